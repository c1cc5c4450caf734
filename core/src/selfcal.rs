//! Self-calibration: the drag model and the wind together, from flight at
//! known ground velocities, without a reference anemometer.
//!
//! In a steady wind `w` (where the air goes, NE), a vehicle flying at ground
//! velocity `g` moves through the air at `g - w`; the air relative to the
//! vehicle moves at `u = w - g`, and the drag it puts on the vehicle points
//! along `u`. Holding a steady velocity the thrust's horizontal part
//! balances that drag, so the tilt vector (where the thrust leans, as
//! [`tilt_vector_ne`](crate::estimator::direction::tilt_vector_ne) gives
//! it) is `-D(|u|, psi) u_hat / (m g)` (METHOD.md section 2, the force
//! balance, with the drag model of `calibrate`). One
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
//!
//! This file holds what is asked and what comes out; `model` is the force
//! balance a segment's tilt is read by, `solve` the least squares, `stages`
//! the fit in its stages, `selection` the drag's form chosen by the legs,
//! and `output` what the calibration writes.

use crate::airframe::{DragParams, CROSS_FLOW_TILT_COEFF};

mod model;
mod output;
mod selection;
mod solve;
mod stages;

pub use model::{drag_guess, without_acceleration};
pub use output::{airframe_toml, autopilot_coefficients, autopilot_params, fold_referral};
pub use selection::{rms, select, SelfCalScore, SelfCalSelection};
pub use stages::self_calibrate;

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

/// Ground speeds must spread at least this much, m/s.
pub const MIN_SPEED_SPREAD_MPS: f64 = 2.0;

#[cfg(test)]
mod tests;
