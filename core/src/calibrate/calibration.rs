//! A fit judged on the turns it came from. Each turn is estimated with the
//! fit from all of them and from all the others, which gives the
//! calibration its model error; and the turns are checked for being enough
//! to judge the richer terms.

use super::fit::{fit_spec, hover_force, hover_speed, mean_speed};
use super::{CalibrateError, Calibration, FitSpec, RefTurn, Residual, TiltTerm};
use crate::airframe::{Airframe, DragParams, CROSS_FLOW_TILT_COEFF};
use crate::estimator::circular::wrap_180;
use crate::estimator::speed::G;
use crate::estimator::{density, estimate, Options};

/// Root-mean-square speed error of a set of residuals, m/s (non-finite ones skipped).
pub fn speed_rms(residuals: &[Residual]) -> f64 {
    let e: Vec<f64> = residuals
        .iter()
        .map(|r| r.speed_mps - r.ref_speed_mps)
        .filter(|x| x.is_finite())
        .collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}

pub(super) fn residual(af: &Airframe, drag: &DragParams, t: &RefTurn) -> Residual {
    let mut a = af.clone();
    a.drag = Some(drag.clone());
    let opts = Options {
        speed_model: crate::airframe::SpeedModel::Drag,
        direction_method: crate::airframe::DirectionMethod::Tilt,
    };
    // The turn's own scatter, without any model error term.
    if let Some(d) = a.drag.as_mut() {
        d.model_sd_mps = 0.0;
    }
    let (speed, err, se) = match estimate(&a, &t.steps, opts) {
        Ok(e) => (e.speed_mps, wrap_180(e.from_deg - t.from_deg), e.speed_se_mps),
        Err(_) => (f64::NAN, f64::NAN, f64::NAN),
    };
    Residual {
        name: t.name.clone(),
        ref_speed_mps: t.speed_mps,
        speed_mps: speed,
        from_error_deg: err,
        speed_se_mps: se,
    }
}

/// Fit on all turns, report residuals and leave-one-out errors.
pub fn calibrate(af: &Airframe, turns: &[RefTurn], orders: u32) -> Result<Calibration, CalibrateError> {
    calibrate_orders(af, turns, &(1..=orders).collect::<Vec<_>>())
}

/// The harmonic orders to fit by default: 1 and 2 (an asymmetric body,
/// and one longer than it is wide), 4 (a box-shaped body: its drag along
/// each axis sums to a 90 deg pattern) and the frame's arm symmetry (4 for
/// a quad, 6 for a hexa, 8 for an octo), each when every turn has enough
/// steps to tell it from the mean (more than twice the order: 16 steps
/// resolve a quad's 4th harmonic, 5 do not).
pub fn default_orders(af: &Airframe, turns: &[RefTurn]) -> Vec<u32> {
    orders_for(af, turns.iter().map(|t| t.steps.len()).min().unwrap_or(0))
}

/// [`default_orders`] for turns of at least `min_steps` steps.
pub(super) fn orders_for(af: &Airframe, min_steps: usize) -> Vec<u32> {
    let mut v = vec![1, 2];
    let arms = u32::try_from(af.motors.len()).unwrap_or(0);
    for order in [4, arms] {
        if order >= 3 && min_steps > 2 * order as usize && !v.contains(&order) {
            v.push(order);
        }
    }
    v
}

/// [`calibrate`] with exactly these harmonic orders.
pub fn calibrate_orders(
    af: &Airframe,
    turns: &[RefTurn],
    orders: &[u32],
) -> Result<Calibration, CalibrateError> {
    calibrate_spec(
        af,
        turns,
        &FitSpec::new(orders.to_vec(), TiltTerm::Held(CROSS_FLOW_TILT_COEFF)),
    )
}

/// [`calibrate`] as `spec` says.
///
/// The drag's `model_sd_mps` (the calibration's own error for one later
/// turn) comes from the leave-one-out errors where the turns are enough to
/// judge a model by them ([`too_few`] says None); otherwise from how far
/// the turns' own scatter moves the fitted drag ([`propagated_sd`]): with
/// two turns, leaving one out leaves a fit that must extrapolate from the
/// other, and its error says nothing of the fit from both.
pub fn calibrate_spec(
    af: &Airframe,
    turns: &[RefTurn],
    spec: &FitSpec,
) -> Result<Calibration, CalibrateError> {
    let refs: Vec<&RefTurn> = turns.iter().collect();
    let drag = fit_spec(af, &refs, spec)?;
    let residuals: Vec<Residual> = turns.iter().map(|t| residual(af, &drag, t)).collect();
    let leave_one_out = leave_one_out(af, turns, spec);
    let mut drag = drag;
    if too_few(turns).is_some() {
        drag.model_sd_mps = propagated_sd(af, turns, spec, &drag, &residuals);
    } else {
        // The model's own error for one turn: the leave-one-out error less
        // what the turns' scatter already explains (both in quadrature).
        let loo = speed_rms(&leave_one_out);
        let se2: Vec<f64> = leave_one_out
            .iter()
            .map(|r| r.speed_se_mps * r.speed_se_mps)
            .filter(|x| x.is_finite())
            .collect();
        let mean_se2 = se2.iter().sum::<f64>() / se2.len().max(1) as f64;
        if loo.is_finite() {
            drag.model_sd_mps = (loo * loo - mean_se2).max(0.0).sqrt();
        }
    }
    drag.model_sd_mps = drag.model_sd_mps.min(MAX_MODEL_SD_MPS);
    Ok(Calibration {
        drag,
        residuals,
        leave_one_out,
    })
}

/// The largest `model_sd_mps` an airframe file accepts is 5 m/s; a fit
/// that poor is refused by the check long before this.
const MAX_MODEL_SD_MPS: f64 = 4.9;

/// Every turn but the `j`th.
fn all_but(turns: &[RefTurn], j: usize) -> Vec<&RefTurn> {
    turns
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != j)
        .map(|(_, t)| t)
        .collect()
}

/// Each turn estimated with the fit from all the other turns (turns whose
/// fit fails are left out).
pub(super) fn leave_one_out(af: &Airframe, turns: &[RefTurn], spec: &FitSpec) -> Vec<Residual> {
    (0..turns.len())
        .filter_map(|j| {
            let others = all_but(turns, j);
            fit_spec(af, &others, spec)
                .ok()
                .map(|d| residual(af, &d, &turns[j]))
        })
        .collect()
}

/// Each turn left out, flown as 4-step turns: its 4-step sub-turns (every
/// n/4-th step, 90 deg apart; n a multiple of 4, 8 or more) estimated with
/// the fit from the other turns; one figure per turn, the RMS of its
/// sub-turns' speed errors. This is where the harmonics act: a 4-step
/// turn sees a quad's 4th harmonic at one phase on every step
/// ([`DragParams::cd_area_for_turn`]). None when a turn has no sub-turns.
pub(super) fn sub_turn_errors(af: &Airframe, turns: &[RefTurn], spec: &FitSpec) -> Option<Vec<f64>> {
    (0..turns.len())
        .map(|j| {
            let t = &turns[j];
            let n = t.steps.len();
            if n < 8 || n % 4 != 0 {
                return None;
            }
            let others = all_but(turns, j);
            let d = fit_spec(af, &others, spec).ok()?;
            let stride = n / 4;
            let sq: Vec<f64> = (0..stride)
                .filter_map(|k| {
                    let part = RefTurn {
                        steps: t.steps.iter().skip(k).step_by(stride).cloned().collect(),
                        ..t.clone()
                    };
                    let r = residual(af, &d, &part);
                    let e = r.speed_mps - r.ref_speed_mps;
                    e.is_finite().then_some(e * e)
                })
                .collect();
            (!sq.is_empty()).then(|| (sq.iter().sum::<f64>() / sq.len() as f64).sqrt())
        })
        .collect()
}

/// Cross-validation needs this many turns: with fewer, leaving one out
/// leaves a fit from two winds that must extrapolate to the third, and
/// the three errors' own scatter is larger than the differences between
/// the models (on the recorded ArduPilot SITL turns, three-turn
/// cross-validation chose the quadratic or the cross-flow form in a
/// quarter of the sets, each 3-6 times worse than quadratic plus linear).
pub const MIN_TURNS_TO_JUDGE: usize = 4;

/// Two reference winds closer than this, m/s, are one wind to the fit:
/// the linear term is then not determined and the quadratic alone is fitted.
pub const MIN_DISTINCT_SPEEDS_MPS: f64 = 1.0;

/// The reference winds must span this much (m/s, fastest less slowest)
/// for the quadratic and the linear term to be told apart: the two terms
/// differ by their curvature, which turns at one speed do not show.
pub const MIN_SPEED_SPREAD_MPS: f64 = 3.0;

/// Fastest less slowest reference wind, m/s.
pub fn speed_spread(turns: &[RefTurn]) -> f64 {
    let (lo, hi) = turns
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t.speed_mps), hi.max(t.speed_mps))
        });
    if hi >= lo {
        hi - lo
    } else {
        0.0
    }
}

/// Why these turns cannot judge the richer drag terms, in words a user
/// can act on, or None when they can.
pub fn too_few(turns: &[RefTurn]) -> Option<String> {
    let spread = speed_spread(turns);
    if turns.len() >= MIN_TURNS_TO_JUDGE && spread >= MIN_SPEED_SPREAD_MPS {
        return None;
    }
    Some(format!(
        "{} turn{} with reference winds {:.1} m/s apart: too few to judge the linear, tilt and harmonic terms \
         by cross-validation; fly at least {MIN_TURNS_TO_JUDGE} turns whose winds span {MIN_SPEED_SPREAD_MPS:.0} m/s \
         or more (e.g. 3, 5, 7 and 9 m/s) to let them be judged",
        turns.len(),
        if turns.len() == 1 { "" } else { "s" },
        spread
    ))
}

/// Air speeds, m/s, over which [`propagated_sd`] averages: those the
/// points are measured in.
const PROPAGATION_SPEEDS_MPS: std::ops::RangeInclusive<u32> = 2..=12;

/// The calibration's error for one later turn that the turns' own scatter
/// leaves in the fit: each turn's reference moved by its standard error,
/// the drag refitted, and the change in the speed a hovering vehicle's
/// force gives, over 2-12 m/s (and up to the fastest turn), summed in
/// quadrature over the turns and averaged in the mean square. This is the
/// fit's uncertainty from its data, not a test of its form: with two
/// turns nothing can test the form. With one wind (the quadratic alone)
/// the split between a quadratic and a linear drag that it cannot tell
/// is added.
pub fn propagated_sd(
    af: &Airframe,
    turns: &[RefTurn],
    spec: &FitSpec,
    drag: &DragParams,
    residuals: &[Residual],
) -> f64 {
    let weight = af.mass_kg * G;
    let rho = density::RHO_SEA_LEVEL;
    let top = turns
        .iter()
        .map(|t| t.speed_mps)
        .fold(f64::from(*PROPAGATION_SPEEDS_MPS.end()), f64::max);
    let grid: Vec<f64> = PROPAGATION_SPEEDS_MPS
        .map(f64::from)
        .chain((top > 12.0).then_some(top))
        .collect();
    let mut var = vec![0.0; grid.len()];
    for (i, r) in residuals.iter().enumerate() {
        let se = r.speed_se_mps;
        if !(se.is_finite() && se > 0.0) {
            continue;
        }
        let moved: Vec<RefTurn> = turns
            .iter()
            .enumerate()
            .map(|(j, t)| RefTurn {
                speed_mps: if i == j { t.speed_mps + se } else { t.speed_mps },
                ..t.clone()
            })
            .collect();
        let refs: Vec<&RefTurn> = moved.iter().collect();
        let Ok(d) = fit_spec(af, &refs, spec) else {
            continue;
        };
        for (v, acc) in grid.iter().zip(var.iter_mut()) {
            let f = hover_force(drag, *v, rho, weight);
            let dv = hover_speed(&d, f, rho, weight) - v;
            if dv.is_finite() {
                *acc += dv * dv;
            }
        }
    }
    if !spec.linear {
        // One wind fixes the force at that speed, not how it grows: any
        // split between the quadratic and a linear term fits it as well.
        // Half the gap between what the pure quadratic and the pure linear
        // drag through that force read counts as one standard deviation.
        let v0 = mean_speed(&turns.iter().collect::<Vec<_>>()).max(0.1);
        let f0 = hover_force(drag, v0, rho, weight);
        for (v, acc) in grid.iter().zip(var.iter_mut()) {
            let ratio = hover_force(drag, *v, rho, weight) / f0;
            let dv = 0.5 * (v0 * ratio - v0 * ratio.max(0.0).sqrt());
            if dv.is_finite() {
                *acc += dv * dv;
            }
        }
    }
    (var.iter().sum::<f64>() / var.len() as f64).sqrt()
}
