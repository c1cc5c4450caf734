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

use crate::airframe::{Airframe, DragParams, Harmonic};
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

fn rows(af: &Airframe, turns: &[&RefTurn], orders: &[u32]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let weight = af.mass_kg * G;
    let (mut a, mut b) = (Vec::new(), Vec::new());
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
            if v < 0.3 {
                continue;
            }
            let upwind = [-u[0] / v, -u[1] / v];
            let tilt = tilt_vector_ne(s.roll_deg, s.pitch_deg, s.heading_deg);
            let force = weight * (tilt[0] * upwind[0] + tilt[1] * upwind[1]);
            let psi =
                (upwind[1].atan2(upwind[0]) - s.heading_deg.to_radians()).rem_euclid(std::f64::consts::TAU);
            let q = 0.5 * density::density(af.air_density, s) * v * v;
            let mut row = vec![q, v];
            for &n in orders {
                let n = f64::from(n);
                row.push(q * (n * psi).cos());
                row.push(q * (n * psi).sin());
            }
            a.push(row);
            b.push(force);
        }
    }
    (a, b)
}

fn solve(a: &[Vec<f64>], b: &[f64], cols: &[usize]) -> Option<Vec<f64>> {
    let m = DMatrix::from_fn(a.len(), cols.len(), |i, j| a[i][cols[j]]);
    let y = DVector::from_column_slice(b);
    let svd = m.svd(true, true);
    let x = svd.solve(&y, 1e-12).ok()?;
    Some(x.iter().copied().collect())
}

/// Fit the drag model (harmonics up to `orders`) from reference turns.
pub fn fit(af: &Airframe, turns: &[&RefTurn], orders: u32) -> Result<DragParams, CalibrateError> {
    fit_orders(af, turns, &(1..=orders).collect::<Vec<_>>())
}

/// Fit the drag model with exactly these harmonic orders (e.g. 1, 2 and a
/// quad's 4: the arms' windage, without the 3rd that nothing causes).
pub fn fit_orders(af: &Airframe, turns: &[&RefTurn], orders: &[u32]) -> Result<DragParams, CalibrateError> {
    let (a, b) = rows(af, turns, orders);
    let unknowns = 2 + 2 * orders.len();
    if a.len() < unknowns + 2 {
        return Err(CalibrateError::TooFewSteps {
            equations: a.len(),
            unknowns,
        });
    }
    let all: Vec<usize> = (0..unknowns).collect();
    let mut x = solve(&a, &b, &all).ok_or_else(|| CalibrateError::Degenerate("no solution".into()))?;
    if x[1] < 0.0 {
        // Negative linear drag is unphysical: refit with k = 0.
        let no_k: Vec<usize> = all.iter().copied().filter(|&c| c != 1).collect();
        let y = solve(&a, &b, &no_k).ok_or_else(|| CalibrateError::Degenerate("no solution".into()))?;
        x = std::iter::once(y[0])
            .chain(std::iter::once(0.0))
            .chain(y[1..].iter().copied())
            .collect();
    }
    let a0 = x[0];
    if !(a0.is_finite() && a0 > 0.0) {
        return Err(CalibrateError::Degenerate(format!("CdA {a0} <= 0")));
    }
    let harmonics = orders
        .iter()
        .enumerate()
        .map(|(k, &n)| {
            let i = 2 + 2 * k;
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
    let (speed, err) = match estimate(&a, &t.steps, opts) {
        Ok(e) => (e.speed_mps, wrap_180(e.from_deg - t.from_deg)),
        Err(_) => (f64::NAN, f64::NAN),
    };
    Residual {
        name: t.name.clone(),
        ref_speed_mps: t.speed_mps,
        speed_mps: speed,
        from_error_deg: err,
    }
}

/// Fit on all turns, report residuals and leave-one-out errors.
pub fn calibrate(af: &Airframe, turns: &[RefTurn], orders: u32) -> Result<Calibration, CalibrateError> {
    calibrate_orders(af, turns, &(1..=orders).collect::<Vec<_>>())
}

/// The harmonic orders to fit by default: 1 and 2 (an asymmetric body,
/// and one longer than it is wide), plus the frame's arm symmetry (4 for a
/// quad, 6 for a hexa, 8 for an octo) when every turn has enough steps to
/// tell it from the mean (more than twice the order: 16 steps resolve a
/// quad's 4th harmonic, 5 do not).
pub fn default_orders(af: &Airframe, turns: &[RefTurn]) -> Vec<u32> {
    let mut v = vec![1, 2];
    let arms = af.motors.len();
    let min_steps = turns.iter().map(|t| t.steps.len()).min().unwrap_or(0);
    if arms >= 3 && min_steps > 2 * arms {
        if let Ok(n) = u32::try_from(arms) {
            v.push(n);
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
    let refs: Vec<&RefTurn> = turns.iter().collect();
    let drag = fit_orders(af, &refs, orders)?;
    let residuals = turns.iter().map(|t| residual(af, &drag, t)).collect();
    let leave_one_out = (0..turns.len())
        .filter_map(|j| {
            let others: Vec<&RefTurn> = turns
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != j)
                .map(|(_, t)| t)
                .collect();
            fit_orders(af, &others, orders)
                .ok()
                .map(|d| residual(af, &d, &turns[j]))
        })
        .collect();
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
