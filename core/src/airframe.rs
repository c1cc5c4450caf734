//! The airframe: what the estimator must know about one vehicle.
//!
//! Parsed from TOML with unknown keys refused; a bad file names the file,
//! line and reason. Owns motor geometry (presets numbered as ArduPilot and
//! PX4 number them), which side of the vehicle works harder in wind, what
//! stands for motor power, and the speed-model calibration. It does no I/O
//! beyond reading the file it is given.
//!
//! This file holds the airframe and the choices it is made of; `parse`
//! reads and checks the file, `motors` and `drag` are the models, and
//! `summary` is what `check-config` says about them.

use serde::{Deserialize, Serialize};

mod drag;
mod motors;
mod parse;
mod summary;

pub use drag::{tilt_factor, DragParams, Harmonic, CROSS_FLOW_TILT_COEFF, TILT_COEFF_RANGE};
pub use motors::{motor_preset, Motor};
pub use parse::AirframeToml;
pub use summary::num;

/// Which motors draw more power when the wind blows (METHOD.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HarderSide {
    /// Motors nearest the downwind direction work harder (drag above the CG).
    #[default]
    Downwind,
    /// Motors nearest the upwind direction work harder.
    Upwind,
}

impl HarderSide {
    /// The name used in configs.
    pub fn as_str(self) -> &'static str {
        match self {
            HarderSide::Downwind => "downwind",
            HarderSide::Upwind => "upwind",
        }
    }
}

/// What the per-motor power columns actually are (the paper allows any
/// quantity tied to motor power).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PowerSource {
    /// Voltage times current from ESC telemetry, W.
    #[default]
    EscPower,
    /// ESC-reported rotor speed, rpm.
    EscRpm,
    /// Motor output PWM, microseconds.
    ServoPwm,
}

impl PowerSource {
    /// The name used in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            PowerSource::EscPower => "esc_power",
            PowerSource::EscRpm => "esc_rpm",
            PowerSource::ServoPwm => "servo_pwm",
        }
    }
}

/// Where an airframe file's numbers come from (its `calibration` key), so
/// that a file copied from the examples cannot pass for this vehicle's own.
/// Absent: not stated, which `check-config` warns about like an example.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Calibration {
    /// Example numbers from someone else's vehicle.
    Example,
    /// A guess for this vehicle (tape measure, spec sheet), never calibrated.
    Uncalibrated,
    /// Calibrated against this vehicle (`windhover calibrate`, the
    /// self-calibration, or a simulator's own drag model for that simulator).
    Calibrated,
}

impl Calibration {
    /// The name used in airframe files.
    pub fn as_str(self) -> &'static str {
        match self {
            Calibration::Example => "example",
            Calibration::Uncalibrated => "uncalibrated",
            Calibration::Calibrated => "calibrated",
        }
    }
}

/// Air density for the drag model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum AirDensity {
    /// From each sample's pressure and temperature, else the ISA at its
    /// altitude, else 1.225 kg/m^3.
    #[default]
    Samples,
    /// The ISA at the sample's altitude (pressure altitude if only pressure is known).
    Isa,
    /// A fixed value, kg/m^3.
    Fixed(f64),
}

impl<'de> Deserialize<'de> for AirDensity {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Name(String),
            Value(f64),
        }
        match Raw::deserialize(d).map_err(|_| {
            serde::de::Error::custom("air_density must be \"samples\", \"isa\" or a number in kg/m^3")
        })? {
            Raw::Name(n) if n == "samples" => Ok(AirDensity::Samples),
            Raw::Name(n) if n == "isa" => Ok(AirDensity::Isa),
            Raw::Name(n) => Err(serde::de::Error::custom(format!(
                "air_density \"{n}\" is not \"samples\", \"isa\" or a number"
            ))),
            Raw::Value(v) if v.is_finite() && (0.3..=1.6).contains(&v) => Ok(AirDensity::Fixed(v)),
            Raw::Value(v) => Err(serde::de::Error::custom(format!(
                "air_density {v} kg/m^3 is outside 0.3..1.6"
            ))),
        }
    }
}

/// Where a point's headings come from (`[direction] heading_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadingSource {
    /// The autopilot's heading (its compass-aided EKF), with the airframe's
    /// compass correction.
    Autopilot,
    /// A dual-antenna GNSS heading (GPS_RAW_INT / GPS2_RAW `yaw`); a point
    /// without one on most of its steps falls back to the autopilot's.
    Gnss,
    /// The GNSS heading when the receiver gives one on most of the steps,
    /// else the autopilot's.
    #[default]
    Auto,
}

impl HeadingSource {
    /// The name in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            HeadingSource::Autopilot => "autopilot",
            HeadingSource::Gnss => "gnss",
            HeadingSource::Auto => "auto",
        }
    }
}

/// Speed model (METHOD.md section 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SpeedModel {
    /// Eqs. 11-12 as the paper writes them.
    Paper,
    /// Calibrated drag balance (default).
    #[default]
    Drag,
}

impl SpeedModel {
    /// The name used in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            SpeedModel::Paper => "paper",
            SpeedModel::Drag => "drag",
        }
    }
}

/// Direction method (METHOD.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DirectionMethod {
    /// The paper's 16-sector motor ranking (eq. 13), circular mean.
    Table,
    /// Power-weighted motor azimuths, continuous.
    PowerVector,
    /// Horizontal projection of the thrust vector (default).
    #[default]
    Tilt,
}

impl DirectionMethod {
    /// The name used in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            DirectionMethod::Table => "table",
            DirectionMethod::PowerVector => "power_vector",
            DirectionMethod::Tilt => "tilt",
        }
    }
}

/// A validated airframe.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Airframe {
    /// Free-form name.
    pub name: String,
    /// Take-off mass, kg.
    pub mass_kg: f64,
    /// Motors in autopilot order (index i is motor i+1's column `p{i+1}`).
    pub motors: Vec<Motor>,
    /// Which side works harder in wind.
    pub harder_side: HarderSide,
    /// What the power columns are.
    pub power_source: PowerSource,
    /// Air density source.
    #[serde(skip)]
    pub air_density: AirDensity,
    /// Default speed model.
    pub speed_model: SpeedModel,
    /// Drag calibration; required for the drag model.
    pub drag: Option<DragParams>,
    /// Default direction method.
    pub direction_method: DirectionMethod,
    /// Table method: two motors count as equal when their powers differ by
    /// less than this fraction of the spread between the strongest and the weakest.
    pub tie_tolerance: f64,
    /// Added to every reported heading (true minus reported, deg): a compass
    /// bias found by `calibrate --self`, or measured otherwise. 0 = none.
    pub heading_correction_deg: f64,
    /// The correction's own 1-sigma, deg (self-calibration's standard
    /// error): folded into every point's heading uncertainty, since the
    /// correction's error is common to every step. 0 = exact or none.
    pub heading_correction_sd_deg: f64,
    /// Where the headings come from: the autopilot's, a GNSS heading, or
    /// the GNSS one where present (the default).
    pub heading_source: HeadingSource,
    /// Where the numbers come from, as the file says (None: it does not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
    /// The preset `motors` names ("quad-x-ardupilot"), None for a list.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_layout: Option<String>,
}

/// A 2 kg PX4 quad with `drag` as its `[speed.drag]` table: the fits'
/// unit tests' airframe.
#[cfg(test)]
pub(crate) fn test_quad(drag: &str) -> Airframe {
    Airframe::from_str(
        std::path::Path::new("t.toml"),
        &format!("mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\n{drag}\n"),
    )
    .unwrap()
}

#[cfg(test)]
mod tests;
