//! Reading and checking an airframe's TOML. Every key and value is checked
//! and each error pointed at its line, and the drag table's two spellings
//! (windhover's and the autopilots') become one `DragParams`.

use std::path::Path;

use serde::Deserialize;

use super::{
    motor_preset, AirDensity, Airframe, Calibration, DirectionMethod, DragParams, HarderSide, Harmonic,
    HeadingSource, Motor, PowerSource, SpeedModel, TILT_COEFF_RANGE,
};
use crate::toml_error::{
    find_key_in, find_table, load_toml, parse_table, parse_toml, unknown_key, ConfigError,
};

/// `motors = "preset"` or an explicit list.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
enum MotorsSpec {
    Preset(String),
    List(Vec<Motor>),
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct DragRaw {
    cd_area_m2: Option<f64>,
    linear_coeff: Option<f64>,
    bcoef_kg_m2: Option<f64>,
    bcoef_y_kg_m2: Option<f64>,
    mcoef_per_s: Option<f64>,
    tilt_coeff: Option<f64>,
    tilt_judged_deg: Option<f64>,
    model_sd_mps: Option<f64>,
    #[serde(default)]
    harmonics: Vec<Harmonic>,
    #[serde(default)]
    side_harmonics: Vec<Harmonic>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PaperRaw {}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpeedRaw {
    model: Option<SpeedModel>,
    drag: Option<DragRaw>,
    // Accepted so a config can name it; the paper model has no parameters.
    #[allow(dead_code)]
    paper: Option<PaperRaw>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct DirectionRaw {
    method: Option<DirectionMethod>,
    tie_tolerance: Option<f64>,
    heading_correction_deg: Option<f64>,
    heading_correction_sd_deg: Option<f64>,
    heading_source: Option<HeadingSource>,
}

/// The airframe table as written in TOML (also embedded in the daemon config).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AirframeToml {
    name: Option<String>,
    mass_kg: f64,
    motors: MotorsSpec,
    #[serde(default)]
    harder_side: HarderSide,
    #[serde(default)]
    power_source: PowerSource,
    #[serde(default)]
    air_density: AirDensity,
    calibration: Option<Calibration>,
    #[serde(default)]
    speed: SpeedRaw,
    #[serde(default)]
    direction: DirectionRaw,
}

/// `AirframeToml`'s keys in the order of its fields: an unknown key found
/// by `Airframe::check_str` is named with these, as serde names them.
pub(super) const KEYS: &[&str] = &[
    "name",
    "mass_kg",
    "motors",
    "harder_side",
    "power_source",
    "air_density",
    "calibration",
    "speed",
    "direction",
];

impl Airframe {
    /// Load and validate an airframe file.
    pub fn load(path: &Path) -> Result<Airframe, ConfigError> {
        let (raw, text): (AirframeToml, String) = load_toml(path)?;
        Airframe::from_toml(raw, path, &text)
    }

    /// Parse an airframe from TOML text (`path` names it in errors).
    pub fn from_str(path: &Path, text: &str) -> Result<Airframe, ConfigError> {
        let raw: AirframeToml = parse_toml(path, text)?;
        Airframe::from_toml(raw, path, text)
    }

    /// Validate a parsed table; `text` is the source, to point errors at lines.
    pub fn from_toml(raw: AirframeToml, path: &Path, text: &str) -> Result<Airframe, ConfigError> {
        Airframe::validate(raw, path, text, "", true).map_err(|e| first(path, e))
    }

    /// An airframe that may lack its drag calibration (the input to `windhover calibrate`).
    pub fn from_str_uncalibrated(path: &Path, text: &str) -> Result<Airframe, ConfigError> {
        let raw: AirframeToml = parse_toml(path, text)?;
        Airframe::validate(raw, path, text, "", false).map_err(|e| first(path, e))
    }

    /// Read and check an airframe file, reporting every error found (`load`
    /// stops at the first); with the file's text.
    pub fn check_file(path: &Path) -> Result<(Airframe, String), Vec<ConfigError>> {
        let text = std::fs::read_to_string(path).map_err(|source| {
            vec![ConfigError::Read {
                path: path.to_path_buf(),
                source,
            }]
        })?;
        let a = Airframe::check_str(path, &text)?;
        Ok((a, text))
    }

    /// Check an airframe's text, reporting every error found: a syntax
    /// error (which stops there, the rest cannot be read), then every key
    /// and table on its own (unknown keys, types), then the values.
    pub fn check_str(path: &Path, text: &str) -> Result<Airframe, Vec<ConfigError>> {
        let errors = structure_errors(path, text);
        if !errors.is_empty() {
            return Err(errors);
        }
        // Each key read on its own; now the whole, as `from_str` reads it.
        let raw: AirframeToml = parse_toml(path, text).map_err(|e| vec![e])?;
        Airframe::validate(raw, path, text, "", true)
    }

    /// Validate a parsed table, every value error at once. `table` is the
    /// TOML table the airframe's keys stand in, to point errors at their
    /// lines: "" for an airframe file, "airframe" inline in a daemon config.
    pub fn check_toml(
        raw: AirframeToml,
        path: &Path,
        text: &str,
        table: &str,
    ) -> Result<Airframe, Vec<ConfigError>> {
        Airframe::validate(raw, path, text, table, true)
    }

    fn validate(
        raw: AirframeToml,
        path: &Path,
        text: &str,
        table: &str,
        require_drag: bool,
    ) -> Result<Airframe, Vec<ConfigError>> {
        // `sub` is a table under the airframe's root ("", "speed",
        // "speed.drag", "direction"); a key that is not written points at
        // the table it would be in (a table of that name, or its parent).
        let at = |sub: &str, key: &str| {
            let t = match (table, sub) {
                ("", s) => s.to_string(),
                (t, "") => t.to_string(),
                (t, s) => format!("{t}.{s}"),
            };
            let inner = if t.is_empty() {
                key.to_string()
            } else {
                format!("{t}.{key}")
            };
            find_key_in(text, &t, key)
                .or_else(|| find_table(text, &inner))
                .or_else(|| find_table(text, &t))
        };
        let mut errors = Vec::new();
        let mut fail = |sub: &str, key: &str, reason: String| {
            errors.push(ConfigError::at_offset(path, text, at(sub, key), reason));
        };
        let mass_ok = raw.mass_kg.is_finite() && raw.mass_kg > 0.05 && raw.mass_kg < 1000.0;
        if !mass_ok {
            fail(
                "",
                "mass_kg",
                format!("mass_kg {} must be between 0.05 and 1000 kg", raw.mass_kg),
            );
        }
        let (motors, motor_layout) = match raw.motors {
            MotorsSpec::Preset(name) => match motor_preset(&name) {
                Some(m) => (m, Some(name)),
                None => {
                    fail(
                        "",
                        "motors",
                        format!("unknown motor preset \"{name}\" (known: quad-x-ardupilot, quad-x-px4, hexa-x, octo-x)"),
                    );
                    (Vec::new(), None)
                }
            },
            MotorsSpec::List(mut list) => {
                list.sort_by_key(|m| m.number);
                let bad = list.iter().enumerate().find_map(|(i, m)| {
                    if usize::from(m.number) != i + 1 {
                        Some("motor numbers must be 1..N, each once".to_string())
                    } else if !m.azimuth_deg.is_finite() {
                        Some(format!("motor {} azimuth is not a number", m.number))
                    } else {
                        None
                    }
                });
                match bad {
                    Some(why) => fail("", "motors", why),
                    None if list.len() < 3 || list.len() > 12 => {
                        fail("", "motors", format!("{} motors: need 3 to 12", list.len()))
                    }
                    None => {}
                }
                (list, None)
            }
        };
        let speed_model = raw.speed.model.unwrap_or_default();
        let drag_given = raw.speed.drag.is_some();
        // A drag given in the autopilots' spelling is converted with the
        // mass: with a wrong mass its errors would be about the mass.
        let drag = match raw.speed.drag {
            Some(d) if mass_ok => match drag_params(d, raw.mass_kg) {
                Ok(p) => Some(p),
                Err((k, r)) => {
                    fail(if k == "drag" { "speed" } else { "speed.drag" }, k, r);
                    None
                }
            },
            _ => None,
        };
        if require_drag && speed_model == SpeedModel::Drag && !drag_given {
            fail(
                "speed",
                "model",
                "the drag speed model needs [speed.drag] with cd_area_m2 or bcoef_kg_m2 (or set speed.model = \"paper\")".into(),
            );
        }
        let heading_correction_deg = raw.direction.heading_correction_deg.unwrap_or(0.0);
        if !(heading_correction_deg.is_finite() && heading_correction_deg.abs() <= 45.0) {
            fail(
                "direction",
                "heading_correction_deg",
                format!("heading_correction_deg {heading_correction_deg} must be within +-45 deg"),
            );
        }
        let heading_correction_sd_deg = raw.direction.heading_correction_sd_deg.unwrap_or(0.0);
        if !(heading_correction_sd_deg.is_finite() && (0.0..=45.0).contains(&heading_correction_sd_deg)) {
            fail(
                "direction",
                "heading_correction_sd_deg",
                format!("heading_correction_sd_deg {heading_correction_sd_deg} must be in 0..45 deg"),
            );
        }
        let tie_tolerance = raw.direction.tie_tolerance.unwrap_or(0.15);
        if !(0.0..0.5).contains(&tie_tolerance) {
            fail(
                "direction",
                "tie_tolerance",
                format!("tie_tolerance {tie_tolerance} must be in 0..0.5"),
            );
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        Ok(Airframe {
            name: raw.name.unwrap_or_else(|| path.display().to_string()),
            mass_kg: raw.mass_kg,
            motors,
            harder_side: raw.harder_side,
            power_source: raw.power_source,
            air_density: raw.air_density,
            speed_model,
            drag,
            direction_method: raw.direction.method.unwrap_or_default(),
            tie_tolerance,
            heading_correction_deg,
            heading_correction_sd_deg,
            heading_source: raw.direction.heading_source.unwrap_or_default(),
            calibration: raw.calibration,
            motor_layout,
        })
    }
}

/// The first of a check's errors (what `load` and `from_str` stop at).
fn first(path: &Path, errors: Vec<ConfigError>) -> ConfigError {
    errors
        .into_iter()
        .next()
        .unwrap_or_else(|| ConfigError::whole_file(path, "the airframe was refused"))
}

/// The structure errors of an airframe file, every one: a syntax error
/// (then only that), unknown top-level keys, and each key's or table's own
/// type and keys, each read on its own; in the order they stand in the file.
fn structure_errors(path: &Path, text: &str) -> Vec<ConfigError> {
    let doc: toml::Table = match parse_toml(path, text) {
        Ok(d) => d,
        Err(e) => return vec![e],
    };
    let mut errors: Vec<ConfigError> = doc
        .keys()
        .filter(|k| !KEYS.contains(&k.as_str()))
        .map(|k| {
            let at = find_key_in(text, "", k).or_else(|| find_table(text, k));
            ConfigError::at_offset(path, text, at, unknown_key(k, KEYS))
        })
        .collect();
    fn one<T: serde::de::DeserializeOwned>(
        path: &Path,
        text: &str,
        key: &str,
        required: bool,
        errors: &mut Vec<ConfigError>,
    ) {
        match parse_table::<T>(path, text, key) {
            Ok(Some(_)) => {}
            Ok(None) if required => {
                errors.push(ConfigError::whole_file(path, format!("missing field `{key}`")))
            }
            Ok(None) => {}
            Err(e) => errors.push(e),
        }
    }
    one::<String>(path, text, "name", false, &mut errors);
    one::<f64>(path, text, "mass_kg", true, &mut errors);
    one::<MotorsSpec>(path, text, "motors", true, &mut errors);
    one::<HarderSide>(path, text, "harder_side", false, &mut errors);
    one::<PowerSource>(path, text, "power_source", false, &mut errors);
    one::<AirDensity>(path, text, "air_density", false, &mut errors);
    one::<Calibration>(path, text, "calibration", false, &mut errors);
    one::<SpeedRaw>(path, text, "speed", false, &mut errors);
    one::<DirectionRaw>(path, text, "direction", false, &mut errors);
    errors.sort_by_key(|e| e.line_col().unwrap_or((usize::MAX, 0)));
    errors
}

/// Turn the drag table, in either spelling, into CdA and k.
fn drag_params(d: DragRaw, mass_kg: f64) -> Result<DragParams, (&'static str, String)> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let mut harmonics = d.harmonics;
    let cd_area_m2 = match (d.cd_area_m2, d.bcoef_kg_m2) {
        (Some(_), Some(_)) => {
            return Err(("bcoef_kg_m2", "give cd_area_m2 or bcoef_kg_m2, not both".into()));
        }
        // Zero is allowed for a purely linear drag (e.g. PX4's SIH), when
        // linear_coeff is positive (checked below).
        (Some(a), None) if a.is_finite() && (0.0..10.0).contains(&a) => a,
        (Some(a), None) => return Err(("cd_area_m2", format!("cd_area_m2 {a} must be in [0, 10) m^2"))),
        (None, Some(b)) if positive(b) => {
            // The autopilots' ballistic coefficient B = m / CdA.
            let ax = mass_kg / b;
            if let Some(by) = d.bcoef_y_kg_m2 {
                if !positive(by) {
                    return Err(("bcoef_y_kg_m2", format!("bcoef_y_kg_m2 {by} must be positive")));
                }
                // CdA(psi) = CdA_x cos^2 psi + CdA_y sin^2 psi
                //          = mean + (CdA_x - CdA_y)/2 cos(2 psi).
                let ay = mass_kg / by;
                let mean = 0.5 * (ax + ay);
                harmonics.push(Harmonic {
                    order: 2,
                    cos: 0.5 * (ax - ay) / mean,
                    sin: 0.0,
                });
                mean
            } else {
                ax
            }
        }
        (None, Some(b)) => return Err(("bcoef_kg_m2", format!("bcoef_kg_m2 {b} must be positive"))),
        (None, None) => return Err(("drag", "[speed.drag] needs cd_area_m2 or bcoef_kg_m2".into())),
    };
    if d.bcoef_y_kg_m2.is_some() && d.bcoef_kg_m2.is_none() {
        return Err(("bcoef_y_kg_m2", "bcoef_y_kg_m2 goes with bcoef_kg_m2".into()));
    }
    let linear_coeff = match (d.linear_coeff, d.mcoef_per_s) {
        (Some(_), Some(_)) => {
            return Err(("mcoef_per_s", "give linear_coeff or mcoef_per_s, not both".into()))
        }
        (Some(k), None) => k,
        // The autopilots' momentum-drag coefficient is specific force per m/s.
        (None, Some(mu)) => mu * mass_kg,
        (None, None) => 0.0,
    };
    if !(linear_coeff.is_finite() && linear_coeff >= 0.0) {
        return Err((
            "linear_coeff",
            format!("linear drag {linear_coeff} N/(m/s) must be >= 0"),
        ));
    }
    if cd_area_m2 == 0.0 && linear_coeff <= 0.0 {
        return Err((
            "cd_area_m2",
            "cd_area_m2 = 0 needs a positive linear_coeff: the drag model would be zero".into(),
        ));
    }
    for (key, set) in [("harmonics", &harmonics), ("side_harmonics", &d.side_harmonics)] {
        if set
            .iter()
            .any(|h| h.order == 0 || !h.cos.is_finite() || !h.sin.is_finite())
        {
            return Err((key, format!("each of {key} needs order >= 1 and finite cos, sin")));
        }
        let total: f64 = set.iter().map(|h| h.cos.hypot(h.sin)).sum();
        if total >= 0.9 {
            return Err((
                key,
                format!("{key} amplitudes sum to {total:.2}; must stay below 0.9"),
            ));
        }
    }
    let tilt_coeff = d.tilt_coeff.unwrap_or(0.0);
    // Above -1.4 the drag area stays positive up to 40 deg of tilt.
    if !(tilt_coeff.is_finite() && TILT_COEFF_RANGE.contains(&tilt_coeff)) {
        return Err((
            "tilt_coeff",
            format!("tilt_coeff {tilt_coeff} must be in -1.4..3 (the drag area must stay positive)"),
        ));
    }
    if let Some(deg) = d.tilt_judged_deg {
        if !(deg.is_finite() && deg > 0.0 && deg < 60.0) {
            return Err((
                "tilt_judged_deg",
                format!("tilt_judged_deg {deg} must be in (0, 60) degrees"),
            ));
        }
    }
    let model_sd_mps = d.model_sd_mps.unwrap_or(0.0);
    if !(model_sd_mps.is_finite() && (0.0..5.0).contains(&model_sd_mps)) {
        return Err((
            "model_sd_mps",
            format!("model_sd_mps {model_sd_mps} must be in [0, 5) m/s"),
        ));
    }
    Ok(DragParams {
        cd_area_m2,
        linear_coeff,
        tilt_coeff,
        tilt_judged_deg: d.tilt_judged_deg,
        model_sd_mps,
        harmonics,
        side_harmonics: d.side_harmonics,
    })
}
