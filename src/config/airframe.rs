//! `[airframe]`: the vehicle, either the airframe file that `file` names or
//! the airframe's own keys written inline. This file decides which it is and
//! hands the airframe's own checks their text; the airframe's keys and
//! defaults are the core's (`windhover_core::airframe`).

use std::path::{Path, PathBuf};

use super::{rel, Check};
use crate::airframe::{Airframe, AirframeToml};
use crate::toml_error::ConfigError;

/// The airframe and its TOML text (None when it could not be read: its
/// errors are kept), and the file `[airframe] file` names (None: inline).
/// `airframe_text` stands in for that file's content (embedded configs).
pub(super) fn resolve(
    c: &mut Check<'_>,
    table: &toml::Table,
    base: &Path,
    airframe_text: Option<&str>,
) -> (Option<(Airframe, String)>, Option<PathBuf>) {
    const T: &str = "airframe";
    if !c.read(&[T]) {
        return (None, None);
    }
    let Some(file) = table.get("file") else {
        return (inline(c, table), None);
    };
    if table.len() != 1 {
        c.at(
            T,
            &[],
            "[airframe] has `file` and other keys: give one or the other",
        );
        return (None, None);
    }
    let Some(f) = file.as_str() else {
        c.at(T, &["file"], "file must be a string");
        return (None, None);
    };
    let found = rel(base, Path::new(f));
    let checked = match airframe_text {
        Some(t) => Airframe::check_str(Path::new(f), t).map(|a| (a, t.to_string())),
        None => Airframe::check_file(&found),
    };
    match checked {
        Ok(a) => (Some(a), Some(found)),
        Err(errors) => {
            for e in errors {
                match e {
                    // A file that is not there is this file's mistake: name our line.
                    ConfigError::Read { path: af, source } => c.at(
                        T,
                        &["file"],
                        format!("[airframe] file {}: cannot read: {source}", af.display()),
                    ),
                    e => c.push(e),
                }
            }
            (None, Some(found))
        }
    }
}

/// The airframe written inline under `[airframe]`, its errors at their
/// lines in the daemon config.
fn inline(c: &mut Check<'_>, table: &toml::Table) -> Option<(Airframe, String)> {
    let parsed: Result<AirframeToml, toml::de::Error> = toml::Value::Table(table.clone()).try_into();
    match parsed {
        Ok(raw) => match Airframe::check_toml(raw, c.path, c.text, "airframe") {
            Ok(a) => Some((a, toml::to_string(table).unwrap_or_default())),
            Err(errors) => {
                for e in errors {
                    c.push(e);
                }
                None
            }
        },
        Err(e) => {
            c.at("airframe", &[], format!("[airframe]: {}", e.message().trim()));
            None
        }
    }
}
