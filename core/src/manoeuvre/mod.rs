//! The measurement manoeuvre: a pure state machine.
//!
//! Inputs are `handle_*(now_ms, ..)` with `now_ms` the vehicle's own clock
//! (time_boot_ms), so it runs unchanged against a simulator faster than real
//! time; outputs are `poll_command()` (what to send the autopilot),
//! `poll_event()` (status texts and finished points) and `poll_timeout()`
//! (when to tick next). No I/O, no clock reads, no MAVLink structs:
//! `telemetry` and `flavour` translate.
//!
//! This facade owns which job runs (`Activity`: a stepped turn, a
//! continuous spin, or the self-calibration pattern) and the rules every
//! job obeys: the pilot always wins (a mode change it did not ask for
//! stops all commanding at once, for good, until a new trigger); it never
//! arms or takes off; on link loss it stops commanding; a command refused
//! or unanswered is retried a bounded number of times, then the job is
//! aborted with the reason. Each job lives in its own file.

use std::collections::VecDeque;

use crate::input::{Attitude, Flavour, FlightMode, Position, Telemetry};
use crate::marker::Marker;
use crate::pattern::{self, LegAccumulator};
use crate::steps::StepAccumulator as Accumulator;
use crate::turbulence::{AttitudeAt, Series, SpecificForceAt, VelocityAt};
use crate::yaw_track::{YawDrift, YawTrack};

mod command;
mod config;
mod control;
mod events;
mod pattern_run;
mod profile;
mod routing;
mod spin;
mod stepped;

pub use crate::estimator::circular::heading_bin;
pub use crate::status::{AbortReason, Status};
pub use crate::steps::CollectedStep;
pub use command::{Command, Timer};
pub use config::{passes_fit, ConfigProblem, ManoeuvreConfig, Safety, TurnMode};
pub use events::{Event, PointData, PrecisionCheck, PrecisionFn, Rejection, Severity, Trigger};

use command::Pending;
use pattern_run::{SelfCal, Setpoints};
use spin::Spin;
use stepped::Stage;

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

/// Where the running job stands. Control hand-over and the profile's climb
/// are shared by the jobs; the rest belongs to one job each.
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
    /// A stepped turn's step `step` (`stepped`).
    Turning {
        step: usize,
        stage: Stage,
    },
    /// Turning continuously (`spin`).
    Spinning(Box<Spin>),
    /// Flying pattern leg `leg`, begun at `since` (`pattern_run`).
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

/// Which job runs: the one answer to "is this the self-calibration?",
/// fixed when the trigger is taken. The pattern's own state lives here,
/// from its setpoints streamed before control is taken to the legs flown.
#[derive(Debug, Clone)]
enum Activity {
    /// The paper's stepped turn, at one point or each point of a profile.
    Stepped,
    /// A continuous turn, its samples binned into the steps' headings.
    Spin,
    /// The self-calibration pattern.
    Pattern(Box<SelfCal>),
}

#[derive(Debug, Clone)]
struct Job {
    trigger: Trigger,
    activity: Activity,
    /// The mode the job flies in.
    mode: FlightMode,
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
    /// The turn's raw attitude and velocity, for its turbulence.
    series: Series,
}

impl Job {
    fn is_pattern(&self) -> bool {
        matches!(self.activity, Activity::Pattern(_))
    }
}

/// The manoeuvre.
#[derive(Debug)]
pub struct Manoeuvre {
    cfg: ManoeuvreConfig,
    vehicle: Vehicle,
    phase: Phase,
    job: Option<Job>,
    /// The command awaiting its answer (`command`).
    pending: Option<Pending>,
    /// A mode restore in flight: (the mode asked for, the mode we flew in).
    restoring: Option<(FlightMode, FlightMode)>,
    commands: VecDeque<Command>,
    events: VecDeque<Event>,
    link_up: bool,
    /// Since when the vehicle has been beyond `max_drift_m` during a turn.
    drifted_since: Option<u64>,
    /// The vehicle time of the last tick, ms.
    last_tick: u64,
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

const POSITION_FRESH_MS: u64 = 3000;

/// The ATTITUDE rate the daemon asks for unless a link's budget lowers it.
const DEFAULT_ATTITUDE_HZ: f64 = 25.0;

impl Manoeuvre {
    /// A new, idle manoeuvre. Its configuration is judged when a job is
    /// triggered ([`ManoeuvreConfig::check`]).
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
            last_tick: 0,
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
    /// to collect its samples (see `stepped::THIN_SHARE`).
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

    /// A request to measure. Err says why not (for COMMAND_ACK and STATUSTEXT).
    pub fn handle_trigger(&mut self, now: u64, trigger: Trigger) -> Result<(), Rejection> {
        if self.job.is_some() {
            return Err(Rejection::Temporarily("a measurement is already running".into()));
        }
        self.cfg
            .check()
            .map_err(|e| Rejection::Denied(format!("manoeuvre config: {e}")))?;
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
        let activity = match (&trigger, self.cfg.mode) {
            (Trigger::SelfCalibrate, _) => Activity::Pattern(Box::new(SelfCal {
                setpoints: Setpoints::default(),
                run: None,
            })),
            (_, TurnMode::Steps) => Activity::Stepped,
            (_, TurnMode::Continuous) => Activity::Spin,
        };
        let is_pattern = matches!(activity, Activity::Pattern(_));
        self.job = Some(Job {
            mode: measuring,
            activity,
            trigger,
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
            series: Series::default(),
        });
        self.restoring = None;
        self.drifted_since = None;
        if took_control {
            self.status(
                Severity::Info,
                format!("windhover: taking control ({})", self.mode_name(measuring)),
            );
            if is_pattern && flavour == Flavour::Px4 {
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
            self.abort(now, AbortReason::Shutdown, true);
        }
    }

    /// The operator called the job off (the RC switch moved back): stop at
    /// once and hand the vehicle back as after a finished point.
    pub fn handle_cancel(&mut self, now: u64, reason: &str) {
        if self.job.is_some() {
            self.abort(now, AbortReason::Cancelled(reason.to_string()), true);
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
            self.abort(now, AbortReason::LinkLost, false);
        }
    }

    /// The telemetry the measurement needs stopped while the link is up
    /// (HEARTBEATs still come): abort and hand back.
    pub fn handle_stale(&mut self, now: u64, what: &str) {
        if self.job.is_some() {
            self.abort(now, AbortReason::Stale(what.to_string()), true);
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
                    self.abort(now, AbortReason::Disarmed, false);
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
                if let Some(series) = self.turn_series() {
                    series.attitude.push(AttitudeAt {
                        t_s: now as f64 / 1000.0,
                        roll_deg: a.roll_deg,
                        pitch_deg: a.pitch_deg,
                        heading_deg: a.yaw_deg,
                    });
                }
                if self.job.is_some() {
                    let tilt = a.roll_deg.abs().max(a.pitch_deg.abs());
                    if let Some(run) = self.pattern_run_mut() {
                        if tilt.is_finite() {
                            run.max_tilt = run.max_tilt.max(tilt);
                        }
                    }
                    if tilt > self.cfg.safety.max_tilt_deg {
                        self.abort(now, AbortReason::Tilt(tilt), true);
                    }
                }
            }
            Telemetry::Imu(f) => {
                if let Some(series) = self.turn_series() {
                    series.specific_force.push(SpecificForceAt {
                        t_s: now as f64 / 1000.0,
                        forward_mps2: f.body_mps2[0],
                        right_mps2: f.body_mps2[1],
                    });
                }
                // An accelerometer report only feeds the series: the
                // turn's timers advance on the messages they always did,
                // so every step collects the same samples with or
                // without SCALED_IMU.
                return;
            }
            Telemetry::Position(p) => {
                self.vehicle.position = Some((now, *p));
                if let Some(series) = self.turn_series() {
                    series.velocity.push(VelocityAt {
                        t_s: now as f64 / 1000.0,
                        vn_mps: p.vel_ned_mps[0],
                        ve_mps: p.vel_ned_mps[1],
                    });
                }
                if self.pattern_run().is_some() {
                    self.on_pattern_position(now, p);
                } else {
                    self.on_point_position(now, p);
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
            Telemetry::Esc(readings) => {
                let n = self.cfg.motor_count;
                if let Some(acc) = self.sampling() {
                    acc.esc(now, readings, n);
                }
            }
            Telemetry::Servo(pwm) => {
                let n = self.cfg.motor_count;
                if let Some(acc) = self.sampling() {
                    acc.servo(pwm, n);
                }
            }
            Telemetry::Battery { remaining_pct } => {
                self.vehicle.battery_pct = Some(*remaining_pct);
                if self.job.is_some() && *remaining_pct < self.cfg.safety.min_battery_pct {
                    self.abort(now, AbortReason::Battery(*remaining_pct), true);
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

    /// Time passes (vehicle clock): resends, timeouts, stage changes.
    pub fn tick(&mut self, now: u64) {
        self.last_tick = self.last_tick.max(now);
        self.tick_pending(now);
        if self.job.is_none() {
            return;
        }
        self.stream_setpoint(now);
        match self.phase.clone() {
            Phase::Idle => {}
            Phase::Priming { since } => self.tick_priming(now, since),
            Phase::TakingControl { since } => self.tick_taking_control(now, since),
            Phase::Climbing { since, target_rel } => self.tick_climb(now, since, target_rel),
            Phase::Turning { step, stage } => self.tick_turn(now, step, stage),
            Phase::Spinning(sp) => self.tick_spin(now, &sp),
            Phase::Pattern { leg, since, acc } => self.tick_pattern(now, leg, since, &acc),
            Phase::Returning { since } => self.tick_return(now, since),
        }
    }

    /// Stop the job. `may_command`: whether a mode restore may still be
    /// sent (false when the pilot took over or the link is gone).
    fn abort(&mut self, now: u64, reason: AbortReason, may_command: bool) {
        let Some(job) = &self.job else { return };
        let is_pattern = job.is_pattern();
        // Whatever was queued is no longer wanted.
        self.commands.clear();
        self.pending = None;
        self.status(
            Severity::Warning,
            Marker::Aborted {
                reason: reason.to_string(),
            }
            .to_string(),
        );
        // A self-calibration is one whether or not its pattern has begun:
        // aborted while priming or taking control, it ends with its reason
        // and no legs, not as a measurement point.
        if is_pattern {
            self.emit_pattern(now, Status::Aborted(reason));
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
            self.emit_point(now, Status::Aborted(reason));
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
