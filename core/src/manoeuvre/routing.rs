//! Where each telemetry sample goes while a job runs: the dwell's
//! accumulator or the continuous turn's heading bin, the pattern leg's
//! settled average, and the turn's raw series for its turbulence.

use super::{Accumulator, Manoeuvre, Phase, Stage};
use crate::pattern::LegAccumulator;
use crate::turbulence::Series;

impl Manoeuvre {
    /// Where samples go now: the dwell's accumulator, or the current
    /// heading bin of a continuous turn while its rate is steady and the
    /// vehicle within `max_drift_m`.
    pub(super) fn sampling(&mut self) -> Option<&mut Accumulator> {
        match &mut self.phase {
            Phase::Turning {
                stage: Stage::Dwell { acc, .. },
                ..
            } => Some(acc),
            Phase::Spinning(sp) if sp.sampling && self.drifted_since.is_none() => sp.bins.get_mut(sp.bin),
            _ => None,
        }
    }

    /// The series a turn in progress records (stepped or continuous).
    pub(super) fn turn_series(&mut self) -> Option<&mut Series> {
        match (&mut self.job, &self.phase) {
            (Some(job), Phase::Turning { .. } | Phase::Spinning(_)) => Some(&mut job.series),
            _ => None,
        }
    }

    /// The pattern leg's accumulator once the leg has settled (its
    /// averaged part), the pattern's counterpart of [`Self::sampling`].
    pub(super) fn settled_leg(&mut self, now: u64) -> Option<&mut LegAccumulator> {
        let settle = self.leg_settle_ms();
        match &mut self.phase {
            Phase::Pattern { since, acc, .. } if now.saturating_sub(*since) >= settle => Some(acc.as_mut()),
            _ => None,
        }
    }
}
