//! The command slot: what the manoeuvre asks of the autopilot, the one
//! command awaiting its answer, its resends with backoff, and the answer
//! inferred from what the vehicle does when a lossy link loses the ACK.
//! Also the manoeuvre's timers, listed in one place (`Timer`,
//! `Manoeuvre::timers`), so a reader sees every deadline together.

use super::{AbortReason, Manoeuvre, Phase, Severity, Stage};
use crate::estimator::circular::wrap_180;
use crate::input::{AckResult, AckedCommand, Flavour, FlightMode};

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
    /// The command a COMMAND_ACK to this one names (None: no ACK
    /// comes, as for ArduPilot's SET_POSITION_TARGET_GLOBAL_INT).
    pub fn ack_id(&self, f: Flavour) -> Option<AckedCommand> {
        match (self, f) {
            (Command::SetMode(_), _) => Some(AckedCommand::SetMode),
            (Command::Yaw { .. }, Flavour::ArduPilot) => Some(AckedCommand::ConditionYaw),
            (Command::Yaw { .. }, Flavour::Px4) => Some(AckedCommand::Reposition),
            (Command::GoTo { .. }, Flavour::ArduPilot) => None,
            (Command::GoTo { .. }, Flavour::Px4) => Some(AckedCommand::Reposition),
            (Command::Velocity { .. }, _) => None,
        }
    }
}

/// The command awaiting its answer.
#[derive(Debug, Clone)]
pub(super) struct Pending {
    pub(super) command: Command,
    ack_id: Option<AckedCommand>,
    pub(super) sent_at: u64,
    attempts: u32,
    pub(super) acked: bool,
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

/// Resends of a command whose phase has a deadline of its own (a step's,
/// a climb's, taking control's): that deadline ends it with its own
/// reason first, so this only bounds the traffic.
const MAX_RESENDS: u32 = 30;

/// How long PX4 is fed setpoints before OFFBOARD is asked for, ms.
pub(super) const PRIMING_MS: u64 = 500;

/// Seconds as whole milliseconds of the vehicle's clock.
pub(super) fn ms(s: f64) -> u64 {
    (s.max(0.0) * 1000.0).round() as u64
}

/// A command as the status texts name it.
pub(super) fn describe(c: &Command) -> String {
    match c {
        Command::SetMode(m) => format!("mode change ({})", m.0),
        Command::Yaw { heading_deg, .. } => format!("yaw to {heading_deg:.1}"),
        Command::GoTo { alt_rel_m, .. } => format!("go to {alt_rel_m:.0} m"),
        Command::Velocity { vn_mps, ve_mps, .. } => format!("velocity {vn_mps:.1} N {ve_mps:.1} E"),
    }
}

/// Every deadline the manoeuvre keeps. Each is the first vehicle time (ms)
/// at which `tick` acts on it with no new telemetry; `Manoeuvre::timers`
/// lists those that are running.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timer {
    /// PX4: setpoints have streamed long enough to ask for OFFBOARD.
    Priming,
    /// The mode asked for has not shown in HEARTBEAT: abort.
    TakingControl,
    /// A profile height not reached: abort.
    Climb,
    /// A step's heading not reached or never steady: abort.
    Step,
    /// A step has stood still long enough: its dwell begins.
    Settle,
    /// A dwell's nominal end (a dwell the link thins runs on to its limit).
    Dwell,
    /// The longest a thinned dwell runs on.
    DwellLimit,
    /// A continuous turn never steady: abort.
    Spin,
    /// A pattern leg's end.
    Leg,
    /// The pattern's return to its start gives up.
    Return,
    /// Out beyond `max_drift_m` for a step's timeout: abort (checked on
    /// the next position report).
    Drift,
    /// The command awaiting its answer is sent again.
    Resend,
    /// The next velocity setpoint of the pattern goes out.
    Setpoint,
}

impl Manoeuvre {
    /// Queue `command` and make it the one awaiting its answer.
    pub(super) fn send(&mut self, now: u64, command: Command) {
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

    /// The pending command is answered, or there is none.
    pub(super) fn answered(&self) -> bool {
        self.pending.as_ref().is_none_or(|p| p.acked)
    }

    pub(super) fn on_ack(&mut self, now: u64, command: AckedCommand, result: AckResult) {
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
                    let attempts = self.cfg.max_attempts;
                    let why = why.to_string();
                    self.abort(
                        now,
                        AbortReason::Refused {
                            command: what,
                            why,
                            attempts,
                        },
                        true,
                    );
                } else {
                    p.sent_at = 0;
                }
            }
        }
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

    /// How long the pending command waits for its answer before it is sent
    /// again, ms. The first three sends are one ACK timeout apart (a lossy
    /// link loses several in a row often enough), then each waits half a
    /// timeout longer, up to twice the timeout, so a link that carries
    /// nothing is not flooded.
    fn resend_wait_ms(&self, p: &Pending) -> u64 {
        let grown = f64::from(p.attempts.saturating_sub(3));
        ms(self.cfg.ack_timeout_s * (1.0 + 0.5 * grown).min(2.0))
    }

    pub(super) fn tick_pending(&mut self, now: u64) {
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
        let wait = self.resend_wait_ms(p);
        let Some(p) = &mut self.pending else { return };
        if now.saturating_sub(p.sent_at) < wait {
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
            let reason = AbortReason::NoAnswer {
                command: what,
                attempts: limit,
            };
            self.abort(now, reason, true);
            return;
        }
        p.attempts += 1;
        p.sent_at = now;
        self.commands.push_back(p.command.clone());
    }

    /// The longest taking control may take, ms: as long as a step may, and
    /// time for a resend or two to get through a lossy link and HEARTBEAT
    /// to show the mode.
    pub(super) fn taking_control_ms(&self) -> u64 {
        (ms(self.cfg.ack_timeout_s) * u64::from(self.cfg.max_attempts + 1)).max(ms(self.cfg.step_timeout_s))
    }

    /// The longest a continuous turn may go unsteady, ms: a full turn takes
    /// 360 / rate; three are allowed, plus a step's timeout.
    pub(super) fn spin_limit_ms(&self) -> u64 {
        ms(3.0 * 360.0 / self.cfg.yaw_rate_dps + self.cfg.step_timeout_s)
    }

    /// The running timers with the vehicle time (ms) each is due at. A
    /// deadline checked as "more than T after" is due one millisecond
    /// after T; one checked as "T or more after" at T.
    pub fn timers(&self) -> Vec<(Timer, u64)> {
        let mut out = Vec::new();
        if let Some(p) = self.pending.as_ref().filter(|p| !p.acked) {
            out.push((Timer::Resend, p.sent_at + self.resend_wait_ms(p)));
        }
        if let Some(t) = self.drifted_since {
            out.push((Timer::Drift, t + ms(self.cfg.step_timeout_s) + 1));
        }
        if let Some(t) = self.setpoints().and_then(|s| s.last) {
            out.push((Timer::Setpoint, t + ms(self.cfg.pattern.setpoint_period_s)));
        }
        if self.job.is_none() {
            return out;
        }
        let step_ms = ms(self.cfg.step_timeout_s);
        match &self.phase {
            Phase::Idle => {}
            Phase::Priming { since } => out.push((Timer::Priming, since + PRIMING_MS)),
            Phase::TakingControl { since } => {
                out.push((Timer::TakingControl, since + self.taking_control_ms() + 1))
            }
            Phase::Climbing { since, .. } => {
                out.push((Timer::Climb, since + ms(self.cfg.climb_timeout_s) + 1))
            }
            Phase::Turning { stage, .. } => match stage {
                Stage::Approach { since } => out.push((Timer::Step, since + step_ms + 1)),
                Stage::Settle { since, approach, .. } => {
                    out.push((Timer::Step, approach + step_ms + 1));
                    out.push((Timer::Settle, since + ms(self.cfg.settle_s)));
                }
                Stage::Dwell { since, .. } => {
                    let dwell = ms(self.cfg.dwell_s);
                    out.push((Timer::Dwell, since + dwell));
                    out.push((Timer::DwellLimit, since + 3 * dwell));
                }
            },
            Phase::Spinning(sp) => out.push((Timer::Spin, sp.since + self.spin_limit_ms() + 1)),
            Phase::Pattern { leg, since, .. } => {
                if let Some(l) = self.pattern_run().and_then(|r| r.legs.get(*leg)) {
                    out.push((Timer::Leg, since + ms(l.secs)));
                }
            }
            Phase::Returning { since } => {
                out.push((Timer::Return, since + ms(self.cfg.pattern.return_timeout_s) + 1))
            }
        }
        out
    }

    /// The earliest running timer due after the last tick, as vehicle time
    /// (ms): when the driver should tick next if no telemetry comes first.
    pub fn poll_timeout(&self) -> Option<u64> {
        self.timers()
            .into_iter()
            .map(|(_, at)| at)
            .filter(|at| *at > self.last_tick)
            .min()
    }
}
