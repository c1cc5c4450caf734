//! The least squares of the self-calibration. Levenberg-Marquardt on every
//! segment's tilt residual (the priors and pins as further residuals),
//! started from a guess of the wind and the airframe's drag, gives the
//! parameters and their covariance.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

use super::model::{drag_guess, predict, Layout, Seg};
use super::SelfCalError;
use crate::airframe::Airframe;
use crate::estimator::speed::G;

/// A pinned parameter's standard deviation, relative to its value: a
/// pin holds it, and the covariance of the others is what it would be
/// with the parameter known.
const PIN_REL_SD: f64 = 1e-6;

/// The least a fit with gusts scales its covariance by: gusts of a sixth
/// of the prior's sd, squared (see `solve`).
const GUST_VARIANCE_FLOOR: f64 = 1.0 / 36.0;

struct Problem<'a> {
    layout: &'a Layout,
    segs: &'a [Seg],
    t0: f64,
    weight_n: f64,
    p: DVector<f64>,
}

impl Problem<'_> {
    fn residual_vec(&self, p: &DVector<f64>) -> DVector<f64> {
        let l = self.layout;
        let n = 2 * self.segs.len();
        let prior = usize::from(l.cda_prior.is_some());
        let mut r = DVector::zeros(n + l.extra_residuals());
        for (i, s) in self.segs.iter().enumerate() {
            let pred = predict(l, p, s, self.t0, self.weight_n, l.gust(p, i));
            r[2 * i] = (s.tilt[0] - pred[0]) / s.sigma;
            r[2 * i + 1] = (s.tilt[1] - pred[1]) / s.sigma;
        }
        if let Some((mean, sd)) = l.cda_prior {
            // One more "measurement": the tape-measure's C_D A.
            r[n] = (p[l.cda()] - mean) / sd;
        }
        if let Some((sd, segs)) = l.gusts {
            // The gusts' prior: each one more "measurement", of zero.
            for i in 0..segs {
                let g = l.gust(p, i);
                r[n + prior + 2 * i] = g[0] / sd;
                r[n + prior + 2 * i + 1] = g[1] / sd;
            }
        }
        let pinned = n + prior + l.gust_residuals();
        for (k, &(i, v)) in l.pins.iter().enumerate() {
            r[pinned + k] = (p[i] - v) / (PIN_REL_SD * v.abs().max(1e-3));
        }
        r
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.p.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.residual_vec(&self.p);
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        // Central differences: the model is smooth and cheap.
        let n = self.p.len();
        let m = 2 * self.segs.len() + self.layout.extra_residuals();
        let mut j = DMatrix::zeros(m, n);
        for c in 0..n {
            let h = 1e-6 * self.p[c].abs().max(1e-3);
            let mut a = self.p.clone();
            let mut b = self.p.clone();
            a[c] += h;
            b[c] -= h;
            let col = (self.residual_vec(&a) - self.residual_vec(&b)) / (2.0 * h);
            j.set_column(c, &col);
        }
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

#[derive(Clone)]
pub(super) struct Fit {
    pub(super) p: DVector<f64>,
    /// The covariance as the residuals scale it (see `solve`): the
    /// standard errors reported.
    pub(super) cov: DMatrix<f64>,
    /// The covariance never scaled below the noise model's: what the
    /// refusals judge by, so a pattern is refused for its design and not
    /// passed or refused by how calm its air happened to be (PX4 SIH has
    /// no turbulence at all, and its linear drag fits C_D A a few
    /// thousandths below zero, well inside this error).
    pub(super) design: DMatrix<f64>,
    pub(super) normalised_rms: f64,
}

/// `start`: where to begin (its first parameters, in this layout's order),
/// else a guess from the mean tilt and the airframe.
pub(super) fn solve(
    layout: &Layout,
    segs: &[Seg],
    af: &Airframe,
    start: Option<&DVector<f64>>,
) -> Result<Fit, SelfCalError> {
    let weight_n = af.mass_kg * G;
    let t0 = segs.iter().map(|s| s.t).fold(f64::INFINITY, f64::min);
    // Start: the wind is the mean ground velocity's opposite plus what a
    // mid-sized drag model makes of the mean tilt; C_D A and k from the
    // airframe's guess when it has one.
    let (cda0, k0) = drag_guess(af);
    let mut p = DVector::zeros(layout.len());
    let mean_tilt = segs
        .iter()
        .fold([0.0, 0.0], |a, s| [a[0] + s.tilt[0], a[1] + s.tilt[1]]);
    let n = segs.len() as f64;
    let (mtn, mte) = (mean_tilt[0] / n, mean_tilt[1] / n);
    let mg = [
        segs.iter().map(|s| s.ground[0]).sum::<f64>() / n,
        segs.iter().map(|s| s.ground[1]).sum::<f64>() / n,
    ];
    let f = weight_n * mtn.hypot(mte);
    let v0 = crate::estimator::speed::invert_drag(f, 1.2, cda0, k0);
    if f > 0.0 {
        // Tilt leans into the wind: the air goes the other way.
        p[0] = mg[0] - v0 * mtn * weight_n / f;
        p[1] = mg[1] - v0 * mte * weight_n / f;
    }
    let c = layout.cda();
    p[c] = cda0;
    p[c + 1] = k0;
    if let Some(x) = start {
        let k = layout.len().min(x.len());
        p.rows_mut(0, k).copy_from(&x.rows(0, k));
    }
    let problem = Problem {
        layout,
        segs,
        t0,
        weight_n,
        p,
    };
    let (problem, report) = LevenbergMarquardt::new().with_patience(200).minimize(problem);
    if !report.termination.was_successful() {
        return Err(SelfCalError::NoConvergence(format!("{:?}", report.termination)));
    }
    let r = problem
        .residuals()
        .ok_or_else(|| SelfCalError::NoConvergence("non-finite residuals".into()))?;
    let j = problem
        .jacobian()
        .ok_or_else(|| SelfCalError::NoConvergence("non-finite Jacobian".into()))?;
    let dof = (r.len() as f64 - layout.len() as f64).max(1.0);
    let s2 = r.norm_squared() / dof;
    let jtj = j.transpose() * &j;
    // The covariance scaled by the residuals' variance per degree of
    // freedom. Without gusts the noise is the tilt's floor, and a fit
    // tighter than that is luck: never scaled below it. With gusts the
    // misfit is theirs, and their prior is a guess for air rougher than
    // the bench's (gust_sd_mps): the legs' own scatter then says how
    // rough the air was, down to gusts a sixth of the prior's (0.1 m/s
    // for 0.6). Held at 1 as well, the drag-free wind's error was 2 to 5
    // times the error found on the accuracy bench, whose legs' gusts are
    // 0.14-0.33 m/s (docs/src/validation.md, self-calibration).
    let floor = if layout.gusts.is_some() {
        GUST_VARIANCE_FLOOR
    } else {
        1.0
    };
    let inverse = jtj.clone().try_inverse().ok_or(SelfCalError::Unobservable(
        "the parameter set",
        f64::INFINITY,
        0.0,
    ))?;
    Ok(Fit {
        p: problem.p,
        cov: &inverse * s2.max(floor),
        design: inverse * s2.max(1.0),
        normalised_rms: (r.norm_squared() / r.len() as f64).sqrt(),
    })
}

/// The standard deviation of `g . (p[i], p[i + 1])` under the covariance
/// `m`: of the drag at a speed (C_D A and k) or of the wind's speed (its
/// two components).
pub(super) fn sd_along(m: &DMatrix<f64>, i: usize, g: [f64; 2]) -> f64 {
    (g[0] * g[0] * m[(i, i)] + 2.0 * g[0] * g[1] * m[(i, i + 1)] + g[1] * g[1] * m[(i + 1, i + 1)])
        .max(0.0)
        .sqrt()
}
