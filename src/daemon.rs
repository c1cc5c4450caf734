//! The tokio driver: one loop around the pure manoeuvre.
//!
//! MAVLink in (a reader task feeding a channel) -> `telemetry` -> the
//! manoeuvre -> `outbound` and the results file out. Owns the link (connect,
//! reconnect, 1 Hz HEARTBEAT, autopilot discovery, link-loss detection),
//! the wall clock (only for link timing; the measurement runs on the
//! vehicle's clock) and the results writer.

use std::future::Future;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage, MavResult};
use mavlink::{MavHeader, Message, MessageData};
use tokio::time::Instant;

use crate::config::DaemonConfig;
use crate::estimator::Options;
use crate::link::{Frame, Link};
use crate::link_quality::LinkQuality;
use crate::manoeuvre::{Command, Event, Manoeuvre, Rejection, Severity, Trigger};
use crate::outbound::{self, Target};
use crate::point::{self, Record};
use crate::results::{utc_now, ResultsStore, ResultsWriter};
use crate::stream_budget;
use crate::telemetry::{self, Flavour, FlightMode, Telemetry};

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

/// The speed's standard error the estimator gives a continuous turn's bins
/// as they stand: what `[manoeuvre] target_speed_se_mps` is judged by.
fn precision_check(
    airframe: &crate::airframe::Airframe,
    heading_sd_deg: f64,
) -> crate::manoeuvre::PrecisionCheck {
    let af = airframe.clone();
    crate::manoeuvre::PrecisionCheck(Box::new(move |steps| {
        let p = crate::manoeuvre::PointData {
            status: crate::manoeuvre::PointStatus::Complete,
            steps: steps.to_vec(),
            steps_planned: steps.len(),
            started_ms: 0,
            ended_ms: 0,
            lat_deg: f64::NAN,
            lon_deg: f64::NAN,
            alt_msl_m: f64::NAN,
            alt_rel_m: f64::NAN,
            index: 0,
            rejected_messages: 0,
            heading_sd_deg,
            heading_sd_source: "prior",
            heading_test_ratio: None,
            continuous: true,
            heading_anchor: None,
        };
        point::evaluate(&af, &p, Options::from_airframe(&af), String::new())
            .0
            .speed_se_mps
    }))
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
    outbox: std::collections::VecDeque<MavMessage>,
    records: std::collections::VecDeque<(Record, Vec<crate::samples::StepSample>)>,
    calibrations: std::collections::VecDeque<CalibrationOutcome>,
    refused_triggers: u64,
    rc: RcSwitch,
    /// `[trigger] mission`: the item just reached, waiting for the
    /// mission's length (link time asked).
    mission_query: Option<MissionQuery>,
    /// The last mission item acted on: PX4 repeats MISSION_ITEM_REACHED
    /// for a second or ten, and a repeat is not a new waypoint.
    mission_last: Option<u16>,
    /// Frames lost and streams received from the autopilot.
    link_quality: LinkQuality,
    /// The flavour `link_quality` counts the streams of.
    link_quality_for: Option<Flavour>,
    /// The link's counters when the running point began, and the
    /// manoeuvre's inferred ACKs and thinned steps then.
    point_mark: Option<(crate::link_quality::Mark, (u64, u64))>,
    /// The counters at the start of the loss check's window, and whether
    /// a warning about the link is out.
    loss_window: (crate::link_quality::Mark, bool),
    /// The link clock at the last frame or tick.
    link_now: Duration,
    /// The rates the streams were last asked for.
    asked: Vec<(u32, f32)>,
    /// The link is losing much of what it carries: the streams the
    /// measurement does not need are at their floors.
    loss_cut: bool,
    /// The log has said that no GNSS heading comes (once a run).
    told_no_gnss: bool,
    /// Self-calibration patterns flown, to fit at the next tick.
    fits: std::collections::VecDeque<crate::pattern::PatternData>,
    /// The job finished while a pattern waited for its fit.
    finish_after_fits: bool,
    /// A telemetry radio's transmit buffer is filling: each level takes
    /// [`CONGESTION_STEP`] off the streams' bytes.
    congestion: i32,
}

/// Each level of a radio's congestion budgets the streams at this share
/// of the level before.
const CONGESTION_STEP: f64 = 0.7;

/// The most congestion levels (0.7^4: a quarter of the bytes).
const MAX_CONGESTION: i32 = 4;

/// A radio reporting less free transmit buffer than this (percent) over a
/// window is congested; more than [`TXBUF_CLEAR_PCT`] over a whole window,
/// it has room again. ArduPilot slows its own streams on similar marks.
const TXBUF_FULL_PCT: u8 = 40;
const TXBUF_CLEAR_PCT: u8 = 80;

/// How often the link's loss is judged for a warning.
const LOSS_WINDOW: Duration = Duration::from_secs(10);

/// Over this share of the autopilot's frames lost in a window, a
/// STATUSTEXT says so; under half of it, the link counts as good again.
const LOSS_WARN_PCT: f64 = 20.0;

/// How long the autopilot has to answer each mission request.
const MISSION_QUERY_TIMEOUT: Duration = Duration::from_secs(2);

/// `[trigger] mission`: what the daemon asks the autopilot about the item
/// just reached before it takes control (MISSION_REQUEST_LIST, then
/// MISSION_REQUEST_INT for each item in order up to that one and on to the
/// next navigation item): is it a
/// place to measure (a waypoint, not a DO command, which ArduPilot also
/// reports reached), and does a navigation item follow (a finished mission
/// does not resume: ArduCopter starts it again from its first item when
/// AUTO is entered anew)?
#[derive(Debug, Clone, Copy)]
struct MissionQuery {
    /// The item reached.
    seq: u16,
    /// The mission's length, once told.
    count: Option<u16>,
    /// The item asked about now.
    asking: u16,
    /// When the last request went out (link time).
    asked: Duration,
}

/// MAV_CMD ids the daemon measures at: NAV_WAYPOINT, NAV_LOITER_TIME,
/// NAV_TAKEOFF (the vehicle holds there, or has just stopped).
fn measurable(command: u32) -> bool {
    matches!(command, 16 | 19 | 22)
}

/// A navigation command (MAV_CMD_NAV_*, up to MAV_CMD_NAV_LAST = 95), as
/// ArduPilot's AP_Mission::is_nav_cmd tells them from DO commands.
fn is_nav(command: u32) -> bool {
    (16..=95).contains(&command)
}

/// A MAVLink message's name by id ("unknown" for one the dialect lacks).
fn message_name(id: u32) -> &'static str {
    MavMessage::default_message_from_id(id).map_or("unknown", |m| m.message_name())
}

/// `[trigger] rc_channel`: the switch's debounced position.
#[derive(Debug, Default)]
struct RcSwitch {
    /// Up (true) or down, once a position has held for the debounce time;
    /// None at start and after the receiver lost its signal, so that only
    /// a movement the pilot makes while the daemon watches is an edge.
    stable: Option<bool>,
    /// A position seen, and since when (vehicle ms).
    candidate: Option<(bool, u64)>,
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
            outbox: std::collections::VecDeque::new(),
            records: std::collections::VecDeque::new(),
            calibrations: std::collections::VecDeque::new(),
            refused_triggers: 0,
            rc: RcSwitch::default(),
            mission_query: None,
            mission_last: None,
            link_quality: LinkQuality::default(),
            link_quality_for: None,
            point_mark: None,
            asked: Vec::new(),
            loss_cut: false,
            congestion: 0,
            told_no_gnss: false,
            fits: std::collections::VecDeque::new(),
            finish_after_fits: false,
            loss_window: (crate::link_quality::Mark::default(), false),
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
    pub fn poll_record(&mut self) -> Option<(Record, Vec<crate::samples::StepSample>)> {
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
        if let Some(q) = self.mission_query {
            if link_now.saturating_sub(q.asked) > MISSION_QUERY_TIMEOUT {
                self.end_mission_query();
                self.status(
                    Severity::Warning,
                    &format!(
                        "windhover: no answer about the mission: no point at item {}",
                        q.seq
                    ),
                );
            }
        }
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
        self.mission_query = None;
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

    /// A self-calibration pattern waits for its fit (at the next tick).
    pub fn fits_pending(&self) -> bool {
        !self.fits.is_empty()
    }

    /// Fit the patterns flown (see `drain`), then say the job finished if
    /// it did meanwhile.
    fn run_fits(&mut self) {
        while let Some(p) = self.fits.pop_front() {
            self.fit_pattern(p);
        }
        if std::mem::take(&mut self.finish_after_fits) {
            self.finished = true;
            self.point_mark = None;
        }
        self.drain();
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
            self.mission_last = None;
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

    /// May this sender command us? Signing first (an unsigned frame on a
    /// signed link is ignored: anyone could have sent it, so it gets no
    /// answer either), then the system allowlist (DENIED, with the reason).
    fn authorised(&mut self, h: &MavHeader, c: &apm::COMMAND_LONG_DATA, signed: bool) -> bool {
        let who = format!("system {} component {}", h.system_id, h.component_id);
        let command = outbound::command_name(c.command as u32);
        if self.cfg.link.signing_key_file.is_some() && !signed {
            self.refused_triggers += 1;
            tracing::warn!("ignoring unsigned {command} from {who}: the link is signed");
            return false;
        }
        let autopilot = self
            .target
            .is_some_and(|(t, _)| u32::from(t.system) == h.system_id);
        let listed = self
            .cfg
            .trigger
            .allowed_systems
            .iter()
            .any(|s| u32::from(*s) == h.system_id);
        if autopilot || listed {
            tracing::info!("{command} (param1 {}) from {who}", c.param1);
            return true;
        }
        self.refused_triggers += 1;
        // Fits one STATUSTEXT (50 characters).
        let why = format!("windhover: system {} not in allowed_systems", h.system_id);
        tracing::warn!("{command} from {who} refused: not in [trigger] allowed_systems");
        self.outbox
            .push_back(outbound::statustext(Severity::Warning, &why));
        self.outbox
            .push_back(outbound::command_ack(c.command, MavResult::MAV_RESULT_DENIED));
        false
    }

    fn handle_gcs_command(&mut self, c: &apm::COMMAND_LONG_DATA) {
        let result = if c.command != MavCmd::MAV_CMD_USER_1 {
            MavResult::MAV_RESULT_UNSUPPORTED
        } else if !self.cfg.trigger.mavlink_command {
            self.status(Severity::Warning, "windhover: MAVLink trigger is disabled");
            MavResult::MAV_RESULT_DENIED
        } else {
            // param1: 0 = one point here, 1 = the configured profile,
            // 2 = the self-calibration pattern; anything else is refused,
            // never guessed at.
            let p1 = c.param1;
            let trigger = if p1.is_finite() && (-0.5..0.5).contains(&p1) {
                Ok(Trigger::Measure)
            } else if p1.is_finite() && (0.5..1.5).contains(&p1) {
                Ok(Trigger::Profile(self.cfg.trigger.profile_alts_m.clone()))
            } else if p1.is_finite() && (1.5..2.5).contains(&p1) {
                Ok(Trigger::SelfCalibrate)
            } else {
                Err(format!(
                    "MAV_CMD_USER_1 param1 {p1} is not 0 (measure), 1 (profile) or 2 (self-calibrate)"
                ))
            };
            let now = self.clock.now_ms;
            let trigger = match trigger {
                Ok(t) => t,
                Err(why) => {
                    self.status(Severity::Warning, &format!("windhover: {why}"));
                    self.outbox
                        .push_back(outbound::command_ack(c.command, MavResult::MAV_RESULT_DENIED));
                    return;
                }
            };
            match self.manoeuvre.handle_trigger(now, trigger) {
                Ok(()) => {
                    self.finished = false;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                Err(r) => {
                    let (res, why) = match r {
                        Rejection::Temporarily(w) => (MavResult::MAV_RESULT_TEMPORARILY_REJECTED, w),
                        Rejection::Denied(w) => (MavResult::MAV_RESULT_DENIED, w),
                    };
                    self.status(Severity::Warning, &format!("windhover: {why}"));
                    res
                }
            }
        };
        self.outbox.push_back(outbound::command_ack(c.command, result));
    }

    fn try_trigger(&mut self, link_now: Duration) {
        let Some(trigger) = self.trigger_pending.clone() else {
            return;
        };
        if !self.manoeuvre.is_idle() {
            return;
        }
        let now = self.clock.now_ms;
        match self.manoeuvre.handle_trigger(now, trigger) {
            Ok(()) => {
                self.trigger_pending = None;
                self.refused_since = None;
            }
            Err(r) => {
                let why = r.to_string();
                // The wait counts from the first refusal, whatever the
                // reasons that follow it.
                match &mut self.refused_since {
                    Some((_, w)) if *w == why => {}
                    Some((_, w)) => {
                        tracing::info!("waiting to measure: {why}");
                        *w = why;
                    }
                    None => {
                        tracing::info!("waiting to measure: {why}");
                        self.refused_since = Some((link_now, why));
                    }
                }
            }
        }
    }

    /// The streams the daemon asks for, with their rates.
    fn streams(&self, flavour: Flavour) -> Vec<(u32, f32)> {
        let mut v = outbound::stream_requests(flavour);
        if self.cfg.airframe.motors.len() <= 4 {
            // ESCs 5 to 8: none on a quad, and the link's budget is not
            // spent on a request the autopilot will not answer.
            v.retain(|&(id, _)| id != apm::ESC_TELEMETRY_5_TO_8_DATA::ID);
        }
        if self.cfg.trigger.rc.is_some() {
            // RC_CHANNELS, for the switch.
            v.push((apm::RC_CHANNELS_DATA::ID, 10.0));
        }
        v
    }

    /// The same with each message's name, for the link's counters: those
    /// every vehicle sends. A second GNSS receiver's GPS2_RAW is asked for
    /// with the rest, but most vehicles have none, so it is neither asked
    /// for again nor named missing.
    fn named_streams(&self, flavour: Flavour) -> Vec<(u32, &'static str, f32)> {
        self.streams(flavour)
            .into_iter()
            .filter(|&(id, _)| id != apm::GPS2_RAW_DATA::ID)
            .map(|(id, hz)| (id, message_name(id), hz))
            .collect()
    }

    /// The streams fitted to the link: a serial link's share of its baud
    /// rate, less for each level of a radio's congestion; with much loss,
    /// what the measurement does not need at its floor.
    fn stream_plan(&self, flavour: Flavour) -> stream_budget::Plan {
        let wanted = self.streams(flavour);
        let signed = self.cfg.link.signing_key_file.is_some();
        let serial = self.cfg.link.serial_baud().map(stream_budget::serial_budget);
        let congested = (self.congestion > 0)
            .then(|| stream_budget::bytes_per_s(&wanted, signed) * CONGESTION_STEP.powi(self.congestion));
        let budget = match (serial, congested) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let cut = self.loss_cut.then_some(stream_budget::Need::Measure);
        stream_budget::fit(&wanted, budget, cut, signed)
    }

    /// Ask for every stream at its planned rate.
    fn request_streams(&mut self, link_now: Duration) {
        let Some((t, flavour)) = self.target else { return };
        let plan = self.stream_plan(flavour);
        for &(id, hz) in &plan.streams {
            self.outbox.push_back(outbound::set_message_interval(t, id, hz));
        }
        self.link_quality.asked_all(link_now);
        if plan.streams != self.asked {
            self.adopt_plan(link_now, &plan);
        }
    }

    /// Ask again for the streams whose planned rate changed, and say why.
    fn replan(&mut self, link_now: Duration, why: &str) {
        let Some((t, flavour)) = self.target else { return };
        let plan = self.stream_plan(flavour);
        if plan.streams == self.asked {
            return;
        }
        for &(id, hz) in &plan.streams {
            if !self.asked.contains(&(id, hz)) {
                self.outbox.push_back(outbound::set_message_interval(t, id, hz));
            }
        }
        tracing::info!("{why}");
        self.adopt_plan(link_now, &plan);
        let text = if plan.lowered.is_empty() {
            "windhover: streams back at their rates".to_string()
        } else {
            format!("windhover: {} streams lowered for the link", plan.lowered.len())
        };
        self.status(Severity::Info, &text);
    }

    /// The plan's rates are what was asked: the link's counters judge
    /// them, the dwell expects them, and what was lowered is said.
    fn adopt_plan(&mut self, link_now: Duration, plan: &stream_budget::Plan) {
        for &(id, hz) in &plan.streams {
            self.link_quality.set_rate(link_now, id, hz);
            if id == apm::ATTITUDE_DATA::ID {
                self.manoeuvre.set_attitude_rate(f64::from(hz));
            }
        }
        let lowered: Vec<String> = plan
            .lowered
            .iter()
            .map(|&(id, want, got)| format!("{} {want} -> {got} Hz", message_name(id)))
            .collect();
        if !lowered.is_empty() {
            tracing::info!(
                "streams lowered to fit the link ({:.0} B/s): {}",
                plan.bytes_per_s,
                lowered.join(", ")
            );
        }
        if plan.over_budget {
            tracing::warn!(
                "the streams the measurement needs ({:.0} B/s at their floors) exceed the link's budget: expect loss",
                plan.bytes_per_s
            );
        }
        if self.asked.is_empty() {
            if let Some(baud) = self.cfg.link.serial_baud() {
                if !plan.lowered.is_empty() {
                    self.status(
                        Severity::Info,
                        &format!(
                            "windhover: {} streams lowered for {baud} baud",
                            plan.lowered.len()
                        ),
                    );
                }
            }
        }
        self.asked = plan.streams.clone();
    }

    /// Ask again for the streams that have not come (a request, or the
    /// stream's first messages, lost on the way), and say when the link
    /// loses much of what the autopilot sends.
    fn check_link(&mut self, link_now: Duration) {
        let Some((t, _)) = self.target else { return };
        if self.link_lost {
            return;
        }
        for (id, hz) in self.link_quality.due_requests(link_now) {
            tracing::debug!("stream {id} not arriving: asking again");
            self.outbox.push_back(outbound::set_message_interval(t, id, hz));
        }
        // The window is timed by the vehicle's clock, as the point is: a
        // simulator running faster than real time loses as much per second
        // of its own.
        let vehicle_now = self.vehicle_now();
        let (from, warned) = &self.loss_window;
        if vehicle_now.saturating_sub(from.at()) >= LOSS_WINDOW {
            let w = self.link_quality.since(from, vehicle_now);
            let warned = *warned;
            if w.loss_pct > LOSS_WARN_PCT && !warned {
                self.status(
                    Severity::Warning,
                    &format!("windhover: link losing {:.0}% of the frames", w.loss_pct),
                );
                self.loss_window.1 = true;
            } else if w.loss_pct < 0.5 * LOSS_WARN_PCT && warned {
                self.status(
                    Severity::Info,
                    &format!("windhover: link recovered ({:.0}% lost)", w.loss_pct),
                );
                self.loss_window.1 = false;
            }
            // Loss alone does not say the link is full (a radio's noise
            // drops frames however few are sent): only what the
            // measurement does not need is lowered for it. A radio's
            // filling transmit buffer does say so: the budget shrinks a
            // level each window until it drains, and grows back once it
            // stays clear.
            if w.loss_pct > LOSS_WARN_PCT && !self.loss_cut {
                self.loss_cut = true;
                self.replan(
                    link_now,
                    &format!("link losing {:.0}%: context streams lowered", w.loss_pct),
                );
            } else if w.loss_pct < 0.5 * LOSS_WARN_PCT && self.loss_cut {
                self.loss_cut = false;
                self.replan(link_now, "link recovered: context streams back at their rates");
            }
            match self.link_quality.take_txbuf_min() {
                Some(b) if b < TXBUF_FULL_PCT && self.congestion < MAX_CONGESTION => {
                    self.congestion += 1;
                    self.replan(
                        link_now,
                        &format!("the radio's transmit buffer is {}% free: streams lowered", b),
                    );
                }
                Some(b) if b > TXBUF_CLEAR_PCT && self.congestion > 0 => {
                    self.congestion -= 1;
                    self.replan(
                        link_now,
                        &format!("the radio's transmit buffer is {b}% free: streams raised"),
                    );
                }
                _ => {}
            }
            self.loss_window.0 = self.link_quality.mark(vehicle_now);
        }
    }

    /// RC_CHANNELS with `[trigger] rc_channel` set: debounce the switch;
    /// up measures here, down calls a running job off. No signal (or a
    /// value between the thresholds) is no position at all.
    fn on_rc(&mut self, now: u64, channels: Option<&[u16]>) {
        let Some(rc) = self.cfg.trigger.rc else { return };
        let Some(channels) = channels else {
            // A receiver without its transmitter: forget the position.
            self.rc = RcSwitch::default();
            return;
        };
        let up = match channels.get(usize::from(rc.channel) - 1) {
            Some(&v) if (800..=2200).contains(&v) && v >= rc.high_us => true,
            Some(&v) if (800..=2200).contains(&v) && v <= rc.low_us => false,
            _ => {
                self.rc.candidate = None;
                return;
            }
        };
        let since = match self.rc.candidate {
            Some((c, since)) if c == up => since,
            _ => {
                self.rc.candidate = Some((up, now));
                now
            }
        };
        let held = now.saturating_sub(since) as f64 >= rc.debounce_s * 1000.0;
        if !held || self.rc.stable == Some(up) {
            return;
        }
        let before = self.rc.stable.replace(up);
        match (before, up) {
            (Some(false), true) => {
                tracing::info!("RC switch (channel {}) up: measuring", rc.channel);
                if let Err(r) = self.manoeuvre.handle_trigger(now, Trigger::Measure) {
                    self.status(Severity::Warning, &format!("windhover: {r}"));
                } else {
                    self.finished = false;
                }
            }
            (Some(true), false) if !self.manoeuvre.is_idle() => {
                self.manoeuvre.handle_cancel(now, "RC switch moved back");
            }
            _ => {}
        }
    }

    /// `[trigger] mission`: an item reached in the mission mode. The
    /// daemon first asks what it is and what follows ([`MissionQuery`]).
    fn on_mission_reached(&mut self, link_now: Duration, seq: u16) {
        let Some(m) = &self.cfg.trigger.mission else {
            return;
        };
        let Some((t, flavour)) = self.target else { return };
        if m.items.as_ref().is_some_and(|items| !items.contains(&seq)) {
            return;
        }
        // Within a metre of the ground: the mission's landing item, done
        // on touch-down.
        let landed = self.manoeuvre.vehicle_height_m().is_some_and(|h| h < 1.0);
        if !self.manoeuvre.vehicle_armed() || landed {
            return;
        }
        if self.manoeuvre.vehicle_mode() != Some(FlightMode::mission(flavour)) {
            tracing::debug!("mission item {seq} reached outside the mission mode");
            return;
        }
        if !self.manoeuvre.is_idle() || self.mission_query.is_some() || self.mission_last == Some(seq) {
            return;
        }
        self.mission_last = Some(seq);
        tracing::info!("mission item {seq} reached: asking the autopilot about it");
        self.mission_query = Some(MissionQuery {
            seq,
            count: None,
            asking: seq,
            asked: link_now,
        });
        self.outbox.push_back(outbound::mission_request_list(t));
    }

    fn on_mission_count(&mut self, link_now: Duration, count: u16) {
        let Some(q) = self.mission_query else {
            // A late answer: close the transfer it opened.
            self.end_mission_query();
            return;
        };
        if q.count.is_some() {
            return;
        }
        if q.seq.saturating_add(1) >= count {
            self.mission_ends_at(q.seq);
            return;
        }
        // PX4 sends a mission only in order from its first item
        // (mavlink_mission.cpp: any other request aborts the transfer).
        self.ask_mission_item(MissionQuery {
            count: Some(count),
            asking: 0,
            asked: link_now,
            ..q
        });
    }

    fn on_mission_item(&mut self, link_now: Duration, now: u64, item: u16, command: u32) {
        let Some(q) = self
            .mission_query
            .filter(|q| q.count.is_some() && q.asking == item)
        else {
            return;
        };
        let count = q.count.unwrap_or(0);
        // Items before the one reached are only the way to it.
        if item == q.seq && !measurable(command) {
            tracing::info!(
                "mission item {item} is {}, not a waypoint: no point",
                outbound::command_name(command)
            );
            self.end_mission_query();
            return;
        }
        if item > q.seq && is_nav(command) {
            // A navigation item follows: the mission will go on after the point.
            self.end_mission_query();
            self.measure_at_mission_item(now, q.seq);
            return;
        }
        if item.saturating_add(1) >= count {
            self.mission_ends_at(q.seq);
            return;
        }
        self.ask_mission_item(MissionQuery {
            asking: item + 1,
            asked: link_now,
            ..q
        });
    }

    fn ask_mission_item(&mut self, q: MissionQuery) {
        let Some((t, _)) = self.target else {
            self.mission_query = None;
            return;
        };
        self.mission_query = Some(q);
        self.outbox.push_back(outbound::mission_request_int(t, q.asking));
    }

    /// No navigation item after `seq`: a point there would end the mission
    /// (ArduCopter would restart it when given AUTO back).
    fn mission_ends_at(&mut self, seq: u16) {
        self.end_mission_query();
        self.status(
            Severity::Warning,
            &format!("windhover: item {seq} ends the mission: no point"),
        );
    }

    /// Close the download the query opened.
    fn end_mission_query(&mut self) {
        self.mission_query = None;
        if let Some((t, _)) = self.target {
            self.outbox.push_back(outbound::mission_ack(t));
        }
    }

    fn measure_at_mission_item(&mut self, now: u64, seq: u16) {
        let Some((_, flavour)) = self.target else { return };
        // The pilot may have moved the vehicle out of the mission meanwhile.
        if self.manoeuvre.vehicle_mode() != Some(FlightMode::mission(flavour)) {
            return;
        }
        tracing::info!("mission item {seq}: measuring");
        match self.manoeuvre.handle_trigger(now, Trigger::Measure) {
            Ok(()) => self.finished = false,
            Err(r) => self.status(Severity::Warning, &format!("windhover: item {seq}: {r}")),
        }
    }

    fn status(&mut self, sev: Severity, text: &str) {
        match sev {
            Severity::Info => tracing::info!("{text}"),
            Severity::Warning => tracing::warn!("{text}"),
        }
        self.outbox.push_back(outbound::statustext(sev, text));
    }

    /// Turn the manoeuvre's outputs into messages and records.
    fn drain(&mut self) {
        if self.point_mark.is_none() && !self.manoeuvre.is_idle() {
            // A job began: the point's link figures count from here.
            self.point_mark = Some((
                self.link_quality.mark(self.vehicle_now()),
                (self.manoeuvre.inferred_acks(), self.manoeuvre.thinned_steps()),
            ));
        }
        while let Some(cmd) = self.manoeuvre.poll_command() {
            let Some((t, flavour)) = self.target else { continue };
            tracing::debug!("sending {}", outbound::describe(&cmd, flavour));
            let time_boot_ms = (self.clock.now_ms & 0xffff_ffff) as u32;
            self.outbox
                .push_back(outbound::encode(&cmd, flavour, t, time_boot_ms));
            if let Command::SetMode(m) = cmd {
                tracing::info!("asking for mode {}", m.name(flavour));
            }
        }
        while let Some(ev) = self.manoeuvre.poll_event() {
            match ev {
                Event::Status(sev, text) => self.status(sev, &text),
                Event::Point(p) => self.publish(&p),
                // Fitted at the next tick, once the commands that end the
                // pattern (the mode restored) have gone out: the fit takes
                // seconds, and an autopilot left in OFFBOARD without
                // setpoints meanwhile would fail safe.
                Event::Pattern(p) => self.fits.push_back(*p),
                Event::Finished if !self.fits.is_empty() => self.finish_after_fits = true,
                Event::Finished => {
                    self.finished = true;
                    self.point_mark = None;
                }
            }
        }
    }

    /// Fit the airframe to a flown pattern and say what came out.
    fn fit_pattern(&mut self, p: crate::pattern::PatternData) {
        use crate::manoeuvre::PointStatus;
        use crate::selfcal::{airframe_toml, fold_referral, select, SelfCalSpec};
        let mut selection = Vec::new();
        let fit = match &p.status {
            PointStatus::Aborted(why) => Err(format!("pattern aborted: {why}")),
            PointStatus::Complete => select(&self.cfg.airframe, &p.segments, &SelfCalSpec::default())
                .map(|(mut cal, sel)| {
                    selection =
                        crate::calibrate::selection_table(&sel.rows(), sel.chosen, &sel.reason, "leg");
                    for line in &selection {
                        tracing::info!("self-calibration model: {line}");
                    }
                    // The legs came referred to the end through the gyros.
                    if p.heading_anchor.is_some() {
                        fold_referral(&mut cal);
                    }
                    cal
                })
                .map_err(|e| e.to_string()),
        };
        let toml = match &fit {
            Ok(cal) => {
                let text = format!(
                    "windhover: self-cal wind {:.1} m/s from {:.0}, CdA {:.3}",
                    cal.wind_speed_mps, cal.wind_from_deg, cal.cd_area.value
                );
                self.status(Severity::Info, &text);
                match airframe_toml(&self.cfg.airframe_source, cal) {
                    Ok(t) => {
                        if self.cfg.calibration_apply {
                            let anchor = p.heading_anchor.filter(|_| self.cfg.calibration_follow_gyro);
                            self.adopt_airframe(&t, anchor);
                        }
                        Some(t)
                    }
                    Err(e) => {
                        tracing::error!("writing the calibrated airframe: {e}");
                        None
                    }
                }
            }
            Err(why) => {
                self.status(Severity::Warning, "windhover: self-cal: no fit (see log)");
                tracing::warn!("self-calibration: {why}");
                None
            }
        };
        self.calibrations.push_back(CalibrationOutcome {
            pattern: p,
            fit,
            selection,
            airframe_toml: toml,
            samples_file: None,
            airframe_file: None,
            params_file: None,
        });
    }

    /// Points measured after a self-calibration in the same run use its
    /// airframe: the drag it found and its compass correction.
    fn adopt_airframe(&mut self, text: &str, anchor: Option<crate::yaw_track::YawDrift>) {
        match crate::airframe::Airframe::from_str(std::path::Path::new("self-calibrated airframe"), text) {
            Ok(af) => {
                // The correction holds for the heading as it was at the
                // pattern's end; later points follow it through the gyros.
                self.manoeuvre
                    .set_heading_anchor(anchor.filter(|_| af.heading_correction_deg != 0.0));
                tracing::info!(
                    "later points use the self-calibrated airframe (heading correction {:+.2} +- {:.2} deg)",
                    af.heading_correction_deg,
                    af.heading_correction_sd_deg
                );
                if self.cfg.manoeuvre.target_speed_se_mps.is_some() {
                    self.manoeuvre
                        .set_precision_check(precision_check(&af, self.cfg.manoeuvre.heading_prior_sd_deg));
                }
                self.manoeuvre.set_hover_drag(crate::pattern::HoverDrag::of(&af));
                self.cfg.airframe = af;
                self.cfg.airframe_source = text.to_string();
                self.status(Severity::Info, "windhover: later points use the self-cal");
            }
            Err(e) => {
                tracing::error!("the self-calibrated airframe does not load, points keep the old one: {e}")
            }
        }
    }

    fn publish(&mut self, p: &crate::manoeuvre::PointData) {
        let af = &self.cfg.airframe;
        let (mut record, samples) = point::evaluate(af, p, Options::from_airframe(af), utc_now());
        if let Some((mark, acks)) = &self.point_mark {
            let acks = *acks;
            let mut link = self.link_quality.since(mark, self.vehicle_now());
            link.inferred_acks = self.manoeuvre.inferred_acks().saturating_sub(acks.0);
            link.thinned_steps = self.manoeuvre.thinned_steps().saturating_sub(acks.1);
            if link.loss_pct > LOSS_WARN_PCT || link.inferred_acks > 0 {
                tracing::info!(
                    "point {}: the link lost {:.0}% of the autopilot's messages; {} commands taken as accepted from what the vehicle did",
                    record.point_index,
                    link.loss_pct,
                    link.inferred_acks
                );
            }
            record.link = Some(link);
        }
        let wants_gnss = self.cfg.airframe.heading_source != crate::airframe::HeadingSource::Autopilot;
        if wants_gnss && record.gnss_heading_offsets_deg.is_empty() && !self.told_no_gnss {
            self.told_no_gnss = true;
            tracing::info!(
                "no GNSS heading (GPS_RAW_INT and GPS2_RAW carry no yaw): the direction rests on the autopilot's heading"
            );
        }
        if record.compass_off {
            if let Some(err) = record.compass_error_deg {
                self.status(
                    Severity::Warning,
                    &format!("windhover: compass {err:+.1} deg off the GNSS heading"),
                );
            }
        }
        // The next point of a profile counts from here.
        self.point_mark = Some((
            self.link_quality.mark(self.vehicle_now()),
            (self.manoeuvre.inferred_acks(), self.manoeuvre.thinned_steps()),
        ));
        if let (Some(speed), Some(from)) = (record.speed_mps, record.from_deg) {
            if record.status == "ok" {
                if self.cfg.output.publish_wind {
                    self.outbox.push_back(outbound::wind(from, speed));
                }
                if self.cfg.output.publish_wind_cov {
                    self.outbox.push_back(outbound::wind_cov(
                        p.ended_ms * 1000,
                        record.wind_n_mps.unwrap_or(0.0),
                        record.wind_e_mps.unwrap_or(0.0),
                        record.var_horiz.unwrap_or(f64::NAN),
                        record.alt_m_msl,
                    ));
                }
                let text = crate::marker::Marker::Wind {
                    speed_mps: speed,
                    from_deg: from,
                    speed_se_mps: record.speed_se_mps.unwrap_or(f64::NAN),
                    from_se_deg: record.from_se_deg.unwrap_or(f64::NAN),
                };
                self.status(Severity::Info, &text.to_string());
            }
        }
        tracing::info!(
            "point {} at {}: {}; {}; paper {}",
            record.point_index,
            crate::logging::quantity(Some(record.alt_m_rel), 1, "m"),
            record.status,
            crate::logging::wind(
                record.speed_mps,
                record.from_deg,
                record.speed_se_mps,
                record.from_se_deg
            ),
            crate::logging::quantity(record.paper.speed_mps, 2, "m/s")
        );
        self.records.push_back((record, samples));
    }
}

/// Run the daemon until `shutdown` resolves (or, for `MeasureOnce`, until
/// the point is done). Returns the records written.
pub async fn run(
    cfg: &DaemonConfig,
    mode: RunMode,
    shutdown: impl Future<Output = ()>,
) -> Result<Vec<Record>, DaemonError> {
    let mut shell = Shell::open(cfg, mode).await?;
    let result = drive(cfg, mode, shutdown, &mut shell).await;
    if let Some(t) = shell.tlog.as_mut() {
        t.flush().await;
    }
    result
}

/// Fly the self-calibration pattern once (`windhover self-calibrate`) and
/// return what came of it; the samples, the airframe and the autopilots'
/// parameters are written as [`CalibrationOutcome`] says.
pub async fn self_calibrate(
    cfg: &DaemonConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<CalibrationOutcome, DaemonError> {
    let mode = RunMode::SelfCalibrateOnce;
    let mut shell = Shell::open(cfg, mode).await?;
    let result = drive(cfg, mode, shutdown, &mut shell).await;
    if let Some(t) = shell.tlog.as_mut() {
        t.flush().await;
    }
    result?;
    shell.calibrations.pop().ok_or(DaemonError::Interrupted)
}

impl Shell {
    async fn open(cfg: &DaemonConfig, mode: RunMode) -> Result<Shell, DaemonError> {
        crate::signing::check(cfg.link.signing_key_file.as_deref(), cfg.link.require_signing)
            .map_err(DaemonError::Signing)?;
        let mut shell = Shell {
            core: Core::new(cfg, mode),
            results: ResultsStore::new(ResultsWriter::new(&cfg.output.results)),
            records: Vec::new(),
            epoch: Instant::now(),
            signer: match &cfg.link.signing_key_file {
                Some(p) => Some(crate::signing::Signer::new(
                    crate::signing::load_key(p).map_err(DaemonError::Signing)?,
                    0,
                    Some(cfg.link.signing_timestamp_file.clone().unwrap_or_else(|| {
                        cfg.output
                            .results
                            .parent()
                            .unwrap_or(std::path::Path::new("."))
                            .join("signing-timestamp")
                    })),
                )),
                None => None,
            },
            sequence: 0,
            tlog: None,
            calibrations: Vec::new(),
        };
        shell.tlog = match &cfg.output.tlog {
            Some(p) => match crate::tlog::TlogWriter::create(p).await {
                Ok(t) => Some(t),
                Err(e) => {
                    tracing::error!("tlog {}: {e}; not recording the link", p.display());
                    None
                }
            },
            None => None,
        };
        Ok(shell)
    }
}

/// The connect / read / tick loop of [`run`].
async fn drive(
    cfg: &DaemonConfig,
    mode: RunMode,
    shutdown: impl Future<Output = ()>,
    shell: &mut Shell,
) -> Result<Vec<Record>, DaemonError> {
    tokio::pin!(shutdown);
    let mut notifier = crate::notify::Notifier::from_env();
    'reconnect: loop {
        // Waiting for a link is not a hang: the watchdog hears from here too.
        notifier.alive(std::time::Instant::now());
        let open = crate::link::open(&cfg.link);
        tokio::pin!(open);
        // A TCP connect can hang for minutes: keep pinging meanwhile.
        let mut waiting = tokio::time::interval(Duration::from_secs(1));
        let opened = loop {
            tokio::select! {
                _ = &mut shutdown => {
                    notifier.stopping();
                    return shell.finish(true);
                }
                l = &mut open => break l,
                _ = waiting.tick() => notifier.alive(std::time::Instant::now()),
            }
        };
        let mut link = match opened {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!("connecting {}: {e}; retrying", cfg.link.address);
                notifier.status(&format!("connecting {}: {e}", cfg.link.address));
                tokio::select! {
                    _ = &mut shutdown => {
                        notifier.stopping();
                        return shell.finish(true);
                    }
                    _ = tokio::time::sleep(Duration::from_secs(2)) => continue 'reconnect,
                }
            }
        };
        tracing::info!("link {} open", cfg.link.address);
        notifier.ready(&format!("link {} open", cfg.link.address));
        let mut beat = tokio::time::interval(Duration::from_secs(1));
        beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = &mut shutdown => {
                    notifier.stopping();
                    shell.core.handle_shutdown();
                    shell.flush(&link).await;
                    // Give the restore command a moment to be answered.
                    shell.linger(&mut link, Duration::from_secs(2)).await;
                    shell.report_drops(&link);
                    return shell.finish(true);
                }
                m = link.rx.recv() => match m {
                    Some(frame) => {
                        if let Some(t) = shell.tlog.as_mut() {
                            t.record(&frame.header, &frame.msg).await;
                        }
                        let now = shell.epoch.elapsed();
                        shell.core.handle_frame(now, frame);
                    }
                    None => {
                        tracing::warn!("link closed; reconnecting");
                        shell.core.handle_disconnect();
                        shell.store();
                        tokio::time::sleep(Duration::from_secs(1)).await;
                        continue 'reconnect;
                    }
                },
                _ = beat.tick() => {
                    let now = shell.epoch.elapsed();
                    crate::notify::stall_for_test(now);
                    // Pinged from this loop, so a loop stuck anywhere stops it.
                    notifier.alive(std::time::Instant::now());
                    shell.results.retry();
                    let multi_thread = tokio::runtime::Handle::current().runtime_flavor()
                        == tokio::runtime::RuntimeFlavor::MultiThread;
                    if shell.core.fits_pending() && multi_thread {
                        // A self-calibration's fit takes seconds: the link's
                        // reader goes on meanwhile, so no frame is lost and
                        // the vehicle's clock runs on unbroken (a
                        // current-thread runtime cannot hand its tasks over,
                        // and waits as before).
                        tokio::task::block_in_place(|| shell.core.handle_tick(now));
                    } else {
                        shell.core.handle_tick(now);
                    }
                    if mode != RunMode::Daemon
                        && shell.core.autopilot().is_none()
                        && now > MEASURE_DISCOVERY_TIMEOUT
                    {
                        return Err(DaemonError::Refused(format!("no autopilot heard on {}", cfg.link.address)));
                    }
                    if let Some((since, why)) = shell.core.refused() {
                        let wait = Duration::from_secs_f64(cfg.trigger.start_timeout_s);
                        if mode != RunMode::Daemon && now.saturating_sub(since) > wait {
                            let missing = shell.core.link_quality().missing(now);
                            let why = if missing.is_empty() {
                                why.to_string()
                            } else {
                                format!("{why} (not arriving, asked again: {})", missing.join(", "))
                            };
                            return Err(DaemonError::Refused(why));
                        }
                    }
                    // A transport that stays open but silent (a TCP peer that
                    // hung, a serial adapter re-enumerated): open it afresh.
                    if shell.core.silent_for(now).is_some_and(|d| d > REOPEN_AFTER) {
                        tracing::warn!("link silent for {} s: reopening {}", REOPEN_AFTER.as_secs(), cfg.link.address);
                        shell.core.handle_disconnect();
                        shell.store();
                        shell.report_drops(&link);
                        continue 'reconnect;
                    }
                }
            }
            shell.flush(&link).await;
            if shell.core.is_finished() && mode != RunMode::Daemon {
                // Let the restore command go out and be answered.
                shell.linger(&mut link, Duration::from_millis(500)).await;
                shell.report_drops(&link);
                return shell.finish(false);
            }
        }
    }
}

/// The I/O around a [`Core`]: sends what it says, writes what it records.
struct Shell {
    core: Core,
    results: ResultsStore,
    records: Vec<Record>,
    epoch: Instant,
    signer: Option<crate::signing::Signer>,
    sequence: u8,
    /// The link recorded both ways, as a GCS would log it.
    tlog: Option<crate::tlog::TlogWriter>,
    /// Self-calibration flights finished, their files written.
    calibrations: Vec<CalibrationOutcome>,
}

impl Shell {
    fn store(&mut self) {
        while let Some((record, samples)) = self.core.poll_record() {
            // Never lose a point: what the disk does not take waits (and
            // the journal gets it whole).
            let record = self.results.push(record, samples);
            self.records.push(record);
        }
        while let Some(mut c) = self.core.poll_calibration() {
            write_calibration(&self.core.cfg, self.results.writer().path(), &mut c);
            self.calibrations.push(c);
        }
    }

    /// Say what the link refused before it goes.
    fn report_drops(&self, link: &Link) {
        let n = link.stats().dropped();
        if n > 0 {
            tracing::warn!(
                "link {}: {n} datagrams dropped from other sources",
                self.core.cfg.link.address
            );
        }
    }

    async fn flush(&mut self, link: &Link) {
        self.store();
        let mut header = self.core.header();
        while let Some(m) = self.core.poll_transmit() {
            let sent = match &mut self.signer {
                Some(signer) => {
                    header.sequence = self.sequence;
                    self.sequence = self.sequence.wrapping_add(1);
                    let raw = signer.sign(header, &m);
                    link.send_raw(&raw).await
                }
                None => link.send(&header, &m).await,
            };
            if let Err(e) = sent {
                tracing::warn!("send failed: {e}");
            }
            if let Some(t) = self.tlog.as_mut() {
                t.record(&header, &m).await;
            }
        }
    }

    async fn linger(&mut self, link: &mut Link, d: Duration) {
        let until = Instant::now() + d;
        while let Ok(Some(frame)) = tokio::time::timeout_at(until, link.rx.recv()).await {
            let now = self.epoch.elapsed();
            self.core.handle_frame(now, frame);
            self.flush(link).await;
        }
    }

    fn finish(&mut self, interrupted: bool) -> Result<Vec<Record>, DaemonError> {
        self.store();
        self.results.retry();
        if self.results.pending() > 0 {
            tracing::error!(
                "{} points could not be written to {}: they are in the journal above",
                self.results.pending(),
                self.results.writer().path().display()
            );
        }
        if self.core.mode == RunMode::SelfCalibrateOnce && self.calibrations.is_empty() {
            return Err(DaemonError::Interrupted);
        }
        if self.core.mode == RunMode::MeasureOnce {
            match self.records.last() {
                None if interrupted => return Err(DaemonError::Interrupted),
                None => return Err(DaemonError::Interrupted),
                Some(r) if r.status != "ok" => {
                    return Err(DaemonError::Aborted {
                        reason: r.status.reason().unwrap_or_default().to_string(),
                        record: Box::new(r.clone()),
                    })
                }
                Some(_) => {}
            }
        }
        Ok(std::mem::take(&mut self.records))
    }
}

/// Write a self-calibration's files: the segments beside the results
/// (always, so the fit can be redone offline, aborted or not), and when the
/// fit succeeded the airframe (`[calibration] output`, else beside the
/// results) and the autopilots' parameters beside it (`.parm`). A write
/// that fails is logged with what it would have written: nothing is lost.
fn write_calibration(cfg: &DaemonConfig, results: &std::path::Path, c: &mut CalibrationOutcome) {
    let dir = results
        .parent()
        .map_or_else(|| std::path::PathBuf::from("."), std::path::Path::to_path_buf);
    let stamp = utc_now().replace(':', "").replace('.', "_");
    let write = |path: &std::path::Path, text: &str| -> bool {
        let r = path
            .parent()
            .map_or(Ok(()), std::fs::create_dir_all)
            .and_then(|()| std::fs::write(path, text));
        match r {
            Ok(()) => {
                tracing::info!("wrote {}", path.display());
                true
            }
            Err(e) => {
                tracing::error!("could not write {} ({e}); it was:\n{text}", path.display());
                false
            }
        }
    };
    if !c.pattern.segments.is_empty() {
        let p = dir.join(format!("selfcal-{stamp}.csv"));
        if write(&p, &crate::samples::to_csv(&c.pattern.segments)) {
            c.samples_file = Some(p);
        }
    }
    let (Some(text), Ok(cal)) = (&c.airframe_toml, &c.fit) else {
        return;
    };
    let path = cfg
        .calibration_output
        .clone()
        .unwrap_or_else(|| dir.join(format!("airframe-selfcal-{stamp}.toml")));
    let body = format!(
        "# self-calibrated in flight by windhover from {} legs; wind {}\n{text}",
        cal.segments,
        crate::logging::wind(Some(cal.wind_speed_mps), Some(cal.wind_from_deg), None, None)
    );
    if write(&path, &body) {
        c.airframe_file = Some(path.clone());
    }
    let parm = path.with_extension("parm");
    if write(
        &parm,
        &crate::selfcal::autopilot_params(cfg.airframe.mass_kg, &cal.drag),
    ) {
        c.params_file = Some(parm);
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
