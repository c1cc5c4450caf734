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
//!
//! This file holds the turns, the fit's form and its outcome; `fit` solves
//! the least squares, `calibration` judges a fit on the turns and gives it
//! its model error, `selection` chooses the drag's form by the turns, and
//! `report` and `files` are the text it prints, reads and writes.

use crate::airframe::{DragParams, CROSS_FLOW_TILT_COEFF};
use crate::samples::StepSample;

mod calibration;
mod files;
mod fit;
mod report;
mod selection;

pub use calibration::{
    calibrate, calibrate_orders, calibrate_spec, default_orders, propagated_sd, speed_rms, speed_spread,
    too_few, MIN_DISTINCT_SPEEDS_MPS, MIN_SPEED_SPREAD_MPS, MIN_TURNS_TO_JUDGE,
};
pub use files::{airframe_toml_with, parse_reference};
pub use fit::{fit, fit_orders, fit_side, fit_spec, MIN_AIR_SPEED_MPS};
pub use report::{selection_table, Row};
pub use selection::{candidates, one_se_rule, rms_and_se, select, Criterion, Ranked, Score, Selection};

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

#[cfg(test)]
mod tests;
