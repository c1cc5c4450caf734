//! The least-squares fit of the drag model from reference turns. Every step
//! is one equation, solved in force and then weighted into speed; the
//! linear term is dropped while it comes out negative.

use nalgebra::{DMatrix, DVector};

use super::{CalibrateError, FitSpec, RefTurn, TiltTerm};
use crate::airframe::{tilt_factor, Airframe, DragParams, Harmonic, CROSS_FLOW_TILT_COEFF, TILT_COEFF_RANGE};
use crate::estimator::density;
use crate::estimator::direction::tilt_vector_ne;
use crate::estimator::speed::G;

/// Steps in slower air than this are left out of the fit: there the tilt
/// the position loop needs to chase its own GNSS wander (a few tenths of a
/// degree) is as large as the drag's, and in speed space such steps would
/// carry the most weight. Measured in the accuracy bench: with them in, k
/// came out 20 % high and turns at 2 to 6 m/s read 0.2-0.3 m/s low.
pub const MIN_AIR_SPEED_MPS: f64 = 2.0;

/// One equation per usable step: force along the flow = sum of terms.
/// Columns: q, v, [q tan^2(alpha)], then q cos(n psi), q sin(n psi) per order; beside
/// each row its density and reference air speed.
/// The fit's equations: rows, right-hand sides, and what else each row
/// knows ([`RowAt`]).
type Equations = (Vec<Vec<f64>>, Vec<f64>, Vec<RowAt>);

/// Beside each row: its density and reference air speed, its force across
/// the flow (positive clockwise of upwind, N), its q (the dynamic
/// pressure times the tilt term's factor where that is held) and its flow
/// angle (rad): what the side force is fitted on.
#[derive(Debug, Clone, Copy)]
struct RowAt {
    rho: f64,
    v: f64,
    side: f64,
    q: f64,
    psi: f64,
}

impl RowAt {
    /// The weight that turns this row's force residual into speed: one
    /// over dF/dv = rho CdA v + k for drag area `cda` and linear term `k`.
    fn speed_weight(&self, cda: f64, k: f64) -> f64 {
        1.0 / (self.rho * cda * self.v + k).max(1e-3)
    }
}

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
            rv.push(RowAt {
                rho,
                v,
                side: weight * (-tilt[0] * upwind[1] + tilt[1] * upwind[0]),
                q,
                psi,
            });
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
    if x[0] > 0.0 {
        let w: Vec<f64> = rv.iter().map(|r| r.speed_weight(x[0], x[1])).collect();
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
        side_harmonics: Vec::new(),
    };
    if drag.tilt_coeff != 0.0 {
        drag.tilt_judged_deg = steepest_lean_deg(turns);
    }
    drag.side_harmonics = fit_side(af, turns, &drag, &side_orders(af, turns));
    if spec.even_split && !spec.linear {
        // Half the force at the turns' speed from each term.
        let v0 = mean_speed(turns);
        let f0 = hover_force(&drag, v0, density::RHO_SEA_LEVEL, af.mass_kg * G);
        drag.cd_area_m2 *= 0.5;
        drag.linear_coeff = 0.5 * f0 / v0.max(0.1);
    }
    Ok(drag)
}

/// The orders the side force is fitted on: those [`super::default_orders`]
/// gives the drag area, whatever form the drag's own fit took (its side
/// force is the body's shape, not its drag's form).
fn side_orders(af: &Airframe, turns: &[&RefTurn]) -> Vec<u32> {
    let min_steps = turns.iter().map(|t| t.steps.len()).min().unwrap_or(0);
    super::calibration::orders_for(af, min_steps)
}

/// The side force of `drag` from reference turns: every step's force
/// across the flow (its tilt's, positive clockwise of upwind) against q
/// cos(n psi), q sin(n psi) for each of `orders`, least squares weighted
/// into speed as the drag's own fit is (by one over dF/dv), relative to
/// `drag.cd_area_m2`. No mean term: a compass's steady error would feed
/// it. Empty where the turns cannot tell it (no orders, too few steps, a
/// fit whose amplitudes sum to 0.9 or more).
pub fn fit_side(af: &Airframe, turns: &[&RefTurn], drag: &DragParams, orders: &[u32]) -> Vec<Harmonic> {
    let spec = FitSpec::new(Vec::new(), TiltTerm::Held(drag.tilt_coeff));
    let (_, _, rv) = rows(af, turns, &spec);
    if orders.is_empty()
        || rv.len() < 2 * orders.len() + 2
        || drag.cd_area_m2.is_nan()
        || drag.cd_area_m2 <= 0.0
    {
        return Vec::new();
    }
    let a: Vec<Vec<f64>> = rv
        .iter()
        .map(|r| {
            orders
                .iter()
                .flat_map(|&n| {
                    let n = f64::from(n);
                    [r.q * (n * r.psi).cos(), r.q * (n * r.psi).sin()]
                })
                .collect()
        })
        .collect();
    let side: Vec<f64> = rv.iter().map(|r| r.side).collect();
    let w: Vec<f64> = rv
        .iter()
        .map(|r| r.speed_weight(drag.cd_area_m2, drag.linear_coeff))
        .collect();
    let cols: Vec<usize> = (0..2 * orders.len()).collect();
    let Some(y) = solve(&a, &side, &cols, &w) else {
        return Vec::new();
    };
    let hs: Vec<Harmonic> = orders
        .iter()
        .enumerate()
        .map(|(k, &n)| Harmonic {
            order: n,
            cos: y[2 * k] / drag.cd_area_m2,
            sin: y[2 * k + 1] / drag.cd_area_m2,
        })
        .collect();
    let total: f64 = hs.iter().map(|h| h.cos.hypot(h.sin)).sum();
    if total.is_finite() && total < 0.9 {
        hs
    } else {
        Vec::new()
    }
}

/// The steepest lean of any step of `turns`, degrees.
pub(super) fn steepest_lean_deg(turns: &[&RefTurn]) -> Option<f64> {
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
pub(super) fn mean_speed(turns: &[&RefTurn]) -> f64 {
    turns.iter().map(|t| t.speed_mps).sum::<f64>() / turns.len().max(1) as f64
}

/// The drag force on a hovering vehicle in air speed `v` (the mean over
/// headings: no harmonics), solving for the tilt it leans to, N.
pub(super) fn hover_force(d: &DragParams, v: f64, rho: f64, weight: f64) -> f64 {
    let mut t = 0.0;
    for _ in 0..50 {
        t = crate::estimator::speed::drag_force(v, rho, d.cd_area_m2 * d.tilt_factor(t), d.linear_coeff)
            / weight;
    }
    t * weight
}

/// The air speed `d` reads from a hovering vehicle's drag force, m/s.
pub(super) fn hover_speed(d: &DragParams, force: f64, rho: f64, weight: f64) -> f64 {
    let cda = d.cd_area_m2 * d.tilt_factor(force / weight);
    crate::estimator::speed::invert_drag(force, rho, cda.max(1e-9), d.linear_coeff.max(0.0))
}
