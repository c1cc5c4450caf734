//! Calibrating the drag model against turns with a known reference wind.
//!
//! Every step of every turn is one equation: the measured horizontal force
//! along the reference wind, m g tan(alpha) . u_upwind, equals
//! 1/2 rho V^2 CdA(psi) + k V with V and psi from the reference wind (less
//! the ground velocity) and the step's heading. CdA(psi) = A0 + sum over
//! orders n of C_n cos(n psi) + S_n sin(n psi), so the unknowns
//! (A0, k, C_n, S_n) enter linearly and one least-squares solve finds them.
//! Turns at several wind speeds are needed to tell the quadratic and the
//! linear term apart. Pure.

use nalgebra::{DMatrix, DVector};

use crate::airframe::{tilt_factor, Airframe, DragParams, Harmonic, CROSS_FLOW_TILT_COEFF, TILT_COEFF_RANGE};
use crate::estimator::circular::wrap_180;
use crate::estimator::direction::tilt_vector_ne;
use crate::estimator::speed::G;
use crate::estimator::{density, estimate, Options};
use crate::samples::StepSample;

/// One calibration turn: its steps and the reference wind.
#[derive(Debug, Clone)]
pub struct RefTurn {
    /// Name (the file), for reports.
    pub name: String,
    /// The turn's step samples.
    pub steps: Vec<StepSample>,
    /// Reference speed, m/s.
    pub speed_mps: f64,
    /// Reference direction the wind comes from, degrees.
    pub from_deg: f64,
}

/// Why calibration failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CalibrateError {
    /// Not enough data for the unknowns.
    #[error("{equations} usable steps for {unknowns} unknowns; add turns (at more than one wind speed)")]
    TooFewSteps {
        /// Steps usable.
        equations: usize,
        /// Unknowns.
        unknowns: usize,
    },
    /// The fit is degenerate or unphysical.
    #[error("the fit is degenerate: {0}")]
    Degenerate(String),
}

/// Root-mean-square speed error of a set of residuals, m/s (non-finite ones skipped).
pub fn speed_rms(residuals: &[Residual]) -> f64 {
    let e: Vec<f64> = residuals
        .iter()
        .map(|r| r.speed_mps - r.ref_speed_mps)
        .filter(|x| x.is_finite())
        .collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}

/// How one turn fares under a calibration.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Residual {
    /// Turn name.
    pub name: String,
    /// Reference speed, m/s.
    pub ref_speed_mps: f64,
    /// Estimated speed, m/s.
    pub speed_mps: f64,
    /// Estimated minus reference direction, degrees.
    pub from_error_deg: f64,
    /// The turn's own standard error of speed (its step scatter), m/s.
    pub speed_se_mps: f64,
}

/// The calibration and its checks.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The fitted drag model.
    pub drag: DragParams,
    /// Each turn estimated with the fit from all turns.
    pub residuals: Vec<Residual>,
    /// Each turn estimated with the fit from all the other turns.
    pub leave_one_out: Vec<Residual>,
}

/// Steps in slower air than this are left out of the fit: there the tilt
/// the position loop needs to chase its own GNSS wander (a few tenths of a
/// degree) is as large as the drag's, and in speed space such steps would
/// carry the most weight. Measured in the accuracy bench: with them in, k
/// came out 20 % high and turns at 2 to 6 m/s read 0.2-0.3 m/s low.
pub const MIN_AIR_SPEED_MPS: f64 = 2.0;

/// What a calibration fits beside C_D A.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSpec {
    /// Harmonic orders of C_D A against the flow angle.
    pub orders: Vec<u32>,
    /// The tilt term of the drag area (`tilt_coeff`).
    pub tilt: TiltTerm,
    /// Whether the linear term k is fitted (false: held at 0, the
    /// quadratic drag alone).
    pub linear: bool,
    /// Turns in one wind fix the force at that speed, not how it splits
    /// into a quadratic and a linear part: with this, the quadratic fit's
    /// force is split evenly between the two (the middle of the drags one
    /// wind cannot tell apart). Only with `linear` false.
    pub even_split: bool,
}

impl FitSpec {
    /// Harmonic orders `orders`, the tilt term `tilt`, the linear term fitted.
    pub fn new(orders: Vec<u32>, tilt: TiltTerm) -> FitSpec {
        FitSpec {
            orders,
            tilt,
            linear: true,
            even_split: false,
        }
    }

    /// The number of parameters the fit determines.
    pub fn parameters(&self) -> usize {
        1 + usize::from(self.linear) + usize::from(self.tilt == TiltTerm::Fitted) + 2 * self.orders.len()
    }

    /// The same with the linear term fitted or held at 0.
    pub fn with_linear(self, linear: bool) -> FitSpec {
        FitSpec { linear, ..self }
    }

    /// The same with the one-wind even split on or off.
    pub fn with_split(self, even_split: bool) -> FitSpec {
        FitSpec { even_split, ..self }
    }

    /// A short name: the drag form and the harmonic orders.
    pub fn label(&self) -> String {
        if self.even_split {
            return "quadratic and linear split evenly (one wind)".to_string();
        }
        let form = match (self.linear, self.tilt) {
            (false, TiltTerm::Held(0.0)) => "quadratic".to_string(),
            (false, TiltTerm::Held(g)) => format!("quadratic, tilt {g}"),
            (false, TiltTerm::Fitted) => "quadratic + tilt fitted".to_string(),
            (true, TiltTerm::Held(0.0)) => "quadratic + linear".to_string(),
            (true, TiltTerm::Held(g)) if g == CROSS_FLOW_TILT_COEFF => "+ cross-flow tilt (-1)".to_string(),
            (true, TiltTerm::Held(g)) => format!("+ tilt held at {g}"),
            (true, TiltTerm::Fitted) => "+ tilt fitted".to_string(),
        };
        if self.orders.is_empty() {
            form
        } else {
            let o: Vec<String> = self.orders.iter().map(u32::to_string).collect();
            format!("{form}, harmonics {}", o.join(","))
        }
    }
}

/// How a calibration treats the drag area's tilt term gamma
/// (`DragParams::tilt_coeff`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TiltTerm {
    /// Held at this value (0: the quadratic-plus-linear model; the
    /// default is [`CROSS_FLOW_TILT_COEFF`]).
    Held(f64),
    /// Fitted with the rest.
    Fitted,
}

/// One equation per usable step: force along the flow = sum of terms.
/// Columns: q, v, [q tan^2(alpha)], then q cos(n psi), q sin(n psi) per order; beside
/// each row its density and reference air speed.
/// The fit's equations: rows, right-hand sides, and (density, air speed) per row.
type Equations = (Vec<Vec<f64>>, Vec<f64>, Vec<(f64, f64)>);

fn rows(af: &Airframe, turns: &[&RefTurn], spec: &FitSpec) -> Equations {
    let weight = af.mass_kg * G;
    let (mut a, mut b, mut rv) = (Vec::new(), Vec::new(), Vec::new());
    for t in turns {
        let to = (t.from_deg + 180.0).to_radians();
        let w = [t.speed_mps * to.cos(), t.speed_mps * to.sin()];
        for s in &t.steps {
            if ![s.heading_deg, s.roll_deg, s.pitch_deg]
                .iter()
                .all(|v| v.is_finite())
            {
                continue;
            }
            let vg = [s.vn_mps.unwrap_or(0.0), s.ve_mps.unwrap_or(0.0)];
            let u = [w[0] - vg[0], w[1] - vg[1]];
            let v = u[0].hypot(u[1]);
            if v < MIN_AIR_SPEED_MPS {
                continue;
            }
            let upwind = [-u[0] / v, -u[1] / v];
            let tilt = tilt_vector_ne(s.roll_deg, s.pitch_deg, s.heading_deg);
            let force = weight * (tilt[0] * upwind[0] + tilt[1] * upwind[1]);
            let psi =
                (upwind[1].atan2(upwind[0]) - s.heading_deg.to_radians()).rem_euclid(std::f64::consts::TAU);
            let rho = density::density(af.air_density, s);
            let t2 = tilt[0] * tilt[0] + tilt[1] * tilt[1];
            let q = match spec.tilt {
                TiltTerm::Held(g) => 0.5 * rho * v * v * tilt_factor(g, t2.sqrt()),
                TiltTerm::Fitted => 0.5 * rho * v * v,
            };
            // The linear column stays (held at 0 by the solve when not fitted).
            let mut row = vec![q, v];
            if spec.tilt == TiltTerm::Fitted {
                row.push(q * t2);
            }
            for &n in &spec.orders {
                let n = f64::from(n);
                row.push(q * (n * psi).cos());
                row.push(q * (n * psi).sin());
            }
            a.push(row);
            b.push(force);
            rv.push((rho, v));
        }
    }
    (a, b, rv)
}

fn solve(a: &[Vec<f64>], b: &[f64], cols: &[usize], w: &[f64]) -> Option<Vec<f64>> {
    let m = DMatrix::from_fn(a.len(), cols.len(), |i, j| w[i] * a[i][cols[j]]);
    let y = DVector::from_iterator(b.len(), b.iter().zip(w).map(|(b, w)| b * w));
    let svd = m.svd(true, true);
    let x = svd.solve(&y, 1e-12).ok()?;
    Some(x.iter().copied().collect())
}

/// Solve with the columns in `cols`, returning all coefficients (zeros for
/// the columns left out); drops the linear term while it comes
/// out negative (unphysical: the force must grow with speed).
fn solve_physical(
    a: &[Vec<f64>],
    b: &[f64],
    w: &[f64],
    unknowns: usize,
    signed: &[usize],
    held: &[usize],
) -> Option<Vec<f64>> {
    let mut cols: Vec<usize> = (0..unknowns).filter(|c| !held.contains(c)).collect();
    loop {
        let y = solve(a, b, &cols, w)?;
        let mut x = vec![0.0; unknowns];
        for (c, v) in cols.iter().zip(&y) {
            x[*c] = *v;
        }
        match signed.iter().find(|&&c| cols.contains(&c) && x[c] < 0.0) {
            Some(&neg) => cols.retain(|&c| c != neg),
            None => return Some(x),
        }
    }
}

/// Fit the drag model (harmonics up to `orders`) from reference turns.
pub fn fit(af: &Airframe, turns: &[&RefTurn], orders: u32) -> Result<DragParams, CalibrateError> {
    fit_orders(af, turns, &(1..=orders).collect::<Vec<_>>())
}

/// Fit the drag model with exactly these harmonic orders (e.g. 1, 2 and a
/// quad's 4: the arms' windage, without the 3rd that nothing causes).
pub fn fit_orders(af: &Airframe, turns: &[&RefTurn], orders: &[u32]) -> Result<DragParams, CalibrateError> {
    fit_spec(
        af,
        turns,
        &FitSpec::new(orders.to_vec(), TiltTerm::Held(CROSS_FLOW_TILT_COEFF)),
    )
}

/// Fit the drag model as `spec` says.
///
/// Least squares in speed, not force: a first fit in force gives dF/dv at
/// each step, and the refit divides each equation by it, so every step's
/// residual counts in m/s. (In force, the fast turns' larger forces would
/// outweigh the slow ones and leave the slow end biased.)
pub fn fit_spec(af: &Airframe, turns: &[&RefTurn], spec: &FitSpec) -> Result<DragParams, CalibrateError> {
    let (a, b, rv) = rows(af, turns, spec);
    let extra = usize::from(spec.tilt == TiltTerm::Fitted);
    let unknowns = 2 + extra + 2 * spec.orders.len();
    if a.len() < spec.parameters() + 2 {
        return Err(CalibrateError::TooFewSteps {
            equations: a.len(),
            unknowns: spec.parameters(),
        });
    }
    let signed: Vec<usize> = vec![1];
    let held: Vec<usize> = if spec.linear { Vec::new() } else { vec![1] };
    let degenerate = || CalibrateError::Degenerate("no solution".into());
    let ones = vec![1.0; a.len()];
    let mut x = solve_physical(&a, &b, &ones, unknowns, &signed, &held).ok_or_else(degenerate)?;
    let slope = |x: &[f64], (rho, v): (f64, f64)| rho * x[0] * v + x[1];
    if x[0] > 0.0 {
        let w: Vec<f64> = rv.iter().map(|&r| 1.0 / slope(&x, r).max(1e-3)).collect();
        x = solve_physical(&a, &b, &w, unknowns, &signed, &held).ok_or_else(degenerate)?;
    }
    let a0 = x[0];
    if !(a0.is_finite() && a0 > 0.0) {
        return Err(CalibrateError::Degenerate(format!("CdA {a0} <= 0")));
    }
    let harmonics = spec
        .orders
        .iter()
        .enumerate()
        .map(|(k, &n)| {
            let i = 2 + extra + 2 * k;
            Harmonic {
                order: n,
                cos: x[i] / a0,
                sin: x[i + 1] / a0,
            }
        })
        .collect::<Vec<_>>();
    let total: f64 = harmonics.iter().map(|h| h.cos.hypot(h.sin)).sum();
    if total >= 0.9 {
        return Err(CalibrateError::Degenerate(format!("harmonics sum to {total:.2}")));
    }
    let mut drag = DragParams {
        cd_area_m2: a0,
        linear_coeff: x[1],
        tilt_coeff: match spec.tilt {
            TiltTerm::Fitted => (x[2] / a0).clamp(*TILT_COEFF_RANGE.start(), *TILT_COEFF_RANGE.end()),
            TiltTerm::Held(g) => g,
        },
        tilt_judged_deg: None,
        model_sd_mps: 0.0,
        harmonics,
    };
    if drag.tilt_coeff != 0.0 {
        drag.tilt_judged_deg = steepest_lean_deg(turns);
    }
    if spec.even_split && !spec.linear {
        // Half the force at the turns' speed from each term.
        let v0 = mean_speed(turns);
        let f0 = hover_force(&drag, v0, density::RHO_SEA_LEVEL, af.mass_kg * G);
        drag.cd_area_m2 *= 0.5;
        drag.linear_coeff = 0.5 * f0 / v0.max(0.1);
    }
    Ok(drag)
}

/// The steepest lean of any step of `turns`, degrees.
fn steepest_lean_deg(turns: &[&RefTurn]) -> Option<f64> {
    turns
        .iter()
        .flat_map(|t| &t.steps)
        .map(|s| {
            let t = tilt_vector_ne(s.roll_deg, s.pitch_deg, s.heading_deg);
            t[0].hypot(t[1]).atan().to_degrees()
        })
        .filter(|d| d.is_finite())
        .reduce(f64::max)
}

/// The turns' mean reference speed, m/s.
fn mean_speed(turns: &[&RefTurn]) -> f64 {
    turns.iter().map(|t| t.speed_mps).sum::<f64>() / turns.len().max(1) as f64
}

fn residual(af: &Airframe, drag: &DragParams, t: &RefTurn) -> Residual {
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
    let mut v = vec![1, 2];
    let min_steps = turns.iter().map(|t| t.steps.len()).min().unwrap_or(0);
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
fn leave_one_out(af: &Airframe, turns: &[RefTurn], spec: &FitSpec) -> Vec<Residual> {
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
fn sub_turn_errors(af: &Airframe, turns: &[RefTurn], spec: &FitSpec) -> Option<Vec<f64>> {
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

/// The drag force on a hovering vehicle in air speed `v` (the mean over
/// headings: no harmonics), solving for the tilt it leans to, N.
fn hover_force(d: &DragParams, v: f64, rho: f64, weight: f64) -> f64 {
    let mut t = 0.0;
    for _ in 0..50 {
        t = crate::estimator::speed::drag_force(v, rho, d.cd_area_m2 * d.tilt_factor(t), d.linear_coeff)
            / weight;
    }
    t * weight
}

/// The air speed `d` reads from a hovering vehicle's drag force, m/s.
fn hover_speed(d: &DragParams, force: f64, rho: f64, weight: f64) -> f64 {
    let cda = d.cd_area_m2 * d.tilt_factor(force / weight);
    crate::estimator::speed::invert_drag(force, rho, cda.max(1e-9), d.linear_coeff.max(0.0))
}

/// How a model was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    /// Leave-one-turn-out cross-validation of the speed, the simplest
    /// model within one standard error of the best.
    CrossValidation,
    /// The turns are too few to judge any term beyond what they determine
    /// ([`too_few`]): that alone is fitted.
    WhatTheTurnsDetermine,
    /// Forced by the command line.
    Forced,
}

/// One candidate model and how it fares.
#[derive(Debug, Clone)]
pub struct Score {
    /// The model.
    pub spec: FitSpec,
    /// Speed RMS error of the turns under the fit from all of them, m/s.
    pub fit_rms_mps: f64,
    /// Leave-one-turn-out speed RMS error, m/s, and its standard error.
    pub cv: Option<(f64, f64)>,
    /// The same of the turns left out flown as 4-step turns
    /// ([`sub_turn_errors`]): what the harmonics are judged by.
    pub cv4: Option<(f64, f64)>,
    /// Leave-one-turn-out direction RMS error, degrees.
    pub cv_dir_deg: Option<f64>,
    /// Each turn's speed error when left out, m/s, in the turns' order.
    pub cv_errors: Vec<f64>,
    /// Why the model could not be fitted (or cross-validated).
    pub error: Option<String>,
}

/// The candidates, how they fared, and the one chosen.
#[derive(Debug, Clone)]
pub struct Selection {
    /// Every candidate, simplest first.
    pub scores: Vec<Score>,
    /// Index of the chosen one.
    pub chosen: usize,
    /// How it was chosen.
    pub criterion: Criterion,
    /// Why, in words.
    pub reason: String,
    /// Why the turns are too few to judge the richer terms, if they are.
    pub too_few: Option<String>,
}

/// One candidate's line in a selection table: what `calibrate` and the
/// self-calibration both print.
#[derive(Debug, Clone)]
pub struct Row {
    /// The model.
    pub label: String,
    /// Parameters it fits.
    pub parameters: usize,
    /// Speed RMS error on the data it was fitted to, m/s.
    pub fit_rms_mps: f64,
    /// Leave-one-out speed RMS error and its standard error, m/s.
    pub cv: Option<(f64, f64)>,
    /// Each left-out turn's (or leg's) speed error, m/s, in one order for
    /// every candidate: what two candidates are compared by, pairwise.
    pub cv_errors: Vec<f64>,
    /// The same of the turns left out flown as 4-step turns, m/s.
    pub cv4: Option<(f64, f64)>,
    /// Why it could not be fitted.
    pub error: Option<String>,
}

/// A selection as lines of text: the candidates with their errors, the
/// one chosen marked, then why. `left_out` names what cross-validation
/// leaves out ("turn", "leg").
pub fn selection_table(rows: &[Row], chosen: usize, reason: &str, left_out: &str) -> Vec<String> {
    let mut out = vec![format!(
        "{:<46} {:>6} {:>8} {:>20} {:>22}",
        "candidate model",
        "params",
        "fit m/s",
        format!("leave-one-{left_out}-out"),
        "as 4-step turns"
    )];
    for (i, r) in rows.iter().enumerate() {
        let mark = if i == chosen { "  <- chosen" } else { "" };
        out.push(match &r.error {
            Some(e) => format!("{:<46} {:>6} not fitted: {e}", r.label, r.parameters),
            None => format!(
                "{:<46} {:>6} {:>8.3} {:>20} {:>22}{mark}",
                r.label,
                r.parameters,
                r.fit_rms_mps,
                r.cv.map_or("-".to_string(), |(v, se)| format!("{v:.3} +- {se:.3} m/s")),
                r.cv4
                    .map_or("-".to_string(), |(v, se)| format!("{v:.3} +- {se:.3} m/s"))
            ),
        });
    }
    if let Some(r) = rows.get(chosen) {
        out.push(format!("chosen: {}: {reason}", r.label));
    }
    out
}

impl Selection {
    /// The table's rows.
    pub fn rows(&self) -> Vec<Row> {
        self.scores
            .iter()
            .map(|s| Row {
                label: s.spec.label(),
                parameters: s.spec.parameters(),
                fit_rms_mps: s.fit_rms_mps,
                cv: s.cv,
                cv_errors: s.cv_errors.clone(),
                cv4: s.cv4,
                error: s.error.clone(),
            })
            .collect()
    }
}

/// A candidate as the one-standard-error rule ranks it.
#[derive(Debug, Clone)]
pub struct Ranked {
    /// Its index among the candidates (listed simplest, then plainest, first).
    pub index: usize,
    /// Its score (a leave-one-out RMS error).
    pub value: f64,
    /// The score's standard error.
    pub se: f64,
    /// Parameters it fits.
    pub parameters: usize,
    /// Its RMS error on the data it was fitted to, for choosing between
    /// candidates with as many parameters (as free as each other, the
    /// better fit is not the more overfitted).
    pub fit: f64,
    /// Its error on each thing left out, in one order for every candidate
    /// (empty where not kept): two candidates are compared turn by turn.
    pub errors: Vec<f64>,
}

/// How much `c` gains on `base` turn by turn, and the standard error of
/// that gain: the mean over the left-out turns of base's squared error
/// less c's. None unless both have the same turns, two or more. Paired,
/// the noise of the turns themselves (a gusty turn is hard for every
/// model) cancels, and what remains is whether one form reads the turns
/// better than the other by more than chance.
fn paired_gain(c: &Ranked, base: &Ranked) -> Option<(f64, f64)> {
    if c.errors.len() != base.errors.len() || c.errors.len() < 2 {
        return None;
    }
    let d: Vec<f64> = base
        .errors
        .iter()
        .zip(&c.errors)
        .map(|(b, e)| b * b - e * e)
        .filter(|x| x.is_finite())
        .collect();
    if d.len() < 2 {
        return None;
    }
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    Some((mean, (var / n).sqrt()))
}

/// The one-standard-error rule: of `scored`, those whose value is within
/// one standard error of the smallest; of them the ones with the fewest
/// parameters; of those the first listed (the plainer: the tilt term at 0
/// before -1) unless a later one is better on the data it was fitted to
/// and, turn by turn, on what was left out by more than one standard
/// error of that gain ([`paired_gain`]). So a richer model must earn its
/// terms by more than the noise of the score that ranks it, and a form as
/// rich as the plainer must read the left-out turns better by more than
/// chance: on ArduCopter SITL, five turns read 0.056 m/s left out with the
/// cross-flow term and 0.057 without, and the term, extrapolated to
/// stronger winds, read them 0.75 m/s off.
/// (chosen, best) indices.
pub fn one_se_rule(scored: &[Ranked]) -> Option<(usize, usize)> {
    let finite = || scored.iter().filter(|s| s.value.is_finite());
    let best = finite().min_by(|a, b| a.value.total_cmp(&b.value))?;
    let bar = best.value + if best.se.is_finite() { best.se } else { 0.0 };
    let fewest = finite().filter(|s| s.value <= bar).map(|s| s.parameters).min()?;
    let fit = |s: &Ranked| if s.fit.is_finite() { s.fit } else { f64::INFINITY };
    let mut tied = finite().filter(|s| s.value <= bar && s.parameters == fewest);
    let mut chosen = tied.next()?;
    for c in tied {
        // Past the plainer only when better both on the data it was fitted
        // to and on what was left out.
        let better_left_out = match paired_gain(c, chosen) {
            Some((gain, se)) => gain > se,
            None => c.value < chosen.value,
        };
        if fit(c) < fit(chosen) && better_left_out {
            chosen = c;
        }
    }
    Some((chosen.index, best.index))
}

/// RMS of `e` and its standard error (from the scatter of the squares).
pub fn rms_and_se(e: &[f64]) -> Option<(f64, f64)> {
    let e: Vec<f64> = e.iter().copied().filter(|x| x.is_finite()).collect();
    if e.is_empty() {
        return None;
    }
    let n = e.len() as f64;
    let sq: Vec<f64> = e.iter().map(|x| x * x).collect();
    let mse = sq.iter().sum::<f64>() / n;
    let sd_sq = if e.len() > 1 {
        (sq.iter().map(|s| (s - mse).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    let rms = mse.sqrt();
    Some((rms, sd_sq / n.sqrt() / (2.0 * rms.max(1e-9))))
}

/// The harmonics a selection can add to the chosen form: the 4th order
/// (a quad's arms and a box-shaped body), where every turn has more than 8
/// steps to tell it from the mean and 4-step sub-turns to judge it by.
/// Only an order the step count divides moves a turn's mean
/// ([`DragParams::cd_area_for_turn`]), so for the 16 and 5 steps points
/// are flown with the others are not applied, and a 4-step point applies
/// this one.
fn judged_orders(af: &Airframe, turns: &[RefTurn]) -> Option<Vec<u32>> {
    let sub_turns = turns.iter().all(|t| t.steps.len() >= 8 && t.steps.len() % 4 == 0);
    (sub_turns && default_orders(af, turns).contains(&4)).then(|| vec![4])
}

/// The nested family of drag forms, simplest first: quadratic, plus
/// linear, plus the cross-flow tilt term held at -1, plus the tilt term
/// fitted (the 4th harmonic is judged after, on the form chosen: see
/// [`select`]). With turns too few to judge ([`too_few`]) only what they
/// determine: the quadratic-plus-linear drag where two winds differ
/// ([`MIN_DISTINCT_SPEEDS_MPS`]), else the force in that one wind split
/// evenly between the two terms; and no harmonics, which only held-out
/// turns can judge (on the recorded ArduPilot SITL turns the harmonics an
/// information criterion over the steps chose made two-turn calibrations
/// worse: 0.21 against 0.17-0.19 m/s).
pub fn candidates(turns: &[RefTurn]) -> Vec<FitSpec> {
    let plain = TiltTerm::Held(0.0);
    if too_few(turns).is_some() {
        let linear = speed_spread(turns) >= MIN_DISTINCT_SPEEDS_MPS;
        let mut one = FitSpec::new(Vec::new(), plain).with_linear(linear);
        one.even_split = !linear;
        return vec![one];
    }
    [
        (false, plain),
        (true, plain),
        (true, TiltTerm::Held(CROSS_FLOW_TILT_COEFF)),
        (true, TiltTerm::Fitted),
    ]
    .into_iter()
    .map(|(linear, tilt)| FitSpec::new(Vec::new(), tilt).with_linear(linear))
    .collect()
}

/// Fit every candidate, choose by the data, calibrate with the chosen one.
pub fn select(af: &Airframe, turns: &[RefTurn]) -> Result<(Calibration, Selection), CalibrateError> {
    let few = too_few(turns);
    let mut first_error = None;
    let mut scores: Vec<Score> = candidates(turns)
        .into_iter()
        .map(|spec| score(af, turns, spec, few.is_none(), &mut first_error))
        .collect();
    let ranked = |scores: &[Score], by: fn(&Score) -> Option<(f64, f64)>| -> Vec<Ranked> {
        scores
            .iter()
            .enumerate()
            .filter(|(_, s)| s.error.is_none())
            .filter_map(|(i, s)| {
                by(s).map(|(value, se)| Ranked {
                    index: i,
                    value,
                    se,
                    parameters: s.spec.parameters(),
                    fit: s.fit_rms_mps,
                    errors: s.cv_errors.clone(),
                })
            })
            .collect()
    };
    let (criterion, stage1) = if few.is_none() {
        (Criterion::CrossValidation, ranked(&scores, |s| s.cv))
    } else {
        (
            Criterion::WhatTheTurnsDetermine,
            ranked(&scores, |s| Some((s.fit_rms_mps, 0.0))),
        )
    };
    let Some((mut chosen, best)) = one_se_rule(&stage1) else {
        return Err(
            first_error.unwrap_or_else(|| CalibrateError::Degenerate("no candidate model fits".into()))
        );
    };
    let mut reason = match criterion {
        Criterion::CrossValidation if chosen == best => {
            "the smallest leave-one-turn-out speed error, and no simpler form within its standard error"
                .to_string()
        }
        Criterion::CrossValidation => {
            let (v, se) = scores[best].cv.unwrap_or((f64::NAN, f64::NAN));
            format!(
                "the simplest form within one standard error of the best ({}: {v:.3} +- {se:.3} m/s leave-one-turn-out)",
                scores[best].spec.label()
            )
        }
        _ => "the only model these turns determine".into(),
    };
    // The 4th harmonic, on the form chosen, judged by the turns left out
    // flown as 4-step turns: the only points it changes.
    if let (None, Some(orders)) = (&few, judged_orders(af, turns)) {
        let base = scores[chosen].spec.clone();
        let plain4 = sub_turn_errors(af, turns, &base).and_then(|e| rms_and_se(&e));
        scores[chosen].cv4 = plain4;
        let with = FitSpec { orders, ..base };
        let mut s = score(af, turns, with, true, &mut first_error);
        s.cv4 = sub_turn_errors(af, turns, &s.spec).and_then(|e| rms_and_se(&e));
        if let (Some((p, _)), Some((h, hse)), None) = (plain4, s.cv4, &s.error) {
            // The simpler (no harmonic) unless the harmonic beats it by
            // more than its own standard error.
            if h + hse < p {
                reason.push_str(&format!(
                    "; the 4th harmonic, for 4-step points: {h:.3} +- {hse:.3} m/s against {p:.3} without"
                ));
                scores.push(s);
                chosen = scores.len() - 1;
            } else {
                reason.push_str(&format!(
                    "; no harmonic: for 4-step points {h:.3} +- {hse:.3} m/s with the 4th, {p:.3} without"
                ));
                scores.push(s);
            }
        } else {
            scores.push(s);
        }
    }
    if scores[chosen].spec.tilt != TiltTerm::Held(0.0) {
        // The tilt term is judged only over the leans the turns flew;
        // beyond the steepest it is held (`DragParams::tilt_factor`).
        let refs: Vec<&RefTurn> = turns.iter().collect();
        let top = turns.iter().map(|t| t.speed_mps).fold(0.0, f64::max);
        if let Some(lean) = steepest_lean_deg(&refs) {
            reason.push_str(&format!(
                "; its tilt term is judged up to a lean of {lean:.1} deg (the fastest turn {top:.1} m/s) and held \
                 beyond: a turn in the strongest wind you will measure lets it be judged there"
            ));
        }
    }
    let calibration = calibrate_spec(af, turns, &scores[chosen].spec)?;
    Ok((
        calibration,
        Selection {
            scores,
            chosen,
            criterion,
            reason,
            too_few: few,
        },
    ))
}

/// One candidate fitted to all the turns and, with `cross_validate`,
/// left out turn by turn.
fn score(
    af: &Airframe,
    turns: &[RefTurn],
    spec: FitSpec,
    cross_validate: bool,
    first_error: &mut Option<CalibrateError>,
) -> Score {
    let refs: Vec<&RefTurn> = turns.iter().collect();
    let mut score = Score {
        spec,
        fit_rms_mps: f64::NAN,
        cv: None,
        cv4: None,
        cv_dir_deg: None,
        cv_errors: Vec::new(),
        error: None,
    };
    match fit_spec(af, &refs, &score.spec) {
        Err(e) => {
            score.error = Some(e.to_string());
            first_error.get_or_insert(e);
        }
        Ok(f) => {
            let residuals: Vec<Residual> = turns.iter().map(|t| residual(af, &f, t)).collect();
            score.fit_rms_mps = speed_rms(&residuals);
            if cross_validate {
                let loo = leave_one_out(af, turns, &score.spec);
                if loo.len() == turns.len() {
                    let e: Vec<f64> = loo.iter().map(|r| r.speed_mps - r.ref_speed_mps).collect();
                    score.cv = rms_and_se(&e);
                    score.cv_errors = e;
                    let d: Vec<f64> = loo.iter().map(|r| r.from_error_deg).collect();
                    score.cv_dir_deg = rms_and_se(&d).map(|x| x.0);
                    if score.cv.is_none() {
                        score.error = Some("no turn could be estimated when left out".into());
                    }
                } else {
                    score.error = Some(format!(
                        "{} of {} turns could not be fitted without them",
                        turns.len() - loo.len(),
                        turns.len()
                    ));
                }
            }
        }
    }
    score
}

/// Parse a reference CSV: header `file,speed_mps,from_deg`, one row per turn.
pub fn parse_reference(text: &str) -> Result<Vec<(String, f64, f64)>, String> {
    let mut lines = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'));
    let header: Vec<&str> = lines
        .next()
        .ok_or("empty reference file")?
        .split(',')
        .map(str::trim)
        .collect();
    if header != ["file", "speed_mps", "from_deg"] {
        return Err(format!(
            "reference header must be file,speed_mps,from_deg (got {})",
            header.join(",")
        ));
    }
    lines
        .enumerate()
        .map(|(i, l)| {
            let f: Vec<&str> = l.split(',').map(str::trim).collect();
            if f.len() != 3 {
                return Err(format!("reference line {}: need 3 fields", i + 2));
            }
            let num = |s: &str| {
                s.parse::<f64>()
                    .map_err(|_| format!("reference line {}: \"{s}\" is not a number", i + 2))
            };
            Ok((f[0].to_string(), num(f[1])?, num(f[2])?))
        })
        .collect()
}

/// The airframe file with its `[speed.drag]` table replaced by `drag`.
pub fn airframe_toml_with(original: &str, drag: &DragParams) -> Result<String, String> {
    let mut doc: toml::Table = toml::from_str(original).map_err(|e| e.to_string())?;
    let mut d = toml::Table::new();
    d.insert("cd_area_m2".into(), toml::Value::Float(round(drag.cd_area_m2, 6)));
    d.insert(
        "linear_coeff".into(),
        toml::Value::Float(round(drag.linear_coeff, 5)),
    );
    if drag.model_sd_mps > 0.0 {
        d.insert(
            "model_sd_mps".into(),
            toml::Value::Float(round(drag.model_sd_mps, 3)),
        );
    }
    if drag.tilt_coeff != 0.0 {
        d.insert("tilt_coeff".into(), toml::Value::Float(round(drag.tilt_coeff, 4)));
    }
    if let (Some(deg), true) = (drag.tilt_judged_deg, drag.tilt_coeff != 0.0) {
        d.insert("tilt_judged_deg".into(), toml::Value::Float(round(deg, 1)));
    }
    let hs: Vec<toml::Value> = drag
        .harmonics
        .iter()
        .map(|h| {
            let mut t = toml::Table::new();
            t.insert("order".into(), toml::Value::Integer(i64::from(h.order)));
            t.insert("cos".into(), toml::Value::Float(round(h.cos, 5)));
            t.insert("sin".into(), toml::Value::Float(round(h.sin, 5)));
            toml::Value::Table(t)
        })
        .collect();
    if !hs.is_empty() {
        d.insert("harmonics".into(), toml::Value::Array(hs));
    }
    let speed = doc
        .entry("speed")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    match speed {
        toml::Value::Table(t) => {
            t.insert("drag".into(), toml::Value::Table(d));
        }
        _ => return Err("`speed` in the airframe is not a table".into()),
    }
    // Whatever the template said (an example, an uncalibrated guess), this
    // file is calibrated against the vehicle.
    doc.insert("calibration".into(), toml::Value::String("calibrated".into()));
    toml::to_string(&doc).map_err(|e| e.to_string())
}

fn round(v: f64, digits: i32) -> f64 {
    let p = 10f64.powi(digits);
    (v * p).round() / p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::direction::attitude_of_tilt;

    /// 16-step turns in winds of 3 to 12 m/s from a drag whose area falls
    /// with the tilt as the cross-flow term says (gamma = -1), no noise.
    fn turns(af: &Airframe, cda: f64, k: f64, gamma: f64) -> Vec<RefTurn> {
        let weight = af.mass_kg * G;
        [
            (3.0, 20.0),
            (5.0, 140.0),
            (8.0, 260.0),
            (10.0, 75.0),
            (12.0, 300.0),
        ]
        .iter()
        .map(|&(v, from): &(f64, f64)| {
            let steps = (0..16)
                .map(|i| {
                    let mut s = StepSample {
                        t_s: f64::from(i),
                        heading_deg: 22.5 * f64::from(i),
                        roll_deg: 0.0,
                        pitch_deg: 0.0,
                        power: vec![f64::NAN; 4],
                        pressure_pa: None,
                        temperature_c: None,
                        vn_mps: Some(0.0),
                        ve_mps: Some(0.0),
                        alt_m_msl: None,
                    };
                    let rho = density::density(af.air_density, &s);
                    // Solve m g tan(a) = 1/2 rho CdA (1 + gamma tan^2 a) V^2 + k V.
                    let mut t = 0.0;
                    for _ in 0..50 {
                        t = (0.5 * rho * cda * tilt_factor(gamma, t) * v * v + k * v) / weight;
                    }
                    // The vehicle leans into the wind, towards where it comes from.
                    let f = from.to_radians();
                    let (roll, pitch) = attitude_of_tilt(t * f.cos(), t * f.sin(), s.heading_deg);
                    s.roll_deg = roll;
                    s.pitch_deg = pitch;
                    s
                })
                .collect();
            RefTurn {
                name: format!("{v}"),
                steps,
                speed_mps: v,
                from_deg: from,
            }
        })
        .collect()
    }

    #[test]
    fn the_held_tilt_term_recovers_a_drag_of_its_form_and_the_plain_model_does_not() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let set = turns(&af, 0.05, 0.16, CROSS_FLOW_TILT_COEFF);
        let spec = |tilt| FitSpec::new(Vec::new(), tilt);
        let held = calibrate_spec(&af, &set, &spec(TiltTerm::Held(CROSS_FLOW_TILT_COEFF))).unwrap();
        assert!((held.drag.cd_area_m2 - 0.05).abs() < 1e-6, "{:?}", held.drag);
        assert!((held.drag.linear_coeff - 0.16).abs() < 1e-5, "{:?}", held.drag);
        assert_eq!(held.drag.tilt_coeff, CROSS_FLOW_TILT_COEFF);
        // Left out, every turn within the others' leans reads exactly; the
        // fastest, beyond them, reads with the term held at the steepest
        // lean of the rest: the price of not extrapolating a term where it
        // was not judged, 0.2 m/s at 12 m/s from turns up to 10 m/s when
        // the drag truly has that form (against 0.6-0.75 m/s saved on
        // ArduCopter SITL, whose drag does not).
        let (inside, fastest) = held.leave_one_out.split_at(set.len() - 1);
        assert!(speed_rms(inside) < 1e-3, "{}", speed_rms(inside));
        let off = (fastest[0].speed_mps - fastest[0].ref_speed_mps).abs();
        assert!(off > 1e-3 && off < 0.25, "{off}");
        let steepest = steepest_lean_deg(&set.iter().collect::<Vec<_>>()).unwrap();
        assert_eq!(held.drag.tilt_judged_deg, Some(steepest));
        // The default is the held cross-flow term.
        let default = calibrate_orders(&af, &set, &[]).unwrap();
        assert_eq!(default.drag, held.drag);
        // Quadratic plus linear bends C_D A and k to fit the same turns
        // and leaves a speed error of its own.
        let plain = calibrate_spec(&af, &set, &spec(TiltTerm::Held(0.0))).unwrap();
        assert_eq!(plain.drag.tilt_coeff, 0.0);
        assert!((plain.drag.cd_area_m2 - 0.05).abs() > 0.003, "{:?}", plain.drag);
        assert!(
            speed_rms(&plain.leave_one_out) > 0.02,
            "{}",
            speed_rms(&plain.leave_one_out)
        );
    }

    /// The same turns with each step's lean jittered by `sd_deg` (a fixed
    /// pseudo-random sequence), as turbulence and sensor noise would.
    fn jittered(mut set: Vec<RefTurn>, sd_deg: f64) -> Vec<RefTurn> {
        let mut x = 0x2545_f491_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 10_000) as f64 / 10_000.0 - 0.5
        };
        for t in &mut set {
            for s in &mut t.steps {
                s.roll_deg += sd_deg * 3.46 * next();
                s.pitch_deg += sd_deg * 3.46 * next();
            }
        }
        set
    }

    #[test]
    fn selection_finds_the_form_the_turns_were_made_with() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let chosen = |gamma: f64, k: f64, jitter: f64| {
            let set = jittered(turns(&af, 0.05, k, gamma), jitter);
            let (cal, sel) = select(&af, &set).unwrap();
            assert_eq!(sel.criterion, Criterion::CrossValidation);
            assert!(sel.too_few.is_none());
            (sel.scores[sel.chosen].spec.clone(), cal)
        };
        // Quadratic plus linear: the quadratic alone is far off, the
        // richer forms earn nothing beyond one standard error.
        let (spec, cal) = chosen(0.0, 0.16, 0.02);
        assert_eq!(spec.tilt, TiltTerm::Held(0.0), "{}", spec.label());
        assert!(spec.linear, "{}", spec.label());
        assert!((cal.drag.cd_area_m2 - 0.05).abs() < 0.002, "{:?}", cal.drag);
        // The cross-flow form: quadratic plus linear leaves an error of its own.
        let (spec, cal) = chosen(CROSS_FLOW_TILT_COEFF, 0.16, 0.02);
        assert_ne!(spec.tilt, TiltTerm::Held(0.0), "{}", spec.label());
        assert!((cal.drag.cd_area_m2 - 0.05).abs() < 0.004, "{:?}", cal.drag);
    }

    #[test]
    fn two_turns_fit_what_they_determine_and_write_no_extrapolation_error() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let all = jittered(turns(&af, 0.05, 0.16, CROSS_FLOW_TILT_COEFF), 0.05);
        let two: Vec<RefTurn> = vec![all[0].clone(), all[4].clone()];
        let why = too_few(&two).expect("two turns are too few");
        assert!(why.contains("2 turns") && why.contains("9.0 m/s apart"), "{why}");
        assert!(candidates(&two)
            .iter()
            .all(|c| c.linear && c.tilt == TiltTerm::Held(0.0)));
        let (cal, sel) = select(&af, &two).unwrap();
        assert_eq!(sel.criterion, Criterion::WhatTheTurnsDetermine);
        assert_eq!(sel.scores.len(), 1);
        // Leaving one of two out extrapolates from a single wind: its error
        // is large, and not what the airframe's later points should carry.
        let loo = speed_rms(&cal.leave_one_out);
        let sd = cal.drag.model_sd_mps;
        assert!(sd > 0.0 && sd < 0.25, "model_sd_mps {sd}");
        assert!(loo > 2.0 * sd, "leave-one-out {loo} against model_sd_mps {sd}");
        // The same two turns at one speed cannot tell the linear term.
        let mut same = two.clone();
        same[1].speed_mps = same[0].speed_mps + 0.5;
        let one = candidates(&same);
        assert!(one.len() == 1 && !one[0].linear && one[0].even_split, "{one:?}");
        // Its drag halves the quadratic's area and puts the other half of
        // the force in the linear term.
        let (cal, _) = select(&af, &same).unwrap();
        let quad = calibrate_spec(&af, &same, &one[0].clone().with_linear(false).with_split(false)).unwrap();
        assert!((cal.drag.cd_area_m2 - 0.5 * quad.drag.cd_area_m2).abs() < 1e-9);
        assert!(cal.drag.linear_coeff > 0.0 && quad.drag.linear_coeff == 0.0);
        // One turn is too few as well.
        assert!(too_few(&two[..1]).unwrap().starts_with("1 turn with"));
    }

    #[test]
    fn the_one_standard_error_rule_takes_the_simplest_within_the_best_ones_noise() {
        let r = |index, value, se, parameters, fit| Ranked {
            index,
            value,
            se,
            parameters,
            fit,
            errors: Vec::new(),
        };
        let s = [
            r(0, 0.30, 0.02, 1, 0.2),
            r(1, 0.12, 0.03, 2, 0.1),
            r(2, 0.10, 0.03, 3, 0.1),
            r(3, 0.14, 0.01, 4, 0.1),
        ];
        assert_eq!(one_se_rule(&s), Some((1, 2)));
        let tight = [
            r(0, 0.30, 0.02, 1, 0.2),
            r(1, 0.12, 0.03, 2, 0.1),
            r(2, 0.10, 0.01, 3, 0.1),
        ];
        assert_eq!(one_se_rule(&tight), Some((2, 2)));
        // As rich as each other: the later only if better both fitted and left out.
        let mixed = [r(0, 0.11, 0.03, 2, 0.06), r(1, 0.12, 0.03, 2, 0.05)];
        assert_eq!(one_se_rule(&mixed), Some((0, 0)));
        let both = [r(0, 0.12, 0.03, 2, 0.06), r(1, 0.11, 0.03, 2, 0.05)];
        assert_eq!(one_se_rule(&both), Some((1, 1)));
        // Turn by turn: a gain within its own noise keeps the plainer, one
        // beyond it does not.
        let with = |mut x: Ranked, e: &[f64]| {
            x.errors = e.to_vec();
            x
        };
        let noisy = [
            with(r(0, 0.12, 0.03, 2, 0.06), &[0.10, 0.14, 0.12, 0.12]),
            with(r(1, 0.11, 0.03, 2, 0.05), &[0.13, 0.10, 0.09, 0.12]),
        ];
        assert_eq!(one_se_rule(&noisy), Some((0, 1)));
        let steady = [
            with(r(0, 0.12, 0.03, 2, 0.06), &[0.12, 0.12, 0.12, 0.12]),
            with(r(1, 0.11, 0.03, 2, 0.05), &[0.11, 0.11, 0.10, 0.11]),
        ];
        assert_eq!(one_se_rule(&steady), Some((1, 1)));
        assert_eq!(one_se_rule(&[r(0, f64::NAN, 0.0, 1, 0.1)]), None);
        let (rms, se) = rms_and_se(&[0.1, -0.1, 0.1, -0.1]).unwrap();
        assert!((rms - 0.1).abs() < 1e-12 && se.abs() < 1e-12);
        let (_, se) = rms_and_se(&[0.0, 0.2, 0.0, 0.2]).unwrap();
        assert!(se > 0.01, "{se}");
    }
}
