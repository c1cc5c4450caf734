//! `windhover replay --config`: the daemon's own tlog, replayed through the
//! daemon's own core. Every frame the daemon received is in its tlog
//! (`[output] tlog` records each one before the core sees it), in the
//! order it arrived; the core's decisions follow the vehicle's clock that
//! those frames carry, so handing them to a fresh [`Core`] with the same
//! configuration makes the same steps of the same samples, and the same
//! records to the last bit: same samples, same code. The daemon's own
//! frames in the log (component `[link] component_id`) are what the core
//! sends again; they are skipped.
//!
//! The 1 Hz tick (heartbeat, link-loss and mission-answer timeouts) runs on
//! the tlog's clock. A point that ended on a timeout therefore ends within
//! a second of where it did; every other point is exact.
//!
//! What a tlog does not keep: frame signatures (the daemon records the
//! message, not the signature), so a log of a signed link replays as
//! unsigned, and triggers that only a signed frame may give are refused.
//!
//! Pure: bytes and a configuration in, records out; no I/O, no clock.

use std::time::Duration;

use crate::config::DaemonConfig;
use crate::daemon::{Core, RunMode};
use crate::link::Frame;
use crate::point::Record;
use crate::replay::{read_tlog, Replay, ReplayError};
use crate::results::rfc3339;
use crate::samples::PointSamples;

/// Re-run the core in `mode` over the log's received frames.
fn run(bytes: &[u8], cfg: &DaemonConfig, mode: RunMode) -> (Vec<(Record, PointSamples)>, usize, usize) {
    let mut core = Core::new(cfg, mode);
    let mut reader = read_tlog(bytes);
    let mut out = Vec::new();
    let mut frames = 0;
    let mut first_us = None;
    let mut next_tick = Duration::from_secs(1);
    for f in reader.by_ref() {
        frames += 1;
        if f.header.component_id == cfg.link.component_id {
            continue;
        }
        let first = *first_us.get_or_insert(f.timestamp_us);
        let now = Duration::from_micros(f.timestamp_us.saturating_sub(first));
        while now >= next_tick {
            core.handle_tick(next_tick);
            next_tick += Duration::from_secs(1);
        }
        core.handle_frame(
            now,
            Frame {
                header: f.header,
                msg: f.message,
                signed: false,
            },
        );
        while core.poll_transmit().is_some() {}
        while let Some((mut record, samples)) = core.poll_record() {
            // The daemon stamped the point with its wall clock as it ended;
            // here that is the tlog's clock at the frame that ended it.
            let us = f.timestamp_us;
            record.time_utc = rfc3339((us / 1_000_000) as i64, ((us / 1000) % 1000) as u32);
            out.push((record, samples));
        }
        while core.poll_calibration().is_some() {}
    }
    (out, frames, reader.bad_frames())
}

/// Replay the daemon's own tlog through its core with its configuration.
/// The log does not say how the daemon ran: as `windhover run` (triggers
/// come in as frames) or as `windhover measure` (it measured at once). It
/// is re-run as the first; if that measures nothing, as the second.
pub fn rerun(bytes: &[u8], cfg: &DaemonConfig) -> Result<Replay, ReplayError> {
    let (mut points, frames, bad_frames) = run(bytes, cfg, RunMode::Daemon);
    if frames == 0 {
        return Err(ReplayError::NoFrames {
            bytes: bytes.len(),
            bad_frames,
        });
    }
    if points.is_empty() {
        points = run(bytes, cfg, RunMode::MeasureOnce).0;
    }
    let (records, samples) = points.into_iter().map(|(r, s)| (r, s.steps)).unzip();
    Ok(Replay {
        records,
        samples,
        frames,
        bad_frames,
    })
}
