//! The self-calibration pattern (see `pattern`): legs at set ground
//! velocities, velocity setpoints streamed and ramped on the vehicle's
//! clock, the pattern's limits checked on every position report, and the
//! flight back to its start. The legs' averages go to the driver as one
//! `PatternData` for the fit.

use super::command::ms;
use super::{AbortReason, Activity, Command, Event, Manoeuvre, Phase, Severity, Status};
use crate::estimator::circular::wrap_360;
use crate::estimator::direction::tilt_vector_ne;
use crate::input::{Flavour, Position};
use crate::pattern::{self, LegAccumulator, PatternConfig, PatternData};
use crate::samples::StepSample;
use crate::yaw_track::YawDrift;

/// The self-calibration job's own state, from the trigger on.
#[derive(Debug, Clone)]
pub(super) struct SelfCal {
    pub(super) setpoints: Setpoints,
    /// The legs in flight, once the pattern has begun.
    pub(super) run: Option<PatternRun>,
}

/// The velocity setpoints streamed to the autopilot.
#[derive(Debug, Clone, Default)]
pub(super) struct Setpoints {
    /// When the last one went out (vehicle time).
    pub(super) last: Option<u64>,
    /// The horizontal velocity last asked for, north and east, m/s: the
    /// next one moves from it at most `pattern::RAMP_MPS2`.
    vel: (f64, f64),
}

/// A self-calibration pattern in flight.
#[derive(Debug, Clone)]
pub(super) struct PatternRun {
    pub(super) legs: Vec<pattern::Leg>,
    /// The legs' ground speeds (the configured ones until the first hover
    /// has adapted them, [`pattern::adapted_speeds`]).
    pub(super) speeds: Vec<f64>,
    pub(super) centre: (f64, f64),
    pub(super) alt_rel: f64,
    pub(super) segments: Vec<StepSample>,
    /// Each segment's mean heading drift against the gyros.
    pub(super) segment_drift: Vec<Option<YawDrift>>,
    pub(super) max_radius: f64,
    /// The largest tilt seen (the larger of |roll| and |pitch|, as
    /// `max_tilt_deg` is checked), deg.
    pub(super) max_tilt: f64,
    /// When the pattern began and the heading then (the spin's origin).
    pub(super) spin_from: (u64, f64),
    /// When the last leg ended (the return began), ms.
    pub(super) legs_ended: Option<u64>,
}

impl Manoeuvre {
    /// The self-calibration's state, when that is the job.
    fn self_cal(&self) -> Option<&SelfCal> {
        match &self.job.as_ref()?.activity {
            Activity::Pattern(sc) => Some(sc),
            _ => None,
        }
    }

    /// The pattern's setpoint stream, when the job is the self-calibration.
    pub(super) fn setpoints(&self) -> Option<&Setpoints> {
        self.self_cal().map(|sc| &sc.setpoints)
    }

    /// The pattern in flight, once its legs have begun.
    pub(super) fn pattern_run(&self) -> Option<&PatternRun> {
        self.self_cal()?.run.as_ref()
    }

    pub(super) fn pattern_run_mut(&mut self) -> Option<&mut PatternRun> {
        match &mut self.job.as_mut()?.activity {
            Activity::Pattern(sc) => sc.run.as_mut(),
            _ => None,
        }
    }

    pub(super) fn start_pattern(&mut self, now: u64) {
        let Some((_, p)) = self.vehicle.position else {
            self.abort(now, AbortReason::NoPatternCentre, true);
            return;
        };
        let legs = pattern::plan(&self.cfg.pattern);
        let secs = pattern::duration_s(&self.cfg.pattern);
        let n = legs.len();
        let yaw = self.vehicle.attitude.map_or(0.0, |(_, a)| a.yaw_deg);
        if let Some(job) = &mut self.job {
            job.point_started = now;
            job.anchor = (p.lat_deg, p.lon_deg);
        }
        if let Some(Activity::Pattern(sc)) = self.job.as_mut().map(|j| &mut j.activity) {
            sc.run = Some(PatternRun {
                legs,
                speeds: self.cfg.pattern.speeds_mps.clone(),
                centre: (p.lat_deg, p.lon_deg),
                alt_rel: p.alt_rel_m,
                segments: Vec::new(),
                segment_drift: Vec::new(),
                max_radius: 0.0,
                max_tilt: 0.0,
                spin_from: (now, yaw),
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
        let run = self.pattern_run();
        let vd = match (run, self.vehicle.position) {
            (Some(r), Some((_, p))) => pattern::height_hold_vd(p.alt_rel_m, r.alt_rel),
            _ => 0.0,
        };
        match (&self.phase, run) {
            (Phase::Priming { .. } | Phase::TakingControl { .. }, _)
                if job.is_pattern() && self.flavour() == Flavour::Px4 =>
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
    pub(super) fn stream_setpoint(&mut self, now: u64) {
        let period = ms(self.cfg.pattern.setpoint_period_s);
        let Some(sp) = self.setpoints() else { return };
        if !self.link_up || sp.last.is_some_and(|t| now.saturating_sub(t) < period) {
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
        let Some(Activity::Pattern(sc)) = self.job.as_mut().map(|j| &mut j.activity) else {
            return;
        };
        let sp = &mut sc.setpoints;
        // Velocity steps ramped: a leg reversing at 5 m/s asked as a step
        // tilts the vehicle to its limit (PX4's OFFBOARD passes velocity
        // setpoints to its controller unshaped).
        let dt = sp.last.map_or(self.cfg.pattern.setpoint_period_s, |t| {
            (now.saturating_sub(t) as f64 / 1000.0).min(1.0)
        });
        let (dn, de) = (vn_mps - sp.vel.0, ve_mps - sp.vel.1);
        let d = dn.hypot(de);
        let rate = if pattern::ramp_full_rate(tilt_ne, (dn, de), max_tilt) {
            pattern::RAMP_MPS2
        } else {
            pattern::RAMP_NEAR_LIMIT_MPS2
        };
        let step = rate * dt;
        sp.vel = if d <= step {
            (vn_mps, ve_mps)
        } else {
            (sp.vel.0 + dn / d * step, sp.vel.1 + de / d * step)
        };
        sp.last = Some(now);
        self.commands.push_back(Command::Velocity {
            vn_mps: sp.vel.0,
            ve_mps: sp.vel.1,
            vd_mps,
            heading_deg,
        });
    }

    /// How long into the current pattern leg its averaging starts, ms.
    pub(super) fn leg_settle_ms(&self) -> u64 {
        let leg = match &self.phase {
            Phase::Pattern { leg, .. } => *leg,
            _ => 0,
        };
        let legs = self.pattern_run().map(|r| &r.legs);
        let settle = legs
            .and_then(|l| l.get(leg))
            .map_or(self.cfg.pattern.leg_settle_s, |l| l.settle_s);
        ms(settle)
    }

    pub(super) fn on_pattern_position(&mut self, now: u64, p: &Position) {
        let lim = self.cfg.pattern.clone();
        let s = self.cfg.safety.clone();
        let flying = matches!(self.phase, Phase::Pattern { .. } | Phase::Returning { .. });
        if let Some(acc) = self.settled_leg(now) {
            acc.position(now, p);
        }
        let Some(run) = self.pattern_run_mut() else {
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
            self.abort(now, AbortReason::HeightOutside(p.alt_rel_m), true);
        } else if !flying {
        } else if r > lim.max_radius_m {
            self.abort(now, AbortReason::BeyondRadius(r), true);
        } else if stop_at > lim.max_radius_m && stop_at > r {
            self.abort(now, AbortReason::WouldStopBeyondRadius(stop_at), true);
        } else if speed > lim.max_ground_speed_mps + 2.0 {
            self.abort(now, AbortReason::GroundSpeed(speed), true);
        } else if height_err.abs() > lim.max_height_error_m {
            self.abort(now, AbortReason::HeightError(height_err), true);
        }
    }

    pub(super) fn tick_pattern(&mut self, now: u64, leg: usize, since: u64, acc: &LegAccumulator) {
        let n = self.cfg.motor_count;
        let Some(Activity::Pattern(sc)) = self.job.as_mut().map(|j| &mut j.activity) else {
            return;
        };
        // A fresh setpoint goes out at once for the next leg.
        let last_setpoint = &mut sc.setpoints.last;
        let Some(run) = sc.run.as_mut() else { return };
        let Some(l) = run.legs.get(leg).copied() else {
            return;
        };
        if now.saturating_sub(since) < ms(l.secs) {
            return;
        }
        let spun = self.cfg.pattern.spin;
        let Some(seg) = acc.segment(now, n, spun) else {
            self.abort(now, AbortReason::LegTooThin(leg + 1), true);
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

    pub(super) fn tick_return(&mut self, now: u64, since: u64) {
        let Some(run) = self.pattern_run() else {
            return;
        };
        let Some((_, p)) = self.vehicle.position else {
            return;
        };
        let off = pattern::offset_ne_m(run.centre, (p.lat_deg, p.lon_deg));
        let speed = p.vel_ned_mps[0].hypot(p.vel_ned_mps[1]);
        let back = off.0.hypot(off.1) < 1.5 && speed < 0.5;
        let timed_out = now.saturating_sub(since) > ms(self.cfg.pattern.return_timeout_s);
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
        self.emit_pattern(now, Status::Ok);
        self.hand_back(now);
    }

    /// A zero-velocity setpoint at the current heading: stop where we are.
    pub(super) fn stop_here(&mut self) {
        let heading = self.vehicle.attitude.map_or(0.0, |(_, a)| a.yaw_deg);
        self.commands.push_back(Command::Velocity {
            vn_mps: 0.0,
            ve_mps: 0.0,
            vd_mps: 0.0,
            heading_deg: heading,
        });
    }

    pub(super) fn emit_pattern(&mut self, now: u64, status: Status) {
        let Some(job) = &mut self.job else { return };
        let Activity::Pattern(sc) = &mut job.activity else {
            return;
        };
        let Some(run) = &mut sc.run else {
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
