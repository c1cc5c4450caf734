//! The drag's form chosen by the legs. Both tilt terms, with and without
//! the harmonics where some leg kept one heading, are fitted and left out
//! leg by leg; the simplest within one standard error of the best is kept.

use super::model::prepare;
use super::stages::self_calibrate;
use super::{SelfCalError, SelfCalSpec, SelfCalibration};
use crate::airframe::{Airframe, CROSS_FLOW_TILT_COEFF};
use crate::samples::StepSample;

/// A self-calibration's candidate model, its label and how it fared.
#[derive(Debug, Clone)]
pub struct SelfCalScore {
    /// The spec it was fitted with.
    pub spec: SelfCalSpec,
    /// The fit, or why there is none.
    pub fit: Result<SelfCalibration, SelfCalError>,
}

/// The candidates of a self-calibration and the one chosen.
#[derive(Debug, Clone)]
pub struct SelfCalSelection {
    /// Every candidate, simplest first.
    pub scores: Vec<SelfCalScore>,
    /// Index of the chosen one.
    pub chosen: usize,
    /// Why, in words.
    pub reason: String,
}

impl SelfCalSelection {
    /// The table's rows (the speed errors per leg: the air speed a leg's
    /// tilt gives against the one the fitted wind gives).
    pub fn rows(&self) -> Vec<crate::calibrate::Row> {
        self.scores
            .iter()
            .map(|s| {
                let (fit_rms_mps, cv_errors, error) = match &s.fit {
                    Ok(c) => (
                        rms(&c.residuals),
                        c.leave_one_out.iter().map(|(w, t)| t - w).collect::<Vec<_>>(),
                        None,
                    ),
                    Err(e) => (f64::NAN, Vec::new(), Some(e.to_string())),
                };
                let cv = crate::calibrate::rms_and_se(&cv_errors);
                crate::calibrate::Row {
                    label: s.spec.label(),
                    parameters: 2 + 2 * s.spec.orders.len(),
                    fit_rms_mps,
                    cv,
                    cv_errors,
                    cv4: None,
                    error,
                }
            })
            .collect()
    }
}

/// Self-calibrate with the drag form chosen by the legs: `base` with the
/// tilt term held at 0 (quadratic plus linear) and at the cross-flow value
/// (-1), each with and without `base`'s harmonics where some leg kept one
/// heading (legs turned through whole turns carry none), and the
/// simplest whose leave-one-leg-out speed error is within one standard
/// error of the best, of two as rich the cross-flow term only where it is
/// better both on the legs it was fitted to and on those left out
/// ([`crate::calibrate::one_se_rule`], as `calibrate` chooses among
/// turns). The first refusal is returned when no candidate
/// fits.
pub fn select(
    af: &Airframe,
    segments: &[StepSample],
    base: &SelfCalSpec,
) -> Result<(SelfCalibration, SelfCalSelection), SelfCalError> {
    let segs = prepare(af, segments);
    let all_turned = !segs.is_empty() && segs.iter().all(|s| s.turned);
    let order_sets: Vec<Vec<u32>> = if all_turned || base.orders.is_empty() {
        vec![Vec::new()]
    } else {
        vec![Vec::new(), base.orders.clone()]
    };
    let mut specs = Vec::new();
    for orders in &order_sets {
        for gamma in [0.0, CROSS_FLOW_TILT_COEFF] {
            specs.push(SelfCalSpec {
                orders: orders.clone(),
                tilt_coeff: gamma,
                ..base.clone()
            });
        }
    }
    let scores: Vec<SelfCalScore> = specs
        .into_iter()
        .map(|spec| SelfCalScore {
            fit: self_calibrate(af, segments, &spec),
            spec,
        })
        .collect();
    let sel = SelfCalSelection {
        scores,
        chosen: 0,
        reason: String::new(),
    };
    let ranked: Vec<crate::calibrate::Ranked> = sel
        .rows()
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            r.cv.map(|(value, se)| crate::calibrate::Ranked {
                index: i,
                value,
                se,
                parameters: r.parameters,
                fit: r.fit_rms_mps,
                errors: r.cv_errors.clone(),
            })
        })
        .collect();
    let (chosen, best) = match crate::calibrate::one_se_rule(&ranked) {
        Some(c) => c,
        None => {
            // No candidate cross-validates: the first that fits at all.
            match sel.scores.iter().position(|s| s.fit.is_ok()) {
                Some(i) => (i, i),
                None => {
                    let first = sel.scores.into_iter().next().map(|s| s.fit);
                    return Err(match first {
                        Some(Err(e)) => e,
                        _ => SelfCalError::NoConvergence("no candidate model".into()),
                    });
                }
            }
        }
    };
    let reason = if chosen == best {
        "the smallest leave-one-leg-out speed error, and no simpler model within its standard error"
            .to_string()
    } else {
        format!(
            "the simplest model within one standard error of the best ({})",
            sel.scores[best].spec.label()
        )
    };
    let sel = SelfCalSelection {
        chosen,
        reason,
        ..sel
    };
    match &sel.scores[chosen].fit {
        Ok(c) => Ok((c.clone(), sel)),
        Err(e) => Err(e.clone()),
    }
}

/// RMS of (reference, estimate) speed differences.
pub fn rms(pairs: &[(f64, f64)]) -> f64 {
    let e: Vec<f64> = pairs
        .iter()
        .map(|(a, b)| b - a)
        .filter(|x| x.is_finite())
        .collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}
