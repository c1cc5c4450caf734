//! The daemon's configuration file (one per vehicle).
//!
//! Parsed into typed values with unknown keys refused; a bad file stops
//! startup with the file, line and reason. Never falls back to defaults
//! silently: every default is documented in the README's table.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::airframe::{Airframe, AirframeToml};
use crate::manoeuvre::{ManoeuvreConfig, Safety, TurnMode};
use crate::pattern::PatternConfig;
use crate::toml_error::{find_key, ConfigError};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinkToml {
    address: String,
    system_id: Option<u8>,
    #[serde(default = "default_component")]
    component_id: u8,
    target_system: Option<u8>,
    signing_key_file: Option<PathBuf>,
    #[serde(default)]
    require_signing: bool,
    signing_timestamp_file: Option<PathBuf>,
}

fn default_component() -> u8 {
    191
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ManoeuvreToml {
    steps: Option<usize>,
    first_heading_deg: Option<f64>,
    yaw_rate_dps: Option<f64>,
    heading_tolerance_deg: Option<f64>,
    heading_bound_deg: Option<f64>,
    heading_prior_sd_deg: Option<f64>,
    settle_s: Option<f64>,
    dwell_s: Option<f64>,
    step_timeout_s: Option<f64>,
    mode: Option<String>,
    turns: Option<usize>,
    alternate: Option<bool>,
    target_speed_se_mps: Option<f64>,
    max_turns: Option<usize>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ControlToml {
    take_control: Option<bool>,
    restore_mode: Option<bool>,
    #[serde(default)]
    allow_unsigned_take_control: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TriggerToml {
    #[serde(default)]
    on_start: bool,
    #[serde(default = "yes")]
    mavlink_command: bool,
    #[serde(default)]
    profile_alts_m: Vec<f64>,
    #[serde(default = "default_allowed_systems")]
    allowed_systems: Vec<u8>,
    rc_channel: Option<u8>,
    rc_high_us: Option<u16>,
    rc_low_us: Option<u16>,
    rc_debounce_s: Option<f64>,
    mission: Option<MissionToml>,
}

/// `[trigger] mission = true` (every waypoint) or a list of item numbers.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum MissionToml {
    All(bool),
    Items(Vec<u16>),
}

impl Default for TriggerToml {
    fn default() -> Self {
        TriggerToml {
            on_start: false,
            mavlink_command: true,
            profile_alts_m: Vec::new(),
            allowed_systems: default_allowed_systems(),
            rc_channel: None,
            rc_high_us: None,
            rc_low_us: None,
            rc_debounce_s: None,
            mission: None,
        }
    }
}

/// The ground station's usual system id.
fn default_allowed_systems() -> Vec<u8> {
    vec![255]
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputToml {
    #[serde(default = "default_results")]
    results: PathBuf,
    #[serde(default = "yes")]
    publish_wind: bool,
    #[serde(default = "yes")]
    publish_wind_cov: bool,
    tlog: Option<PathBuf>,
}

impl Default for OutputToml {
    fn default() -> Self {
        OutputToml {
            results: default_results(),
            publish_wind: true,
            publish_wind_cov: true,
            tlog: None,
        }
    }
}

fn default_results() -> PathBuf {
    PathBuf::from("/var/lib/windhover/results.jsonl")
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SafetyToml {
    max_tilt_deg: Option<f64>,
    max_drift_m: Option<f64>,
    abort_drift_m: Option<f64>,
    min_battery_pct: Option<f64>,
    min_alt_m: Option<f64>,
    max_alt_m: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct CalibrationToml {
    speeds_mps: Option<Vec<f64>>,
    axes: Option<usize>,
    leg_s: Option<f64>,
    leg_settle_s: Option<f64>,
    max_radius_m: Option<f64>,
    max_ground_speed_mps: Option<f64>,
    max_height_error_m: Option<f64>,
    max_duration_s: Option<f64>,
    spin: Option<bool>,
    adapt_speeds: Option<bool>,
    top_air_speed_mps: Option<f64>,
    output: Option<PathBuf>,
    apply: Option<bool>,
    follow_gyro: Option<bool>,
}

/// `[export]`: the WMO UAS campaign's ids for `windhover export`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ExportToml {
    operator_id: Option<String>,
    airframe_id: Option<String>,
    processing_level: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DaemonToml {
    link: LinkToml,
    airframe: toml::Table,
    #[serde(default)]
    manoeuvre: ManoeuvreToml,
    #[serde(default)]
    control: ControlToml,
    #[serde(default)]
    trigger: TriggerToml,
    #[serde(default)]
    output: OutputToml,
    #[serde(default)]
    safety: SafetyToml,
    #[serde(default)]
    calibration: CalibrationToml,
    #[serde(default)]
    export: ExportToml,
}

/// MAVLink link settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// mavlink address: serial:DEV:BAUD, udpin:, udpout:, tcpin:, tcpout:.
    pub address: String,
    /// Our system id (None: the autopilot's).
    pub system_id: Option<u8>,
    /// Our component id (191: onboard computer).
    pub component_id: u8,
    /// The autopilot to talk to (None: the first heard).
    pub target_system: Option<u8>,
    /// MAVLink 2 signing key file (32 bytes raw, or 64 hex digits).
    pub signing_key_file: Option<PathBuf>,
    /// Refuse unsigned incoming frames.
    pub require_signing: bool,
    /// Where the last signing timestamp is kept across restarts.
    pub signing_timestamp_file: Option<PathBuf>,
}

/// Triggers.
#[derive(Debug, Clone, PartialEq)]
pub struct TriggerConfig {
    /// Measure once as soon as the preconditions hold.
    pub on_start: bool,
    /// Accept MAV_CMD_USER_1 from a GCS.
    pub mavlink_command: bool,
    /// Heights above take-off for a profile.
    pub profile_alts_m: Vec<f64>,
    /// Systems whose MAV_CMD_USER_1 we obey (besides the autopilot's own).
    pub allowed_systems: Vec<u8>,
    /// An RC switch that measures on its rising edge and calls the job
    /// off when moved back.
    pub rc: Option<RcTrigger>,
    /// Measure when the autopilot's mission reaches a waypoint.
    pub mission: Option<MissionTrigger>,
}

/// `[trigger] mission`.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionTrigger {
    /// Only these item numbers (as MISSION_ITEM_REACHED numbers them:
    /// ArduPilot's first item after home is 1, PX4's first is 0); None =
    /// every item reached.
    pub items: Option<Vec<u16>>,
}

/// `[trigger] rc_channel` and its thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RcTrigger {
    /// 1-based RC channel.
    pub channel: u8,
    /// At or above: the switch is up, us.
    pub high_us: u16,
    /// At or below: the switch is down, us.
    pub low_us: u16,
    /// A position must hold this long to count, s.
    pub debounce_s: f64,
}

/// Outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputConfig {
    /// Results file (JSON lines).
    pub results: PathBuf,
    /// Send WIND after each point.
    pub publish_wind: bool,
    /// Send WIND_COV after each point.
    pub publish_wind_cov: bool,
    /// Record the link to this telemetry log.
    pub tlog: Option<PathBuf>,
}

/// The whole daemon configuration, validated.
#[derive(Debug, Clone)]
pub struct DaemonConfig {
    /// Link.
    pub link: LinkConfig,
    /// The vehicle.
    pub airframe: Airframe,
    /// How to fly.
    pub manoeuvre: ManoeuvreConfig,
    /// Triggers.
    pub trigger: TriggerConfig,
    /// Outputs.
    pub output: OutputConfig,
    /// `[control] allow_unsigned_take_control`: the operator accepted that
    /// an unauthenticated command may switch the vehicle's mode.
    pub allow_unsigned_take_control: bool,
    /// The airframe as TOML text (the file `[airframe] file` names, or the
    /// inline tables): self-calibration writes its result into a copy.
    pub airframe_source: String,
    /// `[calibration] output`: where a self-calibrated airframe goes (None:
    /// beside the results, named by the time).
    pub calibration_output: Option<PathBuf>,
    /// `[calibration] apply`: points measured later in the same run use
    /// the self-calibrated airframe (drag and heading correction).
    pub calibration_apply: bool,
    /// `[calibration] follow_gyro`: with `apply`, later points refer their
    /// headings to the pattern's end through the gyros, so the compass
    /// correction follows what the autopilot's heading did since.
    pub calibration_follow_gyro: bool,
    /// `[export] operator_id` and `airframe_id`, checked, for the WMO UAS
    /// export (None when the table is absent).
    pub export: Option<crate::export::UasdcIds>,
}

impl DaemonConfig {
    /// The link authenticates its peer (MAVLink 2 signing with a key).
    pub fn is_signed(&self) -> bool {
        self.link.signing_key_file.is_some()
    }

    /// One sentence for `check-config`: who may command the daemon, and what
    /// a command can make it do.
    pub fn control_summary(&self) -> String {
        let who = if self.is_signed() {
            let req = if self.link.require_signing {
                "unsigned frames are dropped"
            } else {
                "unsigned frames are read but their commands ignored"
            };
            format!(
                "signed link ({req}); commands from systems {:?} and the autopilot",
                self.trigger.allowed_systems
            )
        } else {
            format!(
                "UNSIGNED link: anyone who can reach it can pose as systems {:?} or the autopilot",
                self.trigger.allowed_systems
            )
        };
        let what = match (self.manoeuvre.take_control, self.is_signed()) {
            (true, true) => "a trigger may switch the mode itself (take_control)",
            (true, false) => {
                "a trigger may switch the mode itself (take_control, accepted unsigned by allow_unsigned_take_control)"
            }
            (false, _) => "a trigger only turns the vehicle in the mode the pilot chose (take_control off)",
        };
        format!("{who}; {what}")
    }
}

/// `[calibration]`: the self-calibration pattern, checked to fit its own limits.
fn calibration(
    path: &Path,
    text: &str,
    c: &CalibrationToml,
    airframe: &Airframe,
) -> Result<PatternConfig, ConfigError> {
    let d = PatternConfig::default();
    let f = |key: &str, v: Option<f64>, def: f64, lo: f64, hi: f64| {
        check_range(path, text, key, v.unwrap_or(def), lo, hi)
    };
    let speeds = c.speeds_mps.clone().unwrap_or(d.speeds_mps.clone());
    for v in &speeds {
        check_range(path, text, "speeds_mps", *v, 0.5, 15.0)?;
    }
    let axes = c.axes.unwrap_or(d.axes);
    if !(2..=8).contains(&axes) {
        return Err(ConfigError::at_offset(
            path,
            text,
            find_key(text, "axes"),
            format!("axes = {axes}: need 2 to 8"),
        ));
    }
    let p = PatternConfig {
        speeds_mps: speeds,
        axes,
        leg_s: f("leg_s", c.leg_s, d.leg_s, 4.0, 60.0)?,
        leg_settle_s: f("leg_settle_s", c.leg_settle_s, d.leg_settle_s, 0.0, 30.0)?,
        max_radius_m: f("max_radius_m", c.max_radius_m, d.max_radius_m, 5.0, 1000.0)?,
        max_ground_speed_mps: f(
            "max_ground_speed_mps",
            c.max_ground_speed_mps,
            d.max_ground_speed_mps,
            0.5,
            15.0,
        )?,
        max_height_error_m: f(
            "max_height_error_m",
            c.max_height_error_m,
            d.max_height_error_m,
            0.5,
            20.0,
        )?,
        max_duration_s: f("max_duration_s", c.max_duration_s, d.max_duration_s, 30.0, 1800.0)?,
        spin: c.spin.unwrap_or(d.spin),
        top_air_speed_mps: match (
            c.adapt_speeds.unwrap_or(d.top_air_speed_mps.is_some()),
            c.top_air_speed_mps,
        ) {
            (true, v) => Some(f(
                "top_air_speed_mps",
                v,
                crate::pattern::TOP_AIR_SPEED_MPS,
                3.0,
                25.0,
            )?),
            (false, None) => None,
            (false, Some(_)) => {
                return Err(ConfigError::at_offset(
                    path,
                    text,
                    find_key(text, "top_air_speed_mps"),
                    "top_air_speed_mps with adapt_speeds = false: it would do nothing",
                ))
            }
        },
        // The first hover's wind is read with the drag known before the
        // pattern: the tape-measure guess, or an earlier calibration.
        hover_drag: Some(crate::pattern::HoverDrag::of(airframe)),
        ..d
    };
    crate::pattern::check(&p).map_err(|why| {
        ConfigError::at_offset(
            path,
            text,
            text.find("[calibration]"),
            format!("[calibration]: {why}"),
        )
    })?;
    Ok(p)
}

fn check_range(path: &Path, text: &str, key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(ConfigError::at_offset(
            path,
            text,
            find_key(text, key),
            format!("{key} = {v} is outside {lo}..{hi}"),
        ))
    }
}

/// A link address the connection will understand: mavlink's own parser
/// only splits off the protocol, so "udpout:nohostport" would pass it and
/// fail at every connect instead of at startup.
/// Check a link address string the way the config does (also for `--link`).
pub fn check_address(a: &str) -> Result<(), String> {
    const FORMS: &str =
        "serial:DEVICE:BAUD, udpin:ADDR:PORT, udpout:HOST:PORT, tcpin:ADDR:PORT or tcpout:HOST:PORT";
    let Some((proto, rest)) = a.split_once(':') else {
        return Err(format!("need one of {FORMS}"));
    };
    match proto {
        "serial" => match rest.rsplit_once(':') {
            Some((dev, baud)) if !dev.is_empty() && baud.parse::<u32>().is_ok_and(|b| b > 0) => Ok(()),
            _ => Err("need serial:DEVICE:BAUD, e.g. serial:/dev/serial0:921600".into()),
        },
        "udpbcast" => Err(
            "udpbcast would obey anyone on the network: use udpout:HOST:PORT to the autopilot's address"
                .into(),
        ),
        "udpin" | "udpout" | "tcpin" | "tcpout" => match rest.rsplit_once(':') {
            Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(()),
            _ => Err(format!("need {proto}:HOST:PORT, e.g. {proto}:127.0.0.1:14550")),
        },
        "file" if !rest.is_empty() => Ok(()),
        _ => Err(format!("unknown protocol `{proto}`: need one of {FORMS}")),
    }
}

impl DaemonConfig {
    /// Load and validate a daemon config; relative paths are taken from the
    /// config file's folder.
    pub fn load(path: &Path) -> Result<DaemonConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        DaemonConfig::from_text(path, &text, path.parent().unwrap_or(Path::new(".")), None)
    }

    /// Parse a config from text. `path` names it in errors, `base` is where
    /// relative paths start, and `airframe_text` (for embedded configs)
    /// stands in for the file that `[airframe] file` names.
    pub fn from_text(
        path: &Path,
        text: &str,
        base: &Path,
        airframe_text: Option<&str>,
    ) -> Result<DaemonConfig, ConfigError> {
        let raw: DaemonToml = crate::toml_error::parse_toml(path, text)?;
        let text = text.to_string();
        let rel = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        check_address(&raw.link.address)
            .and_then(|()| {
                mavlink::ConnectionAddress::parse_address(&raw.link.address)
                    .map(drop)
                    .map_err(|e| e.to_string())
            })
            .map_err(|why| {
                ConfigError::at_offset(
                    path,
                    &text,
                    find_key(&text, "address"),
                    format!("link address {:?}: {why}", raw.link.address),
                )
            })?;

        // [airframe] is either `file = "..."` or the airframe tables inline.
        let (airframe, airframe_source) = if let Some(file) = raw.airframe.get("file") {
            if raw.airframe.len() != 1 {
                return Err(ConfigError::at_offset(
                    path,
                    &text,
                    text.find("[airframe]"),
                    "[airframe] has `file` and other keys: give one or the other",
                ));
            }
            let Some(f) = file.as_str() else {
                return Err(ConfigError::at_offset(
                    path,
                    &text,
                    find_key(&text, "file"),
                    "file must be a string",
                ));
            };
            match airframe_text {
                Some(t) => (Airframe::from_str(Path::new(f), t)?, t.to_string()),
                None => (
                    Airframe::load(&rel(Path::new(f))).map_err(|e| match e {
                        // A file that is not there is this file's mistake: name our line.
                        ConfigError::Read { path: af, source } => ConfigError::at_offset(
                            path,
                            &text,
                            find_key(&text, "file"),
                            format!("[airframe] file {}: cannot read: {source}", af.display()),
                        ),
                        e => e,
                    })?,
                    // Read once more for its text: it was just read whole.
                    std::fs::read_to_string(rel(Path::new(f))).unwrap_or_default(),
                ),
            }
        } else {
            let at = text.find("[airframe]");
            let table: AirframeToml =
                toml::Value::Table(raw.airframe.clone())
                    .try_into()
                    .map_err(|e: toml::de::Error| {
                        ConfigError::at_offset(path, &text, at, format!("[airframe]: {}", e.message().trim()))
                    })?;
            (
                Airframe::from_toml(table, path, &text)?,
                toml::to_string(&raw.airframe).unwrap_or_default(),
            )
        };

        let m = raw.manoeuvre;
        let d = ManoeuvreConfig::default();
        let steps = m.steps.unwrap_or(d.steps);
        if !(2..=72).contains(&steps) {
            return Err(ConfigError::at_offset(
                path,
                &text,
                find_key(&text, "steps"),
                format!("steps = {steps}: need 2 to 72"),
            ));
        }
        let f = |key: &str, v: Option<f64>, def: f64, lo: f64, hi: f64| {
            check_range(path, &text, key, v.unwrap_or(def), lo, hi)
        };
        let s = raw.safety;
        let ds = Safety::default();
        let safety = Safety {
            max_tilt_deg: f("max_tilt_deg", s.max_tilt_deg, ds.max_tilt_deg, 5.0, 45.0)?,
            max_drift_m: f("max_drift_m", s.max_drift_m, ds.max_drift_m, 0.5, 100.0)?,
            abort_drift_m: f("abort_drift_m", s.abort_drift_m, ds.abort_drift_m, 0.5, 200.0)?,
            min_battery_pct: f(
                "min_battery_pct",
                s.min_battery_pct,
                ds.min_battery_pct,
                0.0,
                100.0,
            )?,
            min_alt_m: f("min_alt_m", s.min_alt_m, ds.min_alt_m, 0.0, 10_000.0)?,
            max_alt_m: f("max_alt_m", s.max_alt_m, ds.max_alt_m, 1.0, 10_000.0)?,
        };
        if safety.abort_drift_m < safety.max_drift_m {
            return Err(ConfigError::at_offset(
                path,
                &text,
                find_key(&text, "abort_drift_m").or_else(|| find_key(&text, "max_drift_m")),
                format!(
                    "abort_drift_m = {} must not be below max_drift_m = {}",
                    safety.abort_drift_m, safety.max_drift_m
                ),
            ));
        }
        if safety.min_alt_m >= safety.max_alt_m {
            return Err(ConfigError::at_offset(
                path,
                &text,
                // The key that is there (a default min_alt_m has no line).
                find_key(&text, "min_alt_m").or_else(|| find_key(&text, "max_alt_m")),
                format!(
                    "min_alt_m = {} must be below max_alt_m = {}",
                    safety.min_alt_m, safety.max_alt_m
                ),
            ));
        }
        let manoeuvre = ManoeuvreConfig {
            steps,
            first_heading_deg: f(
                "first_heading_deg",
                m.first_heading_deg,
                d.first_heading_deg,
                0.0,
                360.0,
            )?,
            yaw_rate_dps: f("yaw_rate_dps", m.yaw_rate_dps, d.yaw_rate_dps, 1.0, 180.0)?,
            heading_tolerance_deg: f(
                "heading_tolerance_deg",
                m.heading_tolerance_deg,
                d.heading_tolerance_deg,
                0.2,
                20.0,
            )?,
            heading_prior_sd_deg: f(
                "heading_prior_sd_deg",
                m.heading_prior_sd_deg,
                d.heading_prior_sd_deg,
                0.0,
                45.0,
            )?,
            heading_bound_deg: f(
                "heading_bound_deg",
                m.heading_bound_deg,
                d.heading_bound_deg,
                1.0,
                45.0,
            )?,
            settle_s: f("settle_s", m.settle_s, d.settle_s, 0.0, 60.0)?,
            dwell_s: f("dwell_s", m.dwell_s, d.dwell_s, 0.2, 120.0)?,
            step_timeout_s: f("step_timeout_s", m.step_timeout_s, d.step_timeout_s, 1.0, 300.0)?,
            take_control: raw.control.take_control.unwrap_or(d.take_control),
            restore_mode: raw.control.restore_mode.unwrap_or(d.restore_mode),
            motor_count: airframe.motors.len(),
            safety,
            pattern: calibration(path, &text, &raw.calibration, &airframe)?,
            mode: match m.mode.as_deref() {
                None | Some("steps") => TurnMode::Steps,
                Some("continuous") => TurnMode::Continuous,
                Some(other) => {
                    return Err(ConfigError::at_offset(
                        path,
                        &text,
                        find_key(&text, "mode"),
                        format!("mode = {other:?}: \"steps\" or \"continuous\""),
                    ))
                }
            },
            turns: match m.turns.unwrap_or(d.turns) {
                t @ 1..=10 => t,
                t => {
                    return Err(ConfigError::at_offset(
                        path,
                        &text,
                        find_key(&text, "turns"),
                        format!("turns = {t}: need 1 to 10"),
                    ))
                }
            },
            alternate: m.alternate.unwrap_or(d.alternate),
            target_speed_se_mps: match m.target_speed_se_mps {
                Some(v) => Some(check_range(path, &text, "target_speed_se_mps", v, 0.01, 5.0)?),
                None => None,
            },
            max_turns: {
                let k = m.max_turns.unwrap_or(d.max_turns.max(m.turns.unwrap_or(d.turns)));
                if !(1..=20).contains(&k) || k < m.turns.unwrap_or(d.turns) {
                    return Err(ConfigError::at_offset(
                        path,
                        &text,
                        find_key(&text, "max_turns"),
                        format!("max_turns = {k}: need turns..20"),
                    ));
                }
                k
            },
            ..d
        };
        for a in &raw.trigger.profile_alts_m {
            if !(a.is_finite() && *a >= manoeuvre.safety.min_alt_m && *a <= manoeuvre.safety.max_alt_m) {
                return Err(ConfigError::at_offset(
                    path,
                    &text,
                    find_key(&text, "profile_alts_m"),
                    format!("profile height {a} m is outside min_alt_m..max_alt_m"),
                ));
            }
        }
        let t = &raw.trigger;
        let rc = match t.rc_channel {
            None => None,
            Some(ch) => {
                let at =
                    |key: &str, why: String| ConfigError::at_offset(path, &text, find_key(&text, key), why);
                if !(1..=18).contains(&ch) {
                    return Err(at("rc_channel", format!("rc_channel = {ch}: need 1 to 18")));
                }
                let (high, low) = (t.rc_high_us.unwrap_or(1700), t.rc_low_us.unwrap_or(1300));
                if !(800..=2200).contains(&high) || !(800..=2200).contains(&low) || low >= high {
                    return Err(at(
                        "rc_high_us",
                        format!("rc_low_us = {low} and rc_high_us = {high}: need 800 <= low < high <= 2200"),
                    ));
                }
                Some(RcTrigger {
                    channel: ch,
                    high_us: high,
                    low_us: low,
                    debounce_s: check_range(
                        path,
                        &text,
                        "rc_debounce_s",
                        t.rc_debounce_s.unwrap_or(0.3),
                        0.0,
                        5.0,
                    )?,
                })
            }
        };
        if t.rc_channel.is_none()
            && (t.rc_high_us.is_some() || t.rc_low_us.is_some() || t.rc_debounce_s.is_some())
        {
            return Err(ConfigError::at_offset(
                path,
                &text,
                find_key(&text, "rc_high_us")
                    .or_else(|| find_key(&text, "rc_low_us"))
                    .or_else(|| find_key(&text, "rc_debounce_s")),
                "RC thresholds without rc_channel",
            ));
        }
        let mission = match &t.mission {
            None | Some(MissionToml::All(false)) => None,
            Some(MissionToml::All(true)) => Some(MissionTrigger { items: None }),
            Some(MissionToml::Items(v)) if v.is_empty() => {
                return Err(ConfigError::at_offset(
                    path,
                    &text,
                    find_key(&text, "mission"),
                    "mission = []: list item numbers, or say true for every waypoint",
                ));
            }
            Some(MissionToml::Items(v)) => Some(MissionTrigger {
                items: Some(v.clone()),
            }),
        };
        if mission.is_some() && !(manoeuvre.take_control && manoeuvre.restore_mode) {
            return Err(ConfigError::at_offset(
                path,
                &text,
                find_key(&text, "mission"),
                "[trigger] mission needs [control] take_control = true (to leave AUTO / Mission for \
                 the point) and restore_mode = true (to give the mission back)",
            ));
        }
        let signed = raw.link.signing_key_file.is_some();
        if manoeuvre.take_control && !signed && !raw.control.allow_unsigned_take_control {
            return Err(ConfigError::at_offset(
                path,
                &text,
                find_key(&text, "take_control"),
                "take_control = true on an unsigned link lets anyone who can send to it switch the \
                 vehicle's mode: set [link] signing_key_file, or accept that with [control] \
                 allow_unsigned_take_control = true",
            ));
        }
        let export = match (&raw.export.operator_id, &raw.export.airframe_id) {
            (None, None) => None,
            (Some(o), Some(a)) => {
                let ids = crate::export::UasdcIds::new(o, a).map_err(|e| {
                    ConfigError::at_offset(path, &text, find_key(&text, "operator_id"), e.to_string())
                })?;
                Some(match &raw.export.processing_level {
                    None => ids,
                    Some(l) => ids.with_level(l).map_err(|e| {
                        ConfigError::at_offset(
                            path,
                            &text,
                            find_key(&text, "processing_level"),
                            e.to_string(),
                        )
                    })?,
                })
            }
            _ => {
                return Err(ConfigError::at_offset(
                    path,
                    &text,
                    find_key(&text, "operator_id").or_else(|| find_key(&text, "airframe_id")),
                    "[export] needs both operator_id and airframe_id",
                ))
            }
        };
        Ok(DaemonConfig {
            export,
            allow_unsigned_take_control: raw.control.allow_unsigned_take_control,
            airframe_source,
            calibration_output: raw.calibration.output.as_deref().map(rel),
            calibration_apply: raw.calibration.apply.unwrap_or(true),
            calibration_follow_gyro: raw.calibration.follow_gyro.unwrap_or(true),
            link: LinkConfig {
                address: raw.link.address,
                system_id: raw.link.system_id,
                component_id: raw.link.component_id,
                target_system: raw.link.target_system,
                signing_key_file: raw.link.signing_key_file.as_deref().map(rel),
                require_signing: raw.link.require_signing,
                signing_timestamp_file: raw.link.signing_timestamp_file.as_deref().map(rel),
            },
            airframe,
            manoeuvre,
            trigger: TriggerConfig {
                on_start: raw.trigger.on_start,
                mavlink_command: raw.trigger.mavlink_command,
                profile_alts_m: raw.trigger.profile_alts_m,
                allowed_systems: raw.trigger.allowed_systems,
                rc,
                mission,
            },
            output: OutputConfig {
                results: rel(&raw.output.results),
                publish_wind: raw.output.publish_wind,
                publish_wind_cov: raw.output.publish_wind_cov,
                tlog: raw.output.tlog.as_deref().map(rel),
            },
        })
    }
}
