//! The airframe: what the estimator must know about one vehicle.
//!
//! Parsed from TOML with unknown keys refused; a bad file names the file,
//! line and reason. Owns motor geometry (presets numbered as ArduPilot and
//! PX4 number them), which side of the vehicle works harder in wind, what
//! stands for motor power, and the speed-model calibration. It does no I/O
//! beyond reading the file it is given.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::toml_error::{
    find_key_in, find_table, load_toml, parse_table, parse_toml, unknown_key, ConfigError,
};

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
    tilt_judged_deg: Option<f64>,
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
    heading_source: Option<HeadingSource>,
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
const KEYS: &[&str] = &[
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
    /// The steepest lean the tilt term was calibrated on, degrees: beyond
    /// it the term's factor is held at its value there
    /// ([`DragParams::tilt_factor`]). None: no limit.
    pub tilt_judged_deg: Option<f64>,
    /// How far the calibrated model is off for one turn, m/s (1 sd), as
    /// `windhover calibrate` writes it: its leave-one-out speed error beyond
    /// the turns' scatter, or from too few turns that scatter carried
    /// through the fit (`calibrate::propagated_sd`); the self-calibration's
    /// fit uncertainty at 10 m/s. Added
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
    /// The tilt term's factor on the drag area at tilt tan(alpha), the
    /// tilt taken no steeper than the calibration's steepest
    /// (`tilt_judged_deg`). A tilt term is judged only over the leans its
    /// turns flew, and 1 + gamma tan^2 alpha bends fastest beyond them:
    /// on ArduCopter SITL, calibrated with the cross-flow term on winds up
    /// to 7-8.5 m/s and extrapolated, 10-12 m/s winds read 0.6-0.75 m/s
    /// RMS off. Held, a drag that truly has the term reads a wind beyond
    /// the calibration a little low instead (0.2 m/s at 12 m/s from turns
    /// up to 10 m/s: `calibrate`'s tests).
    pub fn tilt_factor(&self, tan_alpha: f64) -> f64 {
        let tan_alpha = match self.tilt_judged_deg {
            Some(deg) => tan_alpha.min(deg.to_radians().tan()),
            None => tan_alpha,
        };
        tilt_factor(self.tilt_coeff, tan_alpha)
    }

    /// CdA for air arriving from `psi_rad` clockwise from the nose.
    /// The drag area a turn of `steps` headings, evenly spread, reads at
    /// flow angle `psi_rad`: the harmonics whose order the step count
    /// divides (a quad's 4th in a 4-step turn), which land at one phase on
    /// every step and so move the turn's mean, and none of the others,
    /// which the turn's headings average out. Applying those step by step
    /// adds only their misfit: on ArduCopter SITL's recorded turns,
    /// calibrated with orders 1, 2 and 4, 16-step turns read 0.12-0.14 m/s
    /// RMS with every harmonic applied and 0.08-0.10 with only the aliased
    /// ones (none at 16 steps), while 4-step turns read 0.12-0.14 with the
    /// 4th applied against 0.27-0.29 without it.
    pub fn cd_area_for_turn(&self, psi_rad: f64, steps: usize) -> f64 {
        let aliased = DragParams {
            harmonics: self
                .harmonics
                .iter()
                .filter(|h| steps > 0 && h.order as usize % steps == 0)
                .cloned()
                .collect(),
            ..self.clone()
        };
        aliased.cd_area_at(psi_rad)
    }

    /// The drag area at flow angle `psi_rad` with every harmonic.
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

    /// What `check-config` says about the airframe, a line each: mass,
    /// motors and power signal; the speed model with its numbers rounded;
    /// the direction method; and where the numbers come from.
    pub fn summary(&self) -> Vec<String> {
        let layout = match &self.motor_layout {
            Some(name) => format!("{} motors, {name}", self.motors.len()),
            None => {
                let az: Vec<f64> = self.motors.iter().map(|m| m.azimuth_deg).collect();
                format!(
                    "{} motors at {} deg (motor 1 first)",
                    self.motors.len(),
                    list(&az, 1)
                )
            }
        };
        let density = match self.air_density {
            AirDensity::Samples => "air density from the samples".to_string(),
            AirDensity::Isa => "air density from the ISA".to_string(),
            AirDensity::Fixed(v) => format!("air density {} kg/m^3", num(v, 3)),
        };
        let speed = match (self.speed_model, &self.drag) {
            (SpeedModel::Paper, _) => "paper model (eqs. 11-12)".to_string(),
            (SpeedModel::Drag, None) => "drag model, no [speed.drag] yet".to_string(),
            (SpeedModel::Drag, Some(d)) => {
                let mut s = format!(
                    "drag model: C_D A {} m^2, linear {} N/(m/s)",
                    num(d.cd_area_m2, 4),
                    num(d.linear_coeff, 3)
                );
                if d.tilt_coeff != 0.0 {
                    s.push_str(&format!(", tilt term {}", num(d.tilt_coeff, 3)));
                }
                if !d.harmonics.is_empty() {
                    let orders: Vec<String> = d.harmonics.iter().map(|h| h.order.to_string()).collect();
                    s.push_str(&format!(", harmonics of order {}", orders.join(", ")));
                }
                if d.model_sd_mps > 0.0 {
                    s.push_str(&format!(", model error {} m/s", num(d.model_sd_mps, 3)));
                }
                s
            }
        };
        let mut direction = self.direction_method.as_str().to_string();
        if self.direction_method == DirectionMethod::Table {
            direction.push_str(&format!(
                " (powers within {} of the spread count as equal)",
                num(self.tie_tolerance, 2)
            ));
        }
        if self.heading_correction_deg != 0.0 || self.heading_correction_sd_deg != 0.0 {
            direction.push_str(&format!(
                ", heading correction {} deg (+- {})",
                num(self.heading_correction_deg, 2),
                num(self.heading_correction_sd_deg, 2)
            ));
        }
        direction.push_str(&format!(
            ", headings from {}",
            match self.heading_source {
                HeadingSource::Autopilot => "the autopilot",
                HeadingSource::Gnss => "the GNSS heading",
                HeadingSource::Auto => "the GNSS heading where present, else the autopilot",
            }
        ));
        let calibration = match self.calibration {
            Some(Calibration::Calibrated) => "calibrated against this vehicle",
            Some(Calibration::Example) => "example numbers from another vehicle",
            Some(Calibration::Uncalibrated) => {
                "uncalibrated: a guess for this vehicle, never fitted in flight"
            }
            None => "not stated (no calibration key)",
        };
        vec![
            format!(
                "airframe: \"{}\", {} kg, {layout}, power signal {}, harder side {}",
                self.name,
                num(self.mass_kg, 3),
                self.power_source.as_str(),
                self.harder_side.as_str()
            ),
            format!("speed: {speed}; {density}"),
            format!("direction: {direction}"),
            format!("calibration: {calibration}"),
        ]
    }

    /// The warning `check-config` gives when the airframe's numbers are not
    /// known to be this vehicle's: its speeds may then be far off, and
    /// nothing in a result would show it.
    pub fn calibration_warning(&self) -> Option<String> {
        const CALIBRATE: &str =
            "calibrate this vehicle (windhover calibrate or self-calibrate) before trusting its speeds";
        let name = &self.name;
        match self.calibration {
            Some(Calibration::Calibrated) => None,
            Some(Calibration::Example) => Some(format!("airframe \"{name}\": example numbers: {CALIBRATE}")),
            Some(Calibration::Uncalibrated) => Some(format!(
                "airframe \"{name}\": uncalibrated numbers (a guess, never fitted in flight): {CALIBRATE}"
            )),
            None => Some(format!(
                "airframe \"{name}\": its file does not say where its numbers come from (no calibration \
                 key): unless they were calibrated against this vehicle, {CALIBRATE}; a file that was says \
                 calibration = \"calibrated\""
            )),
        }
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

/// `v` with at most `decimals` decimals and no trailing zeros ("2", "0.055"),
/// for the lines a person reads (`check-config`).
pub fn num(v: f64, decimals: usize) -> String {
    let s = format!("{:.*}", decimals, v);
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".to_string()
    } else {
        s
    }
}

/// Numbers as a list a person reads: "45, 225, 315, 135".
fn list(v: &[f64], decimals: usize) -> String {
    v.iter().map(|x| num(*x, decimals)).collect::<Vec<_>>().join(", ")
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

    #[test]
    fn keys_are_the_fields_serde_names() {
        let e = parse("zz = 1\nmass_kg = 1.0\nmotors = \"quad-x-px4\"\n").unwrap_err();
        assert!(e.to_string().contains(&unknown_key("zz", KEYS)), "{e}");
    }

    #[test]
    fn calibration_key_is_read() {
        let paper = "mass_kg = 1.0\nmotors = \"quad-x-px4\"\n[speed]\nmodel = \"paper\"\n";
        for (v, want) in [
            ("example", Calibration::Example),
            ("uncalibrated", Calibration::Uncalibrated),
            ("calibrated", Calibration::Calibrated),
        ] {
            let a = parse(&format!("calibration = \"{v}\"\n{paper}")).unwrap();
            assert_eq!(a.calibration, Some(want));
            assert_eq!(a.calibration_warning().is_none(), want == Calibration::Calibrated);
        }
        let a = parse(paper).unwrap();
        assert_eq!(a.calibration, None);
        let warning = a.calibration_warning().unwrap();
        assert!(warning.contains("calibrate this vehicle"), "{warning}");
        let e = parse(&format!("calibration = \"measured\"\n{paper}")).unwrap_err();
        assert_eq!(e.line(), Some(1), "{e}");
        assert!(e.to_string().contains("unknown variant `measured`"), "{e}");
    }

    #[test]
    fn check_str_reports_every_error_at_its_line() {
        let lines = |t: &str| -> Vec<Option<usize>> {
            let e = Airframe::check_str(Path::new("test.toml"), t).unwrap_err();
            e.iter().map(|e| e.line()).collect()
        };
        // Keys and types, each table on its own.
        let t = "mass_kg = \"heavy\"\nmotors = \"quad-x-px4\"\nwingspan = 1\n[speed]\nmodle = \"paper\"\n\
                 [direction]\nmethod = \"compass\"\n";
        assert_eq!(lines(t), vec![Some(1), Some(3), Some(5), Some(7)]);
        // Values.
        let t = "mass_kg = -1.0\nmotors = \"tri\"\n[speed]\nmodel = \"paper\"\n[direction]\ntie_tolerance = 0.7\n";
        assert_eq!(lines(t), vec![Some(1), Some(2), Some(6)]);
        // A drag error points at its key in [speed.drag].
        let t = "mass_kg = 1.0\nmotors = \"quad-x-px4\"\n[direction]\nheading_correction_deg = 1.0\n\
                 [speed.drag]\ncd_area_m2 = 0.05\ntilt_coeff = 9.0\n";
        assert_eq!(lines(t), vec![Some(7)]);
    }

    #[test]
    fn the_tilt_term_is_held_beyond_the_steepest_lean_it_was_judged_on() {
        let af = test_quad("cd_area_m2 = 0.05\ntilt_coeff = -1.0\ntilt_judged_deg = 20.0");
        let d = af.drag.clone().unwrap();
        assert_eq!(d.tilt_judged_deg, Some(20.0));
        let at = |deg: f64| d.tilt_factor(f64::to_radians(deg).tan());
        // Within the judged leans the term acts; beyond them it is held.
        assert!((at(10.0) - tilt_factor(-1.0, 10f64.to_radians().tan())).abs() < 1e-12);
        assert!(at(10.0) > at(20.0));
        assert!((at(35.0) - at(20.0)).abs() < 1e-12);
        let unlimited = DragParams {
            tilt_judged_deg: None,
            ..d.clone()
        };
        assert!(unlimited.tilt_factor(35f64.to_radians().tan()) < at(35.0));
        let e = Airframe::check_str(
            Path::new("t.toml"),
            "mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\ncd_area_m2 = 0.05\ntilt_judged_deg = 90.0\n",
        )
        .unwrap_err();
        assert_eq!(e.iter().map(|e| e.line()).collect::<Vec<_>>(), vec![Some(5)]);
    }
}
