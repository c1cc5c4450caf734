//! Triggers from a ground station: MAV_CMD_USER_1 in a COMMAND_LONG, taken
//! only from a sender the link's signing and `[trigger] allowed_systems`
//! admit; and the trigger configured to run at start, retried until taken.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavResult};
use mavlink::MavHeader;

use crate::daemon::Core;
use crate::manoeuvre::{Rejection, Severity, Trigger};
use crate::outbound;

impl Core {
    /// May this sender command us? Signing first (an unsigned frame on a
    /// signed link is ignored: anyone could have sent it, so it gets no
    /// answer either), then the system allowlist (DENIED, with the reason).
    pub(in crate::daemon) fn authorised(
        &mut self,
        h: &MavHeader,
        c: &apm::COMMAND_LONG_DATA,
        signed: bool,
    ) -> bool {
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

    pub(in crate::daemon) fn handle_gcs_command(&mut self, c: &apm::COMMAND_LONG_DATA) {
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

    pub(in crate::daemon) fn try_trigger(&mut self, link_now: Duration) {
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
}
