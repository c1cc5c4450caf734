//! The paper's stepped turn: at each of `steps` headings the vehicle turns
//! (approach), stands still (settle), and its attitude and motor data are
//! averaged (dwell) into one collected step. Also the turn's start, which
//! hands a continuous turn to `spin`.

use super::command::ms;
use super::{
    AbortReason, Accumulator, Activity, CollectedStep, Command, Manoeuvre, Marker, Phase, Severity, Trigger,
};
use crate::estimator::circular::wrap_180;

/// Where one step stands.
#[derive(Debug, Clone)]
pub(super) enum Stage {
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

/// A dwell ends with at least this many attitude samples (10 Hz over
/// 1 s): fewer and it is extended while the link thins the stream.
const MIN_DWELL_ATTITUDES: u32 = 10;

/// A dwell with fewer attitude samples than this share of what a full
/// dwell brings at the rate asked counts as thinned by the link, and goes
/// on (up to half a dwell more) to collect them.
pub(super) const THIN_SHARE: f64 = 0.5;

impl Manoeuvre {
    pub(super) fn start_turn(&mut self, now: u64) {
        if let Some(job) = &mut self.job {
            // The point's duration is the turn's: a climb before it is travel.
            job.point_started = now;
            job.series = Default::default();
        }
        if let (Some(job), Some((_, p))) = (&mut self.job, self.vehicle.position) {
            // The point is where the turn starts.
            if matches!(job.trigger, Trigger::Measure) {
                job.anchor = (p.lat_deg, p.lon_deg);
            }
        }
        let n = self.cfg.steps;
        if self
            .job
            .as_ref()
            .is_some_and(|j| matches!(j.activity, Activity::Spin))
        {
            self.start_spin(now);
            return;
        }
        self.status(Severity::Info, Marker::Turn { steps: n }.to_string());
        self.command_step(now, 0);
    }

    pub(super) fn heading_of(&self, step: usize) -> f64 {
        self.cfg.step_heading_deg(step)
    }

    fn command_step(&mut self, now: u64, step: usize) {
        let heading = self.heading_of(step);
        let cmd = Command::Yaw {
            heading_deg: heading,
            rate_dps: self.cfg.yaw_rate_dps,
            // The paper turns clockwise, and so does a pass flown that way
            // round, and each step from one pass to the next; a reversed
            // pass turns back, the short way. The first heading goes the
            // short way too.
            clockwise: step > 0 && self.cfg.step_yaw_deg(step) > 0.0,
        };
        self.send(now, cmd);
        self.phase = Phase::Turning {
            step,
            stage: Stage::Approach { since: now },
        };
    }

    pub(super) fn tick_turn(&mut self, now: u64, step: usize, stage: Stage) {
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
        let timed_out = |since: u64| now.saturating_sub(since) > ms(self.cfg.step_timeout_s);
        match stage {
            Stage::Approach { since } => {
                let acked = self.answered();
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
                } else if now.saturating_sub(since) >= ms(self.cfg.settle_s) {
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
                let dwell = ms(self.cfg.dwell_s);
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
            AbortReason::HeadingNotReached {
                target_deg: target,
                off_deg: off,
            }
        } else {
            AbortReason::HeadingNeverSteady {
                target_deg: target,
                tolerance_deg: self.cfg.heading_tolerance_deg,
                off_deg: off,
            }
        };
        self.abort(now, reason, true);
    }

    pub(super) fn finish_step(&mut self, now: u64, step_index: usize, acc: &Accumulator) {
        let step = self.collected(now, step_index, acc);
        if let Some(job) = &mut self.job {
            job.steps.push(step);
        }
    }

    /// One step's (or heading bin's) averages, judged at `now`.
    pub(super) fn collected(&self, now: u64, step_index: usize, acc: &Accumulator) -> CollectedStep {
        let stale = ms(self.cfg.esc_stale_s);
        acc.finish(now, self.cfg.motor_count, stale, self.heading_of(step_index))
    }
}
