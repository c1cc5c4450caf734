//! Where a point's headings come from. They are the autopilot's, referred
//! through its gyros to when the compass correction was fitted, or a
//! dual-antenna GNSS receiver's; and the two are compared.

use crate::airframe::{Airframe, HeadingSource};
use crate::estimator::circular::{wrap_180, wrap_360};
use crate::samples::StepSample;
use crate::steps::CollectedStep;
use crate::yaw_track::YawDrift;

/// A point takes its headings from the GNSS receiver when at least this
/// share of its steps with attitude have a healthy GNSS heading.
pub const GNSS_MIN_SHARE: f64 = 0.5;

/// A GNSS heading's 1-sigma where the receiver sends no accuracy (ArduPilot
/// leaves `hdg_acc` at 0), deg: a moving-baseline pair on a baseline of
/// half a metre to a metre (u-blox F9P: about 0.4 deg at 1 m), with room
/// for the antennas' mounting.
pub const GNSS_DEFAULT_SD_DEG: f64 = 1.0;

/// A receiver reporting a heading accuracy worse than this, deg, is not
/// healthy: the point does not take that step's GNSS heading.
pub const GNSS_MAX_ACC_DEG: f64 = 5.0;

/// Where a point's headings came from, and what the GNSS heading said of
/// the autopilot's.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct HeadingChoice {
    /// What the headings are.
    pub(super) used: HeadingSource,
    /// Why the configured source was not used.
    pub(super) fallback: Option<String>,
    /// Per step, the autopilot's heading minus the GNSS heading, deg
    /// (None: no healthy GNSS heading in that step); empty without any.
    pub(super) offsets: Vec<Option<f64>>,
    /// Their mean and its standard error, deg: the autopilot's compass
    /// error over the turn.
    pub(super) compass_error: Option<(f64, f64)>,
    /// The GNSS heading's 1-sigma, deg (with the compass error's standard
    /// error where steps without a GNSS heading were filled from the
    /// autopilot's).
    pub(super) sd_deg: f64,
    /// The two headings disagree by more than twice their combined
    /// uncertainty.
    pub(super) compass_off: bool,
}

/// A step's GNSS heading, if it is healthy: present, and with an accuracy
/// (where the receiver gives one) within [`GNSS_MAX_ACC_DEG`].
fn healthy_gnss(step: &CollectedStep) -> Option<(f64, Option<f64>)> {
    let g = step.gnss_heading?;
    let ok = g.heading_deg.is_finite() && g.accuracy_deg.is_none_or(|a| a <= GNSS_MAX_ACC_DEG);
    ok.then_some((g.heading_deg, g.accuracy_deg))
}

/// Compare the steps' headings with their GNSS headings, and choose the
/// point's heading source. With the GNSS heading chosen, every step's
/// heading is its GNSS heading; a step without one takes the autopilot's
/// less the compass error the other steps measured.
pub(super) fn choose_heading(
    airframe: &Airframe,
    steps: &[CollectedStep],
    autopilot_sd_deg: f64,
    samples: &mut [StepSample],
) -> HeadingChoice {
    let with_attitude = steps.iter().filter(|s| s.sample.heading_deg.is_finite()).count();
    let gnss: Vec<Option<(f64, Option<f64>)>> = steps.iter().map(healthy_gnss).collect();
    let offsets: Vec<Option<f64>> = steps
        .iter()
        .zip(&gnss)
        .map(|(st, g)| {
            let (h, _) = (*g)?;
            st.sample
                .heading_deg
                .is_finite()
                .then(|| wrap_180(st.sample.heading_deg - h))
        })
        .collect();
    let diffs: Vec<f64> = offsets.iter().flatten().copied().collect();
    let compass_error = (!diffs.is_empty()).then(|| {
        let n = diffs.len() as f64;
        let mean = diffs.iter().sum::<f64>() / n;
        let sd = if diffs.len() > 1 {
            (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        (mean, sd / n.sqrt())
    });
    let have = gnss.iter().flatten().count();
    let enough = with_attitude > 0 && have as f64 >= GNSS_MIN_SHARE * with_attitude as f64;
    let why_not = || {
        if have == 0 {
            "no GNSS heading".to_string()
        } else {
            format!("GNSS heading on {have} of {with_attitude} steps")
        }
    };
    let (used, fallback) = match airframe.heading_source {
        HeadingSource::Autopilot => (HeadingSource::Autopilot, None),
        HeadingSource::Gnss if enough => (HeadingSource::Gnss, None),
        HeadingSource::Gnss => (HeadingSource::Autopilot, Some(why_not())),
        HeadingSource::Auto if enough => (HeadingSource::Gnss, None),
        // Some GNSS headings, too few: say why they were not used.
        HeadingSource::Auto if have > 0 => (HeadingSource::Autopilot, Some(why_not())),
        HeadingSource::Auto => (HeadingSource::Autopilot, None),
    };
    let acc: Vec<f64> = gnss
        .iter()
        .flatten()
        .map(|(_, a)| a.unwrap_or(GNSS_DEFAULT_SD_DEG))
        .collect();
    // The receiver's error is taken as common to the turn (a mounting or
    // multipath bias does not average out over the steps).
    let gnss_sd = (acc.iter().map(|a| a * a).sum::<f64>() / acc.len().max(1) as f64).sqrt();
    // The autopilot's heading sd (its EKF's, or the prior) against the
    // receiver's: beyond twice both, and beyond the scatter of the
    // difference, the compass is off.
    let compass_off = compass_error.is_some_and(|(mean, se)| {
        let combined = autopilot_sd_deg.max(0.0).hypot(gnss_sd).hypot(se);
        mean.abs() > 2.0 * combined
    });
    let mut sd_deg = 0.0;
    if used == HeadingSource::Gnss {
        sd_deg = gnss_sd;
        let (err, err_se) = compass_error.unwrap_or((0.0, 0.0));
        let mut filled = false;
        for ((s, st), g) in samples.iter_mut().zip(steps).zip(&gnss) {
            match g {
                Some((h, _)) => s.heading_deg = *h,
                None if st.sample.heading_deg.is_finite() => {
                    s.heading_deg = wrap_360(st.sample.heading_deg - err);
                    filled = true;
                }
                None => {}
            }
        }
        if filled {
            sd_deg = sd_deg.hypot(err_se);
        }
    }
    HeadingChoice {
        used,
        fallback,
        offsets: if diffs.is_empty() { Vec::new() } else { offsets },
        compass_error,
        sd_deg,
        compass_off,
    }
}

/// A compass correction fitted earlier in this run (at `anchor`, the
/// point's `heading_anchor`) holds for the autopilot's heading as it was then; refer
/// every step's heading back to that moment through the gyros, taking out
/// how far the autopilot's heading has moved against them since. Returns
/// the mean shift taken out and the root-mean-square of the gyros' own
/// error over the steps, deg; None (headings untouched) without an anchor,
/// or when any step with a heading was not tracked in the anchor's epoch.
pub(super) fn refer_headings(
    anchor: Option<YawDrift>,
    steps: &[CollectedStep],
    samples: &mut [StepSample],
) -> Option<(f64, f64)> {
    let anchor = anchor?;
    let mut shifts = Vec::with_capacity(steps.len());
    for st in steps {
        shifts.push(if st.sample.heading_deg.is_finite() {
            Some(st.yaw_drift?.since(&anchor)?)
        } else {
            None
        });
    }
    let mut sum = (0.0, 0.0, 0u32);
    for (s, shift) in samples.iter_mut().zip(shifts) {
        if let Some((moved, sd)) = shift {
            s.heading_deg = wrap_360(s.heading_deg - moved);
            sum = (sum.0 + moved, sum.1 + sd * sd, sum.2 + 1);
        }
    }
    (sum.2 > 0).then(|| {
        let k = f64::from(sum.2);
        (sum.0 / k, (sum.1 / k).sqrt())
    })
}
