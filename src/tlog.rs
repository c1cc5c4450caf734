//! Telemetry logs (.tlog): each frame preceded by an 8-byte big-endian
//! microsecond Unix timestamp, as MAVProxy, QGroundControl and Mission
//! Planner write them.

use std::path::Path;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use tokio::io::AsyncWriteExt;

/// Appends received frames to a .tlog.
pub struct TlogWriter {
    file: tokio::io::BufWriter<tokio::fs::File>,
    since_flush: u32,
}

impl TlogWriter {
    /// Open (append) a tlog.
    pub async fn create(path: &Path) -> std::io::Result<TlogWriter> {
        if let Some(dir) = path.parent() {
            tokio::fs::create_dir_all(dir).await?;
        }
        let file = tokio::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .await?;
        Ok(TlogWriter {
            file: tokio::io::BufWriter::new(file),
            since_flush: 0,
        })
    }

    /// Push buffered frames to the file (at shutdown; `record` does it every 200 frames).
    pub async fn flush(&mut self) {
        if let Err(e) = self.file.flush().await {
            tracing::warn!("tlog flush: {e}");
        }
    }

    /// Record one message with the current wall time.
    pub async fn record(&mut self, header: &MavHeader, msg: &MavMessage) {
        let us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        let mut buf = us.to_be_bytes().to_vec();
        if mavlink::write_v2_msg(&mut buf, *header, msg).is_err() {
            return;
        }
        if let Err(e) = self.file.write_all(&buf).await {
            tracing::warn!("tlog write: {e}");
            return;
        }
        self.since_flush += 1;
        if self.since_flush >= 200 {
            self.since_flush = 0;
            let _ = self.file.flush().await;
        }
    }
}
