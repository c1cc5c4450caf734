//! Turning TOML and serde errors into "file:line:col: reason".
//!
//! Every config file the daemon reads (airframe, daemon config) goes through
//! here so that a bad file always names itself, the line and the reason, and
//! never falls back to defaults silently.

use std::fmt;
use std::path::{Path, PathBuf};

/// A configuration file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read at all.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file was read but its content is wrong (syntax, unknown key, type, range).
    #[error("{location}: {reason}")]
    Invalid {
        /// Where, as precisely as known.
        location: Location,
        /// What is wrong, in words.
        reason: String,
    },
}

/// A place in a file: path and, when known, 1-based line and column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file (or a name such as "<inline>").
    pub path: PathBuf,
    /// 1-based line and column, when the error has a span.
    pub line_col: Option<(usize, usize)>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line_col {
            Some((l, c)) => write!(f, "{}:{}:{}", self.path.display(), l, c),
            None => write!(f, "{}", self.path.display()),
        }
    }
}

impl ConfigError {
    /// An error at a byte offset of `text` (the file's content).
    pub fn at_offset(path: &Path, text: &str, offset: Option<usize>, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            location: Location {
                path: path.to_path_buf(),
                line_col: offset.map(|o| line_col(text, o)),
            },
            reason: reason.into(),
        }
    }

    /// An error for the whole file (a cross-field check with no single span).
    pub fn whole_file(path: &Path, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            location: Location {
                path: path.to_path_buf(),
                line_col: None,
            },
            reason: reason.into(),
        }
    }

    /// The 1-based line of the error, if it has one (for tests and tools).
    pub fn line(&self) -> Option<usize> {
        match self {
            ConfigError::Invalid { location, .. } => location.line_col.map(|(l, _)| l),
            ConfigError::Read { .. } => None,
        }
    }
}

/// 1-based line and column of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let col = offset - before.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1) + 1;
    (line, col)
}

/// Parse `text` (the content of `path`) as `T`, with errors that name the line.
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str::<T>(text).map_err(|e| {
        let reason = e.message().trim().to_string();
        name_the_key(
            ConfigError::at_offset(path, text, e.span().map(|s| s.start), reason),
            text,
        )
    })
}

/// serde's type errors say what was wrong but not where in words
/// (`invalid type: string "many", expected usize`): put the key of the
/// line in front.
fn name_the_key(e: ConfigError, text: &str) -> ConfigError {
    match e {
        ConfigError::Invalid { location, reason }
            if reason.starts_with("invalid type")
                || reason.starts_with("invalid value")
                || reason.starts_with("invalid length") =>
        {
            let key = location
                .line_col
                .and_then(|(l, _)| text.lines().nth(l - 1))
                .and_then(|line| line.split_once('='))
                .map(|(k, _)| k.trim())
                .filter(|k| {
                    !k.is_empty()
                        && k.chars()
                            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                });
            let reason = match key {
                Some(k) => format!("{k}: {reason}"),
                None => reason,
            };
            ConfigError::Invalid { location, reason }
        }
        e => e,
    }
}

/// Read and parse a TOML file.
pub fn load_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<(T, String), ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let value = parse_toml(path, &text)?;
    Ok((value, text))
}

/// Byte offset of the first `key =` assignment in `text`, to point a
/// cross-field error (one serde cannot see) at a line.
pub fn find_key(text: &str, key: &str) -> Option<usize> {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if let Some(rest) = trimmed.strip_prefix(key) {
            if rest.trim_start().starts_with('=') {
                return Some(offset + (line.len() - trimmed.len()));
            }
        }
        offset += line.len();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        assert_eq!(line_col(t, 9), (2, 4));
    }

    #[test]
    fn find_key_finds_assignment_not_prefix() {
        let t = "mass_kg_x = 3\n  mass_kg = 2\n";
        assert_eq!(find_key(t, "mass_kg").map(|o| line_col(t, o).0), Some(2));
    }
}
