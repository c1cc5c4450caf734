//! Telemetry logs (.tlog): each frame preceded by an 8-byte big-endian
//! microsecond Unix timestamp, as MAVProxy, QGroundControl and Mission
//! Planner write them. Written by the daemon ([`TlogWriter`]), read by
//! `replay` ([`read_tlog`]), both through the mavlink crate.
//!
//! [`TlogReader`] survives damage: a frame with a bad CRC, garbage, or a
//! truncated last frame is skipped and counted, and the reader
//! resynchronises on the next frame whose CRC checks out.

use std::path::Path;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};

const TS_LEN: usize = 8;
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

/// One frame of a tlog.
#[derive(Debug, Clone, PartialEq)]
pub struct TlogFrame {
    /// The tlog's timestamp, microseconds since the Unix epoch.
    pub timestamp_us: u64,
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// Sender and sequence.
    pub header: MavHeader,
    /// The message.
    pub message: MavMessage,
}

/// Reads the frames of a tlog, skipping damage (see
/// [`crate::replay::Replay::bad_frames`]).
#[derive(Debug, Clone)]
pub struct TlogReader<'a> {
    bytes: &'a [u8],
    pos: usize,
    bad_frames: usize,
    resyncing: bool,
    last_us: Option<u64>,
}

/// Read a tlog's frames.
pub fn read_tlog(bytes: &[u8]) -> TlogReader<'_> {
    TlogReader {
        bytes,
        pos: 0,
        bad_frames: 0,
        resyncing: false,
        last_us: None,
    }
}

impl TlogReader<'_> {
    /// Damaged stretches skipped so far.
    pub fn bad_frames(&self) -> usize {
        self.bad_frames
    }

    fn damaged(&mut self) {
        if !self.resyncing {
            self.bad_frames += 1;
            self.resyncing = true;
        }
    }

    /// Does an intact frame follow at `at` (or the log end there)? A
    /// resynchronisation candidate with an odd timestamp (another log
    /// appended after damage) counts when the next frame confirms it.
    fn confirmed(&self, at: usize) -> bool {
        match self.bytes.get(at..) {
            Some([]) => true,
            Some(rest) if rest.len() > TS_LEN => parse_frame(&rest[TS_LEN..]).is_some(),
            _ => false,
        }
    }

    /// While resynchronising, a candidate's timestamp must be near the last
    /// good one (a CRC match in garbage is rare; this makes it rarer).
    fn plausible(&self, us: u64) -> bool {
        match self.last_us {
            Some(last) if self.resyncing => {
                us.saturating_add(3_600_000_000) >= last && us <= last.saturating_add(86_400_000_000)
            }
            _ => true,
        }
    }
}

impl Iterator for TlogReader<'_> {
    type Item = TlogFrame;

    fn next(&mut self) -> Option<TlogFrame> {
        while self.pos < self.bytes.len() {
            let rest = &self.bytes[self.pos..];
            if rest.len() <= TS_LEN {
                self.damaged();
                self.pos = self.bytes.len();
                break;
            }
            let mut ts = [0u8; TS_LEN];
            ts.copy_from_slice(&rest[..TS_LEN]);
            let us = u64::from_be_bytes(ts);
            if let Some((len, version, header, message)) = parse_frame(&rest[TS_LEN..]) {
                if self.plausible(us) || self.confirmed(self.pos + TS_LEN + len) {
                    self.pos += TS_LEN + len;
                    self.resyncing = false;
                    self.last_us = Some(us);
                    return Some(TlogFrame {
                        timestamp_us: us,
                        version,
                        header,
                        message,
                    });
                }
            }
            self.damaged();
            self.pos += 1;
        }
        None
    }
}

/// The longest MAVLink frame: v2 header, 255 bytes of payload, CRC and a
/// signature.
const MAX_FRAME: usize = 10 + 255 + 2 + 13;

/// One MAVLink frame at the start of `buf`: (its length, version, header,
/// message), or None if it is truncated, fails its CRC or does not parse.
/// The mavlink crate's own reader does the framing, the CRC and the
/// decoding, as on the link; it skips garbage to the next frame, so only a
/// frame that starts at `buf[0]` counts.
fn parse_frame(buf: &[u8]) -> Option<(usize, MavlinkVersion, MavHeader, MavMessage)> {
    let window = &buf[..buf.len().min(MAX_FRAME)];
    let mut reader = mavlink::MavlinkReader::with_capacity(window.len(), window);
    let raw = reader.read_any_raw_message_signed::<MavMessage>(None).ok()?;
    let bytes = match &raw {
        mavlink::MAVLinkMessageRaw::V1(r) => r.raw_bytes(),
        mavlink::MAVLinkMessageRaw::V2(r) => r.raw_bytes(),
    };
    if !buf.starts_with(bytes) {
        return None;
    }
    let f = crate::link::decode(&raw, false)?;
    Some((bytes.len(), raw.version(), f.header, f.msg))
}
