//! `[trigger] rc_channel`: a switch on the pilot's transmitter, debounced on
//! the vehicle's clock. Moved up it measures here; moved back down it calls a
//! running job off.

use crate::daemon::Core;
use crate::manoeuvre::{Severity, Trigger};

/// `[trigger] rc_channel`: the switch's debounced position.
#[derive(Debug, Default)]
pub(in crate::daemon) struct RcSwitch {
    /// Up (true) or down, once a position has held for the debounce time;
    /// None at start and after the receiver lost its signal, so that only
    /// a movement the pilot makes while the daemon watches is an edge.
    stable: Option<bool>,
    /// A position seen, and since when (vehicle ms).
    candidate: Option<(bool, u64)>,
}

impl Core {
    /// RC_CHANNELS with `[trigger] rc_channel` set: debounce the switch;
    /// up measures here, down calls a running job off. No signal (or a
    /// value between the thresholds) is no position at all.
    pub(in crate::daemon) fn on_rc(&mut self, now: u64, channels: Option<&[u16]>) {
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
}
