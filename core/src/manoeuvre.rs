//! The measurement manoeuvre: a pure state machine.
//!
//! Inputs are `handle_*(now_ms, ..)` with `now_ms` the vehicle's own clock
//! (time_boot_ms), so it runs unchanged against a simulator faster than real
//! time; outputs are `poll_command()` (what to send the autopilot) and
//! `poll_event()` (status texts and finished points). No I/O, no clock
//! reads, no MAVLink structs: `telemetry` and `flavour` translate.
//!
//! Safety rules it enforces: the pilot always wins (a mode change it did
//! not ask for stops all commanding at once, for good, until a new
//! trigger); it never arms or takes off; on link loss it stops commanding;
//! a command that is refused or unanswered is retried a bounded number of
//! times, then the point is aborted with the reason.

use std::collections::VecDeque;

use crate::estimator::circular::{wrap_180, wrap_360};
use crate::estimator::direction::tilt_vector_ne;
use crate::geo::distance_m;
use crate::input::{AckResult, Attitude, EscReading, Flavour, FlightMode, Position, Telemetry};
use crate::marker::Marker;
use crate::pattern::{self, LegAccumulator, PatternConfig, PatternData};
use crate::samples::StepSample;
use crate::steps::StepAccumulator as Accumulator;
pub use crate::steps::{CollectedStep, PointStatus};
use crate::yaw_track::{YawDrift, YawTrack};

/// MAV_CMD ids the manoeuvre matches acknowledgements against.
pub mod cmd_id {
    /// MAV_CMD_CONDITION_YAW.
    pub const CONDITION_YAW: u32 = 115;
    /// MAV_CMD_DO_SET_MODE.
    pub const DO_SET_MODE: u32 = 176;
    /// MAV_CMD_DO_REPOSITION.
    pub const DO_REPOSITION: u32 = 192;
}

/// Safety limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Safety {
    /// Abort when roll or pitch exceeds this, degrees.
    pub max_tilt_deg: f64,
    /// Samples are taken only within this of the point, m: beyond it the
    /// step pauses until the vehicle is back (and settles again).
    pub max_drift_m: f64,
    /// Abort at once beyond this, m (a glitch or a vehicle that cannot
    /// hold its point); staying beyond `max_drift_m` for the step timeout
    /// aborts too.
    pub abort_drift_m: f64,
    /// Abort below this battery charge, percent.
    pub min_battery_pct: f64,
    /// Lowest height above take-off to measure at, m.
    pub min_alt_m: f64,
    /// Highest height above take-off to measure at, m.
    pub max_alt_m: f64,
}

impl Default for Safety {
    fn default() -> Self {
        Safety {
            max_tilt_deg: 30.0,
            max_drift_m: 8.0,
            abort_drift_m: 16.0,
            min_battery_pct: 25.0,
            min_alt_m: 3.0,
            max_alt_m: 120.0,
        }
    }
}

/// How to fly one measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct ManoeuvreConfig {
    /// Yaw steps in a full turn (16, 4, or any N >= 2).
    pub steps: usize,
    /// Heading of the first step, degrees.
    pub first_heading_deg: f64,
    /// Yaw rate to ask for, deg/s.
    pub yaw_rate_dps: f64,
    /// A heading counts as stopped when it stays within this of where it
    /// was when the settle began, over the whole settle time, degrees.
    pub heading_tolerance_deg: f64,
    /// A stopped heading must be within this of the target, degrees. The
    /// autopilots hold a steady offset that grows with the wind (ArduCopter
    /// about 2.4 deg at 9 m/s, 4 deg at 12 m/s); the estimator uses the
    /// measured heading, so a steady offset costs nothing.
    pub heading_bound_deg: f64,
    /// The heading's 1-sigma to assume when the autopilot reports none
    /// (ArduPilot sends only a test ratio), degrees.
    pub heading_prior_sd_deg: f64,
    /// Wait after reaching a heading before sampling, s.
    pub settle_s: f64,
    /// Sampling time per step, s.
    pub dwell_s: f64,
    /// Give up on a heading after this, s.
    pub step_timeout_s: f64,
    /// May the daemon switch the vehicle to GUIDED / HOLD itself.
    pub take_control: bool,
    /// Put the previous mode back afterwards.
    pub restore_mode: bool,
    /// Number of motors (ESC indices 0..n are sampled).
    pub motor_count: usize,
    /// Safety limits.
    pub safety: Safety,
    /// Wait this long for a COMMAND_ACK before resending, s.
    pub ack_timeout_s: f64,
    /// Sends of one command before giving up.
    pub max_attempts: u32,
    /// Give up climbing to a profile height after this, s.
    pub climb_timeout_s: f64,
    /// ESC data older than this at the end of a dwell counts as stale, s.
    pub esc_stale_s: f64,
    /// The self-calibration pattern and its limits.
    pub pattern: PatternConfig,
    /// Stepped (the paper's) or continuous rotation.
    pub mode: TurnMode,
    /// Continuous: full turns per point.
    pub turns: usize,
    /// Continuous: reverse the direction from turn to turn, so the
    /// attitude loop's lag (the tilt trailing the heading) cancels.
    pub alternate: bool,
    /// Continuous: after `turns`, keep turning until the speed's standard
    /// error is below this, m/s (needs a precision check from the daemon).
    pub target_speed_se_mps: Option<f64>,
    /// Continuous: never more turns than this.
    pub max_turns: usize,
}

/// How the vehicle turns through a point ("steps" or "continuous" in
/// configs and results).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TurnMode {
    /// Stop at each of `steps` headings and sample (the paper's method).
    Steps,
    /// Yaw at `yaw_rate_dps` through `turns` full turns, sampling all the
    /// way; samples are binned into `steps` heading bins.
    Continuous,
}

impl TurnMode {
    /// The name in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            TurnMode::Steps => "steps",
            TurnMode::Continuous => "continuous",
        }
    }
}

impl Default for ManoeuvreConfig {
    fn default() -> Self {
        ManoeuvreConfig {
            steps: 16,
            first_heading_deg: 0.0,
            // A 16-step point in under a minute of flight (the accuracy bench).
            yaw_rate_dps: 45.0,
            heading_tolerance_deg: 2.0,
            heading_bound_deg: 15.0,
            // A calibrated compass on a multicopter: a few degrees.
            heading_prior_sd_deg: 3.0,
            // From the accuracy bench's trade-off table
            // (docs/src/validation.md, "Time per point"): against 1.0 s and
            // 1.5 s a 16-step point takes 43 s instead of 55, about as
            // accurate (0.060 m/s and 1.75 deg against 0.053 and 1.57).
            settle_s: 0.5,
            dwell_s: 1.25,
            step_timeout_s: 15.0,
            take_control: false,
            restore_mode: true,
            motor_count: 4,
            safety: Safety::default(),
            ack_timeout_s: 1.5,
            max_attempts: 3,
            climb_timeout_s: 90.0,
            esc_stale_s: 1.0,
            pattern: PatternConfig::default(),
            mode: TurnMode::Steps,
            turns: 2,
            alternate: true,
            target_speed_se_mps: None,
            max_turns: 6,
        }
    }
}

/// What the daemon asks of the autopilot; `flavour` encodes it.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Change flight mode.
    SetMode(FlightMode),
    /// Turn to an absolute heading.
    Yaw {
        /// Degrees clockwise from north, [0, 360).
        heading_deg: f64,
        /// deg/s.
        rate_dps: f64,
        /// Turn clockwise (else the shortest way).
        clockwise: bool,
    },
    /// Fly to a point (profile climbs), holding latitude and longitude.
    GoTo {
        /// Degrees.
        lat_deg: f64,
        /// Degrees.
        lon_deg: f64,
        /// Height above take-off, m.
        alt_rel_m: f64,
        /// The same height above mean sea level, m.
        alt_msl_m: f64,
    },
    /// Fly at a ground velocity with a heading (the self-calibration
    /// pattern); refreshed by the manoeuvre, never acknowledged.
    Velocity {
        /// North, m/s.
        vn_mps: f64,
        /// East, m/s.
        ve_mps: f64,
        /// Down, m/s.
        vd_mps: f64,
        /// Degrees clockwise from north.
        heading_deg: f64,
    },
}

impl Command {
    /// The MAV_CMD whose COMMAND_ACK answers this command (None: no ACK
    /// comes, as for ArduPilot's SET_POSITION_TARGET_GLOBAL_INT).
    pub fn ack_id(&self, f: Flavour) -> Option<u32> {
        match (self, f) {
            (Command::SetMode(_), _) => Some(cmd_id::DO_SET_MODE),
            (Command::Yaw { .. }, Flavour::ArduPilot) => Some(cmd_id::CONDITION_YAW),
            (Command::Yaw { .. }, Flavour::Px4) => Some(cmd_id::DO_REPOSITION),
            (Command::GoTo { .. }, Flavour::ArduPilot) => None,
            (Command::GoTo { .. }, Flavour::Px4) => Some(cmd_id::DO_REPOSITION),
            (Command::Velocity { .. }, _) => None,
        }
    }
}

/// STATUSTEXT severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Progress.
    Info,
    /// Something went wrong but the vehicle is safe.
    Warning,
}

/// A finished (or aborted) point, ready for the estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct PointData {
    /// How it ended.
    pub status: PointStatus,
    /// Steps collected, in order.
    pub steps: Vec<CollectedStep>,
    /// Steps planned.
    pub steps_planned: usize,
    /// Vehicle time at start and end, ms.
    pub started_ms: u64,
    /// Vehicle time at the end, ms.
    pub ended_ms: u64,
    /// Where: the anchor latitude, degrees.
    pub lat_deg: f64,
    /// Anchor longitude, degrees.
    pub lon_deg: f64,
    /// Mean altitude above mean sea level during the point, m.
    pub alt_msl_m: f64,
    /// Mean height above take-off, m.
    pub alt_rel_m: f64,
    /// Index in a profile (0 for a single point).
    pub index: usize,
    /// Messages rejected (non-finite or out of range) during the point.
    pub rejected_messages: u32,
    /// The heading's 1-sigma used for the point, degrees: the EKF's own
    /// (mean over the turn) where the autopilot reports it, else
    /// `heading_prior_sd_deg`.
    pub heading_sd_deg: f64,
    /// Where `heading_sd_deg` came from: "ekf" or "prior".
    pub heading_sd_source: &'static str,
    /// The worst heading test ratio the autopilot reported during the turn.
    pub heading_test_ratio: Option<f64>,
    /// Flown as a continuous turn (its steps are heading bins).
    pub continuous: bool,
    /// The heading tracker's state when the airframe's compass correction
    /// was fitted, if that was in this run ([`Manoeuvre::set_heading_anchor`]):
    /// the point's evaluation takes out how far the autopilot's heading has
    /// moved against its gyros since (`yaw_track`).
    pub heading_anchor: Option<YawDrift>,
}

/// Events for the driver.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A STATUSTEXT to send (and log).
    Status(Severity, String),
    /// A point ended.
    Point(Box<PointData>),
    /// A self-calibration pattern ended.
    Pattern(Box<PatternData>),
    /// The job (one point or a whole profile) is over; the daemon is idle.
    Finished,
}

/// What started a job.
#[derive(Debug, Clone, PartialEq)]
pub enum Trigger {
    /// One point here.
    Measure,
    /// Climb to each height above take-off in turn and measure there.
    Profile(Vec<f64>),
    /// Fly the self-calibration pattern around the current position.
    SelfCalibrate,
}

/// Why a trigger was not taken; maps to COMMAND_ACK.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// Busy or not ready yet: try later (MAV_RESULT_TEMPORARILY_REJECTED).
    #[error("{0}")]
    Temporarily(String),
    /// Not allowed in this state (MAV_RESULT_DENIED).
    #[error("{0}")]
    Denied(String),
}

#[derive(Debug, Clone, Default)]
struct Vehicle {
    flavour: Option<Flavour>,
    mode: Option<FlightMode>,
    armed: bool,
    attitude: Option<(u64, Attitude)>,
    position: Option<(u64, Position)>,
    gps_fix: Option<u8>,
    battery_pct: Option<f64>,
}

#[derive(Debug, Clone)]
enum Stage {
    /// Turning towards the target; `since` is when the step was commanded
    /// (or the vehicle came back within `max_drift_m`).
    Approach {
        since: u64,
    },
    /// Stopped near the target: the heading must stay within the tolerance
    /// of `ref_deg` for the settle time. `approach` is the Approach's `since`.
    Settle {
        since: u64,
        approach: u64,
        ref_deg: f64,
    },
    Dwell {
        since: u64,
        acc: Box<Accumulator>,
    },
}

#[derive(Debug, Clone)]
enum Phase {
    Idle,
    /// PX4 enters OFFBOARD only once setpoints are streaming: stream them
    /// for a moment before asking.
    Priming {
        since: u64,
    },
    TakingControl {
        since: u64,
    },
    Climbing {
        since: u64,
        target_rel: f64,
    },
    Turning {
        step: usize,
        stage: Stage,
    },
    /// Turning continuously (`TurnMode::Continuous`).
    Spinning(Box<Spin>),
    /// Flying pattern leg `leg`, begun at `since`.
    Pattern {
        leg: usize,
        since: u64,
        acc: Box<LegAccumulator>,
    },
    /// Legs done: flying back to the pattern's start.
    Returning {
        since: u64,
    },
}

/// A continuous turn in progress: samples go into heading bins, one per
/// step of the stepped turn, so the point's evaluation is the same.
#[derive(Debug, Clone)]
struct Spin {
    /// Turns completed.
    turn: usize,
    clockwise: bool,
    /// The heading last commanded, degrees.
    target_deg: f64,
    /// Heading swept at a steady rate in this turn, degrees.
    swept_deg: f64,
    last_yaw: Option<f64>,
    /// The rate is steady: samples are taken.
    sampling: bool,
    /// The bin of the current heading.
    bin: usize,
    bins: Vec<Accumulator>,
    /// When this turn began.
    since: u64,
}

/// A self-calibration pattern in flight.
#[derive(Debug, Clone)]
struct PatternRun {
    legs: Vec<pattern::Leg>,
    /// The legs' ground speeds (the configured ones until the first hover
    /// has adapted them, [`pattern::adapted_speeds`]).
    speeds: Vec<f64>,
    centre: (f64, f64),
    alt_rel: f64,
    segments: Vec<StepSample>,
    /// Each segment's mean heading drift against the gyros.
    segment_drift: Vec<Option<YawDrift>>,
    max_radius: f64,
    /// The largest tilt seen (the larger of |roll| and |pitch|, as
    /// `max_tilt_deg` is checked), deg.
    max_tilt: f64,
    /// When the pattern began and the heading then (the spin's origin).
    spin_from: (u64, f64),
    /// When the last leg ended (the return began), ms.
    legs_ended: Option<u64>,
}

#[derive(Debug, Clone)]
struct Pending {
    command: Command,
    ack_id: Option<u32>,
    sent_at: u64,
    attempts: u32,
    acked: bool,
    /// Where the command's effect is measured from: the headings the
    /// vehicle would hold without it (where it was when the command went
    /// out, and the last yaw target, which it may still be turning to),
    /// and the height when sent.
    heading_from: (Option<f64>, Option<f64>),
    alt_from: Option<f64>,
    /// The autopilot answered DENIED or FAILED: its word stands, whatever
    /// the vehicle seems to do.
    refused: bool,
}

/// A yaw counts as obeyed once the heading has gone this far past where
/// the previous command would have left it, deg.
const YAW_EFFECT_DEG: f64 = 3.0;

/// A climb counts as obeyed once the height has moved this far towards
/// the target, m.
const CLIMB_EFFECT_M: f64 = 1.0;

/// A dwell ends with at least this many attitude samples (10 Hz over
/// 1 s): fewer and it is extended while the link thins the stream.
const MIN_DWELL_ATTITUDES: u32 = 10;

/// A dwell with fewer attitude samples than this share of what a full
/// dwell brings at the rate asked counts as thinned by the link, and goes
/// on (up to half a dwell more) to collect them.
const THIN_SHARE: f64 = 0.5;

/// The ATTITUDE rate the daemon asks for unless a link's budget lowers it.
const DEFAULT_ATTITUDE_HZ: f64 = 25.0;

/// Resends of a command whose phase has a deadline of its own (a step's,
/// a climb's, taking control's): that deadline ends it with its own
/// reason first, so this only bounds the traffic.
const MAX_RESENDS: u32 = 30;

#[derive(Debug, Clone)]
struct Job {
    trigger: Trigger,
    /// The mode the job flies in.
    mode: FlightMode,
    /// Set while the job is the self-calibration pattern.
    pattern: Option<PatternRun>,
    /// When the last pattern setpoint went out (vehicle time).
    last_setpoint: Option<u64>,
    /// The horizontal velocity last asked for, north and east, m/s: the
    /// next one moves from it at most `pattern::RAMP_MPS2`.
    sp_vel: (f64, f64),
    point_index: usize,
    previous_mode: Option<FlightMode>,
    took_control: bool,
    anchor: (f64, f64),
    home_msl_offset: f64,
    point_started: u64,
    steps: Vec<CollectedStep>,
    rejected: u32,
    /// Sum and count of the EKF's yaw sd during the turn.
    yaw_sd: (f64, u32),
    /// Worst heading test ratio during the turn.
    test_ratio: Option<f64>,
}

/// The manoeuvre.
#[derive(Debug)]
pub struct Manoeuvre {
    cfg: ManoeuvreConfig,
    vehicle: Vehicle,
    phase: Phase,
    job: Option<Job>,
    pending: Option<Pending>,
    /// A mode restore in flight: (the mode asked for, the mode we flew in).
    restoring: Option<(FlightMode, FlightMode)>,
    commands: VecDeque<Command>,
    events: VecDeque<Event>,
    link_up: bool,
    /// Since when the vehicle has been beyond `max_drift_m` during a turn.
    drifted_since: Option<u64>,
    /// Judges a continuous turn's bins for `target_speed_se_mps`.
    precision: Option<PrecisionCheck>,
    /// The autopilot's heading against its gyros, fed every attitude.
    yaw_track: YawTrack,
    /// Stamped on every point: see [`PointData::heading_anchor`].
    heading_anchor: Option<YawDrift>,
    /// The heading the last yaw command asked for.
    last_yaw_target: Option<f64>,
    /// Commands taken as accepted on what the vehicle did, their ACK not
    /// heard (a lossy link).
    inferred_acks: u64,
    /// The rate ATTITUDE was asked for, Hz: what a full dwell brings.
    attitude_hz: f64,
    /// Steps whose dwell the link thinned (counted since the start).
    thinned_steps: u64,
}

/// The speed's standard error (m/s) the bins of a continuous turn would
/// give as they stand, or None when they give no estimate. The daemon
/// supplies it (the estimator on its airframe), so the core needs neither.
pub struct PrecisionCheck(pub Box<PrecisionFn>);

/// What a [`PrecisionCheck`] holds.
pub type PrecisionFn = dyn Fn(&[CollectedStep]) -> Option<f64> + Send;

impl std::fmt::Debug for PrecisionCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PrecisionCheck")
    }
}

const POSITION_FRESH_MS: u64 = 3000;

impl Manoeuvre {
    /// A new, idle manoeuvre.
    pub fn new(cfg: ManoeuvreConfig) -> Manoeuvre {
        Manoeuvre {
            cfg,
            vehicle: Vehicle::default(),
            phase: Phase::Idle,
            job: None,
            pending: None,
            restoring: None,
            commands: VecDeque::new(),
            events: VecDeque::new(),
            link_up: true,
            drifted_since: None,
            precision: None,
            yaw_track: YawTrack::default(),
            heading_anchor: None,
            last_yaw_target: None,
            inferred_acks: 0,
            attitude_hz: DEFAULT_ATTITUDE_HZ,
            thinned_steps: 0,
        }
    }

    /// Commands taken as accepted because the vehicle did what they asked
    /// (its heading, mode or height) though no ACK was heard.
    pub fn inferred_acks(&self) -> u64 {
        self.inferred_acks
    }

    /// Let a continuous turn go on, up to `max_turns`, until `check` says
    /// the speed's standard error is below `target_speed_se_mps`.
    pub fn set_precision_check(&mut self, check: PrecisionCheck) {
        self.precision = Some(check);
    }

    /// The rate the ATTITUDE stream was asked for, Hz (25 unless told):
    /// a dwell that brings much less than that is thinned by the link.
    pub fn set_attitude_rate(&mut self, hz: f64) {
        if hz.is_finite() && hz > 0.0 {
            self.attitude_hz = hz;
        }
    }

    /// Steps whose dwell the link thinned, since the start: each went on
    /// to collect its samples (see [`THIN_SHARE`]).
    pub fn thinned_steps(&self) -> u64 {
        self.thinned_steps
    }

    /// The drag the next pattern reads its first hover's wind with
    /// (`PatternConfig::hover_drag`): the daemon sets it again when it
    /// adopts a self-calibrated airframe, so a later pattern's leg speeds
    /// follow the drag found, not the one loaded at start.
    pub fn set_hover_drag(&mut self, drag: crate::pattern::HoverDrag) {
        self.cfg.pattern.hover_drag = Some(drag);
    }

    /// The vehicle is armed, as last heard.
    pub fn vehicle_armed(&self) -> bool {
        self.vehicle.armed
    }

    /// The vehicle's height above home, as last heard, m.
    pub fn vehicle_height_m(&self) -> Option<f64> {
        self.vehicle.position.map(|(_, p)| p.alt_rel_m)
    }

    /// The vehicle's flight mode, as last heard.
    pub fn vehicle_mode(&self) -> Option<FlightMode> {
        self.vehicle.mode
    }

    /// The configuration.
    pub fn config(&self) -> &ManoeuvreConfig {
        &self.cfg
    }

    /// No job running.
    pub fn is_idle(&self) -> bool {
        self.job.is_none()
    }

    /// Next command to send, if any.
    #[must_use]
    pub fn poll_command(&mut self) -> Option<Command> {
        self.commands.pop_front()
    }

    /// Next event, if any.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }

    fn status(&mut self, sev: Severity, text: String) {
        self.events.push_back(Event::Status(sev, text));
    }

    fn flavour(&self) -> Flavour {
        self.vehicle.flavour.unwrap_or(Flavour::ArduPilot)
    }

    fn mode_name(&self, m: FlightMode) -> String {
        m.name(self.flavour())
    }

    /// Whether the vehicle could be measured now; the reason if not.
    pub fn preconditions(&self, now: u64) -> Result<(), Rejection> {
        self.preconditions_for(now, &Trigger::Measure)
    }

    /// The mode a job flies in: GUIDED on ArduPilot; on PX4 HOLD to
    /// measure, OFFBOARD for the pattern (PX4 follows velocity setpoints
    /// only there).
    fn mode_for(&self, trigger: &Trigger) -> FlightMode {
        let f = self.flavour();
        match trigger {
            Trigger::SelfCalibrate => FlightMode::pattern(f),
            _ => FlightMode::measuring(f),
        }
    }

    /// Whether `trigger` could start now; the reason if not.
    pub fn preconditions_for(&self, now: u64, trigger: &Trigger) -> Result<(), Rejection> {
        let v = &self.vehicle;
        if v.flavour.is_none() {
            return Err(Rejection::Temporarily("no autopilot heard yet".into()));
        }
        if !self.link_up {
            return Err(Rejection::Temporarily("link to the autopilot lost".into()));
        }
        if !v.armed {
            return Err(Rejection::Denied(
                "vehicle not armed (windhover never arms)".into(),
            ));
        }
        let pos = match v.position {
            Some((t, p)) if now.saturating_sub(t) <= POSITION_FRESH_MS => p,
            _ => return Err(Rejection::Temporarily("no position estimate".into())),
        };
        if let Some(fix) = v.gps_fix {
            if fix < 3 {
                return Err(Rejection::Temporarily(format!("GNSS fix type {fix}, need 3D")));
            }
        }
        if v.attitude.is_none() {
            return Err(Rejection::Temporarily("no attitude yet".into()));
        }
        let s = &self.cfg.safety;
        if pos.alt_rel_m < s.min_alt_m {
            return Err(Rejection::Denied(format!(
                "height {:.1} m below min_alt_m {:.1} (not airborne?)",
                pos.alt_rel_m, s.min_alt_m
            )));
        }
        if pos.alt_rel_m > s.max_alt_m {
            return Err(Rejection::Denied(format!(
                "height {:.1} m above max_alt_m",
                pos.alt_rel_m
            )));
        }
        if let Some(b) = v.battery_pct {
            if b < s.min_battery_pct {
                return Err(Rejection::Denied(format!(
                    "battery {b:.0}% below {:.0}%",
                    s.min_battery_pct
                )));
            }
        }
        let measuring = self.mode_for(trigger);
        if v.mode != Some(measuring) && !self.cfg.take_control {
            return Err(Rejection::Denied(format!(
                "mode {} is not {} and take_control is off",
                v.mode.map_or("unknown".into(), |m| self.mode_name(m)),
                self.mode_name(measuring)
            )));
        }
        Ok(())
    }

    /// A request to measure. Err says why not (for COMMAND_ACK and STATUSTEXT).
    pub fn handle_trigger(&mut self, now: u64, trigger: Trigger) -> Result<(), Rejection> {
        if self.job.is_some() {
            return Err(Rejection::Temporarily("a measurement is already running".into()));
        }
        if matches!(trigger, Trigger::SelfCalibrate) {
            pattern::check(&self.cfg.pattern).map_err(Rejection::Denied)?;
        }
        self.preconditions_for(now, &trigger)?;
        if let Trigger::Profile(alts) = &trigger {
            let s = &self.cfg.safety;
            if alts.is_empty() {
                return Err(Rejection::Denied("empty profile".into()));
            }
            if let Some(a) = alts
                .iter()
                .find(|a| !(a.is_finite() && **a >= s.min_alt_m && **a <= s.max_alt_m))
            {
                return Err(Rejection::Denied(format!(
                    "profile height {a} m outside min_alt_m..max_alt_m"
                )));
            }
        }
        let (_, pos) = self
            .vehicle
            .position
            .ok_or_else(|| Rejection::Temporarily("no position".into()))?;
        let flavour = self.flavour();
        let measuring = self.mode_for(&trigger);
        let took_control = self.vehicle.mode != Some(measuring);
        self.job = Some(Job {
            mode: measuring,
            pattern: None,
            last_setpoint: None,
            sp_vel: (0.0, 0.0),
            trigger: trigger.clone(),
            point_index: 0,
            previous_mode: self.vehicle.mode,
            took_control,
            anchor: (pos.lat_deg, pos.lon_deg),
            home_msl_offset: pos.alt_msl_m - pos.alt_rel_m,
            point_started: now,
            steps: Vec::new(),
            rejected: 0,
            yaw_sd: (0.0, 0),
            test_ratio: None,
        });
        self.restoring = None;
        self.drifted_since = None;
        if took_control {
            self.status(
                Severity::Info,
                format!("windhover: taking control ({})", self.mode_name(measuring)),
            );
            if matches!(trigger, Trigger::SelfCalibrate) && flavour == Flavour::Px4 {
                self.phase = Phase::Priming { since: now };
                self.stream_setpoint(now);
            } else {
                self.send(now, Command::SetMode(measuring));
                self.phase = Phase::TakingControl { since: now };
            }
        } else {
            self.start_point(now);
        }
        Ok(())
    }

    /// Stop everything: the daemon is shutting down. Hands the vehicle back
    /// (restores the mode it found if it changed it and `restore_mode`), or
    /// leaves it holding.
    pub fn handle_shutdown(&mut self, now: u64) {
        if self.job.is_some() {
            self.abort(now, "daemon shutting down".into(), true);
        }
    }

    /// The operator called the job off (the RC switch moved back): stop at
    /// once and hand the vehicle back as after a finished point.
    pub fn handle_cancel(&mut self, now: u64, reason: &str) {
        if self.job.is_some() {
            self.abort(now, reason.to_string(), true);
        }
    }

    /// The link to the autopilot is gone (no HEARTBEAT for 3 s).
    pub fn handle_link_lost(&mut self, now: u64) {
        self.link_up = false;
        self.commands.clear();
        self.pending = None;
        self.restoring = None;
        if self.job.is_some() {
            // Nothing can be commanded; keep what was measured.
            self.abort(now, "link to the autopilot lost".into(), false);
        }
    }

    /// The telemetry the measurement needs stopped while the link is up
    /// (HEARTBEATs still come): abort and hand back.
    pub fn handle_stale(&mut self, now: u64, what: &str) {
        if self.job.is_some() {
            self.abort(now, format!("{what} stale"), true);
        }
    }

    /// Later points' compass correction holds for the heading as the tracker
    /// stood at `anchor` (a self-calibration's pattern end, this run), or
    /// for the heading as it comes (None).
    pub fn set_heading_anchor(&mut self, anchor: Option<YawDrift>) {
        self.heading_anchor = anchor;
    }

    /// The link is back; preconditions are checked afresh by the next trigger.
    pub fn handle_link_restored(&mut self) {
        self.link_up = true;
    }

    /// A message from the autopilot.
    pub fn handle_telemetry(&mut self, now: u64, t: &Telemetry) {
        match t {
            Telemetry::Heartbeat(h) => {
                self.link_up = true;
                let before = self.vehicle.mode;
                self.vehicle.flavour = Some(h.flavour);
                self.vehicle.armed = h.armed;
                self.vehicle.mode = Some(h.mode);
                if before != Some(h.mode) {
                    self.on_mode(now, h.mode);
                }
                if self.job.is_some() && !h.armed {
                    self.abort(now, "vehicle disarmed".into(), false);
                }
            }
            Telemetry::Attitude(a) => {
                self.vehicle.attitude = Some((now, *a));
                self.yaw_track.feed(now, a);
                let drift = self.yaw_track.current();
                self.spin_observe(now, a);
                if let Some(acc) = self.sampling() {
                    acc.attitude(now, a);
                    acc.yaw_drift(drift);
                }
                if let Some(acc) = self.settled_leg(now) {
                    acc.attitude(a);
                    acc.yaw_drift(drift);
                }
                if let Some(job) = &mut self.job {
                    let tilt = a.roll_deg.abs().max(a.pitch_deg.abs());
                    if let Some(run) = &mut job.pattern {
                        if tilt.is_finite() {
                            run.max_tilt = run.max_tilt.max(tilt);
                        }
                    }
                    if tilt > self.cfg.safety.max_tilt_deg {
                        self.abort(now, format!("tilt {tilt:.0} deg > max_tilt_deg"), true);
                    }
                }
            }
            Telemetry::Position(p) if self.job.as_ref().is_some_and(|j| j.pattern.is_some()) => {
                self.vehicle.position = Some((now, *p));
                self.on_pattern_position(now, p);
            }
            Telemetry::Position(p) => {
                self.vehicle.position = Some((now, *p));
                if let Some(job) = &self.job {
                    let drift = distance_m(job.anchor, (p.lat_deg, p.lon_deg));
                    let s = self.cfg.safety.clone();
                    let in_turn = matches!(self.phase, Phase::Turning { .. } | Phase::Spinning(_));
                    if let Some(acc) = self.sampling() {
                        acc.position(now, p, drift);
                    }
                    if drift <= s.max_drift_m && self.drifted_since.take().is_some() {
                        let text = format!("windhover: back within {:.0} m, resuming", s.max_drift_m);
                        self.status(Severity::Info, text);
                    }
                    if p.alt_rel_m < s.min_alt_m - 1.0 || p.alt_rel_m > s.max_alt_m + 1.0 {
                        self.abort(now, format!("height {:.1} m outside limits", p.alt_rel_m), true);
                    } else if in_turn && drift > s.abort_drift_m {
                        self.abort(now, format!("drifted {drift:.1} m > abort_drift_m"), true);
                    } else if in_turn && drift > s.max_drift_m {
                        self.on_drifted(now, drift);
                    }
                }
            }
            Telemetry::Pressure {
                pressure_pa,
                temperature_c,
            } => {
                if let Some(acc) = self.sampling() {
                    acc.pressure(*pressure_pa, *temperature_c);
                }
                if let Some(acc) = self.settled_leg(now) {
                    acc.pressure(*pressure_pa, *temperature_c);
                }
            }
            Telemetry::Esc(readings) => self.on_esc(now, readings),
            Telemetry::Servo(pwm) => {
                let n = self.cfg.motor_count;
                if let Some(acc) = self.sampling() {
                    acc.servo(pwm, n);
                }
            }
            Telemetry::Battery { remaining_pct } => {
                self.vehicle.battery_pct = Some(*remaining_pct);
                if self.job.is_some() && *remaining_pct < self.cfg.safety.min_battery_pct {
                    self.abort(
                        now,
                        format!("battery {remaining_pct:.0}% < min_battery_pct"),
                        true,
                    );
                }
            }
            // The first receiver's fix is the vehicle's (the second may be a
            // moving-baseline rover that only gives the heading).
            Telemetry::Gps {
                receiver,
                fix_type,
                heading,
            } => {
                if *receiver == 0 {
                    self.vehicle.gps_fix = Some(*fix_type);
                }
                if let (Some(h), Some(acc)) = (heading, self.sampling()) {
                    acc.gnss_heading(h);
                }
            }
            // The RC switch trigger is the daemon's (it debounces edges).
            Telemetry::Rc(_)
            | Telemetry::MissionReached(_)
            | Telemetry::MissionCount { .. }
            | Telemetry::MissionItem { .. } => {}
            Telemetry::Ack { command, result } => self.on_ack(now, *command, *result),
            Telemetry::Rejected(_) => {
                if let Some(job) = &mut self.job {
                    job.rejected += 1;
                }
            }
            Telemetry::Heading(h) => {
                if let (Some(job), Phase::Turning { .. }) = (&mut self.job, &self.phase) {
                    if let Some(sd) = h.yaw_sd_deg {
                        job.yaw_sd.0 += sd;
                        job.yaw_sd.1 += 1;
                    }
                    if let Some(r) = h.test_ratio {
                        job.test_ratio = Some(job.test_ratio.map_or(r, |w: f64| w.max(r)));
                    }
                }
            }
        }
        self.tick(now);
    }

    /// Beyond `max_drift_m`: pause the step (what was sampled of its dwell
    /// is dropped, and it settles again once back), or abort if it has been
    /// out for the step timeout. A gust the autopilot corrects is no reason
    /// to lose the point; samples taken while it flies back are (its tilt
    /// then accelerates it, it does not only balance the wind).
    fn on_drifted(&mut self, now: u64, drift: f64) {
        let max = self.cfg.safety.max_drift_m;
        match self.drifted_since {
            None => {
                self.drifted_since = Some(now);
                let text = format!("windhover: drifted {drift:.1} m > {max:.0} m, pausing");
                self.status(Severity::Warning, text);
            }
            Some(t) if now.saturating_sub(t) > Self::ms(self.cfg.step_timeout_s) => {
                let secs = self.cfg.step_timeout_s;
                self.abort(
                    now,
                    format!("drifted {drift:.1} m > max_drift_m for {secs:.0} s"),
                    true,
                );
                return;
            }
            Some(_) => {}
        }
        if let Phase::Turning { step, stage } = &self.phase {
            if !matches!(stage, Stage::Approach { .. }) {
                let step = *step;
                self.phase = Phase::Turning {
                    step,
                    stage: Stage::Approach { since: now },
                };
            }
        }
    }

    fn on_esc(&mut self, now: u64, readings: &[EscReading]) {
        let n = self.cfg.motor_count;
        if let Some(acc) = self.sampling() {
            acc.esc(now, readings, n);
        }
    }

    fn on_mode(&mut self, now: u64, mode: FlightMode) {
        if let Some((target, ours)) = self.restoring {
            if mode == target {
                self.restoring = None;
                self.pending = None;
            } else if mode != ours {
                // Someone else chose a mode before our restore landed: theirs stands.
                self.restoring = None;
                self.pending = None;
                self.commands.clear();
            }
        }
        let Some(job) = &self.job else { return };
        let previous = job.previous_mode;
        let measuring = job.mode;
        match self.phase {
            Phase::TakingControl { .. } if mode == measuring => {
                self.pending = None;
                self.status(Severity::Info, format!("windhover: in {}", self.mode_name(mode)));
                self.start_point(now);
            }
            // A mode that is neither ours nor the one we found: the pilot
            // acted while we were asking for control.
            Phase::TakingControl { .. } | Phase::Priming { .. } if Some(mode) == previous => {}
            _ if mode != measuring => {
                // The pilot (or a failsafe, or a GCS) took over: stop at once
                // and never touch the vehicle again until a new trigger.
                let name = self.mode_name(mode);
                self.abort(now, format!("mode changed to {name}: pilot has control"), false);
            }
            _ => {}
        }
    }

    fn on_ack(&mut self, now: u64, command: u32, result: AckResult) {
        let Some(p) = &mut self.pending else { return };
        if p.ack_id != Some(command) {
            return;
        }
        match result {
            AckResult::Accepted => p.acked = true,
            AckResult::TemporarilyRejected => {
                // Resend at the next tick, counted as an attempt.
                p.sent_at = 0;
            }
            AckResult::Refused(why) => {
                // The answer overrides what the vehicle seemed to do.
                p.refused = true;
                p.acked = false;
                if p.attempts >= self.cfg.max_attempts {
                    let what = describe(&p.command);
                    self.pending = None;
                    if self.restoring.take().is_some() {
                        self.status(Severity::Warning, format!("windhover: restore mode {why}"));
                        return;
                    }
                    self.abort(
                        now,
                        format!("{what} {why} after {} attempts", self.cfg.max_attempts),
                        true,
                    );
                } else {
                    p.sent_at = 0;
                }
            }
        }
    }

    fn send(&mut self, now: u64, command: Command) {
        let ack_id = command.ack_id(self.flavour());
        let heading_now = self.vehicle.attitude.map(|(_, a)| a.yaw_deg);
        let heading_from = (heading_now, self.last_yaw_target);
        if let Command::Yaw { heading_deg, .. } = command {
            self.last_yaw_target = Some(heading_deg);
        }
        self.commands.push_back(command.clone());
        self.pending = Some(Pending {
            command,
            ack_id,
            sent_at: now,
            attempts: 1,
            acked: ack_id.is_none(),
            heading_from,
            alt_from: self.vehicle.position.map(|(_, p)| p.alt_rel_m),
            refused: false,
        });
    }

    /// Whether the vehicle is doing what the pending command asked, ACK
    /// or not: on a lossy link the command may arrive and its answer not.
    /// A yaw: the heading has gone past where the previous command left it
    /// towards the new target, or is at the target. A mode: HEARTBEAT
    /// reports it. A climb: the height moves towards the target.
    fn effect_seen(&self, p: &Pending) -> bool {
        match &p.command {
            Command::Yaw { heading_deg, .. } => {
                let Some((_, a)) = self.vehicle.attitude else {
                    return false;
                };
                let now_off = wrap_180(a.yaw_deg - heading_deg).abs();
                // Holding within the step's bound, as a step accepts its
                // heading (an autopilot may hold a few degrees off).
                let steady = a.rates_dps[2].abs() < (0.2 * self.cfg.yaw_rate_dps).max(3.0);
                let arrived = now_off <= self.cfg.heading_bound_deg && steady;
                // Past both where it was and where the last command would
                // leave it: an autopilot holding the last step a few
                // degrees towards this one (ArduCopter in wind) has not
                // obeyed anything yet, nor has a spin still running on.
                let off_from = |h: Option<f64>| h.map_or(f64::INFINITY, |h| wrap_180(h - heading_deg).abs());
                let (was, last) = p.heading_from;
                let start = off_from(was).min(off_from(last));
                let progressed = start.is_finite() && now_off < start - YAW_EFFECT_DEG;
                arrived || progressed
            }
            Command::SetMode(m) => self.vehicle.mode == Some(*m),
            Command::GoTo { alt_rel_m, .. } => {
                let (Some((_, pos)), Some(from)) = (self.vehicle.position, p.alt_from) else {
                    return false;
                };
                let left = (pos.alt_rel_m - alt_rel_m).abs();
                left < 0.5 || left < (from - alt_rel_m).abs() - CLIMB_EFFECT_M
            }
            Command::Velocity { .. } => true,
        }
    }

    fn ms(s: f64) -> u64 {
        (s.max(0.0) * 1000.0).round() as u64
    }

    fn start_point(&mut self, now: u64) {
        let Some(job) = &mut self.job else { return };
        job.point_started = now;
        job.steps.clear();
        job.rejected = 0;
        job.yaw_sd = (0.0, 0);
        job.test_ratio = None;
        let target = match &job.trigger {
            Trigger::Profile(alts) => alts.get(job.point_index).copied(),
            Trigger::Measure => None,
            Trigger::SelfCalibrate => {
                self.start_pattern(now);
                return;
            }
        };
        match target {
            Some(alt) => {
                let cmd = Command::GoTo {
                    lat_deg: job.anchor.0,
                    lon_deg: job.anchor.1,
                    alt_rel_m: alt,
                    alt_msl_m: alt + job.home_msl_offset,
                };
                let text = format!("windhover: climbing to {alt:.0} m");
                self.status(Severity::Info, text);
                self.send(now, cmd);
                self.phase = Phase::Climbing {
                    since: now,
                    target_rel: alt,
                };
            }
            None => self.start_turn(now),
        }
    }

    fn start_turn(&mut self, now: u64) {
        if let Some(job) = &mut self.job {
            // The point's duration is the turn's: a climb before it is travel.
            job.point_started = now;
        }
        if let (Some(job), Some((_, p))) = (&mut self.job, self.vehicle.position) {
            // The point is where the turn starts.
            if matches!(job.trigger, Trigger::Measure) {
                job.anchor = (p.lat_deg, p.lon_deg);
            }
        }
        let n = self.cfg.steps;
        if self.cfg.mode == TurnMode::Continuous {
            let k = self.cfg.turns;
            // `replay` reads this marker for the bins' count.
            self.status(
                Severity::Info,
                Marker::ContinuousTurn { bins: n, turns: k }.to_string(),
            );
            let yaw = self.vehicle.attitude.map_or(0.0, |(_, a)| a.yaw_deg);
            self.phase = Phase::Spinning(Box::new(Spin {
                turn: 0,
                clockwise: true,
                target_deg: yaw,
                swept_deg: 0.0,
                last_yaw: None,
                sampling: false,
                bin: 0,
                bins: vec![Accumulator::default(); n],
                since: now,
            }));
            self.command_spin(now, yaw);
            return;
        }
        self.status(Severity::Info, Marker::Turn { steps: n }.to_string());
        self.command_step(now, 0);
    }

    fn heading_of(&self, step: usize) -> f64 {
        (self.cfg.first_heading_deg + step as f64 * 360.0 / self.cfg.steps as f64).rem_euclid(360.0)
    }

    fn command_step(&mut self, now: u64, step: usize) {
        let heading = self.heading_of(step);
        let cmd = Command::Yaw {
            heading_deg: heading,
            rate_dps: self.cfg.yaw_rate_dps,
            // The paper turns clockwise; the first heading goes the short way.
            clockwise: step > 0,
        };
        self.send(now, cmd);
        self.phase = Phase::Turning {
            step,
            stage: Stage::Approach { since: now },
        };
    }

    /// Time passes (vehicle clock): resends, timeouts, stage changes.
    pub fn tick(&mut self, now: u64) {
        self.tick_pending(now);
        let Some(job) = &self.job else { return };
        let _ = job;
        self.stream_setpoint(now);
        match self.phase.clone() {
            Phase::Idle => {}
            Phase::Priming { since } => {
                if now.saturating_sub(since) >= 500 {
                    let mode = self
                        .job
                        .as_ref()
                        .map_or(FlightMode::pattern(self.flavour()), |j| j.mode);
                    self.send(now, Command::SetMode(mode));
                    self.phase = Phase::TakingControl { since: now };
                }
            }
            Phase::Pattern { leg, since, acc } => self.tick_pattern(now, leg, since, &acc),
            Phase::Returning { since } => self.tick_return(now, since),
            Phase::TakingControl { since } => {
                // As long as a step may take: time for a resend or two to
                // get through a lossy link and HEARTBEAT to show the mode.
                let limit = (Self::ms(self.cfg.ack_timeout_s) * u64::from(self.cfg.max_attempts + 1))
                    .max(Self::ms(self.cfg.step_timeout_s));
                if now.saturating_sub(since) > limit {
                    self.abort(now, "mode change not seen in HEARTBEAT".into(), true);
                }
            }
            Phase::Climbing { since, target_rel } => {
                let Some((_, p)) = self.vehicle.position else {
                    return;
                };
                let reached = (p.alt_rel_m - target_rel).abs() < 0.5 && p.vel_ned_mps[2].abs() < 0.3;
                if reached {
                    self.pending = None;
                    self.start_turn(now);
                } else if now.saturating_sub(since) > Self::ms(self.cfg.climb_timeout_s) {
                    self.abort(now, format!("height {target_rel:.0} m not reached"), true);
                }
            }
            Phase::Turning { step, stage } => self.tick_turn(now, step, stage),
            Phase::Spinning(sp) => {
                // A full turn takes 360 / rate; allow three, plus a step's timeout.
                let limit = Self::ms(3.0 * 360.0 / self.cfg.yaw_rate_dps + self.cfg.step_timeout_s);
                if now.saturating_sub(sp.since) > limit && self.drifted_since.is_none() {
                    let r = self.cfg.yaw_rate_dps;
                    let swept = sp.swept_deg;
                    self.abort(
                        now,
                        format!("turn never steady at {r:.0} deg/s ({swept:.0} deg swept)"),
                        true,
                    );
                }
            }
        }
    }

    fn tick_pending(&mut self, now: u64) {
        let Some(p) = &self.pending else { return };
        if p.acked {
            return;
        }
        if !p.refused && self.effect_seen(p) {
            self.inferred_acks += 1;
            if let Some(p) = &mut self.pending {
                p.acked = true;
            }
            return;
        }
        // Backing off: the first three sends one ACK timeout apart (a lossy
        // link loses several in a row often enough), then each waits half a
        // timeout longer, up to twice the timeout, so a link that carries
        // nothing is not flooded.
        let Some(p) = &mut self.pending else { return };
        let grown = f64::from(p.attempts.saturating_sub(3));
        let wait = self.cfg.ack_timeout_s * (1.0 + 0.5 * grown).min(2.0);
        if now.saturating_sub(p.sent_at) < Self::ms(wait) {
            return;
        }
        // A mode restore has no deadline of its own; every other command's
        // phase does, and ends it with the reason that matters (the heading
        // not reached, the mode not seen), not a lost answer.
        let limit = if self.restoring.is_some() {
            self.cfg.max_attempts
        } else {
            self.cfg.max_attempts.max(MAX_RESENDS)
        };
        if p.attempts >= limit {
            let what = describe(&p.command);
            self.pending = None;
            if self.restoring.take().is_some() {
                self.status(Severity::Warning, format!("windhover: no answer to {what}"));
                return;
            }
            self.abort(now, format!("no answer to {what} after {limit} attempts"), true);
            return;
        }
        p.attempts += 1;
        p.sent_at = now;
        self.commands.push_back(p.command.clone());
    }

    fn tick_turn(&mut self, now: u64, step: usize, stage: Stage) {
        let Some((_, att)) = self.vehicle.attitude else {
            return;
        };
        let target = self.heading_of(step);
        let off = wrap_180(att.yaw_deg - target);
        let err = off.abs();
        let tol = self.cfg.heading_tolerance_deg;
        let bound = self.cfg.heading_bound_deg;
        let steady = att.rates_dps[2].abs() < (0.2 * self.cfg.yaw_rate_dps).max(3.0);
        if self.drifted_since.is_some() {
            // Paused until the vehicle is back (on_drifted aborts if it stays
            // out); the step's clock restarts then.
            self.phase = Phase::Turning {
                step,
                stage: Stage::Approach { since: now },
            };
            return;
        }
        let timed_out = |since: u64| now.saturating_sub(since) > Self::ms(self.cfg.step_timeout_s);
        match stage {
            Stage::Approach { since } => {
                let acked = self.pending.as_ref().is_none_or(|p| p.acked);
                if acked && err <= bound && steady {
                    self.phase = Phase::Turning {
                        step,
                        stage: Stage::Settle {
                            since: now,
                            approach: since,
                            ref_deg: att.yaw_deg,
                        },
                    };
                } else if timed_out(since) {
                    self.abort_step(now, target, off, bound);
                }
            }
            Stage::Settle {
                since,
                approach,
                ref_deg,
            } => {
                // Stopped means: slow, and still where the settle began. A
                // heading that creeps (or is knocked off) starts it afresh.
                let moved = wrap_180(att.yaw_deg - ref_deg).abs() > tol;
                if moved || !steady || err > bound {
                    if timed_out(approach) {
                        self.abort_step(now, target, off, bound);
                    } else {
                        self.phase = Phase::Turning {
                            step,
                            stage: Stage::Settle {
                                since: now,
                                approach,
                                ref_deg: att.yaw_deg,
                            },
                        };
                    }
                } else if now.saturating_sub(since) >= Self::ms(self.cfg.settle_s) {
                    self.phase = Phase::Turning {
                        step,
                        stage: Stage::Dwell {
                            since: now,
                            acc: Box::new(Accumulator::dwell()),
                        },
                    };
                }
            }
            Stage::Dwell { since, acc } => {
                // A dwell thinned by a lossy link goes on until it has its
                // samples (up to three dwells), rather than averaging fewer.
                let long = now.saturating_sub(since);
                let dwell = Self::ms(self.cfg.dwell_s);
                let count = acc.attitude_count();
                let full = THIN_SHARE * self.attitude_hz * self.cfg.dwell_s;
                let thin = (count < MIN_DWELL_ATTITUDES && long < 3 * dwell)
                    || (f64::from(count) < full && long < dwell + dwell / 2);
                if long >= dwell && !thin {
                    // Thinned: its samples came at under THIN_SHARE of
                    // the rate asked, however long it went on.
                    if f64::from(count) * dwell as f64 / (long.max(1) as f64) < full {
                        self.thinned_steps += 1;
                    }
                    self.finish_step(now, step, &acc);
                    let next = step + 1;
                    if next < self.cfg.steps {
                        if next % 4 == 0 || self.cfg.steps <= 4 {
                            let text = Marker::StepDone {
                                done: next,
                                of: self.cfg.steps,
                            };
                            self.status(Severity::Info, text.to_string());
                        }
                        self.command_step(now, next);
                    } else {
                        self.finish_point(now);
                    }
                }
            }
        }
    }

    /// The step timed out: far off, or never stopped moving.
    fn abort_step(&mut self, now: u64, target: f64, off: f64, bound: f64) {
        let reason = if off.abs() > bound {
            format!("heading {target:.1} not reached (off by {off:+.1} deg > heading_bound_deg)")
        } else {
            let tol = self.cfg.heading_tolerance_deg;
            format!("heading {target:.1} never steady within {tol:.1} deg (off by {off:+.1} deg)")
        };
        self.abort(now, reason, true);
    }

    fn finish_step(&mut self, now: u64, step_index: usize, acc: &Accumulator) {
        let step = self.collected(now, step_index, acc);
        if let Some(job) = &mut self.job {
            job.steps.push(step);
        }
    }

    /// One step's (or heading bin's) averages, judged at `now`.
    fn collected(&self, now: u64, step_index: usize, acc: &Accumulator) -> CollectedStep {
        let stale = Self::ms(self.cfg.esc_stale_s);
        acc.finish(now, self.cfg.motor_count, stale, self.heading_of(step_index))
    }

    fn emit_point(&mut self, now: u64, status: PointStatus) {
        let planned = self.cfg.steps;
        let Some(job) = &mut self.job else { return };
        let steps = std::mem::take(&mut job.steps);
        let alts: Vec<(f64, f64)> = steps
            .iter()
            .filter_map(|s| s.sample.alt_m_msl.map(|a| (a, a - job.home_msl_offset)))
            .collect();
        let (alt_msl, alt_rel) = if alts.is_empty() {
            self.vehicle
                .position
                .map_or((f64::NAN, f64::NAN), |(_, p)| (p.alt_msl_m, p.alt_rel_m))
        } else {
            let k = alts.len() as f64;
            (
                alts.iter().map(|a| a.0).sum::<f64>() / k,
                alts.iter().map(|a| a.1).sum::<f64>() / k,
            )
        };
        let point = PointData {
            status,
            steps,
            steps_planned: planned,
            started_ms: job.point_started,
            ended_ms: now,
            lat_deg: job.anchor.0,
            lon_deg: job.anchor.1,
            alt_msl_m: alt_msl,
            alt_rel_m: alt_rel,
            index: job.point_index,
            rejected_messages: job.rejected,
            heading_sd_deg: if job.yaw_sd.1 > 0 {
                job.yaw_sd.0 / f64::from(job.yaw_sd.1)
            } else {
                self.cfg.heading_prior_sd_deg
            },
            heading_sd_source: if job.yaw_sd.1 > 0 { "ekf" } else { "prior" },
            heading_test_ratio: job.test_ratio,
            continuous: self.cfg.mode == TurnMode::Continuous,
            heading_anchor: self.heading_anchor,
        };
        self.events.push_back(Event::Point(Box::new(point)));
    }

    fn finish_point(&mut self, now: u64) {
        self.emit_point(now, PointStatus::Complete);
        let more = match &mut self.job {
            Some(job) => {
                job.point_index += 1;
                matches!(&job.trigger, Trigger::Profile(a) if job.point_index < a.len())
            }
            None => false,
        };
        if more {
            self.start_point(now);
        } else {
            self.hand_back(now);
        }
    }

    /// End the job: restore the mode if we changed it (and may), else leave it holding.
    fn hand_back(&mut self, now: u64) {
        let Some(job) = self.job.take() else { return };
        self.phase = Phase::Idle;
        self.pending = None;
        if job.took_control && self.cfg.restore_mode {
            if let Some(prev) = job.previous_mode {
                let name = self.mode_name(prev);
                self.status(Severity::Info, format!("windhover: restoring {name}"));
                self.send(now, Command::SetMode(prev));
                self.restoring = Some((prev, job.mode));
            }
        } else if job.pattern.is_some()
            && self.flavour() == Flavour::Px4
            && self.vehicle.mode == Some(job.mode)
        {
            // Left in OFFBOARD without setpoints, PX4 would fall into its
            // failsafe after COM_OF_LOSS_T; hand it to HOLD instead.
            let hold = FlightMode::measuring(Flavour::Px4);
            self.status(Severity::Info, format!("windhover: {}", self.mode_name(hold)));
            self.send(now, Command::SetMode(hold));
            self.restoring = Some((hold, job.mode));
        }
        self.events.push_back(Event::Finished);
    }

    /// Stop the point. `may_command`: whether a mode restore may still be
    /// sent (false when the pilot took over or the link is gone).
    fn abort(&mut self, now: u64, reason: String, may_command: bool) {
        if self.job.is_none() {
            return;
        }
        // Whatever was queued is no longer wanted.
        self.commands.clear();
        self.pending = None;
        self.status(
            Severity::Warning,
            Marker::Aborted {
                reason: reason.clone(),
            }
            .to_string(),
        );
        // A self-calibration is one whether or not its pattern has begun:
        // aborted while priming or taking control, it ends with its reason
        // and no legs, not as a measurement point.
        let is_pattern = self
            .job
            .as_ref()
            .is_some_and(|j| j.pattern.is_some() || j.trigger == Trigger::SelfCalibrate);
        if is_pattern {
            self.emit_pattern(now, PointStatus::Aborted(reason));
            if may_command {
                // Stop first: a velocity target would otherwise carry the
                // vehicle on (ArduPilot keeps one for 3 s).
                self.stop_here();
            }
        } else {
            // A continuous turn keeps the bins it had filled.
            if let Phase::Spinning(sp) = std::mem::replace(&mut self.phase, Phase::Idle) {
                self.bins_to_steps(now, &sp, false);
            }
            self.emit_point(now, PointStatus::Aborted(reason));
        }
        if may_command {
            self.hand_back(now);
        } else {
            self.job = None;
            self.phase = Phase::Idle;
            self.restoring = None;
            self.events.push_back(Event::Finished);
        }
    }
}

fn describe(c: &Command) -> String {
    match c {
        Command::SetMode(m) => format!("mode change ({})", m.0),
        Command::Yaw { heading_deg, .. } => format!("yaw to {heading_deg:.1}"),
        Command::GoTo { alt_rel_m, .. } => format!("go to {alt_rel_m:.0} m"),
        Command::Velocity { vn_mps, ve_mps, .. } => format!("velocity {vn_mps:.1} N {ve_mps:.1} E"),
    }
}

/// The self-calibration pattern (see `pattern`): legs at set ground
/// velocities, setpoints streamed on the vehicle's clock, the limits
/// checked on every position report.
impl Manoeuvre {
    fn start_pattern(&mut self, now: u64) {
        let Some((_, p)) = self.vehicle.position else {
            self.abort(now, "no position to centre the pattern on".into(), true);
            return;
        };
        let legs = pattern::plan(&self.cfg.pattern);
        let secs = pattern::duration_s(&self.cfg.pattern);
        let n = legs.len();
        if let Some(job) = &mut self.job {
            job.point_started = now;
            job.anchor = (p.lat_deg, p.lon_deg);
            job.pattern = Some(PatternRun {
                legs,
                speeds: self.cfg.pattern.speeds_mps.clone(),
                centre: (p.lat_deg, p.lon_deg),
                alt_rel: p.alt_rel_m,
                segments: Vec::new(),
                segment_drift: Vec::new(),
                max_radius: 0.0,
                max_tilt: 0.0,
                spin_from: (now, self.vehicle.attitude.map_or(0.0, |(_, a)| a.yaw_deg)),
                legs_ended: None,
            });
        }
        self.status(
            Severity::Info,
            format!("windhover: self-cal pattern, {n} legs, {secs:.0} s"),
        );
        self.phase = Phase::Pattern {
            leg: 0,
            since: now,
            acc: Box::default(),
        };
        self.stream_setpoint(now);
    }

    /// What the pattern wants now, as a velocity setpoint.
    fn pattern_setpoint(&self, now: u64) -> Option<Command> {
        let job = self.job.as_ref()?;
        let heading_now = self.vehicle.attitude.map_or(0.0, |(_, a)| a.yaw_deg);
        let hold = |heading_deg| Command::Velocity {
            vn_mps: 0.0,
            ve_mps: 0.0,
            vd_mps: 0.0,
            heading_deg,
        };
        let run = job.pattern.as_ref();
        let vd = match (run, self.vehicle.position) {
            (Some(r), Some((_, p))) => pattern::height_hold_vd(p.alt_rel_m, r.alt_rel),
            _ => 0.0,
        };
        match (&self.phase, run) {
            (Phase::Priming { .. } | Phase::TakingControl { .. }, _)
                if matches!(job.trigger, Trigger::SelfCalibrate) && self.flavour() == Flavour::Px4 =>
            {
                Some(hold(heading_now))
            }
            (Phase::Pattern { leg, .. }, Some(r)) => {
                let l = r.legs.get(*leg)?;
                let spin = self.cfg.pattern.spin_dps();
                let heading_deg = if spin > 0.0 {
                    let secs = now.saturating_sub(r.spin_from.0) as f64 / 1000.0;
                    (r.spin_from.1 + spin * secs).rem_euclid(360.0)
                } else {
                    l.heading_deg
                };
                Some(Command::Velocity {
                    vn_mps: l.vn_mps,
                    ve_mps: l.ve_mps,
                    vd_mps: vd,
                    heading_deg,
                })
            }
            (Phase::Returning { .. }, Some(r)) => {
                let (_, p) = self.vehicle.position?;
                let off = pattern::offset_ne_m(r.centre, (p.lat_deg, p.lon_deg));
                let (vn, ve) = pattern::return_velocity(off);
                let heading = if self.cfg.pattern.spin {
                    heading_now
                } else {
                    r.legs.last().map_or(heading_now, |l| l.heading_deg)
                };
                Some(Command::Velocity {
                    vn_mps: vn,
                    ve_mps: ve,
                    vd_mps: vd,
                    heading_deg: heading,
                })
            }
            _ => None,
        }
    }

    /// Refresh the setpoint when its period has passed (or a leg began).
    fn stream_setpoint(&mut self, now: u64) {
        let period = Self::ms(self.cfg.pattern.setpoint_period_s);
        let Some(job) = &self.job else { return };
        if !matches!(job.trigger, Trigger::SelfCalibrate) || !self.link_up {
            return;
        }
        if job.last_setpoint.is_some_and(|t| now.saturating_sub(t) < period) {
            return;
        }
        let Some(Command::Velocity {
            vn_mps,
            ve_mps,
            vd_mps,
            heading_deg,
        }) = self.pattern_setpoint(now)
        else {
            return;
        };
        // Near the tilt limit a step that would lean the vehicle further
        // goes slower (`pattern::ramp_full_rate`); the tilt is read from the
        // latest ATTITUDE.
        let tilt_ne = self.vehicle.attitude.map_or([f64::NAN; 2], |(_, a)| {
            tilt_vector_ne(a.roll_deg, a.pitch_deg, a.yaw_deg)
        });
        let max_tilt = self.cfg.safety.max_tilt_deg;
        let Some(job) = &mut self.job else { return };
        // Velocity steps ramped: a leg reversing at 5 m/s asked as a step
        // tilts the vehicle to its limit (PX4's OFFBOARD passes velocity
        // setpoints to its controller unshaped).
        let dt = job.last_setpoint.map_or(self.cfg.pattern.setpoint_period_s, |t| {
            (now.saturating_sub(t) as f64 / 1000.0).min(1.0)
        });
        let (dn, de) = (vn_mps - job.sp_vel.0, ve_mps - job.sp_vel.1);
        let d = dn.hypot(de);
        let rate = if pattern::ramp_full_rate(tilt_ne, (dn, de), max_tilt) {
            pattern::RAMP_MPS2
        } else {
            pattern::RAMP_NEAR_LIMIT_MPS2
        };
        let step = rate * dt;
        job.sp_vel = if d <= step {
            (vn_mps, ve_mps)
        } else {
            (job.sp_vel.0 + dn / d * step, job.sp_vel.1 + de / d * step)
        };
        job.last_setpoint = Some(now);
        self.commands.push_back(Command::Velocity {
            vn_mps: job.sp_vel.0,
            ve_mps: job.sp_vel.1,
            vd_mps,
            heading_deg,
        });
    }

    /// How long into the current pattern leg its averaging starts, ms.
    fn leg_settle_ms(&self) -> u64 {
        let leg = match &self.phase {
            Phase::Pattern { leg, .. } => *leg,
            _ => 0,
        };
        let legs = self
            .job
            .as_ref()
            .and_then(|j| j.pattern.as_ref())
            .map(|r| &r.legs);
        let settle = legs
            .and_then(|l| l.get(leg))
            .map_or(self.cfg.pattern.leg_settle_s, |l| l.settle_s);
        Self::ms(settle)
    }

    fn on_pattern_position(&mut self, now: u64, p: &Position) {
        let lim = self.cfg.pattern.clone();
        let s = self.cfg.safety.clone();
        let flying = matches!(self.phase, Phase::Pattern { .. } | Phase::Returning { .. });
        if let Some(acc) = self.settled_leg(now) {
            acc.position(now, p);
        }
        let Some(run) = self.job.as_mut().and_then(|j| j.pattern.as_mut()) else {
            return;
        };
        let off = pattern::offset_ne_m(run.centre, (p.lat_deg, p.lon_deg));
        let r = off.0.hypot(off.1);
        run.max_radius = run.max_radius.max(r);
        let height_err = p.alt_rel_m - run.alt_rel;
        let vel = (p.vel_ned_mps[0], p.vel_ned_mps[1]);
        let speed = vel.0.hypot(vel.1);
        let stop_at = pattern::stopping_distance_m(off, vel);
        if p.alt_rel_m < s.min_alt_m - 1.0 || p.alt_rel_m > s.max_alt_m + 1.0 {
            self.abort(now, format!("height {:.1} m outside limits", p.alt_rel_m), true);
        } else if !flying {
        } else if r > lim.max_radius_m {
            self.abort(now, format!("{r:.0} m from the start > max_radius_m"), true);
        } else if stop_at > lim.max_radius_m && stop_at > r {
            self.abort(now, format!("would stop {stop_at:.0} m out > max_radius_m"), true);
        } else if speed > lim.max_ground_speed_mps + 2.0 {
            self.abort(
                now,
                format!("ground speed {speed:.1} m/s > max_ground_speed_mps"),
                true,
            );
        } else if height_err.abs() > lim.max_height_error_m {
            self.abort(
                now,
                format!("height off by {height_err:+.1} m > max_height_error_m"),
                true,
            );
        }
    }

    fn tick_pattern(&mut self, now: u64, leg: usize, since: u64, acc: &LegAccumulator) {
        let n = self.cfg.motor_count;
        let Some(job) = self.job.as_mut() else { return };
        // A fresh setpoint goes out at once for the next leg.
        let last_setpoint = &mut job.last_setpoint;
        let Some(run) = job.pattern.as_mut() else { return };
        let Some(l) = run.legs.get(leg).copied() else {
            return;
        };
        if now.saturating_sub(since) < Self::ms(l.secs) {
            return;
        }
        let spun = self.cfg.pattern.spin;
        let Some(seg) = acc.segment(now, n, spun) else {
            let reason = format!(
                "pattern leg {}: too little attitude or position to average",
                leg + 1
            );
            self.abort(now, reason, true);
            return;
        };
        // The first hover: its lean says how much wind there is, and so
        // how fast the legs may go (`pattern::adapted_speeds`).
        let cfg = &self.cfg.pattern;
        let adapted = match cfg.hover_drag {
            Some(drag) if leg == 0 && run.segments.is_empty() => {
                // The lean's size is all that counts, and a turned
                // segment has no heading of its own: any will do.
                let [tn, te] = tilt_vector_ne(seg.roll_deg, seg.pitch_deg, 0.0);
                let wind = drag.air_speed(tn.hypot(te));
                let speeds = pattern::adapted_speeds(cfg, wind, self.cfg.safety.max_tilt_deg);
                (speeds != run.speeds).then_some((wind, speeds))
            }
            _ => None,
        };
        let note = adapted.map(|(wind, speeds)| {
            run.legs = pattern::plan(&PatternConfig {
                speeds_mps: speeds.clone(),
                ..cfg.clone()
            });
            let note = format!(
                "windhover: hover wind ~{wind:.1} m/s: legs at {} m/s",
                pattern::speeds_text(&speeds)
            );
            run.speeds = speeds;
            note
        });
        run.segments.push(seg);
        run.segment_drift.push(acc.drift());
        let total = run.legs.len();
        if leg + 1 >= total {
            run.legs_ended = Some(now);
        }
        *last_setpoint = None;
        if let Some(note) = note {
            self.status(Severity::Info, note);
        }
        if leg + 1 < total {
            if (leg + 1) % 4 == 0 {
                self.status(Severity::Info, format!("windhover: leg {}/{total} done", leg + 1));
            }
            self.phase = Phase::Pattern {
                leg: leg + 1,
                since: now,
                acc: Box::default(),
            };
        } else {
            self.status(Severity::Info, "windhover: pattern flown, returning".into());
            self.phase = Phase::Returning { since: now };
        }
        self.stream_setpoint(now);
    }

    fn tick_return(&mut self, now: u64, since: u64) {
        let Some(run) = self.job.as_ref().and_then(|j| j.pattern.as_ref()) else {
            return;
        };
        let Some((_, p)) = self.vehicle.position else {
            return;
        };
        let off = pattern::offset_ne_m(run.centre, (p.lat_deg, p.lon_deg));
        let speed = p.vel_ned_mps[0].hypot(p.vel_ned_mps[1]);
        let back = off.0.hypot(off.1) < 1.5 && speed < 0.5;
        let timed_out = now.saturating_sub(since) > Self::ms(self.cfg.pattern.return_timeout_s);
        if !(back || timed_out) {
            return;
        }
        if timed_out {
            let d = off.0.hypot(off.1);
            self.status(
                Severity::Warning,
                format!("windhover: {d:.0} m short of the start"),
            );
        }
        self.stop_here();
        self.emit_pattern(now, PointStatus::Complete);
        self.hand_back(now);
    }

    /// A zero-velocity setpoint at the current heading: stop where we are.
    fn stop_here(&mut self) {
        let heading = self.vehicle.attitude.map_or(0.0, |(_, a)| a.yaw_deg);
        self.commands.push_back(Command::Velocity {
            vn_mps: 0.0,
            ve_mps: 0.0,
            vd_mps: 0.0,
            heading_deg: heading,
        });
    }

    fn emit_pattern(&mut self, now: u64, status: PointStatus) {
        let Some(job) = &mut self.job else { return };
        let Some(run) = &mut job.pattern else {
            // Ended before its first leg: nothing flown, the reason kept.
            let data = PatternData {
                status,
                segments: Vec::new(),
                heading_anchor: None,
                legs_planned: pattern::plan(&self.cfg.pattern).len(),
                speeds_mps: self.cfg.pattern.speeds_mps.clone(),
                started_ms: job.point_started,
                ended_ms: now,
                legs_ended_ms: now,
                centre: job.anchor,
                alt_rel_m: self.vehicle.position.map_or(f64::NAN, |(_, p)| p.alt_rel_m),
                max_radius_m: 0.0,
                max_tilt_deg: 0.0,
            };
            self.events.push_back(Event::Pattern(Box::new(data)));
            return;
        };
        // Every leg's heading referred to the pattern's end through the
        // gyros: the compass correction the fit finds is then the one that
        // holds at the end, whatever the autopilot's heading did in between
        // (PX4 SIH's EKF moved its heading by several degrees during one).
        let anchor = self.yaw_track.current();
        let mut segments = std::mem::take(&mut run.segments);
        for (s, d) in segments.iter_mut().zip(&run.segment_drift) {
            if let Some((moved, _)) = anchor.zip(*d).and_then(|(a, d)| d.since(&a)) {
                if s.is_turned() {
                    // The turn's mean tilt vector turns with the frame.
                    let [n, e] = tilt_vector_ne(s.roll_deg, s.pitch_deg, -moved);
                    (s.roll_deg, s.pitch_deg) = crate::estimator::direction::attitude_of_tilt(n, e, 0.0);
                } else {
                    s.heading_deg = wrap_360(s.heading_deg - moved);
                }
            }
        }
        let data = PatternData {
            status,
            segments,
            heading_anchor: anchor,
            legs_planned: run.legs.len(),
            speeds_mps: run.speeds.clone(),
            started_ms: job.point_started,
            ended_ms: now,
            legs_ended_ms: run.legs_ended.unwrap_or(now),
            centre: run.centre,
            alt_rel_m: run.alt_rel,
            max_radius_m: run.max_radius,
            max_tilt_deg: run.max_tilt,
        };
        self.events.push_back(Event::Pattern(Box::new(data)));
    }
}

pub use crate::estimator::circular::heading_bin;

/// The continuous turn (`TurnMode::Continuous`).
impl Manoeuvre {
    /// The pattern leg's accumulator once the leg has settled (its
    /// averaged part), the pattern's counterpart of [`Self::sampling`].
    fn settled_leg(&mut self, now: u64) -> Option<&mut LegAccumulator> {
        let settle = self.leg_settle_ms();
        match &mut self.phase {
            Phase::Pattern { since, acc, .. } if now.saturating_sub(*since) >= settle => Some(acc.as_mut()),
            _ => None,
        }
    }

    /// Where samples go now: the dwell's accumulator, or the current
    /// heading bin of a continuous turn while its rate is steady and the
    /// vehicle within `max_drift_m`.
    fn sampling(&mut self) -> Option<&mut Accumulator> {
        match &mut self.phase {
            Phase::Turning {
                stage: Stage::Dwell { acc, .. },
                ..
            } => Some(acc),
            Phase::Spinning(sp) if sp.sampling && self.drifted_since.is_none() => sp.bins.get_mut(sp.bin),
            _ => None,
        }
    }

    /// The bin of a heading: bin i is centred on the stepped turn's step i.
    fn bin_of(&self, yaw_deg: f64) -> usize {
        heading_bin(yaw_deg, self.cfg.first_heading_deg, self.cfg.steps)
    }

    /// Keep the turn going: aim 120 deg ahead, so the autopilot never
    /// slows for a target (ArduCopter CONDITION_YAW slews at the rate asked;
    /// PX4's HOLD at its MPC_YAWRAUTO_MAX).
    fn command_spin(&mut self, now: u64, yaw_deg: f64) {
        let Phase::Spinning(sp) = &mut self.phase else {
            return;
        };
        let dir = if sp.clockwise { 1.0 } else { -1.0 };
        sp.target_deg = (yaw_deg + dir * 120.0).rem_euclid(360.0);
        let cmd = Command::Yaw {
            heading_deg: sp.target_deg,
            rate_dps: self.cfg.yaw_rate_dps,
            clockwise: sp.clockwise,
        };
        self.send(now, cmd);
    }

    /// An ATTITUDE during a continuous turn: steady or not, which bin, how
    /// far swept; re-aim, reverse or finish.
    fn spin_observe(&mut self, now: u64, a: &Attitude) {
        let rate = self.cfg.yaw_rate_dps;
        let turns = self.cfg.turns;
        let alternate = self.cfg.alternate;
        let bin = self.bin_of(a.yaw_deg);
        let Phase::Spinning(sp) = &mut self.phase else {
            return;
        };
        let dir = if sp.clockwise { 1.0 } else { -1.0 };
        // Steady: turning the right way at half to twice the rate asked
        // (PX4 turns at its own MPC_YAWRAUTO_MAX, whatever is asked).
        let r = dir * a.rates_dps[2];
        let steady = r >= 0.5 * rate && r <= 2.0 * rate;
        if steady {
            if let Some(last) = sp.last_yaw {
                sp.swept_deg += (dir * wrap_180(a.yaw_deg - last)).max(0.0);
            }
            sp.last_yaw = Some(a.yaw_deg);
        } else {
            sp.last_yaw = None;
        }
        sp.sampling = steady;
        sp.bin = bin;
        let ahead = dir * wrap_180(sp.target_deg - a.yaw_deg);
        if sp.swept_deg >= 360.0 {
            sp.turn += 1;
            if sp.turn >= turns && !self.wants_another_turn(now) {
                self.finish_spin(now, a.yaw_deg);
                return;
            }
            let Phase::Spinning(sp) = &mut self.phase else {
                return;
            };
            if alternate {
                sp.clockwise = !sp.clockwise;
            }
            sp.swept_deg = 0.0;
            sp.last_yaw = None;
            sp.sampling = false;
            sp.since = now;
            let k = sp.turn;
            self.status(Severity::Info, format!("windhover: turn {k}/{turns} done"));
            self.command_spin(now, a.yaw_deg);
        } else if ahead < 60.0 && self.pending.as_ref().is_none_or(|p| p.acked) {
            self.command_spin(now, a.yaw_deg);
        }
    }

    /// `target_speed_se_mps`: whether the bins so far leave the speed less
    /// sure than asked, and another turn is allowed.
    fn wants_another_turn(&mut self, now: u64) -> bool {
        let (Some(target), Some(check)) = (self.cfg.target_speed_se_mps, &self.precision) else {
            return false;
        };
        let Phase::Spinning(sp) = &self.phase else {
            return false;
        };
        if sp.turn >= self.cfg.max_turns {
            return false;
        }
        let steps: Vec<CollectedStep> = sp
            .bins
            .iter()
            .enumerate()
            .map(|(i, acc)| self.collected(acc.last_attitude_ms().unwrap_or(now), i, acc))
            .collect();
        match (check.0)(&steps) {
            Some(se) if se <= target => false,
            se => {
                let k = sp.turn + 1;
                let se = se.map_or("none".into(), |s| format!("{s:.2}"));
                self.status(
                    Severity::Info,
                    format!("windhover: speed se {se} > {target:.2}, turn {k}"),
                );
                true
            }
        }
    }

    /// The turns are done: stop where the vehicle is and evaluate the bins
    /// as the steps of a point.
    fn finish_spin(&mut self, now: u64, yaw_deg: f64) {
        let Phase::Spinning(sp) = std::mem::replace(&mut self.phase, Phase::Idle) else {
            return;
        };
        // Stop the turn: the heading it is at, the short way.
        self.send(
            now,
            Command::Yaw {
                heading_deg: yaw_deg,
                rate_dps: self.cfg.yaw_rate_dps,
                clockwise: false,
            },
        );
        self.bins_to_steps(now, &sp, true);
        self.pending = None;
        self.finish_point(now);
    }

    /// The bins as the point's steps (`all`: empty ones too, as NaN steps
    /// the evaluation reports; else only those with samples).
    fn bins_to_steps(&mut self, now: u64, sp: &Spin, all: bool) {
        for (i, acc) in sp.bins.iter().enumerate() {
            if !all && acc.attitude_count() == 0 {
                continue;
            }
            // Each bin's ESC data is judged fresh against its own samples.
            let at = acc.last_attitude_ms().unwrap_or(now);
            self.finish_step(at, i, acc);
        }
    }
}
