//! The airframe: what the estimator must know about one vehicle.
//!
//! Parsed from TOML with unknown keys refused; a bad file names the file,
//! line and reason. Owns motor geometry (presets numbered as ArduPilot and
//! PX4 number them), which side of the vehicle works harder in wind, what
//! stands for motor power, and the speed-model calibration. It does no I/O
//! beyond reading the file it is given.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::toml_error::{find_key, load_toml, parse_toml, ConfigError};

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

/// One motor: its number as the autopilot reports it and its azimuth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    /// 1-based motor number (ESC index + 1, SERVO output order).
    pub number: u8,
    /// Degrees clockwise from the nose.
    pub azimuth_deg: f64,
}

/// `motors = "preset"` or an explicit list.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
enum MotorsSpec {
    Preset(String),
    List(Vec<Motor>),
}

/// Motor layouts as the autopilots number them (azimuth clockwise from the nose).
pub fn motor_preset(name: &str) -> Option<Vec<Motor>> {
    // ArduPilot AP_MotorsMatrix: quad X M1 front-right, M2 rear-left,
    // M3 front-left, M4 rear-right; PX4's quad_x mixer numbers the same way.
    let az: &[f64] = match name {
        "quad-x-ardupilot" | "quad-x-px4" => &[45.0, 225.0, 315.0, 135.0],
        // ArduPilot hexa X: M1 90 (right), M2 270, M3 330, M4 150, M5 30, M6 210.
        "hexa-x" => &[90.0, 270.0, 330.0, 150.0, 30.0, 210.0],
        // ArduPilot octo X: 22.5, 202.5, 337.5, 157.5, 67.5, 247.5, 292.5, 112.5.
        "octo-x" => &[22.5, 202.5, 337.5, 157.5, 67.5, 247.5, 292.5, 112.5],
        _ => return None,
    };
    Some(
        az.iter()
            .enumerate()
            .map(|(i, &a)| Motor {
                number: (i + 1) as u8,
                azimuth_deg: a,
            })
            .collect(),
    )
}

/// A heading-dependent term of the drag area: relative amplitude of
/// cos(order*psi) and sin(order*psi), psi = where the air comes from,
/// clockwise from the nose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    /// 1, 2, 3, ...
    pub order: u32,
    /// Relative amplitude of cos(order * psi).
    #[serde(default)]
    pub cos: f64,
    /// Relative amplitude of sin(order * psi).
    #[serde(default)]
    pub sin: f64,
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
    model_sd_mps: Option<f64>,
    #[serde(default)]
    harmonics: Vec<Harmonic>,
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
    #[serde(default)]
    speed: SpeedRaw,
    #[serde(default)]
    direction: DirectionRaw,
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

/// Calibrated drag: F = 1/2 rho CdA(psi) V^2 + k V.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DragParams {
    /// Mean drag area C_D A, m^2.
    pub cd_area_m2: f64,
    /// Linear (rotor momentum) drag, N per m/s.
    pub linear_coeff: f64,
    /// Tilt term gamma: the drag area is C_D A (1 + gamma tan^2 alpha) at
    /// tilt alpha (0 = the quadratic-plus-linear model). A real body's
    /// projected area changes with the tilt the wind causes (its front
    /// turns away from the flow, its top into it), so the force is not
    /// quadratic in speed; the tilt is measured at every step, so this
    /// costs one coefficient. `windhover calibrate --tilt-term` fits it.
    pub tilt_coeff: f64,
    /// How far the calibrated model is off for one turn, m/s (1 sd): its
    /// leave-one-out speed error, written by `windhover calibrate`. Added
    /// in quadrature to the turn's own scatter in `speed_se_mps`, so the
    /// reported uncertainty includes the model's error, not only noise.
    pub model_sd_mps: f64,
    /// Heading-dependent terms of CdA, relative to `cd_area_m2`.
    pub harmonics: Vec<Harmonic>,
}

/// The tilt term both calibrations hold unless told otherwise:
/// C_D A (1 - tan^2 alpha), nearly C_D A cos^2 alpha.
///
/// Why a fixed value: a body leaning by alpha into a horizontal flow meets
/// it on its upright faces at V cos alpha, and by the cross-flow principle
/// (Hoerner, *Fluid-Dynamic Drag*, 1965, ch. 3) their pressure force goes
/// with the square of that normal component and acts along their normal,
/// so its horizontal part is C_D A cos^3 alpha (1 - 1.5 tan^2 alpha for
/// small tilts), while the top faces turned into the flow add some back
/// (a sin^3 alpha term). Gamma lies between -1.5 and 0 on that argument;
/// -1 was chosen where the simulator's four airframes' hover curves
/// (each m g tan alpha against the air speed, 1 to 15 m/s) fitted best,
/// -0.84 to -1.41, so that figure is not an independent test of it.
/// Held, not fitted: a pattern in light wind leans too little to fit
/// it, and fitted on anemometer turns (`TiltTerm::Fitted`) each step's
/// noisy tilt dilutes it towards zero (the accuracy bench: -0.1 to -0.4).
pub const CROSS_FLOW_TILT_COEFF: f64 = -1.0;

/// The tilt terms an airframe may carry: beyond them the drag area could
/// turn negative within the tilts a multicopter flies.
pub const TILT_COEFF_RANGE: std::ops::RangeInclusive<f64> = -1.4..=3.0;

/// The tilt term's factor 1 + gamma tan^2(alpha) on the drag area,
/// floored at 0.2 for tilts beyond any a calibration saw.
pub fn tilt_factor(gamma: f64, tan_alpha: f64) -> f64 {
    (1.0 + gamma * tan_alpha * tan_alpha).max(0.2)
}

impl DragParams {
    /// The tilt term's factor on the drag area at tilt tan(alpha) (floored
    /// at 0.2 for tilts beyond any the calibration saw).
    pub fn tilt_factor(&self, tan_alpha: f64) -> f64 {
        tilt_factor(self.tilt_coeff, tan_alpha)
    }

    /// CdA for air arriving from `psi_rad` clockwise from the nose.
    pub fn cd_area_at(&self, psi_rad: f64) -> f64 {
        let rel: f64 = self
            .harmonics
            .iter()
            .map(|h| {
                let n = f64::from(h.order);
                h.cos * (n * psi_rad).cos() + h.sin * (n * psi_rad).sin()
            })
            .sum();
        // Harmonics are validated to sum below 1 in magnitude; the floor
        // only guards a sample far outside calibration.
        self.cd_area_m2 * (1.0 + rel).max(0.05)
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
}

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
        Airframe::from_toml_checked(raw, path, text, true)
    }

    /// An airframe that may lack its drag calibration (the input to `windhover calibrate`).
    pub fn from_str_uncalibrated(path: &Path, text: &str) -> Result<Airframe, ConfigError> {
        let raw: AirframeToml = parse_toml(path, text)?;
        Airframe::from_toml_checked(raw, path, text, false)
    }

    fn from_toml_checked(
        raw: AirframeToml,
        path: &Path,
        text: &str,
        require_drag: bool,
    ) -> Result<Airframe, ConfigError> {
        let err = |key: &str, reason: String| ConfigError::at_offset(path, text, find_key(text, key), reason);
        if !(raw.mass_kg.is_finite() && raw.mass_kg > 0.05 && raw.mass_kg < 1000.0) {
            return Err(err(
                "mass_kg",
                format!("mass_kg {} must be between 0.05 and 1000 kg", raw.mass_kg),
            ));
        }
        let motors = match raw.motors {
            MotorsSpec::Preset(name) => motor_preset(&name).ok_or_else(|| {
                err(
                    "motors",
                    format!("unknown motor preset \"{name}\" (known: quad-x-ardupilot, quad-x-px4, hexa-x, octo-x)"),
                )
            })?,
            MotorsSpec::List(mut list) => {
                list.sort_by_key(|m| m.number);
                for (i, m) in list.iter().enumerate() {
                    if usize::from(m.number) != i + 1 {
                        return Err(err("motors", "motor numbers must be 1..N, each once".into()));
                    }
                    if !m.azimuth_deg.is_finite() {
                        return Err(err("motors", format!("motor {} azimuth is not a number", m.number)));
                    }
                }
                list
            }
        };
        if motors.len() < 3 || motors.len() > 12 {
            return Err(err("motors", format!("{} motors: need 3 to 12", motors.len())));
        }
        let speed_model = raw.speed.model.unwrap_or_default();
        let drag = match raw.speed.drag {
            None => None,
            Some(d) => Some(drag_params(d, raw.mass_kg).map_err(|(k, r)| err(k, r))?),
        };
        if require_drag && speed_model == SpeedModel::Drag && drag.is_none() {
            return Err(err(
                "model",
                "the drag speed model needs [speed.drag] with cd_area_m2 or bcoef_kg_m2 (or set speed.model = \"paper\")".into(),
            ));
        }
        let heading_correction_deg = raw.direction.heading_correction_deg.unwrap_or(0.0);
        if !(heading_correction_deg.is_finite() && heading_correction_deg.abs() <= 45.0) {
            return Err(err(
                "heading_correction_deg",
                format!("heading_correction_deg {heading_correction_deg} must be within +-45 deg"),
            ));
        }
        let heading_correction_sd_deg = raw.direction.heading_correction_sd_deg.unwrap_or(0.0);
        if !(heading_correction_sd_deg.is_finite() && (0.0..=45.0).contains(&heading_correction_sd_deg)) {
            return Err(err(
                "heading_correction_sd_deg",
                format!("heading_correction_sd_deg {heading_correction_sd_deg} must be in 0..45 deg"),
            ));
        }
        let tie_tolerance = raw.direction.tie_tolerance.unwrap_or(0.15);
        if !(0.0..0.5).contains(&tie_tolerance) {
            return Err(err(
                "tie_tolerance",
                format!("tie_tolerance {tie_tolerance} must be in 0..0.5"),
            ));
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
        })
    }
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
    for h in &harmonics {
        if h.order == 0 || !h.cos.is_finite() || !h.sin.is_finite() {
            return Err((
                "harmonics",
                "each harmonic needs order >= 1 and finite cos, sin".into(),
            ));
        }
    }
    let total: f64 = harmonics.iter().map(|h| h.cos.hypot(h.sin)).sum();
    if total >= 0.9 {
        return Err((
            "harmonics",
            format!("harmonic amplitudes sum to {total:.2}; must stay below 0.9"),
        ));
    }
    let tilt_coeff = d.tilt_coeff.unwrap_or(0.0);
    // Above -1.4 the drag area stays positive up to 40 deg of tilt.
    if !(tilt_coeff.is_finite() && TILT_COEFF_RANGE.contains(&tilt_coeff)) {
        return Err((
            "tilt_coeff",
            format!("tilt_coeff {tilt_coeff} must be in -1.4..3 (the drag area must stay positive)"),
        ));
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
        model_sd_mps,
        harmonics,
    })
}

/// A 2 kg PX4 quad with `drag` as its `[speed.drag]` table: the fits'
/// unit tests' airframe.
#[cfg(test)]
pub(crate) fn test_quad(drag: &str) -> Airframe {
    Airframe::from_str(
        Path::new("t.toml"),
        &format!("mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\n{drag}\n"),
    )
    .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Airframe, ConfigError> {
        Airframe::from_str(Path::new("test.toml"), text)
    }

    #[test]
    fn preset_and_drag() {
        let a =
            parse("mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\n[speed.drag]\ncd_area_m2 = 0.05\n").unwrap();
        assert_eq!(a.motors.len(), 4);
        assert_eq!(a.motors[1].azimuth_deg, 225.0);
        assert_eq!(a.drag.unwrap().cd_area_m2, 0.05);
    }

    #[test]
    fn autopilot_spelling_converts() {
        let a = parse(
            "mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\nbcoef_kg_m2 = 40.0\nmcoef_per_s = 0.15\n",
        )
        .unwrap();
        let d = a.drag.unwrap();
        assert!((d.cd_area_m2 - 0.05).abs() < 1e-12);
        assert!((d.linear_coeff - 0.3).abs() < 1e-12);
    }

    #[test]
    fn bcoef_y_becomes_second_harmonic() {
        let a = parse(
            "mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\nbcoef_kg_m2 = 40.0\nbcoef_y_kg_m2 = 20.0\n",
        )
        .unwrap();
        let d = a.drag.unwrap();
        // Air along the body x axis sees CdA_x = m / B_x.
        assert!((d.cd_area_at(0.0) - 0.05).abs() < 1e-12);
        assert!((d.cd_area_at(std::f64::consts::FRAC_PI_2) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn unknown_key_names_its_line() {
        let e = parse("mass_kg = 2.0\nmotors = \"quad-x-px4\"\nmass_lb = 3\n").unwrap_err();
        assert_eq!(e.line(), Some(3), "{e}");
        assert!(e.to_string().contains("mass_lb"), "{e}");
        assert!(e.to_string().starts_with("test.toml:3:"), "{e}");
    }

    #[test]
    fn wrong_type_names_its_line_and_key() {
        let e = parse("mass_kg = \"heavy\"\nmotors = \"quad-x-px4\"\n").unwrap_err();
        assert_eq!(e.line(), Some(1), "{e}");
        assert!(e.to_string().contains("mass_kg: invalid type"), "{e}");
    }

    #[test]
    fn range_error_names_its_line() {
        let e = parse("motors = \"quad-x-px4\"\nmass_kg = -1.0\n[speed]\nmodel = \"paper\"\n").unwrap_err();
        assert_eq!(e.line(), Some(2), "{e}");
        let e = parse("mass_kg = 1.0\nmotors = \"tri\"\n[speed]\nmodel = \"paper\"\n").unwrap_err();
        assert_eq!(e.line(), Some(2), "{e}");
        assert!(e.to_string().contains("unknown motor preset"), "{e}");
    }

    #[test]
    fn drag_model_without_calibration_is_refused() {
        let e = parse("mass_kg = 1.0\nmotors = \"quad-x-px4\"\n").unwrap_err();
        assert!(e.to_string().contains("[speed.drag]"), "{e}");
    }

    #[test]
    fn explicit_motor_list() {
        let a = parse(
            "mass_kg = 1.0\nmotors = [{ number = 2, azimuth_deg = 180.0 }, { number = 1, azimuth_deg = 0.0 }, { number = 3, azimuth_deg = 90.0 }]\n[speed]\nmodel = \"paper\"\n",
        )
        .unwrap();
        assert_eq!(a.motors[0].azimuth_deg, 0.0);
        assert_eq!(a.motors[1].azimuth_deg, 180.0);
    }

    #[test]
    fn air_density_forms() {
        for (v, want) in [
            ("\"isa\"", AirDensity::Isa),
            ("\"samples\"", AirDensity::Samples),
            ("1.1", AirDensity::Fixed(1.1)),
        ] {
            let a = parse(&format!(
                "mass_kg = 1.0\nmotors = \"quad-x-px4\"\nair_density = {v}\n[speed]\nmodel = \"paper\"\n"
            ))
            .unwrap();
            assert_eq!(a.air_density, want);
        }
        let e = parse("mass_kg = 1.0\nmotors = \"quad-x-px4\"\nair_density = 7.0\n").unwrap_err();
        assert_eq!(e.line(), Some(3), "{e}");
    }
}
