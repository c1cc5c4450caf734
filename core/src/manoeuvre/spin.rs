//! The continuous turn (`TurnMode::Continuous`): the vehicle yaws at a
//! steady rate through whole turns, reversing from turn to turn, and its
//! samples fall into heading bins, one per step of the stepped turn, so a
//! point is evaluated the same way whichever turn flew it.

use super::{
    heading_bin, AbortReason, Accumulator, CollectedStep, Command, Manoeuvre, Marker, Phase, Severity,
};
use crate::estimator::circular::wrap_180;
use crate::input::Attitude;

/// A continuous turn in progress: samples go into heading bins, one per
/// step of the stepped turn, so the point's evaluation is the same.
#[derive(Debug, Clone)]
pub(super) struct Spin {
    /// Turns completed.
    pub(super) turn: usize,
    pub(super) clockwise: bool,
    /// The heading last commanded, degrees.
    pub(super) target_deg: f64,
    /// Heading swept at a steady rate in this turn, degrees.
    pub(super) swept_deg: f64,
    pub(super) last_yaw: Option<f64>,
    /// The rate is steady: samples are taken.
    pub(super) sampling: bool,
    /// The bin of the current heading.
    pub(super) bin: usize,
    pub(super) bins: Vec<Accumulator>,
    /// When this turn began.
    pub(super) since: u64,
}

impl Manoeuvre {
    pub(super) fn start_spin(&mut self, now: u64) {
        let n = self.cfg.steps;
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
    }

    pub(super) fn tick_spin(&mut self, now: u64, sp: &Spin) {
        if now.saturating_sub(sp.since) > self.spin_limit_ms() && self.drifted_since.is_none() {
            let reason = AbortReason::SpinNeverSteady {
                rate_dps: self.cfg.yaw_rate_dps,
                swept_deg: sp.swept_deg,
            };
            self.abort(now, reason, true);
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
    pub(super) fn spin_observe(&mut self, now: u64, a: &Attitude) {
        let rate = self.cfg.yaw_rate_dps;
        let turns = self.cfg.turns;
        let alternate = self.cfg.alternate;
        if !matches!(self.phase, Phase::Spinning(_)) {
            return;
        }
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
        } else if ahead < 60.0 && self.answered() {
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
    pub(super) fn bins_to_steps(&mut self, now: u64, sp: &Spin, all: bool) {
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
