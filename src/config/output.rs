//! `[output]` and `[export]`: where the results go, what is sent after each
//! point, and the WMO UAS campaign's ids for `windhover export`. This file
//! owns both tables' defaults (the processing level's is the export's own,
//! `UasdcIds`) and their typed forms.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{rel, Check};
use crate::export::UasdcIds;

/// The results file unless `results` says otherwise.
const RESULTS: &str = "/var/lib/windhover/results.jsonl";

/// `[output]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct OutputToml {
    results: PathBuf,
    publish_wind: bool,
    publish_wind_cov: bool,
    tlog: Option<PathBuf>,
}

impl Default for OutputToml {
    fn default() -> Self {
        OutputToml {
            results: PathBuf::from(RESULTS),
            publish_wind: true,
            publish_wind_cov: true,
            tlog: None,
        }
    }
}

impl OutputToml {
    /// The typed outputs, relative paths taken from `base`.
    pub(super) fn into_config(self, base: &Path) -> OutputConfig {
        OutputConfig {
            results: rel(base, &self.results),
            publish_wind: self.publish_wind,
            publish_wind_cov: self.publish_wind_cov,
            tlog: self.tlog.as_deref().map(|p| rel(base, p)),
        }
    }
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

/// `[export]` as written: the table may be left out, but when it is there
/// both ids are.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct ExportToml {
    operator_id: Option<String>,
    airframe_id: Option<String>,
    processing_level: Option<String>,
}

/// `[export]`'s ids, checked as the export checks them (None when the
/// table gives neither id, or on an error, which is kept).
pub(super) fn export(c: &mut Check<'_>, x: &ExportToml) -> Option<UasdcIds> {
    const T: &str = "export";
    let (o, a) = match (&x.operator_id, &x.airframe_id) {
        (None, None) => return None,
        (Some(o), Some(a)) => (o, a),
        _ => {
            c.at(
                T,
                &["operator_id", "airframe_id"],
                "[export] needs both operator_id and airframe_id",
            );
            return None;
        }
    };
    let ids = match UasdcIds::new(o, a) {
        Ok(ids) => ids,
        Err(e) => {
            // The message names the id that is wrong: point at it.
            let why = e.to_string();
            let key = if why.starts_with("airframe_id") {
                "airframe_id"
            } else {
                "operator_id"
            };
            c.at(T, &[key], why);
            return None;
        }
    };
    let Some(level) = &x.processing_level else {
        return Some(ids);
    };
    match ids.with_level(level) {
        Ok(ids) => Some(ids),
        Err(e) => {
            c.at(T, &["processing_level"], e.to_string());
            None
        }
    }
}
