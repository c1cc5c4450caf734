//! `windhover replay`: find the measurement turns in a flight log and
//! estimate each as the daemon would have.
//!
//! The log is told apart by its first bytes ([`LogFormat`]): a MAVLink
//! .tlog (read here, frame by frame with `crate::tlog`), an ArduPilot
//! DataFlash log (`crate::dataflash`) or a PX4 ULog (`crate::ulog`). Each
//! becomes the core's time line (`timeline::Log`), and the core's
//! `segment` finds the turns and evaluates them, the same for all three;
//! the sections below describe it. (The daemon's own tlog is better
//! replayed through its core with its config: `crate::rerun`.)
//!
//! # Finding the turns
//!
//! The step samples always come from the telemetry itself, so a log without
//! any windhover markers (a pilot flying the turn by hand, or a log of the
//! companion's own link, which holds what the autopilot sent but not the
//! STATUSTEXT the daemon sent) replays the same way:
//!
//! 1. **Heading plateaus** from ATTITUDE: a run of samples whose heading
//!    stays within [`HEADING_TOL_DEG`] of the run's circular mean and whose
//!    yaw rate stays below [`MAX_YAW_RATE_DPS`], lasting at least
//!    [`MIN_PLATEAU_S`]; samples that do not fit for less than 0.5 s
//!    (noise) do not end it, and neighbouring plateaus split by a longer
//!    wobble are merged.
//! 2. **Turns**: a run of plateaus whose headings advance by roughly equal
//!    steps of 360/N deg (N in 4..=36, either direction; each step within
//!    max(3 deg, a quarter of a step) of 360/N), each following the last
//!    within [`MAX_TRANSITION_S`], N of them covering a full circle, while
//!    the horizontal position stays within [`MAX_DRIFT_M`] of where the turn
//!    started. A run longer than N (consecutive turns of a profile, or a
//!    hover before the first step at a heading one step short of it) is cut
//!    into whole turns; where that leaves a choice, the turns starting
//!    nearest north win (the paper and the daemon start at north).
//! 3. **Windows**: the first and last plateau of a turn also hold whatever
//!    hover came before and after it, so they are cut to the median length
//!    of the turn's other plateaus (the first keeps its end, the last its
//!    start). Then each plateau's first [`SETTLE_S`] is dropped and the rest
//!    averaged into a [`CollectedStep`](windhover_core::steps::CollectedStep): roll and pitch arithmetically,
//!    heading circularly, ESC power (V*I per motor, from ESC_TELEMETRY_x_TO_y
//!    or ESC_STATUS), rpm, SERVO_OUTPUT_RAW pwm, SCALED_PRESSURE pressure
//!    and temperature, GLOBAL_POSITION_INT velocity and altitude; NaN or
//!    None where a signal is missing.
//!
//! When the daemon's own STATUSTEXT markers are in the log ("windhover:
//! turn of N steps", then "WIND ... m/s from ..." or "windhover: aborted:
//! reason"), they delimit the turns instead of step 2: each turn is the
//! plateaus inside [start marker, end marker], clipped to it, with N and the
//! outcome (complete or aborted, and why) from the markers. A turn whose
//! plateaus do not match its markers (a different count, or steps that are
//! not 360/N apart) is reported as aborted with the reason. When markers are
//! present, only marked turns are reported.
//!
//! In a tlog, time is the vehicle's own `time_boot_ms` (via
//! [`telemetry::vehicle_time_ms`]) as ATTITUDE carries it; every other
//! message gets the last ATTITUDE time plus the tlog time since (at most
//! 1 s), so one time base rules even where message types disagree. A
//! vehicle clock that jumps back (a reboot, or two logs joined) continues
//! the time line instead of rewinding it. A log whose vehicle clock does not
//! run (zero) falls back to the tlog timestamps.
//!
//! # The records
//!
//! Each turn becomes a `PointData` (lat/lon where the turn started,
//! altitudes averaged over the steps' windows) evaluated by
//! [`point::evaluate`](windhover_core::point::evaluate), exactly as the daemon evaluates its points: the
//! same power-signal choice, estimator and record. `time_utc` is the tlog
//! timestamp of the turn's end; `vehicle_time_s` and `duration_s` are on
//! the time line above; `point_index` counts the turns in the log from 0;
//! `samples_file` is left for the caller to fill.
//!
//! In a DataFlash log and a ULog, time is the log's own boot clock, and UTC
//! comes from GPS time. In a tlog, only the vehicle's messages count: the
//! system and component of the first
//! ArduPilot or PX4 vehicle HEARTBEAT (or, with none, of the first
//! ATTITUDE). Markers are accepted from any component (the daemon's is 191).
//!
//! Pure: bytes in, records out; no I/O, no clock.

use mavlink::dialects::ardupilotmega::MavMessage;

use crate::airframe::Airframe;
use crate::estimator::Options;
use crate::point::Record;
use crate::samples::StepSample;
pub use crate::segment::{
    HEADING_TOL_DEG, MAX_DRIFT_M, MAX_TRANSITION_S, MAX_YAW_RATE_DPS, MIN_PLATEAU_S, SETTLE_S, STEPS_RANGE,
};
use crate::telemetry::{self, Telemetry};
use crate::timeline::{marker, Log, Mark, Wind};
pub use crate::tlog::{read_tlog, TlogFrame, TlogReader};

/// A vehicle clock going back more than this is a reboot (or a joined log), ms.
const CLOCK_BACK_MS: u64 = 1000;
/// The daemon's component id, MAV_COMP_ID_ONBOARD_COMPUTER (informational).
pub const DAEMON_COMPONENT_ID: u8 = 191;

/// The turns found in a log.
#[derive(Debug, Clone)]
pub struct Replay {
    /// One results record per turn, in time order (what the daemon would print).
    pub records: Vec<Record>,
    /// `samples[i]`: turn i's step samples with the chosen power signal
    /// filled (the `windhover estimate` CSV rows, see [`crate::samples::to_csv`]).
    pub samples: Vec<Vec<StepSample>>,
    /// MAVLink frames (or DataFlash or ULog messages) read intact.
    pub frames: usize,
    /// Damaged stretches skipped: a frame with a bad CRC, an unknown or
    /// unparsable message, a run of garbage, or a truncated last frame
    /// (each stretch counted once).
    pub bad_frames: usize,
}

/// Why a log gives no turns.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// Not one intact MAVLink frame: empty, or not a tlog.
    #[error("no MAVLink frames in {bytes} bytes ({bad_frames} damaged stretches): not a .tlog?")]
    NoFrames {
        /// Size of the input.
        bytes: usize,
        /// Damaged stretches skipped.
        bad_frames: usize,
    },
    /// Frames, but no attitude from a vehicle: headings are needed to find turns.
    #[error("{frames} {} but no {}: cannot find turns", .format.records(), .format.attitude())]
    NoAttitude {
        /// Intact frames (or messages).
        frames: usize,
        /// What the log is.
        format: LogFormat,
    },
    /// A DataFlash log whose ATT has no time: ArduCopter 3.1 and older.
    #[error(
        "{frames} DataFlash messages, but ATT has no time column ({columns}): DataFlash from ArduCopter \
         3.1 or older, before TimeMS (3.2) and TimeUS (3.3), cannot place its headings in time"
    )]
    UntimedAttitude {
        /// Intact messages.
        frames: usize,
        /// ATT's columns.
        columns: String,
    },
    /// Attitude, but no hold-and-turn segment.
    #[error(
        "no turn found in {frames} frames ({bad_frames} damaged stretches skipped): {plateaus} heading \
         plateaus, none forming {min}-{max} equal steps round a full circle",
        min = STEPS_RANGE.start(),
        max = STEPS_RANGE.end()
    )]
    NoTurns {
        /// Intact frames.
        frames: usize,
        /// Damaged stretches skipped.
        bad_frames: usize,
        /// Heading plateaus found.
        plateaus: usize,
    },
}

/// Keep what a vehicle message says, at time line `t` (ms) and tlog time `us`.
fn ingest(log: &mut Log, t: f64, us: u64, msg: &MavMessage) {
    match msg {
        // ArduPilot's EKF wind: where it comes from.
        MavMessage::WIND(w) if w.speed.is_finite() && w.direction.is_finite() => {
            let (s, d) = (f64::from(w.speed), f64::from(w.direction).to_radians());
            log.wind.push(Wind {
                t,
                n: -s * d.cos(),
                e: -s * d.sin(),
            });
        }
        // PX4's: where the air goes.
        MavMessage::WIND_COV(w) if w.wind_x.is_finite() && w.wind_y.is_finite() => log.wind.push(Wind {
            t,
            n: f64::from(w.wind_x),
            e: f64::from(w.wind_y),
        }),
        _ => {
            if let Some(tel) = telemetry::from_mavlink(msg) {
                log.ingest_telemetry(t, us, tel);
            }
        }
    }
}

/// The time line: vehicle time, continued across reboots, with the tlog
/// clock filling in for messages that carry no time.
#[derive(Debug, Default)]
struct Clock {
    offset_ms: f64,
    last_vehicle_ms: Option<u64>,
    last_t: f64,
    last_us: u64,
    first_us: Option<u64>,
}

impl Clock {
    fn observe(&mut self, vehicle_ms: Option<u64>, us: u64) -> f64 {
        let first = *self.first_us.get_or_insert(us);
        match (vehicle_ms, self.last_vehicle_ms) {
            (Some(v), last) => {
                if last.is_some_and(|l| v.saturating_add(CLOCK_BACK_MS) < l) {
                    // Rebooted (or another log follows): carry on from here.
                    let gap = (us.saturating_sub(self.last_us) as f64 / 1000.0).clamp(1.0, 60_000.0);
                    self.offset_ms = self.last_t + gap - v as f64;
                }
                let t = (v as f64 + self.offset_ms).max(self.last_t);
                self.last_vehicle_ms = Some(v);
                self.last_t = t;
                self.last_us = us;
                t
            }
            (None, Some(_)) => {
                let since = us.saturating_sub(self.last_us) as f64 / 1000.0;
                self.last_t + since.min(1000.0)
            }
            (None, None) => us.saturating_sub(first) as f64 / 1000.0,
        }
    }
}

/// The vehicle's system and component: the first vehicle HEARTBEAT's, else the first ATTITUDE's.
fn find_vehicle(bytes: &[u8]) -> Option<(u32, u8)> {
    let mut first_attitude = None;
    for f in read_tlog(bytes) {
        match &f.message {
            MavMessage::HEARTBEAT(_) => {
                if let Some(Telemetry::Heartbeat(_)) = telemetry::from_mavlink(&f.message) {
                    return Some((f.header.system_id, f.header.component_id));
                }
            }
            MavMessage::ATTITUDE(_) if first_attitude.is_none() => {
                first_attitude = Some((f.header.system_id, f.header.component_id));
            }
            _ => {}
        }
    }
    first_attitude
}

fn collect(bytes: &[u8]) -> Log {
    let vehicle = find_vehicle(bytes);
    let mut log = Log::default();
    let mut clock = Clock::default();
    let mut reader = read_tlog(bytes);
    for f in reader.by_ref() {
        log.frames += 1;
        let from_vehicle = vehicle == Some((f.header.system_id, f.header.component_id));
        if let MavMessage::STATUSTEXT(s) = &f.message {
            if let Some(kind) = s.text.to_str().ok().and_then(marker) {
                let t = clock.observe(None, f.timestamp_us);
                log.markers.push(Mark { t, kind });
            }
            continue;
        }
        if !from_vehicle {
            continue;
        }
        // One clock for everything: ATTITUDE's (the series the turns are
        // found in); a second message type on another time base would
        // otherwise look like a reboot at every sample.
        let vehicle_ms = match f.message {
            MavMessage::ATTITUDE(_) => telemetry::vehicle_time_ms(&f.message),
            _ => None,
        };
        let t = clock.observe(vehicle_ms, f.timestamp_us);
        ingest(&mut log, t, f.timestamp_us, &f.message);
    }
    log.bad_frames = reader.bad_frames();
    if let (Some(a), Some(b)) = (log.att.first(), log.att.last()) {
        // A vehicle clock that does not run: use the tlog's.
        let vehicle_span = b.t - a.t;
        let tlog_span = b.us.saturating_sub(a.us) as f64 / 1000.0;
        if tlog_span > 10_000.0 && vehicle_span < 0.1 * tlog_span {
            retime_from_tlog(bytes, vehicle, &mut log);
        }
    }
    log.finish();
    log
}

/// Collect again with every message timed by the tlog alone.
fn retime_from_tlog(bytes: &[u8], vehicle: Option<(u32, u8)>, log: &mut Log) {
    let mut fresh = Log {
        frames: log.frames,
        bad_frames: log.bad_frames,
        ..Log::default()
    };
    let Some(first) = read_tlog(bytes).next().map(|f| f.timestamp_us) else {
        return;
    };
    for f in read_tlog(bytes) {
        let t = f.timestamp_us.saturating_sub(first) as f64 / 1000.0;
        let from_vehicle = vehicle == Some((f.header.system_id, f.header.component_id));
        if let MavMessage::STATUSTEXT(s) = &f.message {
            if let Some(kind) = s.text.to_str().ok().and_then(marker) {
                fresh.markers.push(Mark { t, kind });
            }
            continue;
        }
        if !from_vehicle {
            continue;
        }
        ingest(&mut fresh, t, f.timestamp_us, &f.message);
    }
    *log = fresh;
}

/// The kinds of log `replay` reads, told apart by their first bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    /// MAVLink telemetry log: 8-byte big-endian Unix microseconds (whose
    /// first byte is 0 until the year 2540), then a frame.
    Tlog,
    /// ArduPilot DataFlash: starts with a message header, 0xA3 0x95.
    Dataflash,
    /// PX4 ULog: starts with "ULog" and 0x01 0x12 0x35.
    Ulog,
    /// ArduPilot's text DataFlash log (Mission Planner's `.log`): starts
    /// with an `FMT,` line.
    DataflashText,
}

impl LogFormat {
    /// What its records are called, plural.
    fn records(self) -> &'static str {
        match self {
            LogFormat::Tlog => "MAVLink frames",
            LogFormat::Dataflash | LogFormat::DataflashText => "DataFlash messages",
            LogFormat::Ulog => "ULog messages",
        }
    }

    /// Its attitude message.
    fn attitude(self) -> &'static str {
        match self {
            LogFormat::Tlog => "ATTITUDE from a vehicle",
            LogFormat::Dataflash | LogFormat::DataflashText => "ATT",
            LogFormat::Ulog => "vehicle_attitude",
        }
    }

    /// Which one `bytes` is.
    pub fn of(bytes: &[u8]) -> LogFormat {
        if bytes.starts_with(&[0xA3, 0x95]) {
            LogFormat::Dataflash
        } else if bytes.starts_with(&crate::ulog::MAGIC) {
            LogFormat::Ulog
        } else if bytes.starts_with(b"FMT,") {
            LogFormat::DataflashText
        } else {
            LogFormat::Tlog
        }
    }
}

/// The log's telemetry, or why there is none worth reading.
fn collect_checked(bytes: &[u8]) -> Result<Log, ReplayError> {
    let format = LogFormat::of(bytes);
    // A DataFlash log, binary (the text form packed into it).
    let mut dataflash = None;
    let log = match format {
        LogFormat::Tlog => collect(bytes),
        LogFormat::Dataflash => crate::dataflash::to_log(bytes),
        LogFormat::DataflashText => {
            let (bin, skipped) = crate::dataflash::from_text(&String::from_utf8_lossy(bytes));
            let mut log = crate::dataflash::to_log(&bin);
            log.bad_frames += skipped;
            dataflash = Some(bin);
            log
        }
        LogFormat::Ulog => crate::ulog::to_log(bytes),
    };
    if log.frames == 0 {
        return Err(ReplayError::NoFrames {
            bytes: bytes.len(),
            bad_frames: log.bad_frames,
        });
    }
    if log.att.is_empty() {
        let bin = match format {
            LogFormat::Dataflash => Some(bytes),
            _ => dataflash.as_deref(),
        };
        if let Some(columns) = bin.and_then(|b| crate::dataflash::untimed_columns(b, "ATT")) {
            return Err(ReplayError::UntimedAttitude {
                frames: log.frames,
                columns,
            });
        }
        return Err(ReplayError::NoAttitude {
            frames: log.frames,
            format,
        });
    }
    Ok(log)
}

/// Find the turns in a tlog and estimate each (see the module docs).
pub fn replay(bytes: &[u8], airframe: &Airframe, opts: Options) -> Result<Replay, ReplayError> {
    let log = collect_checked(bytes)?;
    let turns =
        crate::segment::evaluate_log(&log, airframe, opts).map_err(|plateaus| ReplayError::NoTurns {
            frames: log.frames,
            bad_frames: log.bad_frames,
            plateaus,
        })?;
    let (records, samples) = turns.into_iter().unzip();
    Ok(Replay {
        records,
        samples,
        frames: log.frames,
        bad_frames: log.bad_frames,
    })
}

/// The steady legs in a log, one [`StepSample`] each (mean attitude,
/// heading, ground velocity and air data, its acceleration taken out of
/// the tilt): the input of `windhover calibrate --self`, from a pattern
/// flown by hand (legs at steady speeds in several directions, in Position
/// mode or Loiter), by a ground station or by the daemon.
pub fn pattern_segments(bytes: &[u8]) -> Result<Vec<StepSample>, ReplayError> {
    Ok(crate::segment::pattern_legs(&collect_checked(bytes)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::marker::Marker;

    #[test]
    fn markers_are_recognised() {
        assert_eq!(
            marker("windhover: turn of 16 steps"),
            Some(Marker::Turn { steps: 16 })
        );
        assert!(matches!(
            marker("WIND 6.1 m/s from 240 deg (+-0.2, +-3)"),
            Some(Marker::Wind { .. })
        ));
        assert_eq!(
            marker("windhover: aborted: tilt 31 deg > max_tilt_deg"),
            Some(Marker::Aborted {
                reason: "tilt 31 deg > max_tilt_deg".into()
            })
        );
        assert_eq!(marker("windhover: step 4/16 done"), None);
        assert_eq!(marker("PreArm: GPS"), None);
    }

    #[test]
    fn garbage_is_counted_not_fatal() {
        let mut r = read_tlog(&[0xFD; 100]);
        assert!(r.next().is_none());
        assert_eq!(r.bad_frames(), 1);
        assert!(read_tlog(&[]).next().is_none());
    }
}
