//! The wind's time series during a point and its turbulence statistics:
//! every attitude sample's force balance inverted through the calibrated
//! drag (the vehicle's acceleration and the heading-dependent windage
//! taken out), then the along- and cross-wind variances, turbulence
//! intensity, TKE and the eddy dissipation rate from the second-order
//! structure function under Taylor's hypothesis, each with its standard
//! error and the band it was computed over.
//!
//! Why the plain inversion and no Kalman filter: the force balance
//! m a = T_h + D holds at every instant, so with the measured acceleration
//! in it the tilt needs no model of the attitude and position loops' lag;
//! what filters the high frequencies is the acceleration's own smoothing
//! (a central difference over `ACCEL_HALF_WINDOW_S` of the velocity), whose
//! response is known exactly and bounds the trusted band. Sensor noise adds
//! a white floor that the structure function's intercept measures and
//! both the variances and the EDR take out.
//!
//! What limits it today (the turbulence bench, docs/src/validation.md):
//! the tilt alone is no wind gauge in turbulence (the position loop leans
//! the vehicle to hold its point, and a tilt-only series reads its
//! corrections as gusts, twenty times a light turbulence's variance), and
//! the acceleration that cancels them, differentiated from the reported
//! velocity, leaves a residual of a few tenths of (m/s)^2 correlated over
//! seconds, which the white-noise intercept does not take out: the EDR
//! holds where the turbulence is moderate or strong, the variances of a
//! light turbulence do not.

use crate::airframe::Airframe;
use crate::estimator::direction::tilt_vector_ne;
use crate::estimator::speed::{invert_drag, G};

/// One attitude report during a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeAt {
    /// Vehicle time, s.
    pub t_s: f64,
    /// Roll, degrees.
    pub roll_deg: f64,
    /// Pitch, degrees.
    pub pitch_deg: f64,
    /// Heading, degrees clockwise from north (as the autopilot reports it).
    pub heading_deg: f64,
}

/// One ground-velocity report during a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityAt {
    /// Vehicle time, s.
    pub t_s: f64,
    /// North, m/s.
    pub vn_mps: f64,
    /// East, m/s.
    pub ve_mps: f64,
}

/// The raw telemetry of a point, in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Attitude reports.
    pub attitude: Vec<AttitudeAt>,
    /// Ground-velocity reports.
    pub velocity: Vec<VelocityAt>,
}

pub use crate::samples::WindAt;

/// Half the window of the central difference that gives the acceleration,
/// s. Its response sin(2 pi f h) / (2 pi f h) is 0.9 at f = 0.125 / h.
pub const ACCEL_HALF_WINDOW_S: f64 = 0.1;

/// The acceleration's response at the top of the trusted band.
#[cfg(test)]
const TRUSTED_RESPONSE: f64 = 0.9;

/// The rate the series is resampled to for its statistics, Hz.
pub const GRID_HZ: f64 = 10.0;

/// Kolmogorov's constant of the longitudinal second-order structure
/// function, D_LL(r) = C2 (eps r)^(2/3) (Pope, *Turbulent Flows*, 6.2);
/// the transverse one is 4/3 of it.
const C2_LONGITUDINAL: f64 = 2.0;

/// Shortest point that gives an EDR, s: the structure function needs lags
/// up to a few seconds and enough of them to average.
const MIN_EDR_DURATION_S: f64 = 30.0;

/// Lightest mean wind for Taylor's hypothesis, m/s, and the largest
/// turbulence intensity it stands (beyond it eddies pass the vehicle at
/// speeds unlike the mean's).
const MIN_TAYLOR_WIND_MPS: f64 = 1.5;
const MAX_TAYLOR_INTENSITY: f64 = 0.5;

/// The largest separation the EDR's fit uses, m: well inside the
/// inertial subrange of a boundary layer whose integral scales are tens to
/// hundreds of metres.
const MAX_EDR_SEPARATION_M: f64 = 20.0;

/// The instantaneous wind at every attitude report: the tilt's horizontal
/// thrust less the vehicle's mass times its acceleration is the drag
/// (m a = T_h + D), inverted through the calibrated drag area at that
/// sample's flow angle (every harmonic: the windage the vehicle's heading
/// adds), plus the ground velocity. `rho` is the point's air density.
/// Empty without a drag calibration or with fewer than two velocities.
pub fn wind_series(airframe: &Airframe, series: &Series, rho: f64) -> Vec<WindAt> {
    let Some(d) = airframe.drag.as_ref() else {
        return Vec::new();
    };
    let v = &series.velocity;
    if v.len() < 2 || !(rho.is_finite() && rho > 0.0) {
        return Vec::new();
    }
    let weight = airframe.mass_kg * G;
    let (t0, t1) = (v[0].t_s, v[v.len() - 1].t_s);
    let h = ACCEL_HALF_WINDOW_S;
    series
        .attitude
        .iter()
        .filter(|a| a.t_s - h >= t0 && a.t_s + h <= t1)
        .filter_map(|a| {
            let heading = a.heading_deg + airframe.heading_correction_deg;
            let [tn, te] = tilt_vector_ne(a.roll_deg, a.pitch_deg, heading);
            let (vn, ve) = velocity_at(v, a.t_s)?;
            let (n0, e0) = velocity_at(v, a.t_s - h)?;
            let (n1, e1) = velocity_at(v, a.t_s + h)?;
            let (an, ae) = ((n1 - n0) / (2.0 * h), (e1 - e0) / (2.0 * h));
            // Toward where the air comes from, relative to the vehicle.
            let fn_ = weight * tn - airframe.mass_kg * an;
            let fe = weight * te - airframe.mass_kg * ae;
            let force = fn_.hypot(fe);
            if !force.is_finite() {
                return None;
            }
            let (un, ue) = if force > 0.0 {
                (fn_ / force, fe / force)
            } else {
                (0.0, 0.0)
            };
            let psi = (ue.atan2(un) - heading.to_radians()).rem_euclid(std::f64::consts::TAU);
            let area = d.cd_area_at(psi) * d.tilt_factor(force / weight);
            let air = invert_drag(force, rho, area, d.linear_coeff);
            Some(WindAt {
                t_s: a.t_s,
                north_mps: vn - air * un,
                east_mps: ve - air * ue,
                heading_deg: heading,
            })
        })
        .collect()
}

/// The ground velocity at `t`, linearly between reports.
fn velocity_at(v: &[VelocityAt], t: f64) -> Option<(f64, f64)> {
    let i = v.partition_point(|s| s.t_s <= t);
    let (a, b) = (v.get(i.checked_sub(1)?)?, v.get(i).unwrap_or(&v[v.len() - 1]));
    let span = b.t_s - a.t_s;
    let w = if span > 0.0 { (t - a.t_s) / span } else { 0.0 };
    let out = (
        a.vn_mps + w * (b.vn_mps - a.vn_mps),
        a.ve_mps + w * (b.ve_mps - a.ve_mps),
    );
    (out.0.is_finite() && out.1.is_finite()).then_some(out)
}

/// A variance with its standard error, (m/s)^2.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WithSe {
    /// The value.
    pub value: f64,
    /// Its standard error.
    pub se: f64,
}

/// A point's turbulence.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Turbulence {
    /// Variance of the along-wind component (the point's mean wind's
    /// direction), noise floor taken out, (m/s)^2.
    pub var_along: WithSe,
    /// Variance of the cross-wind component, (m/s)^2.
    pub var_cross: WithSe,
    /// The horizontal TKE, (var_along + var_cross) / 2, (m/s)^2.
    pub tke_horizontal: WithSe,
    /// TKE with the vertical variance, which a hovering multicopter does
    /// not measure, taken as the mean of the horizontal two (isotropy):
    /// 3/4 (var_along + var_cross), (m/s)^2.
    pub tke: WithSe,
    /// Turbulence intensity: sqrt of the mean horizontal variance over the
    /// mean wind speed.
    pub intensity: f64,
    /// The eddy dissipation rate eps^(1/3), m^(2/3) s^-1, where the point
    /// gives one.
    pub edr: Option<f64>,
    /// The EDR's standard error as a factor (exp of the SE of its log).
    pub edr_se_factor: Option<f64>,
    /// Why there is no EDR.
    pub edr_missing: Option<String>,
    /// The band the variances cover, Hz: from one over the window to where
    /// the acceleration's response falls to 0.9.
    pub band_hz: [f64; 2],
    /// The separations the EDR was fitted over, m.
    pub edr_range_m: Option<[f64; 2]>,
    /// The noise floor taken out of each variance, (m/s)^2.
    pub noise_var: f64,
    /// Seconds of series.
    pub duration_s: f64,
}

/// The wind resampled on a regular grid, along and across the mean wind.
struct Grid {
    along: Vec<f64>,
    cross: Vec<f64>,
    dt: f64,
}

fn grid(wind: &[WindAt]) -> Option<(Grid, f64)> {
    let (first, last) = (wind.first()?, wind.last()?);
    let dt = 1.0 / GRID_HZ;
    let n = ((last.t_s - first.t_s) / dt).floor() as usize + 1;
    if n < 4 {
        return None;
    }
    let (mut north, mut east) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut j = 0;
    for i in 0..n {
        let t = first.t_s + i as f64 * dt;
        while j + 1 < wind.len() && wind[j + 1].t_s <= t {
            j += 1;
        }
        let (a, b) = (wind[j], wind[(j + 1).min(wind.len() - 1)]);
        let w = if b.t_s > a.t_s {
            (t - a.t_s) / (b.t_s - a.t_s)
        } else {
            0.0
        };
        north.push(a.north_mps + w * (b.north_mps - a.north_mps));
        east.push(a.east_mps + w * (b.east_mps - a.east_mps));
    }
    let mn = mean(&north);
    let me = mean(&east);
    let speed = mn.hypot(me);
    let (un, ue) = if speed > 0.0 {
        (mn / speed, me / speed)
    } else {
        (1.0, 0.0)
    };
    let along = north
        .iter()
        .zip(&east)
        .map(|(n, e)| (n - mn) * un + (e - me) * ue)
        .collect();
    let cross = north
        .iter()
        .zip(&east)
        .map(|(n, e)| -(n - mn) * ue + (e - me) * un)
        .collect();
    Some((Grid { along, cross, dt }, speed))
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Variance about the mean of a zero-mean series.
fn variance(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64
}

/// The integral time scale: the autocorrelation summed to its first zero.
fn integral_time_s(x: &[f64], dt: f64) -> f64 {
    let var = variance(x);
    if var <= 0.0 {
        return dt;
    }
    let mut sum = 0.5;
    for lag in 1..x.len() / 2 {
        let r = x.iter().zip(&x[lag..]).map(|(a, b)| a * b).sum::<f64>() / ((x.len() - lag) as f64 * var);
        if r <= 0.0 {
            break;
        }
        sum += r;
    }
    sum * dt
}

/// A variance's standard error over a window of `duration_s` with
/// integral scale `t_int`: var sqrt(2 / N), N = duration / (2 t_int)
/// independent samples (Lenschow, Mann and Kristensen 1994).
fn variance_se(var: f64, duration_s: f64, t_int: f64) -> f64 {
    let n = (duration_s / (2.0 * t_int)).max(1.0);
    var.abs() * (2.0 / n).sqrt()
}

/// The second-order structure function at lags 1..=max_lag samples.
fn structure(x: &[f64], max_lag: usize) -> Vec<(usize, f64)> {
    (1..=max_lag.min(x.len().saturating_sub(1)))
        .map(|k| {
            let d = x.iter().zip(&x[k..]).map(|(a, b)| (b - a) * (b - a)).sum::<f64>() / (x.len() - k) as f64;
            (k, d)
        })
        .collect()
}

/// Least squares of D = a + b r^(2/3) over `points` (r, D): (a, b).
fn fit_two_thirds(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    if n < 3.0 {
        return None;
    }
    let xs: Vec<f64> = points.iter().map(|(r, _)| r.powf(2.0 / 3.0)).collect();
    let mx = xs.iter().sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let sxy: f64 = xs.iter().zip(points).map(|(x, p)| (x - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

/// Epsilon from the along- and cross-wind structure functions of one
/// stretch of grid, fitted over lags whose separation U tau lies within
/// `range_m`; and the fit's intercept (twice the noise variance).
fn dissipation(along: &[f64], cross: &[f64], dt: f64, speed: f64, range_m: [f64; 2]) -> Option<(f64, f64)> {
    let max_lag = (range_m[1] / (speed * dt)).floor() as usize;
    let pick = |d: Vec<(usize, f64)>| -> Vec<(f64, f64)> {
        d.into_iter()
            .map(|(k, v)| (k as f64 * dt * speed, v))
            .filter(|(r, _)| *r >= range_m[0] && *r <= range_m[1])
            .collect()
    };
    let (a_l, b_l) = fit_two_thirds(&pick(structure(along, max_lag)))?;
    let (a_t, b_t) = fit_two_thirds(&pick(structure(cross, max_lag)))?;
    if b_l <= 0.0 || b_t <= 0.0 {
        return None;
    }
    // D_LL = C2 eps^(2/3) r^(2/3), D_NN = 4/3 of it.
    let eps_l = (b_l / C2_LONGITUDINAL).powf(1.5);
    let eps_t = (b_t / (C2_LONGITUDINAL * 4.0 / 3.0)).powf(1.5);
    Some(((eps_l * eps_t).sqrt(), 0.5 * (a_l + a_t)))
}

/// The turbulence of a point's wind series. None when it is too short to
/// say anything (under 10 s, or no mean wind direction to resolve along).
pub fn turbulence(wind: &[WindAt]) -> Option<Turbulence> {
    let (g, speed) = grid(wind)?;
    let duration = g.along.len() as f64 * g.dt;
    if duration < 10.0 {
        return None;
    }
    let f_top = (TRUSTED_RESPONSE_X / (2.0 * std::f64::consts::PI * ACCEL_HALF_WINDOW_S)).min(0.5 / g.dt);
    let band_hz = [1.0 / duration, f_top];
    let r_min = speed / (2.0 * f_top);
    let range_m = [r_min, MAX_EDR_SEPARATION_M.max(3.0 * r_min)];
    let whole = dissipation(&g.along, &g.cross, g.dt, speed, range_m);
    // The intercept is twice the noise variance the variances carry.
    let noise_var = whole.map_or(0.0, |(_, a)| (0.5 * a).max(0.0));
    let var_along = (variance(&g.along) - noise_var).max(0.0);
    let var_cross = (variance(&g.cross) - noise_var).max(0.0);
    let se_along = variance_se(var_along, duration, integral_time_s(&g.along, g.dt));
    let se_cross = variance_se(var_cross, duration, integral_time_s(&g.cross, g.dt));
    let sum_se = se_along.hypot(se_cross);
    let intensity = if speed > 0.0 {
        (0.5 * (var_along + var_cross)).sqrt() / speed
    } else {
        f64::INFINITY
    };
    let mut out = Turbulence {
        var_along: WithSe {
            value: var_along,
            se: se_along,
        },
        var_cross: WithSe {
            value: var_cross,
            se: se_cross,
        },
        tke_horizontal: WithSe {
            value: 0.5 * (var_along + var_cross),
            se: 0.5 * sum_se,
        },
        tke: WithSe {
            value: 0.75 * (var_along + var_cross),
            se: 0.75 * sum_se,
        },
        intensity,
        edr: None,
        edr_se_factor: None,
        edr_missing: None,
        band_hz,
        edr_range_m: None,
        noise_var,
        duration_s: duration,
    };
    out.edr_missing = if duration < MIN_EDR_DURATION_S {
        Some(format!(
            "{duration:.0} s of series, under {MIN_EDR_DURATION_S:.0} s"
        ))
    } else if speed < MIN_TAYLOR_WIND_MPS {
        Some(format!(
            "mean wind {speed:.1} m/s, too light for Taylor's hypothesis"
        ))
    } else if intensity > MAX_TAYLOR_INTENSITY {
        Some(format!(
            "turbulence intensity {intensity:.2}, too high for Taylor's hypothesis"
        ))
    } else if whole.is_none() {
        Some("the structure function does not grow over the separations resolved".into())
    } else {
        None
    };
    if let (None, Some((eps, _))) = (&out.edr_missing, whole) {
        // The EDR's spread from four quarters of the window, each fitted
        // on its own: the structure function's lags overlap within a
        // stretch, so a formula for independent samples would understate it.
        let q = g.along.len() / 4;
        let logs: Vec<f64> = (0..4)
            .filter_map(|k| {
                let r = k * q..(k + 1) * q;
                dissipation(&g.along[r.clone()], &g.cross[r], g.dt, speed, range_m)
            })
            .map(|(e, _)| e.ln() / 3.0)
            .collect();
        out.edr = Some(eps.cbrt());
        out.edr_range_m = Some(range_m);
        out.edr_se_factor = (logs.len() >= 3).then(|| {
            let m = mean(&logs);
            let sd = (logs.iter().map(|l| (l - m) * (l - m)).sum::<f64>() / (logs.len() - 1) as f64).sqrt();
            (sd / (logs.len() as f64).sqrt()).exp()
        });
    }
    Some(out)
}

/// sin(x) / x = `TRUSTED_RESPONSE` at this x.
const TRUSTED_RESPONSE_X: f64 = 0.7867;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_trusted_response_is_where_the_central_difference_gives_it() {
        let x = TRUSTED_RESPONSE_X;
        assert!((x.sin() / x - TRUSTED_RESPONSE).abs() < 1e-3);
    }

    /// A random walk has D(r) ~ r, white noise a constant: the fit of
    /// a + b r^(2/3) reads a Kolmogorov field's b and the noise's a.
    #[test]
    fn the_structure_fit_recovers_a_two_thirds_law_and_its_noise_floor() {
        let pts: Vec<(f64, f64)> = (1..20)
            .map(|k| {
                let r = k as f64;
                (r, 0.02 + 0.3 * r.powf(2.0 / 3.0))
            })
            .collect();
        let (a, b) = fit_two_thirds(&pts).unwrap();
        assert!((a - 0.02).abs() < 1e-9 && (b - 0.3).abs() < 1e-9, "{a} {b}");
    }

    #[test]
    fn a_steady_wind_has_no_turbulence_and_says_why_no_edr() {
        let wind: Vec<WindAt> = (0..600)
            .map(|i| WindAt {
                t_s: i as f64 * 0.04,
                north_mps: -3.0,
                east_mps: -4.0,
                heading_deg: i as f64,
            })
            .collect();
        let t = turbulence(&wind).unwrap();
        assert!(t.var_along.value.abs() < 1e-12 && t.var_cross.value.abs() < 1e-12);
        assert!(t.edr.is_none());
        assert!(
            t.edr_missing.as_deref().unwrap().contains("under 30 s"),
            "{:?}",
            t.edr_missing
        );
        assert!(turbulence(&wind[..100]).is_none(), "4 s is too short");
    }
}
