//! Per-step samples of one turn, and their CSV form.
//!
//! One row per yaw step, values averaged over that step's dwell. The CSV is
//! the exchange format between the daemon (which writes one beside every
//! point), `windhover replay`, `windhover estimate` and `windhover calibrate`.
//! Attitude is as MAVLink ATTITUDE gives it: roll right-wing-down positive,
//! pitch nose-up positive, heading clockwise from north.

use std::fmt::Write as _;

/// The averaged telemetry of one yaw step.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct StepSample {
    /// Time of the step (end of its dwell), s, on any monotonic clock.
    pub t_s: f64,
    /// Heading, degrees clockwise from north.
    pub heading_deg: f64,
    /// Roll, degrees, right wing down positive.
    pub roll_deg: f64,
    /// Pitch, degrees, nose up positive.
    pub pitch_deg: f64,
    /// Per-motor power stand-in (W, rpm or PWM as the airframe says); NaN where missing.
    pub power: Vec<f64>,
    /// Static pressure, Pa.
    pub pressure_pa: Option<f64>,
    /// Temperature, degC (the barometer's: see `estimator::density`).
    pub temperature_c: Option<f64>,
    /// Ground velocity north, m/s (residual drift).
    pub vn_mps: Option<f64>,
    /// Ground velocity east, m/s.
    pub ve_mps: Option<f64>,
    /// Altitude above mean sea level, m (for the ISA density fallback).
    pub alt_m_msl: Option<f64>,
}

impl StepSample {
    /// A self-calibration leg whose nose turned through a whole turn while
    /// it was averaged: no heading (`heading_deg` NaN, an empty field in a
    /// CSV), and `roll_deg`, `pitch_deg` its mean tilt vector over the turn
    /// written as the attitude of a body at heading 0 (north).
    pub fn is_turned(&self) -> bool {
        self.heading_deg.is_nan() && self.roll_deg.is_finite() && self.pitch_deg.is_finite()
    }
}

/// The instantaneous horizontal wind during a point (`turbulence`): where
/// the air moves to, m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindAt {
    /// Vehicle time, s.
    pub t_s: f64,
    /// North, m/s.
    pub north_mps: f64,
    /// East, m/s.
    pub east_mps: f64,
    /// The vehicle's heading then, degrees (the windage it adds goes with it).
    pub heading_deg: f64,
}

/// A point's samples: its steps (what the estimator read), and the wind's
/// time series over its turn (what its turbulence was computed from).
/// Reads as its steps where a slice of them is wanted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointSamples {
    /// The steps, in order.
    pub steps: Vec<StepSample>,
    /// The wind at every attitude report of the turn.
    pub wind: Vec<WindAt>,
}

impl std::ops::Deref for PointSamples {
    type Target = [StepSample];
    fn deref(&self) -> &[StepSample] {
        &self.steps
    }
}

/// The wind series as CSV: `t_s,wind_north_mps,wind_east_mps,heading_deg`,
/// the air's velocity (where it moves to) and the vehicle's heading.
pub fn wind_csv(wind: &[WindAt]) -> String {
    let mut out = String::from("t_s,wind_north_mps,wind_east_mps,heading_deg\n");
    for w in wind {
        let _ = writeln!(
            out,
            "{:.3},{:.4},{:.4},{:.2}",
            w.t_s, w.north_mps, w.east_mps, w.heading_deg
        );
    }
    out
}

/// A samples file that cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SamplesError {
    /// No header line.
    #[error("empty file: need a header row")]
    Empty,
    /// Columns the format does not know.
    #[error("unknown column(s): {0}")]
    UnknownColumns(String),
    /// Required columns absent.
    #[error("missing column(s): {0}")]
    MissingColumns(String),
    /// A column named twice.
    #[error("column {0} appears twice")]
    DuplicateColumn(String),
    /// A row with the wrong number of fields.
    #[error("line {line}: {got} fields, header has {want}")]
    FieldCount {
        /// 1-based line.
        line: usize,
        /// Fields found.
        got: usize,
        /// Fields expected.
        want: usize,
    },
    /// A field that is not a number.
    #[error("line {line}, column {column}: \"{value}\" is not a number")]
    NotANumber {
        /// 1-based line.
        line: usize,
        /// Column name.
        column: String,
        /// The text.
        value: String,
    },
    /// No data rows.
    #[error("no data rows")]
    NoRows,
}

const OPTIONAL: [&str; 5] = ["pressure_pa", "temperature_c", "vn_mps", "ve_mps", "alt_m_msl"];
const REQUIRED: [&str; 4] = ["t_s", "heading_deg", "roll_deg", "pitch_deg"];

/// Parse a samples CSV for an airframe with `motor_count` motors.
///
/// Empty fields and `nan` read as missing (NaN / None); the estimator
/// decides what a missing value means.
pub fn parse_csv(text: &str, motor_count: usize) -> Result<Vec<StepSample>, SamplesError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines.next().ok_or(SamplesError::Empty)?;
    let cols: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
    let power_names: Vec<String> = (1..=motor_count).map(|i| format!("p{i}")).collect();
    let mut seen = std::collections::HashSet::new();
    let mut unknown = Vec::new();
    for c in &cols {
        if !seen.insert(c.as_str()) {
            return Err(SamplesError::DuplicateColumn(c.clone()));
        }
        let known =
            REQUIRED.contains(&c.as_str()) || OPTIONAL.contains(&c.as_str()) || power_names.contains(c);
        if !known {
            unknown.push(c.clone());
        }
    }
    if !unknown.is_empty() {
        return Err(SamplesError::UnknownColumns(unknown.join(", ")));
    }
    let missing: Vec<String> = REQUIRED
        .iter()
        .map(|s| s.to_string())
        .chain(power_names.iter().cloned())
        .filter(|c| !cols.contains(c))
        .collect();
    if !missing.is_empty() {
        return Err(SamplesError::MissingColumns(missing.join(", ")));
    }
    let idx = |name: &str| cols.iter().position(|c| c == name);
    let mut out = Vec::new();
    for (i, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(SamplesError::FieldCount {
                line: i + 1,
                got: fields.len(),
                want: cols.len(),
            });
        }
        let num = |name: &str| -> Result<Option<f64>, SamplesError> {
            let Some(j) = idx(name) else { return Ok(None) };
            let f = fields[j];
            if f.is_empty() || f.eq_ignore_ascii_case("nan") {
                return Ok(None);
            }
            f.parse::<f64>().map(Some).map_err(|_| SamplesError::NotANumber {
                line: i + 1,
                column: name.to_string(),
                value: f.to_string(),
            })
        };
        let req = |name: &str| num(name).map(|v| v.unwrap_or(f64::NAN));
        out.push(StepSample {
            t_s: req("t_s")?,
            heading_deg: req("heading_deg")?,
            roll_deg: req("roll_deg")?,
            pitch_deg: req("pitch_deg")?,
            power: power_names.iter().map(|p| req(p)).collect::<Result<_, _>>()?,
            pressure_pa: num("pressure_pa")?,
            temperature_c: num("temperature_c")?,
            vn_mps: num("vn_mps")?,
            ve_mps: num("ve_mps")?,
            alt_m_msl: num("alt_m_msl")?,
        });
    }
    if out.is_empty() {
        return Err(SamplesError::NoRows);
    }
    Ok(out)
}

/// Write samples as CSV (the inverse of [`parse_csv`]); optional columns
/// appear when any row has them.
pub fn to_csv(samples: &[StepSample]) -> String {
    let motor_count = samples.iter().map(|s| s.power.len()).max().unwrap_or(0);
    type Getter = fn(&StepSample) -> Option<f64>;
    let optional: [(&str, Getter); 5] = [
        ("pressure_pa", |s| s.pressure_pa),
        ("temperature_c", |s| s.temperature_c),
        ("vn_mps", |s| s.vn_mps),
        ("ve_mps", |s| s.ve_mps),
        ("alt_m_msl", |s| s.alt_m_msl),
    ];
    let present: Vec<_> = optional
        .iter()
        .filter(|(_, g)| samples.iter().any(|s| g(s).is_some()))
        .collect();
    let mut out = String::from("t_s,heading_deg,roll_deg,pitch_deg");
    for i in 1..=motor_count {
        let _ = write!(out, ",p{i}");
    }
    for (name, _) in &present {
        let _ = write!(out, ",{name}");
    }
    out.push('\n');
    let fmt = |v: f64| {
        if v.is_finite() {
            format!("{v}")
        } else {
            String::new()
        }
    };
    for s in samples {
        let _ = write!(
            out,
            "{},{},{},{}",
            fmt(s.t_s),
            fmt(s.heading_deg),
            fmt(s.roll_deg),
            fmt(s.pitch_deg)
        );
        for i in 0..motor_count {
            let _ = write!(out, ",{}", fmt(s.power.get(i).copied().unwrap_or(f64::NAN)));
        }
        for (_, g) in &present {
            let _ = write!(out, ",{}", g(s).map(fmt).unwrap_or_default());
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let s = vec![StepSample {
            t_s: 1.5,
            heading_deg: 22.5,
            roll_deg: -1.25,
            pitch_deg: 3.0,
            power: vec![100.0, 101.0, f64::NAN, 99.0],
            pressure_pa: Some(101325.0),
            temperature_c: None,
            vn_mps: Some(0.1),
            ve_mps: Some(-0.1),
            alt_m_msl: None,
        }];
        let text = to_csv(&s);
        let back = parse_csv(&text, 4).unwrap();
        assert_eq!(back[0].power[1], 101.0);
        assert!(back[0].power[2].is_nan());
        assert_eq!(back[0].pressure_pa, Some(101325.0));
        assert_eq!(back[0].vn_mps, Some(0.1));
        assert_eq!(back[0].temperature_c, None);
    }

    #[test]
    fn unknown_and_missing_columns_are_named() {
        let e = parse_csv("t_s,heading_deg,roll_deg,pitch_deg,p1,p2,p3,p4,wind\n", 4).unwrap_err();
        assert_eq!(e, SamplesError::UnknownColumns("wind".into()));
        let e = parse_csv("t_s,heading_deg,roll_deg,p1,p2,p3\n", 4).unwrap_err();
        assert_eq!(e, SamplesError::MissingColumns("pitch_deg, p4".into()));
    }

    #[test]
    fn bad_number_names_line_and_column() {
        let e = parse_csv("t_s,heading_deg,roll_deg,pitch_deg,p1,p2,p3\n0,0,0,x,1,1,1\n", 3).unwrap_err();
        assert_eq!(
            e,
            SamplesError::NotANumber {
                line: 2,
                column: "pitch_deg".into(),
                value: "x".into()
            }
        );
    }
}
