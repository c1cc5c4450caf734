//! The files a calibration reads and writes. The turns' reference winds
//! come in as CSV, and the airframe file goes out with its `[speed.drag]`
//! table replaced by the fit.

use crate::airframe::DragParams;

/// Parse a reference CSV: header `file,speed_mps,from_deg`, one row per turn.
pub fn parse_reference(text: &str) -> Result<Vec<(String, f64, f64)>, String> {
    let mut lines = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'));
    let header: Vec<&str> = lines
        .next()
        .ok_or("empty reference file")?
        .split(',')
        .map(str::trim)
        .collect();
    if header != ["file", "speed_mps", "from_deg"] {
        return Err(format!(
            "reference header must be file,speed_mps,from_deg (got {})",
            header.join(",")
        ));
    }
    lines
        .enumerate()
        .map(|(i, l)| {
            let f: Vec<&str> = l.split(',').map(str::trim).collect();
            if f.len() != 3 {
                return Err(format!("reference line {}: need 3 fields", i + 2));
            }
            let num = |s: &str| {
                s.parse::<f64>()
                    .map_err(|_| format!("reference line {}: \"{s}\" is not a number", i + 2))
            };
            Ok((f[0].to_string(), num(f[1])?, num(f[2])?))
        })
        .collect()
}

/// The airframe file with its `[speed.drag]` table replaced by `drag`.
pub fn airframe_toml_with(original: &str, drag: &DragParams) -> Result<String, String> {
    let mut doc: toml::Table = toml::from_str(original).map_err(|e| e.to_string())?;
    let mut d = toml::Table::new();
    d.insert("cd_area_m2".into(), toml::Value::Float(round(drag.cd_area_m2, 6)));
    d.insert(
        "linear_coeff".into(),
        toml::Value::Float(round(drag.linear_coeff, 5)),
    );
    if drag.model_sd_mps > 0.0 {
        d.insert(
            "model_sd_mps".into(),
            toml::Value::Float(round(drag.model_sd_mps, 3)),
        );
    }
    if drag.tilt_coeff != 0.0 {
        d.insert("tilt_coeff".into(), toml::Value::Float(round(drag.tilt_coeff, 4)));
    }
    if let (Some(deg), true) = (drag.tilt_judged_deg, drag.tilt_coeff != 0.0) {
        d.insert("tilt_judged_deg".into(), toml::Value::Float(round(deg, 1)));
    }
    for (key, set) in [
        ("harmonics", &drag.harmonics),
        ("side_harmonics", &drag.side_harmonics),
    ] {
        let hs: Vec<toml::Value> = set
            .iter()
            .map(|h| {
                let mut t = toml::Table::new();
                t.insert("order".into(), toml::Value::Integer(i64::from(h.order)));
                t.insert("cos".into(), toml::Value::Float(round(h.cos, 5)));
                t.insert("sin".into(), toml::Value::Float(round(h.sin, 5)));
                toml::Value::Table(t)
            })
            .collect();
        if !hs.is_empty() {
            d.insert(key.into(), toml::Value::Array(hs));
        }
    }
    let speed = doc
        .entry("speed")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    match speed {
        toml::Value::Table(t) => {
            t.insert("drag".into(), toml::Value::Table(d));
        }
        _ => return Err("`speed` in the airframe is not a table".into()),
    }
    // Whatever the template said (an example, an uncalibrated guess), this
    // file is calibrated against the vehicle.
    doc.insert("calibration".into(), toml::Value::String("calibrated".into()));
    toml::to_string(&doc).map_err(|e| e.to_string())
}

fn round(v: f64, digits: i32) -> f64 {
    let p = 10f64.powi(digits);
    (v * p).round() / p
}
