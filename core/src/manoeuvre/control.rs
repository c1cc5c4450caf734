//! Control of the vehicle: whether a job may start, taking control
//! (priming PX4's OFFBOARD, asking for the mode), the pilot-wins rule on
//! every mode change, the drift pause every turn obeys, and handing the
//! vehicle back (restoring the mode that was found).

use super::command::{ms, PRIMING_MS};
use super::{
    AbortReason, Command, Event, Manoeuvre, Phase, Rejection, Severity, Stage, Trigger, POSITION_FRESH_MS,
};
use crate::geo::distance_m;
use crate::input::{Flavour, FlightMode, Position};

impl Manoeuvre {
    /// Whether the vehicle could be measured now; the reason if not.
    pub fn preconditions(&self, now: u64) -> Result<(), Rejection> {
        self.preconditions_for(now, &Trigger::Measure)
    }

    /// The mode a job flies in: GUIDED on ArduPilot; on PX4 HOLD to
    /// measure, OFFBOARD for the pattern (PX4 follows velocity setpoints
    /// only there).
    pub(super) fn mode_for(&self, trigger: &Trigger) -> FlightMode {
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

    pub(super) fn on_mode(&mut self, now: u64, mode: FlightMode) {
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
                self.abort(now, AbortReason::PilotTookOver(name), false);
            }
            _ => {}
        }
    }

    /// PX4 has had setpoints for a moment: ask for the job's mode.
    pub(super) fn tick_priming(&mut self, now: u64, since: u64) {
        if now.saturating_sub(since) >= PRIMING_MS {
            let mode = self
                .job
                .as_ref()
                .map_or(FlightMode::pattern(self.flavour()), |j| j.mode);
            self.send(now, Command::SetMode(mode));
            self.phase = Phase::TakingControl { since: now };
        }
    }

    pub(super) fn tick_taking_control(&mut self, now: u64, since: u64) {
        if now.saturating_sub(since) > self.taking_control_ms() {
            self.abort(now, AbortReason::ModeNotSeen, true);
        }
    }

    /// A position report while measuring a point (or before a pattern's
    /// legs begin): the height limits always, the drift limits during a turn.
    pub(super) fn on_point_position(&mut self, now: u64, p: &Position) {
        let Some(job) = &self.job else { return };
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
            self.abort(now, AbortReason::HeightOutside(p.alt_rel_m), true);
        } else if in_turn && drift > s.abort_drift_m {
            self.abort(now, AbortReason::Drifted(drift), true);
        } else if in_turn && drift > s.max_drift_m {
            self.on_drifted(now, drift);
        }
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
            Some(t) if now.saturating_sub(t) > ms(self.cfg.step_timeout_s) => {
                let secs = self.cfg.step_timeout_s;
                self.abort(now, AbortReason::DriftedTooLong { drift_m: drift, secs }, true);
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

    /// End the job: restore the mode if we changed it (and may), else leave it holding.
    pub(super) fn hand_back(&mut self, now: u64) {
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
        } else if job.is_pattern() && self.flavour() == Flavour::Px4 && self.vehicle.mode == Some(job.mode) {
            // Left in OFFBOARD without setpoints, PX4 would fall into its
            // failsafe after COM_OF_LOSS_T; hand it to HOLD instead.
            let hold = FlightMode::measuring(Flavour::Px4);
            self.status(Severity::Info, format!("windhover: {}", self.mode_name(hold)));
            self.send(now, Command::SetMode(hold));
            self.restoring = Some((hold, job.mode));
        }
        self.events.push_back(Event::Finished);
    }
}
