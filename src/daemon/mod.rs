//! The daemon: a sans-IO [`Core`] (MAVLink messages in, MAVLink messages and
//! records out, the measurement timed on the vehicle's clock) and the tokio
//! `shell` that gives it a link, a wall clock and the results file.
//!
//! This module owns the core's state, its public API and the dispatch of each
//! message; each concern the core handles has a module of its own:
//! `triggers` (what starts a job), `streams` (what is asked of the link),
//! `calibration` (the self-calibration fit) and `publish` (what goes out).

use std::collections::VecDeque;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, Message};

use crate::config::DaemonConfig;
use crate::link::Frame;
use crate::link_quality::LinkQuality;
use crate::manoeuvre::{Manoeuvre, Trigger};
use crate::outbound::{self, Target};
use crate::point::Record;
use crate::telemetry::{self, Flavour, Telemetry};

mod calibration;
mod publish;
mod shell;
mod streams;
mod triggers;

pub use shell::{run, self_calibrate};

use calibration::precision_check;
use streams::StreamState;
use triggers::{MissionState, RcSwitch};

/// How long without a message from the autopilot before the link counts
/// as lost (and nothing more is sent).
pub const LINK_TIMEOUT: Duration = Duration::from_secs(3);

/// How long a point waits for a lost link to come back before it is
/// given up. Meanwhile the autopilot holds the last command (the position,
/// the heading) and the vehicle's clock, which times the point, stands
/// still; a lossy radio's bursts of a few seconds do not end the point.
/// A mode changed meanwhile is seen in the first HEARTBEAT after, and ends
/// the point then.
pub const LINK_GIVE_UP: Duration = Duration::from_secs(10);

/// How long the vehicle-time streams may be silent during a point.
pub const STREAM_TIMEOUT: Duration = Duration::from_secs(2);

/// Reopen the transport after this long without an autopilot HEARTBEAT.
pub const REOPEN_AFTER: Duration = Duration::from_secs(10);

/// How long `measure` waits for an autopilot before giving up.
pub const MEASURE_DISCOVERY_TIMEOUT: Duration = Duration::from_secs(30);

/// What `run` is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunMode {
    /// Serve triggers until a signal.
    Daemon,
    /// Measure once at the current point, then return.
    MeasureOnce,
    /// Fly the self-calibration pattern once, then return.
    SelfCalibrateOnce,
}

/// A self-calibration flight's outcome.
#[derive(Debug, Clone)]
pub struct CalibrationOutcome {
    /// What was flown and recorded.
    pub pattern: crate::pattern::PatternData,
    /// The fit, or why there is none (the pattern aborted, or the fit refused).
    pub fit: Result<crate::selfcal::SelfCalibration, String>,
    /// The candidate drag models and the one chosen, as a table's lines
    /// (`calibrate::selection_table`); empty when nothing was fitted.
    pub selection: Vec<String>,
    /// The calibrated airframe TOML, when the fit succeeded.
    pub airframe_toml: Option<String>,
    /// Where the segments were written (beside the results).
    pub samples_file: Option<std::path::PathBuf>,
    /// Where the calibrated airframe was written.
    pub airframe_file: Option<std::path::PathBuf>,
    /// Where the autopilots' drag parameters were written.
    pub params_file: Option<std::path::PathBuf>,
}

/// Why the daemon stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The measurement was aborted; the record (status "aborted: ...") was written.
    #[error("measurement aborted: {reason}")]
    Aborted {
        /// Why.
        reason: String,
        /// What was recorded.
        record: Box<Record>,
    },
    /// `measure` could not start: the preconditions did not hold.
    #[error("cannot measure: {0}")]
    Refused(String),
    /// Stopped by a signal before the measurement finished.
    #[error("interrupted before the measurement finished")]
    Interrupted,
    /// The signing key could not be used.
    #[error("signing: {0}")]
    Signing(String),
}

/// The vehicle's clock, from time_boot_ms, kept monotonic.
#[derive(Debug, Default)]
struct VehicleClock {
    now_ms: u64,
    seen: bool,
}

impl VehicleClock {
    /// Observe a timestamp; true when the vehicle has rebooted (time jumped back).
    fn observe(&mut self, t_ms: u64) -> bool {
        let rebooted = self.seen && t_ms + 10_000 < self.now_ms;
        if rebooted || t_ms > self.now_ms || !self.seen {
            self.now_ms = t_ms;
        }
        self.seen = true;
        rebooted
    }
}

/// The daemon's link logic without the I/O: MAVLink messages in, MAVLink
/// messages and records out. `link_now` is any monotonic clock (the wall
/// clock in the daemon, simulated time in tests and benchmarks); it only
/// times the link (HEARTBEAT loss), never the measurement.
pub struct Core {
    cfg: DaemonConfig,
    mode: RunMode,
    manoeuvre: Manoeuvre,
    clock: VehicleClock,
    target: Option<(Target, Flavour)>,
    last_autopilot_hb: Option<Duration>,
    last_vehicle_time: Option<Duration>,
    link_lost: bool,
    /// The manoeuvre was told the link is gone (after [`LINK_GIVE_UP`]).
    link_given_up: bool,
    trigger_pending: Option<Trigger>,
    refused_since: Option<(Duration, String)>,
    finished: bool,
    outbox: VecDeque<MavMessage>,
    records: VecDeque<(Record, crate::samples::PointSamples)>,
    calibrations: VecDeque<CalibrationOutcome>,
    refused_triggers: u64,
    rc: RcSwitch,
    /// `[trigger] mission`: the item being asked about, and the last acted on.
    mission: MissionState,
    /// Frames lost and streams received from the autopilot.
    link_quality: LinkQuality,
    /// The flavour `link_quality` counts the streams of.
    link_quality_for: Option<Flavour>,
    /// The link's counters when the running point began, and the
    /// manoeuvre's inferred ACKs and thinned steps then.
    point_mark: Option<(crate::link_quality::Mark, (u64, u64))>,
    /// The link clock at the last frame or tick.
    link_now: Duration,
    /// The rates asked of the link and what the link's state has cut.
    stream_state: StreamState,
    /// The log has said that no GNSS heading comes (once a run).
    told_no_gnss: bool,
    /// Self-calibration patterns flown, to fit at the next tick.
    fits: VecDeque<crate::pattern::PatternData>,
    /// The job finished while a pattern waited for its fit.
    finish_after_fits: bool,
}

impl Core {
    /// A core for this configuration.
    pub fn new(cfg: &DaemonConfig, mode: RunMode) -> Core {
        let mut manoeuvre = Manoeuvre::new(cfg.manoeuvre.clone());
        if cfg.manoeuvre.target_speed_se_mps.is_some() {
            manoeuvre.set_precision_check(precision_check(&cfg.airframe, cfg.manoeuvre.heading_prior_sd_deg));
        }
        Core {
            cfg: cfg.clone(),
            mode,
            manoeuvre,
            clock: VehicleClock::default(),
            target: None,
            last_autopilot_hb: None,
            last_vehicle_time: None,
            link_lost: false,
            link_given_up: false,
            trigger_pending: match mode {
                RunMode::MeasureOnce => Some(Trigger::Measure),
                RunMode::SelfCalibrateOnce => Some(Trigger::SelfCalibrate),
                RunMode::Daemon if cfg.trigger.on_start => Some(if cfg.trigger.profile_alts_m.is_empty() {
                    Trigger::Measure
                } else {
                    Trigger::Profile(cfg.trigger.profile_alts_m.clone())
                }),
                RunMode::Daemon => None,
            },
            refused_since: None,
            finished: false,
            outbox: VecDeque::new(),
            records: VecDeque::new(),
            calibrations: VecDeque::new(),
            refused_triggers: 0,
            rc: RcSwitch::default(),
            mission: MissionState::default(),
            link_quality: LinkQuality::default(),
            link_quality_for: None,
            point_mark: None,
            stream_state: StreamState::default(),
            told_no_gnss: false,
            fits: VecDeque::new(),
            finish_after_fits: false,
            link_now: Duration::ZERO,
        }
    }

    /// What the link has carried from the autopilot: frames lost, streams.
    pub fn link_quality(&self) -> &LinkQuality {
        &self.link_quality
    }

    /// The vehicle's clock as a duration: a point's stream rates are per
    /// second of the vehicle's time, as they were asked for (a simulator
    /// running faster than real time streams faster on the wall clock).
    fn vehicle_now(&self) -> Duration {
        Duration::from_millis(self.clock.now_ms)
    }

    /// Our system id: configured, else the autopilot's, else 1 until one is heard.
    pub fn system_id(&self) -> u8 {
        self.cfg
            .link
            .system_id
            .or(self.target.map(|(t, _)| t.system))
            .unwrap_or(1)
    }

    /// The header for what we send.
    pub fn header(&self) -> MavHeader {
        MavHeader {
            system_id: u32::from(self.system_id()),
            component_id: self.cfg.link.component_id,
            sequence: 0,
        }
    }

    /// The autopilot found, with its flavour.
    pub fn autopilot(&self) -> Option<(Target, Flavour)> {
        self.target
    }

    /// The vehicle's clock, ms since its boot.
    pub fn vehicle_time_ms(&self) -> u64 {
        self.clock.now_ms
    }

    /// How long since the autopilot's last HEARTBEAT (None before the first).
    pub fn silent_for(&self, link_now: Duration) -> Option<Duration> {
        self.last_autopilot_hb.map(|t| link_now.saturating_sub(t))
    }

    /// The job is over (for `MeasureOnce`).
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Why a pending trigger is not taken, and since when.
    pub fn refused(&self) -> Option<(Duration, &str)> {
        self.refused_since.as_ref().map(|(t, w)| (*t, w.as_str()))
    }

    /// Next message to send.
    #[must_use]
    pub fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.outbox.pop_front()
    }

    /// Next finished point, with its samples (to write beside the results).
    #[must_use]
    pub fn poll_record(&mut self) -> Option<(Record, crate::samples::PointSamples)> {
        self.records.pop_front()
    }

    /// Next finished self-calibration flight.
    #[must_use]
    pub fn poll_calibration(&mut self) -> Option<CalibrationOutcome> {
        self.calibrations.pop_front()
    }

    /// A message arrived (unsigned, as far as the core is told).
    pub fn handle_message(&mut self, link_now: Duration, h: MavHeader, msg: MavMessage) {
        self.handle_frame(
            link_now,
            Frame {
                header: h,
                msg,
                signed: false,
            },
        );
    }

    /// A frame arrived, with whether its signature was verified.
    pub fn handle_frame(&mut self, link_now: Duration, frame: Frame) {
        self.link_now = link_now;
        self.on_message(link_now, frame.header, frame.msg, frame.signed);
        self.drain();
    }

    /// Triggers refused because they came unsigned on a signed link, or from
    /// a system not in `[trigger] allowed_systems`.
    pub fn refused_triggers(&self) -> u64 {
        self.refused_triggers
    }

    /// Once a second: our HEARTBEAT, the link-loss check, and the fit of
    /// a self-calibration pattern that has ended.
    pub fn handle_tick(&mut self, link_now: Duration) {
        self.link_now = link_now;
        self.run_fits();
        self.outbox.push_back(outbound::heartbeat());
        self.check_link(link_now);
        self.check_mission_query(link_now);
        let silent = self.last_autopilot_hb.map(|t| link_now.saturating_sub(t));
        if silent.is_some_and(|d| d > LINK_TIMEOUT) && !self.link_lost {
            self.link_lost = true;
            if self.manoeuvre.is_idle() {
                tracing::warn!(
                    "nothing from the autopilot for {} s: link lost",
                    LINK_TIMEOUT.as_secs()
                );
            } else {
                tracing::warn!(
                    "nothing from the autopilot for {} s: link lost; the point waits up to {} s for it",
                    LINK_TIMEOUT.as_secs(),
                    LINK_GIVE_UP.as_secs()
                );
            }
        }
        if silent.is_some_and(|d| d > LINK_GIVE_UP) && !self.link_given_up {
            self.link_given_up = true;
            let now = self.clock.now_ms;
            self.manoeuvre.handle_link_lost(now);
        }
        // HEARTBEATs without ATTITUDE/position: the vehicle clock has stopped,
        // so the manoeuvre cannot time anything; stop it from here.
        let stale = self
            .last_vehicle_time
            .is_some_and(|t| link_now.saturating_sub(t) > STREAM_TIMEOUT);
        // Only while HEARTBEATs still come: total silence is link loss, below.
        let hb_recent = self
            .last_autopilot_hb
            .is_some_and(|t| link_now.saturating_sub(t) < Duration::from_millis(1500));
        if stale && hb_recent && !self.link_lost && !self.manoeuvre.is_idle() {
            let now = self.clock.now_ms;
            self.manoeuvre.handle_stale(now, "ATTITUDE and position streams");
        }
        self.drain();
    }

    /// The transport closed (TCP reset, serial unplugged).
    pub fn handle_disconnect(&mut self) {
        self.mission.query = None;
        let now = self.clock.now_ms;
        self.manoeuvre.handle_link_lost(now);
        self.link_lost = true;
        self.link_given_up = true;
        self.target = None;
        // The new transport starts its own count; the autopilot is found afresh.
        self.last_autopilot_hb = None;
        self.last_vehicle_time = None;
        self.drain();
    }

    /// Stopping: hand the vehicle back.
    pub fn handle_shutdown(&mut self) {
        let now = self.clock.now_ms;
        self.manoeuvre.handle_shutdown(now);
        self.drain();
        self.run_fits();
    }

    fn on_message(&mut self, link_now: Duration, h: MavHeader, msg: MavMessage, signed: bool) {
        // A GCS asking us (our system and component) to measure.
        if let MavMessage::COMMAND_LONG(c) = &msg {
            if c.target_system == self.system_id() && c.target_component == self.cfg.link.component_id {
                if self.authorised(&h, c, signed) {
                    self.handle_gcs_command(c);
                }
                return;
            }
        }
        if let MavMessage::HEARTBEAT(hb) = &msg {
            if self.target.is_none() {
                if let Some(Telemetry::Heartbeat(t)) = telemetry::from_mavlink(&msg) {
                    let wanted = self
                        .cfg
                        .link
                        .target_system
                        .is_none_or(|s| u32::from(s) == h.system_id);
                    if let (true, Ok(system)) = (wanted, u8::try_from(h.system_id)) {
                        let target = Target {
                            system,
                            component: h.component_id,
                        };
                        tracing::info!(
                            "autopilot {} at system {} component {} ({})",
                            crate::logging::autopilot_name(t.flavour),
                            h.system_id,
                            h.component_id,
                            outbound::vehicle_type(hb.mavtype)
                        );
                        self.target = Some((target, t.flavour));
                        self.link_lost = false;
                        self.link_given_up = false;
                        self.manoeuvre.handle_link_restored();
                        if self.link_quality_for != Some(t.flavour) {
                            self.link_quality = LinkQuality::new(&self.named_streams(t.flavour));
                            self.link_quality_for = Some(t.flavour);
                        }
                        self.link_quality.restart();
                        self.request_streams(link_now);
                    }
                }
            }
        }
        // A telemetry radio reports from a system of its own (a SiK
        // radio's is 51): its counters are the uplink's, whoever sent it.
        if let MavMessage::RADIO_STATUS(r) = &msg {
            self.link_quality
                .radio_status(r.rxerrors, r.fixed, r.txbuf, r.rssi, r.remrssi);
            return;
        }
        let Some((target, _)) = self.target else { return };
        if h.system_id != u32::from(target.system) || h.component_id != target.component {
            return;
        }
        if let MavMessage::SYS_STATUS(st) = &msg {
            self.link_quality.autopilot_drops(st.drop_rate_comm);
        }
        self.link_quality.observe(link_now, h.sequence, msg.message_id());
        // Any message is a sign of life: on a lossy link HEARTBEATs alone
        // (1 Hz) would miss three in a row too often.
        self.last_autopilot_hb = Some(link_now);
        if self.link_lost {
            self.link_lost = false;
            tracing::info!("link to the autopilot is back");
            if std::mem::take(&mut self.link_given_up) {
                self.manoeuvre.handle_link_restored();
            }
            self.request_streams(link_now);
        }
        if let Some(t) = telemetry::vehicle_time_ms(&msg) {
            self.last_vehicle_time = Some(link_now);
            if self.clock.observe(t) {
                tracing::warn!("vehicle clock went back: autopilot rebooted");
                let now = self.clock.now_ms;
                self.manoeuvre.handle_link_lost(now);
                self.manoeuvre.handle_link_restored();
            }
        }
        // An answer to someone else's command (a ground station's, on a
        // link shared through a router) is not ours: MAVLink 2 addresses
        // COMMAND_ACK to its requester (0 where the sender does not say).
        if let MavMessage::COMMAND_ACK(a) = &msg {
            if a.target_system != 0 && a.target_system != self.system_id() {
                return;
            }
        }
        let Some(tel) = telemetry::from_mavlink(&msg) else {
            return;
        };
        if let Telemetry::Rejected(what) = tel {
            tracing::debug!("rejected {what}: values out of range");
        }
        let now = self.clock.now_ms;
        self.manoeuvre.handle_telemetry(now, &tel);
        if !self.manoeuvre.vehicle_armed() {
            // A new flight: its mission items are new.
            self.mission.last = None;
        }
        if let Telemetry::Rc(channels) = &tel {
            self.on_rc(now, channels.as_deref());
        }
        match tel {
            Telemetry::MissionReached(seq) => self.on_mission_reached(link_now, seq),
            Telemetry::MissionCount {
                count,
                target_system,
                target_component,
            } if target_system == self.system_id() && target_component == self.cfg.link.component_id => {
                self.on_mission_count(link_now, count);
            }
            Telemetry::MissionItem {
                seq,
                command,
                target_system,
                target_component,
            } if target_system == self.system_id() && target_component == self.cfg.link.component_id => {
                self.on_mission_item(link_now, now, seq, command);
            }
            _ => {}
        }
        if matches!(tel, Telemetry::Heartbeat(_)) {
            self.try_trigger(link_now);
        }
    }
}

/// Feed raw link bytes to a core, parsed exactly as the connection's reader
/// parses them (MAVLink 1 and 2, resynchronising after garbage). Returns
/// (messages handled, frames rejected). Used by the fuzz target and the
/// robustness tests; the daemon itself reads through `mavlink::connect_async`.
pub fn feed_bytes(core: &mut Core, link_now: Duration, bytes: &[u8]) -> (usize, usize) {
    let mut reader = mavlink::MavlinkReader::new(bytes);
    let (mut ok, mut bad) = (0, 0);
    loop {
        match reader.read_any_message::<MavMessage>() {
            Ok((h, m)) => {
                ok += 1;
                core.handle_message(link_now, h, m);
            }
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(_) => bad += 1,
        }
    }
    (ok, bad)
}
