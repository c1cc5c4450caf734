//! Heading plateaus: runs of attitude samples at one steady heading. A
//! noisy sample or a short gap does not end one, and neighbours a wobble
//! split are joined again.

use super::{HEADING_TOL_DEG, MAX_YAW_RATE_DPS};
use crate::estimator::circular::{wrap_180, AngleSum};
use crate::timeline::Att;

/// Samples off the plateau's heading (noise) for up to this long do not end it, s.
const OUTLIER_S: f64 = 0.5;
/// A gap in ATTITUDE longer than this ends a plateau, s.
const MAX_ATTITUDE_GAP_S: f64 = 1.0;
/// Plateaus this close in time and heading are one (a wobble split them).
const MERGE_GAP_S: f64 = 1.5;

/// A run of ATTITUDE samples at one steady heading.
#[derive(Debug, Clone, Copy)]
pub(super) struct Plateau {
    /// First and last attitude index (inclusive).
    pub(super) i0: usize,
    pub(super) i1: usize,
    /// Times of those samples, ms.
    pub(super) t0: f64,
    pub(super) t1: f64,
    /// Circular mean heading, degrees [0, 360).
    pub(super) heading: f64,
}

impl Plateau {
    pub(super) fn duration_ms(&self) -> f64 {
        self.t1 - self.t0
    }
}

pub(super) fn plateaus(att: &[Att], min_s: f64) -> Vec<Plateau> {
    struct Run {
        i0: usize,
        /// The last sample that fitted.
        last_in: usize,
        yaw: AngleSum,
    }
    let close = |run: &Run, out: &mut Vec<Plateau>| {
        let p = Plateau {
            i0: run.i0,
            i1: run.last_in,
            t0: att[run.i0].t,
            t1: att[run.last_in].t,
            heading: run.yaw.mean_deg(),
        };
        if p.duration_ms() >= min_s * 1000.0 {
            out.push(p);
        }
    };
    let mut raw = Vec::new();
    let mut run: Option<Run> = None;
    for (i, a) in att.iter().enumerate() {
        let steady = a.yaw_rate.abs() <= MAX_YAW_RATE_DPS;
        if let Some(r) = &mut run {
            let gap = i.checked_sub(1).map_or(0.0, |p| a.t - att[p].t);
            let fits = steady && wrap_180(a.yaw - r.yaw.mean_deg()).abs() <= HEADING_TOL_DEG;
            if gap <= MAX_ATTITUDE_GAP_S * 1000.0 {
                if fits {
                    r.yaw.add(a.yaw);
                    r.last_in = i;
                    continue;
                }
                if a.t - att[r.last_in].t <= OUTLIER_S * 1000.0 {
                    // A noisy sample (or a short run of them) does not end it.
                    continue;
                }
            }
            close(r, &mut raw);
            run = None;
        }
        if steady {
            run = Some(Run {
                i0: i,
                last_in: i,
                yaw: std::iter::once(a.yaw).collect(),
            });
        }
    }
    if let Some(r) = &run {
        close(r, &mut raw);
    }
    // Merge neighbours a wobble split.
    let mut out: Vec<Plateau> = Vec::with_capacity(raw.len());
    for p in raw {
        if let Some(last) = out.last_mut() {
            if p.t0 - last.t1 <= MERGE_GAP_S * 1000.0
                && wrap_180(p.heading - last.heading).abs() <= 2.0 * HEADING_TOL_DEG
            {
                last.i1 = p.i1;
                last.t1 = p.t1;
                last.heading = att[last.i0..=p.i1]
                    .iter()
                    .map(|a| a.yaw)
                    .collect::<AngleSum>()
                    .mean_deg();
                continue;
            }
        }
        out.push(p);
    }
    out
}
