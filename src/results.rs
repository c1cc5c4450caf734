//! The results file: JSON lines, appended, flushed and fsynced per point,
//! with each point's step samples as a CSV beside it.
//!
//! A line is written whole with one `write_all` and synced before the
//! next point starts, so a crash (even SIGKILL) leaves every earlier line
//! intact; a failed write is logged with the whole record, so the data
//! reaches the journal even when the disk does not take it.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::point::Record;
use crate::samples::{to_csv, StepSample};

/// Why a result could not be stored.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// The file or folder could not be written.
    #[error("{path}: {source}")]
    Io {
        /// Which file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The record could not be serialised (a bug).
    #[error("serialising a record: {0}")]
    Json(#[from] serde_json::Error),
}

/// Appends records to one results file.
#[derive(Debug, Clone)]
pub struct ResultsWriter {
    path: PathBuf,
}

impl ResultsWriter {
    /// A writer for `path` (created with its folders on first write).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        ResultsWriter { path: path.into() }
    }

    /// The results file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write the samples CSV beside the results, then append the record
    /// (with `samples_file` set) and fsync both.
    pub fn write(&self, record: &mut Record, samples: &[StepSample]) -> Result<(), ResultsError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ResultsError::Io { path, source }
        };
        let dir = self
            .path
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let stem = self
            .path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("results");
        let points = dir.join(format!("{stem}-points"));
        fs::create_dir_all(&points).map_err(io(&points))?;
        let name = format!(
            "{}-p{}.csv",
            record.time_utc.replace(':', "").replace('.', "_"),
            record.point_index
        );
        let csv_path = points.join(&name);
        if !samples.is_empty() {
            let mut f = fs::File::create(&csv_path).map_err(io(&csv_path))?;
            f.write_all(to_csv(samples).as_bytes()).map_err(io(&csv_path))?;
            f.sync_all().map_err(io(&csv_path))?;
            record.samples_file = Some(format!("{stem}-points/{name}"));
        }
        let mut line = serde_json::to_string(record)?;
        line.push('\n');
        let mut f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .map_err(io(&self.path))?;
        f.write_all(line.as_bytes()).map_err(io(&self.path))?;
        f.sync_data().map_err(io(&self.path))?;
        Ok(())
    }
}

/// Read every complete record of a results file; a torn last line (a crash
/// mid-write on a file system that does not guarantee append atomicity) is
/// skipped and counted rather than failing the whole file.
pub fn read_records(text: &str) -> (Vec<Record>, usize) {
    let mut bad = 0;
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        match serde_json::from_str::<Record>(line) {
            Ok(r) => out.push(r),
            Err(_) => bad += 1,
        }
    }
    (out, bad)
}

/// Now, UTC, as RFC 3339 with milliseconds ("2026-12-13T04:40:00.123Z").
pub fn utc_now() -> String {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    rfc3339(d.as_secs() as i64, d.subsec_millis())
}

/// Format seconds since the epoch as RFC 3339 UTC.
pub fn rfc3339(secs: i64, millis: u32) -> String {
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_known_dates() {
        assert_eq!(rfc3339(0, 0), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339(1_797_136_800, 5), "2026-12-13T04:40:00.005Z");
        assert_eq!(rfc3339(951_782_400, 0), "2000-02-29T00:00:00.000Z");
    }
}
