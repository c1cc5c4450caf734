//! The wind estimator: from the averaged samples of one yaw turn to wind
//! speed, direction and their uncertainty.
//!
//! Pure: no I/O, no clock. Conventions (METHOD.md section 4): directions in
//! degrees clockwise from true north that the wind blows FROM, [0, 360);
//! vectors in NED, the wind vector pointing where the air moves TO.
//!
//! Both the paper's formulas (eqs. 11-14) and the calibrated drag model run
//! on every turn; the options choose which one is the headline answer.

pub mod circular;
pub mod density;
pub mod direction;
pub mod speed;

use serde::Serialize;

use crate::airframe::{Airframe, DirectionMethod, SpeedModel};
use crate::samples::StepSample;

use circular::{circular_mean, circular_stats, wrap_360};
use direction::{power_vector_beta, table_sector, tilt_vector_ne};
use speed::{drag_force, invert_drag, paper_step_speed, G};

/// Largest roll or pitch accepted in a step; beyond it the sample is not a
/// hover and the small-disturbance force balance does not hold.
pub const MAX_TILT_DEG: f64 = 45.0;

/// Which models to report as the headline answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// Speed model.
    pub speed_model: SpeedModel,
    /// Direction method.
    pub direction_method: DirectionMethod,
}

impl Options {
    /// The airframe's defaults.
    pub fn from_airframe(a: &Airframe) -> Options {
        Options {
            speed_model: a.speed_model,
            direction_method: a.direction_method,
        }
    }
}

/// Why a turn could not be estimated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EstimateError {
    /// Fewer usable steps than the method needs.
    #[error("{usable} usable step(s) of {total}; need at least 2")]
    TooFewSteps {
        /// Steps with finite, plausible attitude.
        usable: usize,
        /// Steps given.
        total: usize,
    },
    /// The drag model was asked for but the airframe has no calibration.
    #[error("the drag speed model needs a [speed.drag] calibration in the airframe")]
    NoDragCalibration,
}

/// One step as the estimator saw it.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct StepResult {
    /// Heading, degrees clockwise from north.
    pub heading_deg: f64,
    /// Thrust tilt alpha, degrees (cos alpha = cos roll cos pitch).
    pub tilt_deg: f64,
    /// The table's sector, relative to the nose (None without power data).
    pub beta_deg: Option<f64>,
    /// (beta + heading) mod 360, eq. 13.
    pub theta_deg: Option<f64>,
    /// The power-vector direction, from, clockwise from north.
    pub power_from_deg: Option<f64>,
    /// The tilt direction, from, clockwise from north (drift-corrected).
    pub tilt_from_deg: f64,
    /// This step's speed under the headline speed model, m/s.
    pub speed_mps: f64,
    /// Air density used, kg/m^3.
    pub density_kg_m3: f64,
}

/// What the paper's own formulas give on the same samples.
#[derive(Debug, Clone, Serialize)]
pub struct PaperResult {
    /// Eq. 12: mean of eq. 11 over the turn, m/s.
    pub speed_mps: f64,
    /// Eq. 14 as written: the arithmetic mean of the theta_i, degrees.
    pub from_deg: Option<f64>,
    /// The circular mean of the same theta_i, degrees.
    pub from_deg_circular: Option<f64>,
}

/// Each direction method's answer on the same samples, for comparison.
#[derive(Debug, Clone, Serialize)]
pub struct ByMethod {
    /// Tilt (direction of the mean force vector, drift-corrected).
    pub tilt_from_deg: f64,
    /// Circular mean of the power-vector directions.
    pub power_vector_from_deg: Option<f64>,
    /// Circular mean of the table directions (eq. 13).
    pub table_from_deg: Option<f64>,
    /// The drag model's speed, when the airframe is calibrated, m/s.
    pub drag_speed_mps: Option<f64>,
}

/// The wind over one turn.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// Horizontal wind speed, m/s.
    pub speed_mps: f64,
    /// Where the wind comes from, degrees clockwise from north, [0, 360).
    pub from_deg: f64,
    /// Spread of the per-step speeds (sample standard deviation), m/s.
    pub speed_sd_mps: f64,
    /// Circular standard deviation of the per-step directions, degrees.
    pub from_sd_deg: f64,
    /// Standard error of the speed (sd / sqrt(steps)), m/s.
    pub speed_se_mps: f64,
    /// Standard error of the direction, degrees.
    pub from_se_deg: f64,
    /// North component of the air's motion, m/s.
    pub wind_n_mps: f64,
    /// East component of the air's motion, m/s.
    pub wind_e_mps: f64,
    /// Speed model of the headline answer.
    pub speed_model: &'static str,
    /// Direction method of the headline answer (after any fallback).
    pub direction_method: DirectionMethod,
    /// Why the requested direction method was not used, if it was not.
    pub direction_fallback: Option<String>,
    /// What the power columns were.
    pub power_source: &'static str,
    /// Steps used.
    pub steps_used: usize,
    /// Steps rejected (non-finite or implausible attitude).
    pub steps_rejected: usize,
    /// Mean air density, kg/m^3.
    pub density_kg_m3: f64,
    /// Per-step detail.
    pub steps: Vec<StepResult>,
    /// The paper's formulas on the same samples.
    pub paper: PaperResult,
    /// Every method's answer, for comparison.
    pub by_method: ByMethod,
}

impl Estimate {
    /// Variance of the horizontal wind vector estimate, m^2/s^2 (for WIND_COV).
    pub fn horizontal_variance(&self) -> f64 {
        let along = self.speed_se_mps.powi(2);
        let across = (self.speed_mps * self.from_se_deg.to_radians()).powi(2);
        along + across
    }
}

fn usable(s: &StepSample) -> bool {
    [s.heading_deg, s.roll_deg, s.pitch_deg]
        .iter()
        .all(|v| v.is_finite())
        && s.roll_deg.abs() <= MAX_TILT_DEG
        && s.pitch_deg.abs() <= MAX_TILT_DEG
}

/// Where the wind comes from (deg, [0, 360)) when the air moves along
/// (north, east): the opposite direction.
pub fn from_of_vector(n: f64, e: f64) -> f64 {
    wrap_360((-e).atan2(-n).to_degrees())
}

fn sample_sd(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let ss: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
    (ss / (values.len() - 1) as f64).sqrt()
}

/// Estimate the wind from one turn's steps.
pub fn estimate(
    airframe: &Airframe,
    samples: &[StepSample],
    opts: Options,
) -> Result<Estimate, EstimateError> {
    // A known compass bias (true minus reported) corrects every heading
    // before anything is derived from it.
    let corrected: Vec<StepSample>;
    let samples = if airframe.heading_correction_deg != 0.0 {
        corrected = samples
            .iter()
            .map(|s| StepSample {
                heading_deg: wrap_360(s.heading_deg + airframe.heading_correction_deg),
                ..s.clone()
            })
            .collect();
        &corrected[..]
    } else {
        samples
    };
    let steps: Vec<&StepSample> = samples.iter().filter(|s| usable(s)).collect();
    if steps.len() < 2 {
        return Err(EstimateError::TooFewSteps {
            usable: steps.len(),
            total: samples.len(),
        });
    }
    if opts.speed_model == SpeedModel::Drag && airframe.drag.is_none() {
        return Err(EstimateError::NoDragCalibration);
    }
    let m = steps.len();
    let weight_n = airframe.mass_kg * G;

    // Per-step cues.
    let mut tilt_ne = Vec::with_capacity(m);
    let mut tan_alpha = Vec::with_capacity(m);
    let mut rho = Vec::with_capacity(m);
    let mut drift = Vec::with_capacity(m);
    let mut power_from = Vec::with_capacity(m);
    let mut table_beta = Vec::with_capacity(m);
    for s in &steps {
        let t = tilt_vector_ne(s.roll_deg, s.pitch_deg, s.heading_deg);
        tilt_ne.push(t);
        tan_alpha.push(t[0].hypot(t[1]));
        rho.push(density::density(airframe.air_density, s));
        let v = match (s.vn_mps, s.ve_mps) {
            (Some(n), Some(e)) if n.is_finite() && e.is_finite() => [n, e],
            _ => [0.0, 0.0],
        };
        drift.push(v);
        let pv = power_vector_beta(&airframe.motors, airframe.harder_side, &s.power);
        power_from.push(pv.map(|b| wrap_360(b + s.heading_deg)));
        table_beta.push(
            table_sector(
                &airframe.motors,
                airframe.harder_side,
                &s.power,
                airframe.tie_tolerance,
                pv,
            )
            .map(|(_, b)| b),
        );
    }
    let mean_rho = rho.iter().sum::<f64>() / m as f64;
    let mean_drift = [
        drift.iter().map(|d| d[0]).sum::<f64>() / m as f64,
        drift.iter().map(|d| d[1]).sum::<f64>() / m as f64,
    ];

    // Drag model, per step and for the turn.
    let drag = airframe.drag.as_ref().map(|d| {
        let mut step_wind = Vec::with_capacity(m);
        let (mut f0n, mut f0e) = (0.0, 0.0);
        for i in 0..m {
            let [tn, te] = tilt_ne[i];
            let force = weight_n * tan_alpha[i];
            // Unit vector toward where the air comes from, relative to the vehicle.
            let (un, ue) = if tan_alpha[i] > 0.0 {
                (tn / tan_alpha[i], te / tan_alpha[i])
            } else {
                (0.0, 0.0)
            };
            let psi_rel =
                (ue.atan2(un) - steps[i].heading_deg.to_radians()).rem_euclid(std::f64::consts::TAU);
            let v_air = invert_drag(
                force,
                rho[i],
                d.cd_area_for_turn(psi_rel, m) * d.tilt_factor(tan_alpha[i]),
                d.linear_coeff,
            );
            // The force this air speed would put on the heading-averaged
            // body: removes the heading-dependent windage before averaging.
            let f0 = drag_force(
                v_air,
                rho[i],
                d.cd_area_m2 * d.tilt_factor(tan_alpha[i]),
                d.linear_coeff,
            );
            f0n += f0 * un;
            f0e += f0 * ue;
            step_wind.push([-v_air * un + drift[i][0], -v_air * ue + drift[i][1]]);
        }
        // Average the force vectors in the north-east frame, then invert.
        // Noise and the heading-dependent windage enter the force linearly;
        // speed is a nonlinear function of its magnitude (a square root, and
        // a vector length that turbulence only ever lengthens), so averaging
        // speeds or angles instead would bias the result.
        f0n /= m as f64;
        f0e /= m as f64;
        let f0 = f0n.hypot(f0e);
        let v = invert_drag(
            f0,
            mean_rho,
            d.cd_area_m2 * d.tilt_factor(f0 / weight_n),
            d.linear_coeff,
        );
        let (un, ue) = if f0 > 0.0 {
            (f0n / f0, f0e / f0)
        } else {
            (0.0, 0.0)
        };
        let wind = [-v * un + mean_drift[0], -v * ue + mean_drift[1]];
        (wind, step_wind)
    });

    // Tilt direction without a calibration: the mean tilt vector (its
    // direction does not depend on the drag law), drift ignored.
    let (tilt_wind_dir, step_tilt_from): ([f64; 2], Vec<f64>) = match &drag {
        Some((w, sw)) => (*w, sw.iter().map(|v| from_of_vector(v[0], v[1])).collect()),
        None => {
            let n = tilt_ne.iter().map(|t| t[0]).sum::<f64>();
            let e = tilt_ne.iter().map(|t| t[1]).sum::<f64>();
            (
                [-n, -e],
                tilt_ne.iter().map(|t| from_of_vector(-t[0], -t[1])).collect(),
            )
        }
    };
    let tilt_from = if tilt_wind_dir[0] == 0.0 && tilt_wind_dir[1] == 0.0 {
        0.0
    } else {
        from_of_vector(tilt_wind_dir[0], tilt_wind_dir[1])
    };

    // The paper: eqs. 11-14.
    let dt: Vec<f64> = (0..m)
        .map(|i| {
            // dT_i = t_i - t_(i-1); the first step has no predecessor, so it
            // takes the first interval.
            let (a, b) = if i == 0 { (0, 1) } else { (i - 1, i) };
            (steps[b].t_s - steps[a].t_s).abs()
        })
        .map(|d| if d.is_finite() { d } else { 0.0 })
        .collect();
    let paper_steps: Vec<f64> = (0..m).map(|i| paper_step_speed(tan_alpha[i], dt[i])).collect();
    let paper_speed = paper_steps.iter().sum::<f64>() / m as f64; // eq. 12
    let theta: Vec<f64> = (0..m)
        .filter_map(|i| table_beta[i].map(|b| wrap_360(b + steps[i].heading_deg))) // eq. 13
        .collect();
    let paper_from = (!theta.is_empty()).then(|| theta.iter().sum::<f64>() / theta.len() as f64); // eq. 14
    let table_stats = circular_mean(&theta);
    let power_list: Vec<f64> = power_from.iter().flatten().copied().collect();
    let power_stats = circular_mean(&power_list);

    // Headline speed.
    let (speed, step_speeds): (f64, Vec<f64>) = match (opts.speed_model, &drag) {
        (SpeedModel::Drag, Some((w, sw))) => {
            (w[0].hypot(w[1]), sw.iter().map(|v| v[0].hypot(v[1])).collect())
        }
        // Checked above: drag without calibration already returned an error.
        (SpeedModel::Drag, None) => return Err(EstimateError::NoDragCalibration),
        (SpeedModel::Paper, _) => (paper_speed, paper_steps.clone()),
    };

    // Headline direction, falling back to tilt when power data says nothing.
    let need = |have: usize| have * 2 >= m; // at least half the steps
    let (method, from, from_sd, fallback) = match (opts.direction_method, table_stats, power_stats) {
        (DirectionMethod::Table, Some(s), _) if need(theta.len()) => {
            (DirectionMethod::Table, s.mean_deg, s.sd_deg, None)
        }
        (DirectionMethod::PowerVector, _, Some(s)) if need(power_list.len()) => {
            (DirectionMethod::PowerVector, s.mean_deg, s.sd_deg, None)
        }
        (requested, _, _) => {
            let sd = circular_mean(&step_tilt_from).map_or(180.0, |s| s.sd_deg);
            let fallback = (requested != DirectionMethod::Tilt).then(|| {
                format!(
                    "{} needs motor power on at least half the steps; {} of {} had it: used tilt",
                    requested.as_str(),
                    if requested == DirectionMethod::Table {
                        theta.len()
                    } else {
                        power_list.len()
                    },
                    m
                )
            });
            (DirectionMethod::Tilt, tilt_from, sd, fallback)
        }
    };
    let to = (from + 180.0).to_radians();
    let speed_sd = sample_sd(&step_speeds);
    let root_m = (m as f64).sqrt();
    // A standard deviation from m steps is itself uncertain: the 68.3 %
    // quantile of Student's t with m - 1 degrees of freedom (1 + 0.6/nu
    // matches it within 1 % from nu = 3: 1.197 there, 1.031 at 15) keeps
    // a 4-step turn's "1 sigma" a 68 % interval.
    let t68 = 1.0 + 0.6 / (m as f64 - 1.0).max(1.0);

    let step_results = (0..m)
        .map(|i| StepResult {
            heading_deg: steps[i].heading_deg,
            tilt_deg: tan_alpha[i].atan().to_degrees(),
            beta_deg: table_beta[i],
            theta_deg: table_beta[i].map(|b| wrap_360(b + steps[i].heading_deg)),
            power_from_deg: power_from[i],
            tilt_from_deg: step_tilt_from[i],
            speed_mps: step_speeds[i],
            density_kg_m3: rho[i],
        })
        .collect();

    Ok(Estimate {
        speed_mps: speed,
        from_deg: from,
        speed_sd_mps: speed_sd,
        from_sd_deg: from_sd,
        speed_se_mps: {
            // The turn's own scatter, and (drag model) the calibration's
            // error for one turn, which no number of steps averages away.
            let model = match (opts.speed_model, &airframe.drag) {
                (SpeedModel::Drag, Some(d)) => d.model_sd_mps,
                _ => 0.0,
            };
            ((t68 * speed_sd / root_m).powi(2) + model * model).sqrt()
        },
        from_se_deg: {
            // Harmonics of the windage whose order the step count divides
            // land at one phase on every step (4 steps on a quad's 90 deg
            // windage): the lean they give the force off the flow, about
            // 1/2 n a_n rad for a drag-area harmonic of relative amplitude
            // a_n, is the same at every step, so no scatter shows it; add
            // its RMS over the unknown phase.
            let aliased = match (opts.speed_model, &airframe.drag) {
                (SpeedModel::Drag, Some(d)) if m >= 2 => d
                    .harmonics
                    .iter()
                    .filter(|h| h.order as usize % m == 0)
                    .map(|h| {
                        let lean = 0.5 * f64::from(h.order) * h.cos.hypot(h.sin);
                        (lean / std::f64::consts::SQRT_2).to_degrees()
                    })
                    .fold(0.0_f64, |a, x| a.hypot(x)),
                _ => 0.0,
            };
            (t68 * from_sd / root_m).hypot(aliased)
        },
        wind_n_mps: speed * to.cos(),
        wind_e_mps: speed * to.sin(),
        speed_model: opts.speed_model.as_str(),
        direction_method: method,
        direction_fallback: fallback,
        power_source: airframe.power_source.as_str(),
        steps_used: m,
        steps_rejected: samples.len() - m,
        density_kg_m3: mean_rho,
        steps: step_results,
        paper: PaperResult {
            speed_mps: paper_speed,
            from_deg: paper_from,
            from_deg_circular: table_stats.map(|s| s.mean_deg),
        },
        by_method: ByMethod {
            tilt_from_deg: tilt_from,
            power_vector_from_deg: power_stats.map(|s| s.mean_deg),
            table_from_deg: table_stats.map(|s| s.mean_deg),
            drag_speed_mps: drag.as_ref().map(|(w, _)| w[0].hypot(w[1])),
        },
    })
}

/// Circular statistics re-exported for callers that combine directions.
pub use circular::CircularStats;

/// Weighted circular statistics (re-exported helper).
pub fn weighted_circular(angles: impl IntoIterator<Item = (f64, f64)>) -> Option<CircularStats> {
    circular_stats(angles)
}
