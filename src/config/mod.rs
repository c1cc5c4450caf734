//! The daemon's configuration file (one per vehicle).
//!
//! Parsed into typed values with unknown keys refused; a bad file stops
//! startup with the file, line and reason. Never falls back to defaults
//! silently: every key and default is documented in
//! docs/src/config-reference.md. This module owns `DaemonConfig`, the order
//! its checks run in and `Check`, which keeps every error at its key; each
//! group of tables, with its defaults, is a file beside it.

mod airframe;
mod calibration;
mod link;
mod manoeuvre;
mod output;
mod summary;
mod trigger;

use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use crate::airframe::Airframe;
use crate::manoeuvre::ManoeuvreConfig;
use crate::toml_error::{parse_table, parse_toml, unknown_key, ConfigError, KeySpans};

pub use link::{check_address, LinkConfig};
pub use output::OutputConfig;
pub use trigger::{MissionTrigger, RcTrigger, TriggerConfig};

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
    link: link::LinkToml,
    airframe: toml::Table,
    manoeuvre: manoeuvre::ManoeuvreToml,
    control: manoeuvre::ControlToml,
    trigger: trigger::TriggerToml,
    output: output::OutputToml,
    safety: manoeuvre::SafetyToml,
    calibration: calibration::CalibrationToml,
    export: output::ExportToml,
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
            let at = KeySpans::of(&text).key("link", key);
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
            c.at(k, &[], unknown_key(k, TABLES));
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

        // The values, table by table; a check that compares tables runs
        // after both of them.
        link::check(&mut c, &raw.link);
        let (resolved, airframe_file) = airframe::resolve(&mut c, &raw.airframe, base, airframe_text);
        let flight = manoeuvre::check(&mut c, &raw.manoeuvre, &raw.safety, &raw.control);
        let pattern = calibration::pattern(&mut c, &raw.calibration, resolved.as_ref().map(|(a, _)| a));
        let trigger = trigger::check(&mut c, raw.trigger, &flight.config, flight.safety_ok);
        manoeuvre::check_signed_control(&mut c, &raw.control, raw.link.is_signed());
        let export = output::export(&mut c, &raw.export);

        // Every failed check above kept an error; the airframe too.
        let Some((airframe, airframe_source)) = resolved else {
            return Err(c.errors);
        };
        if !c.errors.is_empty() {
            return Err(c.errors);
        }
        let manoeuvre = ManoeuvreConfig {
            motor_count: airframe.motors.len(),
            pattern,
            ..flight.config
        };
        Ok(DaemonConfig {
            export,
            allow_unsigned_take_control: raw.control.allow_unsigned_take_control,
            airframe_source,
            airframe_file,
            calibration_output: raw.calibration.output.as_deref().map(|p| rel(base, p)),
            calibration_apply: raw.calibration.apply,
            calibration_follow_gyro: raw.calibration.follow_gyro,
            link: raw.link.into_config(base),
            airframe,
            manoeuvre,
            trigger,
            output: raw.output.into_config(base),
        })
    }
}

/// `p` as the daemon opens it: a relative path is taken from `base`, the
/// config's folder.
fn rel(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// A config's errors as they are found, so that one run reports them all,
/// each at the key it is about (the parser's span of it, in its own table).
struct Check<'a> {
    path: &'a Path,
    text: &'a str,
    spans: KeySpans<'a>,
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
            spans: KeySpans::of(text),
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

    /// An error found by another check (the airframe's), kept as it is.
    fn push(&mut self, e: ConfigError) {
        self.errors.push(e);
    }

    /// An error at the first of `keys` written in `[table]`, else where
    /// the table is opened, else at the whole file.
    fn at(&mut self, table: &str, keys: &[&str], reason: impl Into<String>) {
        let at = keys
            .iter()
            .find_map(|k| self.spans.key(table, k))
            .or_else(|| self.spans.table(table));
        self.errors
            .push(ConfigError::at_offset(self.path, self.text, at, reason));
    }

    /// `v` if it is within `ok`; otherwise the error is kept and `stand_in`
    /// (the key's default) takes its place, so later checks see a value
    /// that passes rather than repeat this one.
    fn range(&mut self, table: &str, key: &str, v: f64, stand_in: f64, ok: RangeInclusive<f64>) -> f64 {
        if v.is_finite() && ok.contains(&v) {
            v
        } else {
            let (lo, hi) = (ok.start(), ok.end());
            self.at(table, &[key], format!("{key} = {v} is outside {lo}..{hi}"));
            stand_in
        }
    }
}
