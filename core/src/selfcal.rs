//! Self-calibration: the drag model and the wind together, from flight at
//! known ground velocities, without a reference anemometer.
//!
//! In a steady wind `w` (where the air goes, NE), a vehicle flying at ground
//! velocity `g` moves through the air at `g - w`; the air relative to the
//! vehicle moves at `u = w - g`, and the drag it puts on the vehicle points
//! along `u`. Holding a steady velocity the thrust's horizontal part
//! balances that drag, so the tilt vector (where the thrust leans, as
//! [`tilt_vector_ne`] gives it) is `-D(|u|, psi) u_hat / (m g)` (METHOD.md
//! section 2, the force balance, with the drag model of `calibrate`). One
//! hover alone cannot tell C_D A from the wind speed: every (C_D A, |w|)
//! pair on one curve explains it. Several segments at different known
//! ground velocities change `u` by known amounts, and then the wind, C_D A,
//! k, the heading harmonics and a heading bias are all fixed by the tilts.
//!
//! The fit is nonlinear least squares (Levenberg-Marquardt, the
//! `levenberg-marquardt` crate on nalgebra): residuals are the measured
//! minus the predicted tilt vector of every segment, each component scaled
//! by the segment's own standard error; the parameter covariance is
//! `s^2 (J^T J)^-1` at the solution. The heading bias is observable because
//! the ground velocity comes from GNSS in the true frame while the tilt's
//! direction comes in the autopilot's heading frame.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

use crate::airframe::{tilt_factor, Airframe, DragParams, Harmonic, CROSS_FLOW_TILT_COEFF};
use crate::estimator::density;
use crate::estimator::direction::{attitude_of_tilt, tilt_vector_ne};
use crate::estimator::speed::G;
use crate::samples::StepSample;

/// Why a self-calibration cannot be trusted.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum SelfCalError {
    /// Not enough usable segments.
    #[error("{usable} usable segments (of {total}); need at least {need}: fly a longer pattern")]
    TooFewSegments {
        /// Segments with finite attitude and ground velocity.
        usable: usize,
        /// Segments given.
        total: usize,
        /// Needed for the parameters asked for.
        need: usize,
    },
    /// The ground velocities do not spread enough to separate drag from wind.
    #[error("ground speeds spread {spread:.1} m/s in {directions} directions; need {need_spread} m/s in 3 or more: fly legs at two speeds in several directions")]
    NotSpread {
        /// Largest minus smallest ground speed, m/s.
        spread: f64,
        /// Distinct directions of travel (45 deg bins).
        directions: usize,
        /// Required spread, m/s.
        need_spread: f64,
    },
    /// The solver did not converge.
    #[error("the fit did not converge: {0}")]
    NoConvergence(String),
    /// Converged, but some parameter is not determined by the data.
    #[error("{0} is not determined by this pattern (standard error {1:.3} against value {2:.3})")]
    Unobservable(&'static str, f64, f64),
    /// The wind changed during the pattern more than the noise allows.
    #[error("the fit leaves {0:.1} standard errors RMS per segment: the wind changed during the pattern, or the vehicle was not steady")]
    PoorFit(f64),
}

/// What to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfCalSpec {
    /// Harmonic orders of C_D A against the flow angle.
    pub orders: Vec<u32>,
    /// Fit a heading bias of the autopilot's frame.
    pub heading_bias: bool,
    /// Fit a wind changing linearly in time.
    pub wind_drift: bool,
    /// Take the airframe's C_D A (the tape-measure guess) as a prior with
    /// this relative standard deviation (None, the default: no prior).
    /// With 30 % the fit keeps C_D A at the guess: on the accuracy bench,
    /// whose guesses are within 3 % of the anemometer's C_D A, that read
    /// 0.129 m/s mean, but with the guess 25 % low or 33 % high 0.36 and
    /// 0.30, worse than no prior at all (0.18): a tape measure does not
    /// know C_D A to 30 %.
    pub cda_prior_rel_sd: Option<f64>,
    /// Turbulence: each segment's mean wind may differ from the pattern's
    /// by a gust of this 1-sigma, m/s, independent from segment to segment
    /// (None: one wind for every segment, the tilt's noise the same on
    /// every leg). A gust moves a leg's drag by more the faster the air
    /// goes past, so this weighs the fast legs less, as their noise
    /// deserves. 0.6 m/s, twice the bench's light turbulence (0.3 m/s),
    /// for air rougher than the bench's. With the C_D A prior above, 1.2
    /// left the legs too little say against the prior. Without the prior 0.3, 0.6 and
    /// 1.2 read 0.185, 0.181 and 0.187 m/s mean on the bench's 48
    /// patterns; at 1.2 every calm pattern was refused (the drag at 10
    /// m/s not determined to 25 %), at 0.6 three of twelve. A
    /// correlation from leg to leg (10, 20 or 40 s) did worse (with 1.2).
    pub gust_sd_mps: Option<f64>,
    /// The pattern's mean wind (north, east, where the air goes; m/s) when
    /// it is known from elsewhere, a mast beside the pattern or a
    /// simulator's truth: the drag is then fitted with the wind held there
    /// (the compass bias and the reported wind come from the second stage
    /// as always). None: the wind is fitted with the drag.
    pub known_wind: Option<[f64; 2]>,
    /// Each segment's mean wind (north, east, m/s), in the order given,
    /// when known from elsewhere (a simulator's truth): the drag is then
    /// fitted with every segment's wind held there, gusts and all. A
    /// diagnostic of what the pattern could give with its turbulence
    /// known; ignored unless it has one wind per segment.
    pub known_segment_winds: Option<Vec<[f64; 2]>>,
    /// The drag area's tilt term gamma (`DragParams::tilt_coeff`), held
    /// at this value (default [`CROSS_FLOW_TILT_COEFF`], as `calibrate`
    /// holds it): a pattern's legs in light wind lean too little to fit it.
    pub tilt_coeff: f64,
}

impl Default for SelfCalSpec {
    fn default() -> Self {
        Self {
            orders: vec![2, 4],
            heading_bias: true,
            wind_drift: false,
            cda_prior_rel_sd: None,
            gust_sd_mps: Some(0.6),
            known_wind: None,
            known_segment_winds: None,
            tilt_coeff: CROSS_FLOW_TILT_COEFF,
        }
    }
}

/// A parameter and its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Fitted value.
    pub value: f64,
    /// Standard error (from the covariance, scaled by the fit's residual).
    pub se: f64,
}

/// The outcome.
#[derive(Debug, Clone)]
pub struct SelfCalibration {
    /// The drag model (with `model_sd_mps` from the leave-one-out errors).
    pub drag: DragParams,
    /// Wind north component (where the air goes), m/s.
    pub wind_n: Estimate,
    /// Wind east component, m/s.
    pub wind_e: Estimate,
    /// Wind speed, m/s, and where it blows from, deg.
    pub wind_speed_mps: f64,
    /// Direction the wind comes from, deg.
    pub wind_from_deg: f64,
    /// The wind speed's standard error with the drag free (the first
    /// stage's covariance), m/s: how well the pattern tells the wind from
    /// the drag. The second stage's `wind_n`/`wind_e` errors hold the
    /// drag fixed and are smaller. In wind, a later point reads off by
    /// about the error of this speed (docs/src/validation.md,
    /// self-calibration), so this is a floor on what the airframe can give.
    pub wind_speed_se_mps: f64,
    /// C_D A, m^2.
    pub cd_area: Estimate,
    /// Linear coefficient k, N/(m/s).
    pub linear: Estimate,
    /// Heading bias (true minus reported heading), deg, when fitted.
    pub heading_bias_deg: Option<Estimate>,
    /// Per segment: air speed from the fitted wind, and the one its tilt gives with the fit, m/s.
    pub residuals: Vec<(f64, f64)>,
    /// Per segment left out in turn: the same with a fit from the others.
    pub leave_one_out: Vec<(f64, f64)>,
    /// RMS of the normalised residuals (about 1 when the noise model is right).
    pub normalised_rms: f64,
    /// Segments used.
    pub segments: usize,
}

/// A pinned parameter's standard deviation, relative to its value: a
/// pin holds it, and the covariance of the others is what it would be
/// with the parameter known.
const PIN_REL_SD: f64 = 1e-6;

/// Ground speeds must spread at least this much, m/s.
pub const MIN_SPEED_SPREAD_MPS: f64 = 2.0;

/// One segment's data, prepared.
#[derive(Debug, Clone, Copy)]
struct Seg {
    t: f64,
    tilt: [f64; 2],
    heading_rad: f64,
    ground: [f64; 2],
    rho: f64,
    /// Standard error of each tilt component (from the sample's scatter, or a floor).
    sigma: f64,
    /// Averaged over a whole turn ([`StepSample::is_turned`]): no flow
    /// angle, so neither the harmonics nor the body-frame tilt offset act.
    turned: bool,
}

/// A segment's tilt standard error: 0.25 deg of tilt, what light
/// turbulence and the position loop leave on a 7 s average (the
/// covariance is scaled by the fit's own residual in any case).
const SIGMA_FLOOR: f64 = 0.004_4;

/// The least a fit with gusts scales its covariance by: gusts of a sixth
/// of the prior's sd, squared (see `solve`).
const GUST_VARIANCE_FLOOR: f64 = 1.0 / 36.0;

fn prepare(af: &Airframe, segs: &[StepSample]) -> Vec<Seg> {
    segs.iter()
        .filter_map(|s| {
            let (vn, ve) = (s.vn_mps?, s.ve_mps?);
            let turned = s.is_turned();
            let heading = if turned { 0.0 } else { s.heading_deg };
            if ![s.roll_deg, s.pitch_deg, heading, vn, ve, s.t_s]
                .iter()
                .all(|v| v.is_finite())
            {
                return None;
            }
            Some(Seg {
                t: s.t_s,
                tilt: tilt_vector_ne(s.roll_deg, s.pitch_deg, heading),
                heading_rad: heading.to_radians(),
                ground: [vn, ve],
                rho: density::density(af.air_density, s),
                sigma: SIGMA_FLOOR,
                turned,
            })
        })
        .collect()
}

/// Parameter layout: [wn, we, (dwn, dwe), cda, k, (a_n, b_n)..., tx, ty, (bias)]:
/// tx, ty is a constant tilt offset in the body frame (an attitude
/// estimate's roll and pitch bias, or a centre of gravity off the thrust
/// axis), which the turns of a measurement average out but a pattern at
/// one heading would read as wind; the pattern varies the heading, so it
/// is fitted (and held at zero when every leg turned through a turn, which
/// averages it out of the tilt).
#[derive(Debug, Clone)]
struct Layout {
    drift: bool,
    orders: Vec<u32>,
    bias: bool,
    /// A prior on C_D A: (mean, standard deviation), m^2.
    cda_prior: Option<(f64, f64)>,
    /// Per-segment gusts (1-sigma m/s) and how many segments: two
    /// parameters each, after the others.
    gusts: Option<(f64, usize)>,
    /// Parameters held at a value (index, value): the drag, in the second
    /// stage of a fit with gusts.
    pins: Vec<(usize, f64)>,
    /// The drag area's tilt term, held.
    tilt_coeff: f64,
}

impl Layout {
    /// The parameters but the gusts.
    fn base_len(&self) -> usize {
        2 + 2 * usize::from(self.drift) + 2 + 2 * self.orders.len() + 2 + usize::from(self.bias)
    }
    fn len(&self) -> usize {
        self.base_len() + self.gusts.map_or(0, |(_, n)| 2 * n)
    }
    /// Segment i's gust (north, east), m/s.
    fn gust(&self, p: &DVector<f64>, i: usize) -> [f64; 2] {
        match self.gusts {
            Some((_, n)) if i < n => [p[self.base_len() + 2 * i], p[self.base_len() + 2 * i + 1]],
            _ => [0.0, 0.0],
        }
    }
    /// Residuals the gusts' prior adds.
    fn gust_residuals(&self) -> usize {
        self.gusts.map_or(0, |(_, n)| 2 * n)
    }
    /// Residuals beyond the segments': the C_D A prior, the gusts', the pins.
    fn extra_residuals(&self) -> usize {
        usize::from(self.cda_prior.is_some()) + self.gust_residuals() + self.pins.len()
    }
    /// The drag's parameters: C_D A, k and the harmonics.
    fn drag_indices(&self) -> std::ops::Range<usize> {
        self.cda()..self.cda() + 2 + 2 * self.orders.len()
    }
    fn offset(&self) -> usize {
        self.cda() + 2 + 2 * self.orders.len()
    }
    fn cda(&self) -> usize {
        2 + 2 * usize::from(self.drift)
    }
    fn bias(&self) -> Option<usize> {
        self.bias.then(|| self.base_len() - 1)
    }
}

/// The model's predicted tilt vector for one segment.
fn predict(l: &Layout, p: &DVector<f64>, s: &Seg, t0: f64, weight_n: f64, gust: [f64; 2]) -> [f64; 2] {
    let (mut wn, mut we) = (p[0] + gust[0], p[1] + gust[1]);
    if l.drift {
        wn += p[2] * (s.t - t0);
        we += p[3] * (s.t - t0);
    }
    let c = l.cda();
    let (cda, k) = (p[c], p[c + 1]);
    let bias = l.bias().map_or(0.0, |i| p[i]);
    let u = [wn - s.ground[0], we - s.ground[1]];
    let v = u[0].hypot(u[1]);
    if v < 1e-6 {
        return [0.0, 0.0];
    }
    // psi: where the air comes from, clockwise from the (true) nose.
    let from = (-u[1]).atan2(-u[0]);
    let psi = from - (s.heading_rad + bias);
    let mut rel = 1.0;
    let mut d_rel = 0.0;
    let orders = if s.turned { &[][..] } else { &l.orders[..] };
    for (j, &n) in orders.iter().enumerate() {
        let n = f64::from(n);
        let (a, b) = (p[c + 2 + 2 * j], p[c + 3 + 2 * j]);
        rel += a * (n * psi).cos() + b * (n * psi).sin();
        d_rel += n * (-a * (n * psi).sin() + b * (n * psi).cos());
    }
    // The drag area at the segment's measured tilt, as a measurement
    // reads it (`DragParams::tilt_factor`).
    let q = 0.5 * s.rho * v * v * tilt_factor(l.tilt_coeff, s.tilt[0].hypot(s.tilt[1]));
    let d = q * cda * rel + k * v;
    // A drag area that changes with the flow angle goes with a side force,
    // -1/2 dCdA/dpsi q, towards decreasing psi (for the 2nd harmonic
    // exactly a body with different drag areas along x and y): the force
    // leans off the flow, which a 16-step turn averages out but a pattern
    // at a few headings does not. Along the air's motion u / v and across
    // it, (u_e, -u_n) / v being the direction of increasing psi's opposite.
    let side = -0.5 * q * cda * d_rel;
    let fn_ = d * u[0] / v + side * (-u[1] / v);
    let fe = d * u[1] / v + side * (u[0] / v);
    // True-frame tilt, then into the autopilot's frame (rotated by -bias).
    let tn = -fn_ / weight_n;
    let te = -fe / weight_n;
    let (sb, cb) = bias.sin_cos();
    let (ox, oy) = if s.turned {
        (0.0, 0.0)
    } else {
        (p[l.offset()], p[l.offset() + 1])
    };
    // The body-frame offset rotated by the reported heading (x forward,
    // y right; north, east as tilt_vector_ne).
    let (sh, ch) = s.heading_rad.sin_cos();
    [
        cb * tn + sb * te + ch * ox - sh * oy,
        -sb * tn + cb * te + sh * ox + ch * oy,
    ]
}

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

/// Distinct directions of travel among segments faster than 0.5 m/s, in 45 deg bins.
fn directions(segs: &[Seg]) -> usize {
    let mut bins = [false; 8];
    for s in segs {
        if s.ground[0].hypot(s.ground[1]) > 0.5 {
            let a = s.ground[1].atan2(s.ground[0]).to_degrees().rem_euclid(360.0);
            bins[((a / 45.0).round() as usize) % 8] = true;
        }
    }
    bins.iter().filter(|b| **b).count()
}

#[derive(Clone)]
struct Fit {
    p: DVector<f64>,
    /// The covariance as the residuals scale it (see `solve`): the
    /// standard errors reported.
    cov: DMatrix<f64>,
    /// The covariance never scaled below the noise model's: what the
    /// refusals judge by, so a pattern is refused for its design and not
    /// passed or refused by how calm its air happened to be (PX4 SIH has
    /// no turbulence at all, and its linear drag fits C_D A a few
    /// thousandths below zero, well inside this error).
    design: DMatrix<f64>,
    normalised_rms: f64,
}

/// `start`: where to begin (its first parameters, in this layout's order),
/// else a guess from the mean tilt and the airframe.
fn solve(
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
fn sd_along(m: &DMatrix<f64>, i: usize, g: [f64; 2]) -> f64 {
    (g[0] * g[0] * m[(i, i)] + 2.0 * g[0] * g[1] * m[(i, i + 1)] + g[1] * g[1] * m[(i + 1, i + 1)])
        .max(0.0)
        .sqrt()
}

/// C_D A (m^2) and k (N/(m/s)) as known before any self-calibration: the
/// airframe's drag model, or for an airframe without one (the paper's
/// speed model) 0.025 m^2 and 0.1 N/(m/s) per kg, about an X500's.
pub fn drag_guess(af: &Airframe) -> (f64, f64) {
    af.drag
        .as_ref()
        .map_or((0.05 * af.mass_kg / 2.0, 0.1 * af.mass_kg), |d| {
            (d.cd_area_m2.max(1e-3), d.linear_coeff)
        })
}

/// Air speed the fit gives a segment from its ground velocity, and the one
/// its tilt gives through the fitted drag model along the same flow.
fn speeds(layout: &Layout, p: &DVector<f64>, s: &Seg, t0: f64, weight_n: f64, gust: [f64; 2]) -> (f64, f64) {
    let (mut wn, mut we) = (p[0] + gust[0], p[1] + gust[1]);
    if layout.drift {
        wn += p[2] * (s.t - t0);
        we += p[3] * (s.t - t0);
    }
    let u = [wn - s.ground[0], we - s.ground[1]];
    let v = u[0].hypot(u[1]);
    let c = layout.cda();
    let bias = layout.bias().map_or(0.0, |i| p[i]);
    let psi = (-u[1]).atan2(-u[0]) - (s.heading_rad + bias);
    let mut rel = 1.0;
    let orders = if s.turned { &[][..] } else { &layout.orders[..] };
    for (j, &n) in orders.iter().enumerate() {
        let n = f64::from(n);
        rel += p[c + 2 + 2 * j] * (n * psi).cos() + p[c + 3 + 2 * j] * (n * psi).sin();
    }
    let tan_alpha = s.tilt[0].hypot(s.tilt[1]);
    let force = weight_n * tan_alpha;
    let cda = p[c] * rel * tilt_factor(layout.tilt_coeff, tan_alpha);
    let from_tilt = crate::estimator::speed::invert_drag(force, s.rho, cda.max(1e-6), p[c + 1].max(0.0));
    (v, from_tilt)
}

/// Fit drag and wind from pattern segments (one [`StepSample`] per steady
/// segment: its mean attitude, ground velocity and air data).
pub fn self_calibrate(
    af: &Airframe,
    segments: &[StepSample],
    spec: &SelfCalSpec,
) -> Result<SelfCalibration, SelfCalError> {
    let segs = prepare(af, segments);
    // Legs turned through whole turns (the default pattern) see no single
    // flow angle: with every leg so, the harmonics and the tilt offset are
    // not in the data (the offset is held at zero).
    let all_turned = !segs.is_empty() && segs.iter().all(|s| s.turned);
    let mut layout = Layout {
        drift: spec.wind_drift,
        orders: if all_turned {
            Vec::new()
        } else {
            spec.orders.clone()
        },
        bias: spec.heading_bias,
        cda_prior: match (spec.cda_prior_rel_sd, &af.drag) {
            (Some(rel), Some(d)) if d.cd_area_m2 > 0.0 => Some((d.cd_area_m2, rel * d.cd_area_m2)),
            _ => None,
        },
        gusts: spec.gust_sd_mps.map(|g| (g, segs.len())),
        pins: spec.known_wind.map_or(Vec::new(), |w| vec![(0, w[0]), (1, w[1])]),
        tilt_coeff: spec.tilt_coeff,
    };
    if let Some(w) = spec
        .known_segment_winds
        .as_ref()
        .filter(|w| w.len() == segs.len())
    {
        // The pattern's wind at the segments' mean, each segment's gust
        // the rest, all held.
        let n = w.len() as f64;
        let mean = [
            w.iter().map(|x| x[0]).sum::<f64>() / n,
            w.iter().map(|x| x[1]).sum::<f64>() / n,
        ];
        let sd = layout.gusts.map_or(1.0, |(g, _)| g);
        layout.gusts = Some((sd, w.len()));
        let base = layout.base_len();
        layout.pins = vec![(0, mean[0]), (1, mean[1])];
        for (i, x) in w.iter().enumerate() {
            layout.pins.push((base + 2 * i, x[0] - mean[0]));
            layout.pins.push((base + 2 * i + 1, x[1] - mean[1]));
        }
    }
    if all_turned {
        let o = layout.offset();
        layout.pins.push((o, 0.0));
        layout.pins.push((o + 1, 0.0));
    }
    let need = layout.base_len().div_ceil(2) + 3;
    if segs.len() < need {
        return Err(SelfCalError::TooFewSegments {
            usable: segs.len(),
            total: segments.len(),
            need,
        });
    }
    let gs: Vec<f64> = segs.iter().map(|s| s.ground[0].hypot(s.ground[1])).collect();
    let spread = gs.iter().copied().fold(f64::MIN, f64::max) - gs.iter().copied().fold(f64::MAX, f64::min);
    let dirs = directions(&segs);
    if spread < MIN_SPEED_SPREAD_MPS || dirs < 3 {
        return Err(SelfCalError::NotSpread {
            spread,
            directions: dirs,
            need_spread: MIN_SPEED_SPREAD_MPS,
        });
    }
    // Harmonics scale C_D A: with a drag area that the plain model cannot
    // tell from zero they are not determined, and the solver wanders in
    // their flat directions (7400 evaluations, 28 s in a debug build, on
    // PX4 SIH's linear drag) before the check below throws them out. So
    // ask the plain model first.
    if !layout.orders.is_empty() {
        let plain = Layout {
            orders: Vec::new(),
            ..layout.clone()
        };
        if let Ok(f) = solve(&plain, &segs, af, None) {
            let c = plain.cda();
            if f.p[c] <= 2.0 * f.design[(c, c)].max(0.0).sqrt() {
                let plain = SelfCalSpec {
                    orders: Vec::new(),
                    ..spec.clone()
                };
                return self_calibrate(af, segments, &plain);
            }
        }
    }
    let fit = match solve(&layout, &segs, af, None) {
        Ok(f) => f,
        // Harmonics that the data cannot fix (a drag area near zero) can
        // keep the solver wandering: try the plain model before giving up.
        Err(SelfCalError::NoConvergence(_)) if !layout.orders.is_empty() => {
            let plain = SelfCalSpec {
                orders: Vec::new(),
                ..spec.clone()
            };
            return self_calibrate(af, segments, &plain);
        }
        Err(e) => return Err(e),
    };
    // Harmonics scale C_D A: where it is near zero they are not determined
    // and come out as noise too large for an airframe to carry (the
    // airframe refuses amplitudes summing to 0.9). Then fit without them.
    let c = layout.cda();
    let amplitude: f64 = (0..layout.orders.len())
        .map(|j| fit.p[c + 2 + 2 * j].hypot(fit.p[c + 3 + 2 * j]))
        .sum();
    if amplitude >= 0.9 {
        let plain = SelfCalSpec {
            orders: Vec::new(),
            ..spec.clone()
        };
        return self_calibrate(af, segments, &plain);
    }
    // Second stage, with gusts: the drag held where the first put it, the
    // wind, tilt offset and compass bias fitted again with one wind for the
    // whole pattern. The gusts weigh the legs right for the drag, but they
    // also give every leg a wind direction of its own to explain its lean
    // with, which left the compass bias two to three times less certain
    // than it was (the bench: +-3.5 to 6 deg, where it was found within 1
    // to 2 of the truth).
    let (wfit, wlayout) = if layout.gusts.is_some() {
        let l = Layout {
            gusts: None,
            pins: layout
                .drag_indices()
                .map(|i| (i, fit.p[i]))
                .chain(
                    layout
                        .pins
                        .iter()
                        .copied()
                        .filter(|(i, _)| *i >= layout.offset() && *i < layout.base_len()),
                )
                .collect(),
            ..layout.clone()
        };
        (solve(&l, &segs, af, Some(&fit.p))?, l)
    } else {
        (fit.clone(), layout.clone())
    };
    let se = |i: usize| fit.cov[(i, i)].max(0.0).sqrt();
    let wse = |i: usize| wfit.cov[(i, i)].max(0.0).sqrt();
    let c = layout.cda();
    let (cda, k) = (fit.p[c], fit.p[c + 1]);
    // What must be determined is the drag itself, not how it splits into
    // its quadratic and linear parts: a frame whose drag is nearly linear
    // (rotor drag dominating, as PX4 SIH's is by construction) has a C_D A
    // near zero, and that is an answer. So: the drag force at 10 m/s of
    // air (where a pattern flown in calm air must extrapolate to measure
    // the upper half of the range) to within a quarter, and C_D A not
    // negative beyond its error.
    let (v_ref, rho_ref) = (10.0, 1.2);
    let g = [0.5 * rho_ref * v_ref * v_ref, v_ref];
    let f_ref = g[0] * cda + g[1] * k;
    let (f_se, f_design) = (sd_along(&fit.cov, c, g), sd_along(&fit.design, c, g));
    if !(f_ref.is_finite() && f_ref > 0.0 && f_design < 0.25 * f_ref) {
        return Err(SelfCalError::Unobservable("the drag at 10 m/s", f_design, f_ref));
    }
    let cda_design = fit.design[(c, c)].max(0.0).sqrt();
    if !(cda.is_finite() && cda > -2.0 * cda_design) {
        return Err(SelfCalError::Unobservable("C_D A", cda_design, cda));
    }
    let cda = cda.max(0.0);
    if wfit.normalised_rms > 4.0 {
        return Err(SelfCalError::PoorFit(wfit.normalised_rms));
    }
    let weight_n = af.mass_kg * G;
    let t0 = segs.iter().map(|s| s.t).fold(f64::INFINITY, f64::min);
    let residuals: Vec<(f64, f64)> = segs
        .iter()
        .map(|s| speeds(&wlayout, &wfit.p, s, t0, weight_n, [0.0, 0.0]))
        .collect();
    let leave_one_out: Vec<(f64, f64)> = (0..segs.len())
        .filter_map(|j| {
            let others: Vec<Seg> = segs
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != j)
                .map(|(_, s)| *s)
                .collect();
            // The left-out segment's gust is not known to the others' fit:
            // judged against the pattern's wind.
            let base = layout.base_len();
            let l = Layout {
                gusts: layout.gusts.map(|(g, _)| (g, others.len())),
                // Held gusts (known segment winds) follow their segments.
                pins: layout
                    .pins
                    .iter()
                    .filter(|(i, _)| *i < base || (*i - base) / 2 != j)
                    .map(|&(i, v)| if i >= base + 2 * j { (i - 2, v) } else { (i, v) })
                    .collect(),
                ..layout.clone()
            };
            // Started from the whole fit (less the left-out gust): the same
            // answer as from scratch, in a few iterations.
            let skip = layout.gusts.map(|_| layout.base_len() + 2 * j);
            let start = DVector::from_iterator(
                l.len(),
                (0..layout.len())
                    .filter(|&i| skip.is_none_or(|g| i != g && i != g + 1))
                    .map(|i| fit.p[i]),
            );
            solve(&l, &others, af, Some(&start))
                .ok()
                .map(|f| speeds(&l, &f.p, &segs[j], t0, weight_n, [0.0, 0.0]))
        })
        .collect();
    // The model's error for one measured turn: the fit's own uncertainty
    // of C_D A and k propagated to the air speed at 10 m/s (dv = -(dF/dp) dp
    // / (dF/dv)); the leave-one-out figures are per segment, noisier than a
    // turn of 16 steps, and are reported, not used here.
    let model_sd = f_se / (rho_ref * cda * v_ref + k.max(0.0)).max(1e-6);
    let harmonics = layout
        .orders
        .iter()
        .enumerate()
        .map(|(j, &n)| Harmonic {
            order: n,
            cos: fit.p[c + 2 + 2 * j],
            sin: fit.p[c + 3 + 2 * j],
        })
        .collect();
    let (wn, we) = (wfit.p[0], wfit.p[1]);
    // The speed's gradient in (wn, we) is the wind's unit vector.
    let speed = wn.hypot(we).max(1e-6);
    let gw = [wn / speed, we / speed];
    let wind_speed_se = sd_along(&fit.cov, 0, gw);
    Ok(SelfCalibration {
        drag: DragParams {
            cd_area_m2: cda,
            linear_coeff: k.max(0.0),
            tilt_coeff: spec.tilt_coeff,
            // As `calibrate` records it: the tilt term is judged only over
            // the leans the legs flew.
            tilt_judged_deg: (spec.tilt_coeff != 0.0)
                .then(|| {
                    segs.iter()
                        .map(|s| s.tilt[0].hypot(s.tilt[1]).atan().to_degrees())
                        .filter(|d| d.is_finite())
                        .reduce(f64::max)
                })
                .flatten(),
            model_sd_mps: if model_sd.is_finite() {
                model_sd.min(4.9)
            } else {
                0.0
            },
            harmonics,
        },
        wind_n: Estimate {
            value: wn,
            se: wse(0),
        },
        wind_e: Estimate {
            value: we,
            se: wse(1),
        },
        wind_speed_mps: wn.hypot(we),
        wind_from_deg: crate::estimator::from_of_vector(wn, we),
        wind_speed_se_mps: wind_speed_se,
        cd_area: Estimate {
            value: cda,
            se: se(c),
        },
        linear: Estimate {
            value: k,
            se: se(c + 1),
        },
        heading_bias_deg: wlayout.bias().map(|i| Estimate {
            value: wfit.p[i].to_degrees(),
            se: wse(i).to_degrees(),
        }),
        residuals,
        leave_one_out,
        normalised_rms: wfit.normalised_rms,
        segments: segs.len(),
    })
}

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

impl SelfCalSpec {
    /// The drag form's name, as `calibrate` names its candidates.
    pub fn label(&self) -> String {
        crate::calibrate::FitSpec::new(
            self.orders.clone(),
            crate::calibrate::TiltTerm::Held(self.tilt_coeff),
        )
        .label()
    }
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

/// A compass correction fitted to legs referred to the pattern's end
/// through the gyros carries the gyros' integration error as well, which
/// the fit's residuals do not show: its standard error gets
/// [`crate::yaw_track::REFERRAL_SD_DEG`] in quadrature.
pub fn fold_referral(cal: &mut SelfCalibration) {
    if let Some(b) = &mut cal.heading_bias_deg {
        b.se = b.se.hypot(crate::yaw_track::REFERRAL_SD_DEG);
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

/// The autopilots' own drag parameters for this model, as `NAME VALUE`
/// lines a ground station loads: ballistic coefficients B = m / C_D A along
/// the body's x and y axes, and the momentum-drag coefficient mu = k / m.
pub fn autopilot_params(mass_kg: f64, drag: &DragParams) -> String {
    let (bx, by, mu) = autopilot_coefficients(mass_kg, drag);
    format!(
        "# ArduPilot (EKF3)\nEK3_DRAG_BCOEF_X {bx:.2}\nEK3_DRAG_BCOEF_Y {by:.2}\nEK3_DRAG_MCOEF {mu:.3}\n\
         # PX4 (EKF2)\nEKF2_BCOEF_X {bx:.2}\nEKF2_BCOEF_Y {by:.2}\nEKF2_MCOEF {mu:.3}\n"
    )
}

/// The autopilots' coefficients of this drag model: (B_x, B_y, mu), with
/// B = m / C_D A for flow along the body's x and y axes (kg/m^2) and
/// mu = k / m (1/s).
pub fn autopilot_coefficients(mass_kg: f64, drag: &DragParams) -> (f64, f64, f64) {
    let bx = mass_kg / drag.cd_area_at(0.0).max(1e-6);
    let by = mass_kg / drag.cd_area_at(std::f64::consts::FRAC_PI_2).max(1e-6);
    (bx, by, drag.linear_coeff / mass_kg)
}

/// The airframe file with the self-calibration in it: `[speed.drag]` as
/// `calibrate` writes it, and the compass bias as
/// `[direction] heading_correction_deg` (with its standard error as
/// `heading_correction_sd_deg`) when it was fitted.
pub fn airframe_toml(original: &str, cal: &SelfCalibration) -> Result<String, String> {
    let text = crate::calibrate::airframe_toml_with(original, &cal.drag)?;
    let Some(b) = cal.heading_bias_deg else {
        return Ok(text);
    };
    let mut doc: toml::Table = toml::from_str(&text).map_err(|e| e.to_string())?;
    let dir = doc
        .entry("direction")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    match dir {
        toml::Value::Table(t) => {
            t.insert(
                "heading_correction_deg".into(),
                toml::Value::Float((b.value * 100.0).round() / 100.0),
            );
            t.insert(
                "heading_correction_sd_deg".into(),
                toml::Value::Float((b.se * 100.0).round() / 100.0),
            );
        }
        _ => return Err("`direction` in the airframe is not a table".into()),
    }
    toml::to_string(&doc).map_err(|e| e.to_string())
}

/// A leg still gaining speed: its tilt is the drag's plus m a (the thrust
/// leans by a/g more than the drag needs: m a = T_h + F). Takes the mean
/// acceleration (north, east, m/s^2) out of a mean attitude and returns
/// the roll and pitch (deg) of the drag's share, exactly: in the body
/// frame forward = -tan(pitch), right = tan(roll) / cos(pitch).
pub fn without_acceleration(
    roll_deg: f64,
    pitch_deg: f64,
    heading_deg: f64,
    accel_ne: (f64, f64),
) -> (f64, f64) {
    let [n, e] = tilt_vector_ne(roll_deg, pitch_deg, heading_deg);
    attitude_of_tilt(n - accel_ne.0 / G, e - accel_ne.1 / G, heading_deg)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A turned leg at ground velocity `g` in the wind `w` (both north,
    /// east, m/s) whose tilt balances the drag of `cda` and `k` with the
    /// cross-flow tilt term, in air of 1.225 kg/m^3 (no baro, sea level).
    fn leg(t_s: f64, g: [f64; 2], w: [f64; 2], cda: f64, k: f64, weight_n: f64) -> StepSample {
        let u = [w[0] - g[0], w[1] - g[1]];
        let v = u[0].hypot(u[1]);
        // The drag depends on the tilt it causes: a few fixed-point steps.
        let mut tan = 0.0;
        for _ in 0..50 {
            let d = 0.5 * 1.225 * v * v * cda * tilt_factor(CROSS_FLOW_TILT_COEFF, tan) + k * v;
            tan = d / weight_n;
        }
        let (roll, pitch) = attitude_of_tilt(-tan * u[0] / v, -tan * u[1] / v, 0.0);
        StepSample {
            t_s,
            heading_deg: f64::NAN,
            roll_deg: roll,
            pitch_deg: pitch,
            power: Vec::new(),
            pressure_pa: None,
            temperature_c: None,
            vn_mps: Some(g[0]),
            ve_mps: Some(g[1]),
            alt_m_msl: Some(0.0),
        }
    }

    #[test]
    fn known_segment_winds_hold_each_gust_and_recover_the_drag() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.05\nlinear_coeff = 0.2");
        let (cda, k) = (0.045, 0.16);
        // Six directions out and back at 2.5 and 5 m/s, each leg in a wind
        // of its own: 4 m/s from the west plus a gust of up to 0.6 m/s.
        let mut segs = Vec::new();
        let mut winds = Vec::new();
        for i in 0..12 {
            let a = (i as f64 * 60.0).to_radians();
            let s = if i % 2 == 0 { 2.5 } else { 5.0 };
            let w = [0.6 * (1.7 * i as f64).sin(), 4.0 + 0.6 * (2.3 * i as f64).cos()];
            segs.push(leg(
                12.0 * i as f64,
                [s * a.cos(), s * a.sin()],
                w,
                cda,
                k,
                2.0 * G,
            ));
            winds.push(w);
        }
        let known = SelfCalSpec {
            known_segment_winds: Some(winds.clone()),
            cda_prior_rel_sd: None,
            ..SelfCalSpec::default()
        };
        let fit = self_calibrate(&af, &segs, &known).unwrap();
        assert!((fit.cd_area.value - cda).abs() < 1e-4, "{:?}", fit.cd_area);
        assert!((fit.linear.value - k).abs() < 1e-3, "{:?}", fit.linear);
        // Fitted without them the gusts are noise the drag absorbs some of.
        let free = SelfCalSpec {
            cda_prior_rel_sd: None,
            ..SelfCalSpec::default()
        };
        let fit = self_calibrate(&af, &segs, &free).unwrap();
        assert!((fit.cd_area.value - cda).abs() > 1e-3, "{:?}", fit.cd_area);
        // A list that does not match the segments one for one is ignored.
        let short = SelfCalSpec {
            known_segment_winds: Some(winds[..5].to_vec()),
            cda_prior_rel_sd: None,
            ..SelfCalSpec::default()
        };
        let fit_short = self_calibrate(&af, &segs, &short).unwrap();
        assert_eq!(fit_short.cd_area.value, fit.cd_area.value);
    }

    /// Three axes out and back at `speeds`, a hover at each end, in 8 m/s
    /// of wind towards the east with a gust of up to 0.3 m/s a leg.
    fn gusty_pattern(speeds: [f64; 2], cda: f64, k: f64) -> Vec<StepSample> {
        let mut ground = vec![[0.0, 0.0]];
        for s in speeds {
            for a in 0..3 {
                let d = f64::from(a * 120).to_radians();
                ground.push([s * d.cos(), s * d.sin()]);
                ground.push([-s * d.cos(), -s * d.sin()]);
            }
        }
        ground.push([0.0, 0.0]);
        ground
            .iter()
            .enumerate()
            .map(|(i, &g)| {
                let x = i as f64;
                let w = [0.3 * (1.7 * x).sin(), 8.0 + 0.3 * (2.3 * x).cos()];
                leg(12.0 * x, g, w, cda, k, 2.0 * G)
            })
            .collect()
    }

    #[test]
    fn the_selection_fits_both_tilt_terms_and_keeps_the_simplest_within_the_noise() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.05\nlinear_coeff = 0.2");
        let legs = gusty_pattern([5.0, 10.0], 0.0535, 0.162);
        let (cal, sel) = select(&af, &legs, &SelfCalSpec::default()).unwrap();
        // Turned legs carry no harmonics: the two tilt terms alone.
        let rows = sel.rows();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].label, "quadratic + linear");
        assert_eq!(rows[1].label, "+ cross-flow tilt (-1)");
        let cv: Vec<(f64, f64)> = rows.iter().map(|r| r.cv.unwrap()).collect();
        let best = if cv[0].0 <= cv[1].0 { 0 } else { 1 };
        // The chosen one is the best, or the simpler within the best's error.
        assert!(
            sel.chosen == best || (sel.chosen == 0 && cv[0].0 <= cv[1].0 + cv[1].1),
            "{rows:?}"
        );
        assert_eq!(cal.drag.tilt_coeff, [0.0, CROSS_FLOW_TILT_COEFF][sel.chosen]);
        let table = crate::calibrate::selection_table(&rows, sel.chosen, &sel.reason, "leg");
        assert!(table[0].contains("leave-one-leg-out"), "{table:?}");
        assert!(table.iter().any(|l| l.ends_with("<- chosen")), "{table:?}");
    }

    #[test]
    fn the_wind_speed_error_is_the_drag_free_one_and_faster_legs_shrink_it() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.05\nlinear_coeff = 0.2");
        let (cda, k) = (0.0535, 0.162);
        let slow = self_calibrate(&af, &gusty_pattern([2.5, 5.0], cda, k), &SelfCalSpec::default()).unwrap();
        let fast = self_calibrate(&af, &gusty_pattern([5.0, 10.0], cda, k), &SelfCalSpec::default()).unwrap();
        for fit in [&slow, &fast] {
            // The air goes east: the speed's error with the drag free is
            // wider than the east component's with the drag held, since in
            // 8 m/s of wind a wind off by dw and a drag curve shifted by it
            // explain the legs nearly alike.
            assert!(
                fit.wind_speed_se_mps > 1.5 * fit.wind_e.se,
                "{} vs {}",
                fit.wind_speed_se_mps,
                fit.wind_e.se
            );
            // And it covers the error the gusts made.
            let err = (fit.wind_speed_mps - 8.0).abs();
            assert!(
                err < 3.0 * fit.wind_speed_se_mps,
                "{err} vs {}",
                fit.wind_speed_se_mps
            );
        }
        // Legs as fast as the wind reach air speeds the slow ones do not
        // (the downwind ones near zero, where the drag is zero whatever its
        // parameters), and pin the wind better.
        assert!(
            fast.wind_speed_se_mps < 0.8 * slow.wind_speed_se_mps,
            "{} vs {}",
            fast.wind_speed_se_mps,
            slow.wind_speed_se_mps
        );
    }
}
