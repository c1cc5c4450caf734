//! The daemon's configuration file (one per vehicle).
//!
//! Parsed into typed values with unknown keys refused; a bad file stops
//! startup with the file, line and reason. Never falls back to defaults
//! silently: every key and default is documented in
//! docs/src/config-reference.md.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::airframe::{num, Airframe, AirframeToml};
use crate::manoeuvre::{ManoeuvreConfig, Safety, TurnMode};
use crate::pattern::PatternConfig;
use crate::toml_error::{find_key_in, find_table, parse_table, parse_toml, unknown_key, ConfigError};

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

/// Stands in for a `[link]` that could not be read, so that the other
/// tables are still checked (the address stays required: serde's
/// requirement is the field's, not this default's).
impl Default for LinkToml {
    fn default() -> Self {
        LinkToml {
            address: String::new(),
            system_id: None,
            component_id: default_component(),
            target_system: None,
            signing_key_file: None,
            require_signing: false,
            signing_timestamp_file: None,
        }
    }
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
    start_timeout_s: Option<f64>,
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
            start_timeout_s: None,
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

/// The daemon config's tables, in the reference's order: a table not
/// among them is refused, and named with these.
const TABLES: &[&str] = &[
    "link",
    "airframe",
    "manoeuvre",
    "control",
    "trigger",
    "output",
    "safety",
    "calibration",
    "export",
];

/// The config's tables as written, each deserialized on its own
/// (`Check::table`) so that a mistake in one does not hide another's.
struct DaemonToml {
    link: LinkToml,
    airframe: toml::Table,
    manoeuvre: ManoeuvreToml,
    control: ControlToml,
    trigger: TriggerToml,
    output: OutputToml,
    safety: SafetyToml,
    calibration: CalibrationToml,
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

impl LinkConfig {
    /// The baud rate of a serial link (None for a network link).
    pub fn serial_baud(&self) -> Option<u32> {
        let rest = self.address.strip_prefix("serial:")?;
        rest.rsplit_once(':')?.1.parse().ok().filter(|&b| b > 0)
    }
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
    /// `measure` and `self-calibrate` wait this long for their
    /// preconditions (the autopilot's streams, its position and attitude)
    /// before they give up and say what is missing, s.
    pub start_timeout_s: f64,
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
    /// The file `[airframe] file` names, relative names taken from the
    /// config's folder (None: the airframe is inline).
    pub airframe_file: Option<PathBuf>,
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
        let senders = systems(&self.trigger.allowed_systems);
        let who = if self.is_signed() {
            let req = if self.link.require_signing {
                "unsigned frames are dropped"
            } else {
                "unsigned frames are read but their commands ignored"
            };
            format!("signed link ({req}); commands from {senders} and the autopilot")
        } else {
            format!("UNSIGNED link: anyone who can reach it can pose as {senders} or the autopilot")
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

    /// What `check-config` says about a config that loads, a line each and
    /// in words (no Rust notation): the airframe as resolved, who may
    /// command, every trigger and whether it is on, the profile heights,
    /// the turn, the safety limits, the self-calibration pattern and the
    /// export ids.
    pub fn summary(&self) -> Vec<String> {
        let mut out = vec![match &self.airframe_file {
            Some(p) => format!("airframe file: {}", p.display()),
            None => "airframe file: none, the airframe is inline under [airframe]".to_string(),
        }];
        out.extend(self.airframe.summary());
        out.push(format!("control: {}", self.control_summary()));
        let t = &self.trigger;
        out.push(if t.mavlink_command {
            format!(
                "trigger: MAVLink command on: MAV_CMD_USER_1 from {} and the autopilot (param1 0 a \
                 point here, 1 the profile, 2 the self-calibration pattern)",
                systems(&t.allowed_systems)
            )
        } else {
            "trigger: MAVLink command off (mavlink_command = false)".to_string()
        });
        out.push(match &t.rc {
            Some(rc) => format!(
                "trigger: RC channel {}: at or above {} us measures a point, at or below {} us calls \
                 it off; a position counts after {} s",
                rc.channel,
                rc.high_us,
                rc.low_us,
                num(rc.debounce_s, 2)
            ),
            None => "trigger: RC switch off (no rc_channel)".to_string(),
        });
        out.push(match &t.mission {
            Some(MissionTrigger { items: None }) => {
                "trigger: mission: a point at every mission item reached".to_string()
            }
            Some(MissionTrigger { items: Some(items) }) => {
                format!("trigger: mission: a point at items {}", ints(items))
            }
            None => "trigger: mission off".to_string(),
        });
        out.push(match (t.on_start, t.profile_alts_m.is_empty()) {
            (false, _) => "trigger: on start off".to_string(),
            (true, true) => "trigger: on start: one point where the vehicle is, once".to_string(),
            (true, false) => "trigger: on start: the profile, once".to_string(),
        });
        out.push(if t.profile_alts_m.is_empty() {
            "profile: no heights (profile_alts_m is empty: a profile trigger is refused)".to_string()
        } else {
            format!(
                "profile: {} m above take-off, in this order",
                list(&t.profile_alts_m, 1)
            )
        });
        let m = &self.manoeuvre;
        out.push(match m.mode {
            TurnMode::Steps => format!(
                "turn: {} steps of {} deg from {} deg, settle {} s, dwell {} s",
                m.steps,
                num(360.0 / m.steps as f64, 1),
                num(m.first_heading_deg, 1),
                num(m.settle_s, 2),
                num(m.dwell_s, 2)
            ),
            TurnMode::Continuous => format!(
                "turn: continuous, {} turns at {} deg/s{}{}, {} heading bins",
                m.turns,
                num(m.yaw_rate_dps, 1),
                if m.alternate {
                    ", alternating direction"
                } else {
                    ""
                },
                match m.target_speed_se_mps {
                    Some(v) => format!(
                        ", up to {} while the speed's standard error is above {} m/s",
                        m.max_turns,
                        num(v, 2)
                    ),
                    None => String::new(),
                },
                m.steps
            ),
        });
        let s = &m.safety;
        out.push(format!(
            "safety: heights {}..{} m above take-off, tilt at most {} deg, drift {} m (abort at {} m), \
             battery at least {} %",
            num(s.min_alt_m, 1),
            num(s.max_alt_m, 1),
            num(s.max_tilt_deg, 1),
            num(s.max_drift_m, 1),
            num(s.abort_drift_m, 1),
            num(s.min_battery_pct, 0)
        ));
        let p = &m.pattern;
        out.push(format!(
            "self-calibration: legs at {} m/s on {} axes within {} m of the start, at most {} s{}",
            list(&p.speeds_mps, 1),
            p.axes,
            num(p.max_radius_m, 0),
            num(p.max_duration_s, 0),
            match p.top_air_speed_mps {
                Some(v) => format!(", sped up in light wind up to {} m/s air speed", num(v, 1)),
                None => String::new(),
            }
        ));
        out.push(match &self.export {
            Some(ids) => format!(
                "export: operator_id {}, airframe_id {}, processing level {}",
                ids.operator_id, ids.airframe_id, ids.processing_level
            ),
            None => {
                "export: no [export] ids (windhover export then needs them on its command line)".to_string()
            }
        });
        out
    }

    /// What `check-config` warns about in a config that loads: airframe
    /// numbers not known to be this vehicle's, a turn whose step count
    /// samples the frame's arms at one phase, no trigger at all. None of
    /// these stops the daemon; each can make its results wrong or absent.
    pub fn warnings(&self) -> Vec<String> {
        let mut out: Vec<String> = self.airframe.calibration_warning().into_iter().collect();
        let (steps, arms) = (self.manoeuvre.steps, self.airframe.motors.len());
        if let Some(k) = crate::point::aliased_order(steps, arms) {
            out.push(format!(
                "turn: {steps} steps on a {arms}-arm frame sample its arms' windage at one phase \
                 (harmonic {k} lands in the mean); {} steps avoid it (a quad's short turn: steps = 5, \
                 dwell_s = 4.0)",
                steps + 1
            ));
        }
        let t = &self.trigger;
        if !t.on_start && !t.mavlink_command && t.rc.is_none() && t.mission.is_none() {
            out.push(
                "no trigger is on (mavlink_command = false, no rc_channel, no mission, on_start = \
                 false): the daemon will never measure"
                    .to_string(),
            );
        }
        out
    }
}

/// "systems 255" (or "systems 1, 255"), for who may send a command.
fn systems(ids: &[u8]) -> String {
    if ids.is_empty() {
        "no other system".to_string()
    } else {
        format!("systems {}", ints(ids))
    }
}

/// Whole numbers as a list a person reads: "2, 4".
fn ints<T: std::fmt::Display>(v: &[T]) -> String {
    v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", ")
}

/// Numbers as a list a person reads: "20, 40, 60".
fn list(v: &[f64], decimals: usize) -> String {
    v.iter().map(|x| num(*x, decimals)).collect::<Vec<_>>().join(", ")
}

/// A config's errors as they are found, so that one run reports them all.
struct Check<'a> {
    path: &'a Path,
    text: &'a str,
    errors: Vec<ConfigError>,
    /// Tables that could not be read: they stand at their defaults, and the
    /// checks that compare them with another table are left out (their
    /// verdict would be about the defaults, not about the file).
    failed: Vec<&'static str>,
}

impl<'a> Check<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        Check {
            path,
            text,
            errors: Vec::new(),
            failed: Vec::new(),
        }
    }

    /// Table `name` of the file, read on its own; its default when it is
    /// not there (an error if `required`) or cannot be read (the error kept).
    fn table<T: serde::de::DeserializeOwned + Default>(&mut self, name: &'static str, required: bool) -> T {
        match parse_table::<T>(self.path, self.text, name) {
            Ok(Some(t)) => t,
            Ok(None) => {
                if required {
                    self.errors.push(ConfigError::whole_file(
                        self.path,
                        format!("missing field `{name}`"),
                    ));
                    self.failed.push(name);
                }
                T::default()
            }
            Err(e) => {
                self.errors.push(e);
                self.failed.push(name);
                T::default()
            }
        }
    }

    /// Every one of `tables` was read.
    fn read(&self, tables: &[&str]) -> bool {
        tables.iter().all(|t| !self.failed.contains(t))
    }

    /// The number of errors so far (to tell whether a group of checks passed).
    fn count(&self) -> usize {
        self.errors.len()
    }

    /// An error at the first of `keys` written in `[table]`, else at the
    /// table's header, else at the whole file.
    fn at(&mut self, table: &str, keys: &[&str], reason: impl Into<String>) {
        let at = keys
            .iter()
            .find_map(|k| find_key_in(self.text, table, k))
            .or_else(|| find_table(self.text, table));
        self.errors
            .push(ConfigError::at_offset(self.path, self.text, at, reason));
    }

    /// `v` (`def` when not given) if it is within lo..hi; otherwise the
    /// error is kept and `def` stands in, so later checks see a value that
    /// passes rather than repeat this one.
    fn range(&mut self, table: &str, key: &str, v: Option<f64>, def: f64, lo: f64, hi: f64) -> f64 {
        let v = v.unwrap_or(def);
        if v.is_finite() && v >= lo && v <= hi {
            v
        } else {
            self.at(table, &[key], format!("{key} = {v} is outside {lo}..{hi}"));
            def
        }
    }
}

/// `[calibration]`: the self-calibration pattern, checked to fit its own
/// limits. That check runs only when each of its keys is in range: with a
/// stand-in it would judge a pattern nobody wrote.
fn calibration(c: &mut Check<'_>, cal: &CalibrationToml, airframe: Option<&Airframe>) -> PatternConfig {
    const T: &str = "calibration";
    let d = PatternConfig::default();
    let before = c.count();
    let speeds = cal.speeds_mps.clone().unwrap_or(d.speeds_mps.clone());
    if let Some(v) = speeds
        .iter()
        .find(|v| !(v.is_finite() && **v >= 0.5 && **v <= 15.0))
    {
        c.at(T, &["speeds_mps"], format!("speeds_mps = {v} is outside 0.5..15"));
    }
    let axes = match cal.axes.unwrap_or(d.axes) {
        a @ 2..=8 => a,
        a => {
            c.at(T, &["axes"], format!("axes = {a}: need 2 to 8"));
            d.axes
        }
    };
    let top_air_speed_mps = match (
        cal.adapt_speeds.unwrap_or(d.top_air_speed_mps.is_some()),
        cal.top_air_speed_mps,
    ) {
        (true, v) => Some(c.range(
            T,
            "top_air_speed_mps",
            v,
            crate::pattern::TOP_AIR_SPEED_MPS,
            3.0,
            25.0,
        )),
        (false, None) => None,
        (false, Some(_)) => {
            c.at(
                T,
                &["top_air_speed_mps"],
                "top_air_speed_mps with adapt_speeds = false: it would do nothing",
            );
            None
        }
    };
    let p = PatternConfig {
        speeds_mps: speeds,
        axes,
        leg_s: c.range(T, "leg_s", cal.leg_s, d.leg_s, 4.0, 60.0),
        leg_settle_s: c.range(T, "leg_settle_s", cal.leg_settle_s, d.leg_settle_s, 0.0, 30.0),
        max_radius_m: c.range(T, "max_radius_m", cal.max_radius_m, d.max_radius_m, 5.0, 1000.0),
        max_ground_speed_mps: c.range(
            T,
            "max_ground_speed_mps",
            cal.max_ground_speed_mps,
            d.max_ground_speed_mps,
            0.5,
            15.0,
        ),
        max_height_error_m: c.range(
            T,
            "max_height_error_m",
            cal.max_height_error_m,
            d.max_height_error_m,
            0.5,
            20.0,
        ),
        max_duration_s: c.range(
            T,
            "max_duration_s",
            cal.max_duration_s,
            d.max_duration_s,
            30.0,
            1800.0,
        ),
        spin: cal.spin.unwrap_or(d.spin),
        top_air_speed_mps,
        // The first hover's wind is read with the drag known before the
        // pattern: the tape-measure guess, or an earlier calibration.
        hover_drag: airframe.map(crate::pattern::HoverDrag::of),
        ..d
    };
    if c.count() == before {
        if let Err(why) = crate::pattern::check(&p) {
            c.at(T, &[], format!("[calibration]: {why}"));
        }
    }
    p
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

    /// Read and check a config file as `check-config` does: every error it
    /// can find (see `check_text`), and then the signing key file as the
    /// daemon reads it at start.
    pub fn check_all(path: &Path) -> Result<DaemonConfig, Vec<ConfigError>> {
        let text = std::fs::read_to_string(path).map_err(|source| {
            vec![ConfigError::Read {
                path: path.to_path_buf(),
                source,
            }]
        })?;
        let c = DaemonConfig::check_text(path, &text, path.parent().unwrap_or(Path::new(".")), None)?;
        if let Err(why) = crate::signing::check(c.link.signing_key_file.as_deref(), c.link.require_signing) {
            let key = if c.link.signing_key_file.is_some() {
                "signing_key_file"
            } else {
                "require_signing"
            };
            let at = find_key_in(&text, "link", key);
            return Err(vec![ConfigError::at_offset(path, &text, at, why)]);
        }
        Ok(c)
    }

    /// Parse a config from text. `path` names it in errors, `base` is where
    /// relative paths start, and `airframe_text` (for embedded configs)
    /// stands in for the file that `[airframe] file` names. The daemon
    /// stops at the first of `check_text`'s errors.
    pub fn from_text(
        path: &Path,
        text: &str,
        base: &Path,
        airframe_text: Option<&str>,
    ) -> Result<DaemonConfig, ConfigError> {
        DaemonConfig::check_text(path, text, base, airframe_text).map_err(|errors| {
            errors
                .into_iter()
                .next()
                .unwrap_or_else(|| ConfigError::whole_file(path, "the config was refused"))
        })
    }

    /// Check a config's text as `from_text` reads it, collecting every
    /// error it can find, each with its file, line and column: a syntax
    /// error (which stops there: the rest cannot be read), then unknown
    /// tables and each table's keys and types, each table read on its own,
    /// in the order they stand in the file; then the airframe (its file's
    /// errors the same way); then the values, each range and each
    /// cross-check (those that compare a table that could not be read are
    /// left out).
    pub fn check_text(
        path: &Path,
        text: &str,
        base: &Path,
        airframe_text: Option<&str>,
    ) -> Result<DaemonConfig, Vec<ConfigError>> {
        let doc: toml::Table = parse_toml(path, text).map_err(|e| vec![e])?;
        let mut c = Check::new(path, text);
        for k in doc.keys().filter(|k| !TABLES.contains(&k.as_str())) {
            let at = find_table(text, k).or_else(|| find_key_in(text, "", k));
            c.errors
                .push(ConfigError::at_offset(path, text, at, unknown_key(k, TABLES)));
        }
        let raw = DaemonToml {
            link: c.table("link", true),
            airframe: c.table("airframe", true),
            manoeuvre: c.table("manoeuvre", false),
            control: c.table("control", false),
            trigger: c.table("trigger", false),
            output: c.table("output", false),
            safety: c.table("safety", false),
            calibration: c.table("calibration", false),
            export: c.table("export", false),
        };
        c.errors.sort_by_key(|e| e.line_col().unwrap_or((usize::MAX, 0)));
        let rel = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };

        if c.read(&["link"]) {
            let address = &raw.link.address;
            let parsed = check_address(address).and_then(|()| {
                mavlink::ConnectionAddress::parse_address(address)
                    .map(drop)
                    .map_err(|e| e.to_string())
            });
            if let Err(why) = parsed {
                c.at("link", &["address"], format!("link address \"{address}\": {why}"));
            }
        }

        // [airframe] is either `file = "..."` or the airframe tables inline.
        let mut airframe_file = None;
        let resolved: Option<(Airframe, String)> = if !c.read(&["airframe"]) {
            None
        } else if let Some(file) = raw.airframe.get("file") {
            if raw.airframe.len() != 1 {
                c.at(
                    "airframe",
                    &[],
                    "[airframe] has `file` and other keys: give one or the other",
                );
                None
            } else if let Some(f) = file.as_str() {
                let found = rel(Path::new(f));
                airframe_file = Some(found.clone());
                let checked = match airframe_text {
                    Some(t) => Airframe::check_str(Path::new(f), t).map(|a| (a, t.to_string())),
                    None => Airframe::check_file(&found),
                };
                match checked {
                    Ok(a) => Some(a),
                    Err(errors) => {
                        for e in errors {
                            match e {
                                // A file that is not there is this file's mistake: name our line.
                                ConfigError::Read { path: af, source } => c.at(
                                    "airframe",
                                    &["file"],
                                    format!("[airframe] file {}: cannot read: {source}", af.display()),
                                ),
                                e => c.errors.push(e),
                            }
                        }
                        None
                    }
                }
            } else {
                c.at("airframe", &["file"], "file must be a string");
                None
            }
        } else {
            let parsed: Result<AirframeToml, toml::de::Error> =
                toml::Value::Table(raw.airframe.clone()).try_into();
            match parsed {
                Ok(table) => match Airframe::check_toml(table, path, text, "airframe") {
                    Ok(a) => Some((a, toml::to_string(&raw.airframe).unwrap_or_default())),
                    Err(errors) => {
                        c.errors.extend(errors);
                        None
                    }
                },
                Err(e) => {
                    c.at("airframe", &[], format!("[airframe]: {}", e.message().trim()));
                    None
                }
            }
        };

        let m = &raw.manoeuvre;
        let d = ManoeuvreConfig::default();
        let steps = match m.steps.unwrap_or(d.steps) {
            s @ 2..=72 => s,
            s => {
                c.at("manoeuvre", &["steps"], format!("steps = {s}: need 2 to 72"));
                d.steps
            }
        };
        let s = &raw.safety;
        let ds = Safety::default();
        let before = c.count();
        let safety = Safety {
            max_tilt_deg: c.range(
                "safety",
                "max_tilt_deg",
                s.max_tilt_deg,
                ds.max_tilt_deg,
                5.0,
                45.0,
            ),
            max_drift_m: c.range("safety", "max_drift_m", s.max_drift_m, ds.max_drift_m, 0.5, 100.0),
            abort_drift_m: c.range(
                "safety",
                "abort_drift_m",
                s.abort_drift_m,
                ds.abort_drift_m,
                0.5,
                200.0,
            ),
            min_battery_pct: c.range(
                "safety",
                "min_battery_pct",
                s.min_battery_pct,
                ds.min_battery_pct,
                0.0,
                100.0,
            ),
            min_alt_m: c.range("safety", "min_alt_m", s.min_alt_m, ds.min_alt_m, 0.0, 10_000.0),
            max_alt_m: c.range("safety", "max_alt_m", s.max_alt_m, ds.max_alt_m, 1.0, 10_000.0),
        };
        // The limits compared with each other (and the profile with them)
        // only when each was read and in range.
        let mut safety_ok = c.read(&["safety"]) && c.count() == before;
        if safety_ok && safety.abort_drift_m < safety.max_drift_m {
            c.at(
                "safety",
                &["abort_drift_m", "max_drift_m"],
                format!(
                    "abort_drift_m = {} must not be below max_drift_m = {}",
                    safety.abort_drift_m, safety.max_drift_m
                ),
            );
        }
        if safety_ok && safety.min_alt_m >= safety.max_alt_m {
            // The key that is there (a default min_alt_m has no line).
            c.at(
                "safety",
                &["min_alt_m", "max_alt_m"],
                format!(
                    "min_alt_m = {} must be below max_alt_m = {}",
                    safety.min_alt_m, safety.max_alt_m
                ),
            );
            safety_ok = false;
        }
        let first_heading_deg = c.range(
            "manoeuvre",
            "first_heading_deg",
            m.first_heading_deg,
            d.first_heading_deg,
            0.0,
            360.0,
        );
        let yaw_rate_dps = c.range(
            "manoeuvre",
            "yaw_rate_dps",
            m.yaw_rate_dps,
            d.yaw_rate_dps,
            1.0,
            180.0,
        );
        let heading_tolerance_deg = c.range(
            "manoeuvre",
            "heading_tolerance_deg",
            m.heading_tolerance_deg,
            d.heading_tolerance_deg,
            0.2,
            20.0,
        );
        let heading_prior_sd_deg = c.range(
            "manoeuvre",
            "heading_prior_sd_deg",
            m.heading_prior_sd_deg,
            d.heading_prior_sd_deg,
            0.0,
            45.0,
        );
        let heading_bound_deg = c.range(
            "manoeuvre",
            "heading_bound_deg",
            m.heading_bound_deg,
            d.heading_bound_deg,
            1.0,
            45.0,
        );
        let settle_s = c.range("manoeuvre", "settle_s", m.settle_s, d.settle_s, 0.0, 60.0);
        let dwell_s = c.range("manoeuvre", "dwell_s", m.dwell_s, d.dwell_s, 0.2, 120.0);
        let step_timeout_s = c.range(
            "manoeuvre",
            "step_timeout_s",
            m.step_timeout_s,
            d.step_timeout_s,
            1.0,
            300.0,
        );
        let mode = match m.mode.as_deref() {
            None | Some("steps") => TurnMode::Steps,
            Some("continuous") => TurnMode::Continuous,
            Some(other) => {
                c.at(
                    "manoeuvre",
                    &["mode"],
                    format!("mode = \"{other}\": \"steps\" or \"continuous\""),
                );
                TurnMode::Steps
            }
        };
        let asked_turns = m.turns.unwrap_or(d.turns);
        let turns = match asked_turns {
            t @ 1..=10 => t,
            t => {
                c.at("manoeuvre", &["turns"], format!("turns = {t}: need 1 to 10"));
                d.turns
            }
        };
        let target_speed_se_mps = m
            .target_speed_se_mps
            .map(|v| c.range("manoeuvre", "target_speed_se_mps", Some(v), v, 0.01, 5.0));
        let max_turns = m.max_turns.unwrap_or(d.max_turns.max(asked_turns));
        // Judged against `turns` only when that is in range itself.
        let max_turns = if asked_turns == turns && (!(1..=20).contains(&max_turns) || max_turns < turns) {
            c.at(
                "manoeuvre",
                &["max_turns"],
                format!("max_turns = {max_turns}: need turns..20"),
            );
            d.max_turns.max(turns)
        } else {
            max_turns
        };
        let take_control = raw.control.take_control.unwrap_or(d.take_control);
        let restore_mode = raw.control.restore_mode.unwrap_or(d.restore_mode);
        let pattern = calibration(&mut c, &raw.calibration, resolved.as_ref().map(|(a, _)| a));

        let t = &raw.trigger;
        if safety_ok && c.read(&["trigger"]) {
            let outside = |a: f64| !(a.is_finite() && a >= safety.min_alt_m && a <= safety.max_alt_m);
            if let Some(a) = t.profile_alts_m.iter().find(|a| outside(**a)) {
                c.at(
                    "trigger",
                    &["profile_alts_m"],
                    format!("profile height {a} m is outside min_alt_m..max_alt_m"),
                );
            }
        }
        let rc = match t.rc_channel {
            None => {
                if t.rc_high_us.is_some() || t.rc_low_us.is_some() || t.rc_debounce_s.is_some() {
                    c.at(
                        "trigger",
                        &["rc_high_us", "rc_low_us", "rc_debounce_s"],
                        "RC thresholds without rc_channel",
                    );
                }
                None
            }
            Some(ch) => {
                if !(1..=18).contains(&ch) {
                    c.at(
                        "trigger",
                        &["rc_channel"],
                        format!("rc_channel = {ch}: need 1 to 18"),
                    );
                }
                let (high, low) = (t.rc_high_us.unwrap_or(1700), t.rc_low_us.unwrap_or(1300));
                if !(800..=2200).contains(&high) || !(800..=2200).contains(&low) || low >= high {
                    c.at(
                        "trigger",
                        &["rc_high_us", "rc_low_us"],
                        format!("rc_low_us = {low} and rc_high_us = {high}: need 800 <= low < high <= 2200"),
                    );
                }
                Some(RcTrigger {
                    channel: ch,
                    high_us: high,
                    low_us: low,
                    debounce_s: c.range("trigger", "rc_debounce_s", t.rc_debounce_s, 0.3, 0.0, 5.0),
                })
            }
        };
        let start_timeout_s = c.range("trigger", "start_timeout_s", t.start_timeout_s, 20.0, 1.0, 600.0);
        let mission = match &t.mission {
            None | Some(MissionToml::All(false)) => None,
            Some(MissionToml::All(true)) => Some(MissionTrigger { items: None }),
            Some(MissionToml::Items(v)) if v.is_empty() => {
                c.at(
                    "trigger",
                    &["mission"],
                    "mission = []: list item numbers, or say true for every waypoint",
                );
                None
            }
            Some(MissionToml::Items(v)) => Some(MissionTrigger {
                items: Some(v.clone()),
            }),
        };
        if mission.is_some() && c.read(&["control"]) && !(take_control && restore_mode) {
            c.at(
                "trigger",
                &["mission"],
                "[trigger] mission needs [control] take_control = true (to leave AUTO / Mission for \
                 the point) and restore_mode = true (to give the mission back)",
            );
        }
        let signed = raw.link.signing_key_file.is_some();
        if take_control && c.read(&["link"]) && !signed && !raw.control.allow_unsigned_take_control {
            c.at(
                "control",
                &["take_control"],
                "take_control = true on an unsigned link lets anyone who can send to it switch the \
                 vehicle's mode: set [link] signing_key_file, or accept that with [control] \
                 allow_unsigned_take_control = true",
            );
        }
        let x = &raw.export;
        let export = match (&x.operator_id, &x.airframe_id) {
            (None, None) => None,
            (Some(o), Some(a)) => match crate::export::UasdcIds::new(o, a) {
                Ok(ids) => match &x.processing_level {
                    None => Some(ids),
                    Some(l) => match ids.with_level(l) {
                        Ok(ids) => Some(ids),
                        Err(e) => {
                            c.at("export", &["processing_level"], e.to_string());
                            None
                        }
                    },
                },
                Err(e) => {
                    // The message names the id that is wrong: point at it.
                    let why = e.to_string();
                    let key = if why.starts_with("airframe_id") {
                        "airframe_id"
                    } else {
                        "operator_id"
                    };
                    c.at("export", &[key], why);
                    None
                }
            },
            _ => {
                c.at(
                    "export",
                    &["operator_id", "airframe_id"],
                    "[export] needs both operator_id and airframe_id",
                );
                None
            }
        };

        // Every failed check above kept an error; the airframe too.
        let Some((airframe, airframe_source)) = resolved else {
            return Err(c.errors);
        };
        if !c.errors.is_empty() {
            return Err(c.errors);
        }
        let manoeuvre = ManoeuvreConfig {
            steps,
            first_heading_deg,
            yaw_rate_dps,
            heading_tolerance_deg,
            heading_prior_sd_deg,
            heading_bound_deg,
            settle_s,
            dwell_s,
            step_timeout_s,
            take_control,
            restore_mode,
            motor_count: airframe.motors.len(),
            safety,
            pattern,
            mode,
            turns,
            alternate: m.alternate.unwrap_or(d.alternate),
            target_speed_se_mps,
            max_turns,
            ..d
        };
        Ok(DaemonConfig {
            export,
            allow_unsigned_take_control: raw.control.allow_unsigned_take_control,
            airframe_source,
            airframe_file,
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
                start_timeout_s,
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
