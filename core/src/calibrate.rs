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

/// What a calibration fits beside C_D A and k.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSpec {
    /// Harmonic orders of C_D A against the flow angle.
    pub orders: Vec<u32>,
    /// The tilt term of the drag area (`tilt_coeff`).
    pub tilt: TiltTerm,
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
) -> Option<Vec<f64>> {
    let mut cols: Vec<usize> = (0..unknowns).collect();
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
        &FitSpec {
            orders: orders.to_vec(),
            tilt: TiltTerm::Held(CROSS_FLOW_TILT_COEFF),
        },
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
    if a.len() < unknowns + 2 {
        return Err(CalibrateError::TooFewSteps {
            equations: a.len(),
            unknowns,
        });
    }
    let signed: Vec<usize> = vec![1];
    let degenerate = || CalibrateError::Degenerate("no solution".into());
    let ones = vec![1.0; a.len()];
    let mut x = solve_physical(&a, &b, &ones, unknowns, &signed).ok_or_else(degenerate)?;
    let slope = |x: &[f64], (rho, v): (f64, f64)| rho * x[0] * v + x[1];
    if x[0] > 0.0 {
        let w: Vec<f64> = rv.iter().map(|&r| 1.0 / slope(&x, r).max(1e-3)).collect();
        x = solve_physical(&a, &b, &w, unknowns, &signed).ok_or_else(degenerate)?;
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
    Ok(DragParams {
        cd_area_m2: a0,
        linear_coeff: x[1],
        tilt_coeff: match spec.tilt {
            TiltTerm::Fitted => (x[2] / a0).clamp(*TILT_COEFF_RANGE.start(), *TILT_COEFF_RANGE.end()),
            TiltTerm::Held(g) => g,
        },
        model_sd_mps: 0.0,
        harmonics,
    })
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
        &FitSpec {
            orders: orders.to_vec(),
            tilt: TiltTerm::Held(CROSS_FLOW_TILT_COEFF),
        },
    )
}

/// [`calibrate`] as `spec` says.
pub fn calibrate_spec(
    af: &Airframe,
    turns: &[RefTurn],
    spec: &FitSpec,
) -> Result<Calibration, CalibrateError> {
    let refs: Vec<&RefTurn> = turns.iter().collect();
    let drag = fit_spec(af, &refs, spec)?;
    let residuals = turns.iter().map(|t| residual(af, &drag, t)).collect();
    let leave_one_out = (0..turns.len())
        .filter_map(|j| {
            let others: Vec<&RefTurn> = turns
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != j)
                .map(|(_, t)| t)
                .collect();
            fit_spec(af, &others, spec)
                .ok()
                .map(|d| residual(af, &d, &turns[j]))
        })
        .collect::<Vec<_>>();
    // The model's own error for one turn: the leave-one-out error less
    // what the turns' scatter already explains (both in quadrature).
    let mut drag = drag;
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
    Ok(Calibration {
        drag,
        residuals,
        leave_one_out,
    })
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
        let spec = |tilt| FitSpec {
            orders: Vec::new(),
            tilt,
        };
        let held = calibrate_spec(&af, &set, &spec(TiltTerm::Held(CROSS_FLOW_TILT_COEFF))).unwrap();
        assert!((held.drag.cd_area_m2 - 0.05).abs() < 1e-6, "{:?}", held.drag);
        assert!((held.drag.linear_coeff - 0.16).abs() < 1e-5, "{:?}", held.drag);
        assert_eq!(held.drag.tilt_coeff, CROSS_FLOW_TILT_COEFF);
        assert!(
            speed_rms(&held.leave_one_out) < 1e-3,
            "{}",
            speed_rms(&held.leave_one_out)
        );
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
}
