//! The results file: JSON lines, appended, flushed and fsynced per point,
//! with each point's step samples as a CSV beside it.
//!
//! A line is written whole with one `write_all` and synced before the
//! next point starts, so a crash (even SIGKILL) leaves every earlier line
//! intact; a write that fails part-way is cut off again. A failed record
//! is logged whole (so it reaches the journal) and kept, in order, by
//! [`ResultsStore`] until the disk takes it.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::point::Record;
use crate::samples::{to_csv, wind_csv, PointSamples};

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

    /// Write the samples CSV (and the wind's time series) beside the
    /// results, then append the record (with `samples_file` and
    /// `wind_file` set) and fsync them all.
    pub fn write(&self, record: &mut Record, samples: &PointSamples) -> Result<(), ResultsError> {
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
            let written = fs::File::create(&csv_path).and_then(|mut f| {
                f.write_all(to_csv(samples).as_bytes())?;
                f.sync_all()
            });
            if let Err(e) = written {
                // No half file left to be mistaken for the point's samples.
                let _ = fs::remove_file(&csv_path);
                return Err(io(&csv_path)(e));
            }
            record.samples_file = Some(format!("{stem}-points/{name}"));
        }
        if !samples.wind.is_empty() {
            // The wind's time series beside the steps, as `...-wind.csv`.
            let wind_name = name.replace(".csv", "-wind.csv");
            let wind_path = points.join(&wind_name);
            let written = fs::File::create(&wind_path).and_then(|mut f| {
                f.write_all(wind_csv(&samples.wind).as_bytes())?;
                f.sync_all()
            });
            if let Err(e) = written {
                let _ = fs::remove_file(&wind_path);
                return Err(io(&wind_path)(e));
            }
            record.wind_file = Some(format!("{stem}-points/{wind_name}"));
        }
        let mut line = serde_json::to_string(record)?;
        line.push('\n');
        let mut f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .map_err(io(&self.path))?;
        let before = f.metadata().map_err(io(&self.path))?.len();
        if before > 0 && !ends_with_newline(&self.path, before) {
            // A torn line from before (a crash, or a cut-off that could not
            // be taken back): end it, so this record starts a line of its own.
            line.insert(0, '\n');
        }
        if let Err(e) = f.write_all(line.as_bytes()).and_then(|()| f.sync_data()) {
            // A full disk takes part of a line: cut it off again, or the
            // next record would be glued to it and both be lost.
            let _ = f.set_len(before);
            record.samples_file = None;
            record.wind_file = None;
            return Err(io(&self.path)(e));
        }
        Ok(())
    }
}

/// Whether the file's last byte (at `len`) is a newline; unreadable counts as yes.
fn ends_with_newline(path: &Path, len: u64) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let mut b = [0u8; 1];
    fs::File::open(path)
        .and_then(|mut f| {
            f.seek(SeekFrom::Start(len - 1))?;
            f.read_exact(&mut b)
        })
        .map_or(true, |()| b[0] == b'\n')
}

/// Records waiting for the disk, at most this many keep their samples
/// (the record lines themselves are always kept).
const PENDING_WITH_SAMPLES: usize = 64;

/// The results file with a queue in front: a record that cannot be written
/// (disk full, folder gone) waits, in order, and is written before any
/// later one once the disk takes it again. No point is lost while the
/// daemon runs; the journal gets each failed record whole as well.
#[derive(Debug)]
pub struct ResultsStore {
    writer: ResultsWriter,
    pending: std::collections::VecDeque<(Record, PointSamples)>,
}

impl ResultsStore {
    /// A store in front of `writer`.
    pub fn new(writer: ResultsWriter) -> Self {
        ResultsStore {
            writer,
            pending: std::collections::VecDeque::new(),
        }
    }

    /// The writer.
    pub fn writer(&self) -> &ResultsWriter {
        &self.writer
    }

    /// Records not yet on disk.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Store a finished point: at once if nothing waits, else behind the
    /// waiting ones (written by [`ResultsStore::retry`]). Returns the
    /// record as it stands (with `samples_file` once written).
    pub fn push(&mut self, mut record: Record, samples: PointSamples) -> Record {
        if self.pending.is_empty() {
            match self.writer.write(&mut record, &samples) {
                Ok(()) => return record,
                Err(e) => self.failed(&record, &e.to_string()),
            }
        } else {
            self.failed(&record, "earlier points still wait for the disk");
        }
        self.pending.push_back((record.clone(), samples));
        let n = self.pending.len();
        if n > PENDING_WITH_SAMPLES {
            if let Some((r, s)) = self.pending.get_mut(n - 1 - PENDING_WITH_SAMPLES) {
                if !s.is_empty() {
                    tracing::warn!(
                        "results still not writable: dropping the samples of point {}",
                        r.time_utc
                    );
                    *s = PointSamples::default();
                }
            }
        }
        record
    }

    /// Try the waiting records again, oldest first, until one fails.
    /// Returns how many are now written.
    pub fn retry(&mut self) -> usize {
        let mut done = 0;
        while let Some((record, samples)) = self.pending.front_mut() {
            if self.writer.write(record, samples).is_err() {
                break;
            }
            self.pending.pop_front();
            done += 1;
        }
        if done > 0 {
            tracing::info!("results writable again: {done} waiting points written");
        }
        done
    }

    fn failed(&self, record: &Record, e: &str) {
        let line = serde_json::to_string(record).unwrap_or_default();
        tracing::error!("could not write results ({e}); kept to retry; record: {line}");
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

pub use windhover_core::utc::rfc3339;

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
