//! A wind series' turbulence statistics: the along- and cross-wind
//! variances with the noise taken out, the TKE, and the eddy dissipation
//! rate from the second-order structure function under Taylor's
//! hypothesis, each with its standard error.

use super::{DragFrom, HeadingPart, WindAt, WindSeries, ACCEL_HALF_WINDOW_S, GRID_HZ};

/// Kolmogorov's constant of the longitudinal second-order structure
/// function, D_LL(r) = C2 (eps r)^(2/3) (Pope, *Turbulent Flows*, 6.2);
/// the transverse one is 4/3 of it.
pub(super) const C2_LONGITUDINAL: f64 = 2.0;
pub(super) const C2_TRANSVERSE: f64 = C2_LONGITUDINAL * 4.0 / 3.0;

/// Shortest point that gives an EDR, s: the structure function needs lags
/// up to a few seconds and enough of them to average.
pub const MIN_EDR_DURATION_S: f64 = 30.0;

/// Lightest mean wind for Taylor's hypothesis, m/s, and the largest
/// turbulence intensity it stands (beyond it eddies pass the vehicle at
/// speeds unlike the mean's).
pub(super) const MIN_TAYLOR_WIND_MPS: f64 = 1.5;
pub(super) const MAX_TAYLOR_INTENSITY: f64 = 0.5;

/// Student's t at the normal's one-sigma quantile (0.8413), one, two and
/// three degrees of freedom: the EDR's spread from two halves, or three
/// or four quarters.
pub(super) const T_ONE_SIGMA_1_DOF: f64 = 1.8373;
pub(super) const T_ONE_SIGMA_2_DOF: f64 = 1.3213;
pub(super) const T_ONE_SIGMA_3_DOF: f64 = 1.1966;

/// How well the turbulence within a block is known, relative: the 2/3
/// law at the band's top (a few metres, near the vehicle's own size) and
/// the EDR it takes (within a factor of 1.5 on the turbulence bench).
pub(super) const WITHIN_UNCERTAINTY: f64 = 0.5;

/// The fewest blocks a longer block leaves the variances.
pub(super) const MIN_BLOCKS: usize = 16;

/// The means the air's integral time is taken on, s.
pub(super) const SLOW_BLOCK_S: f64 = 0.5;

/// The largest separation the EDR's fit uses, m: well inside the
/// inertial subrange of a boundary layer whose integral scales are tens to
/// hundreds of metres.
pub(super) const MAX_EDR_SEPARATION_M: f64 = 20.0;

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
    /// mean wind speed; none where the mean wind is nil.
    #[serde(default)]
    pub intensity: Option<f64>,
    /// The eddy dissipation rate eps^(1/3), m^(2/3) s^-1, where the point
    /// gives one.
    pub edr: Option<f64>,
    /// The EDR's standard error as a factor (exp of the SE of its log).
    pub edr_se_factor: Option<f64>,
    /// Why there is no EDR.
    pub edr_missing: Option<String>,
    /// The band the variances cover, Hz: from one over the window to the
    /// series' trusted top ([`WindSeries::top_hz`]).
    pub band_hz: [f64; 2],
    /// What the drag was read from.
    pub drag_from: Option<DragFrom>,
    /// The separations the EDR was fitted over, m.
    pub edr_range_m: Option<[f64; 2]>,
    /// The noise floor taken out of each variance, (m/s)^2.
    pub noise_var: f64,
    /// The horizontal TKE of the part that went round with the heading,
    /// taken out before the statistics, (m/s)^2: the force fixed in the
    /// body frame and, in a continuous turn, the heading's harmonics
    /// ([`remove_heading_harmonics`](super::remove_heading_harmonics)), as the series carries it
    /// ([`WindSeries::heading_part`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_part_var: Option<f64>,
    /// The turbulence's expected share of `heading_part_var`, (m/s)^2,
    /// put back into the variances (each gets it whole, and so the
    /// horizontal TKE) and into their standard errors ([`HeadingPart`](super::HeadingPart)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_part_turbulence: Option<f64>,
    /// Seconds of series.
    pub duration_s: f64,
}

/// The wind resampled on a regular grid, along and across the mean wind.
pub(super) struct Grid {
    along: Vec<f64>,
    cross: Vec<f64>,
    dt: f64,
}

/// The grid, the mean wind speed and the mean wind's unit vector and
/// components (north, east).
pub(super) fn grid(wind: &[WindAt]) -> Option<(Grid, f64, [f64; 4])> {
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
    Some((Grid { along, cross, dt }, speed, [un, ue, mn, me]))
}

/// The series at its own rate, along and across the mean wind, and its
/// typical sample interval (the median), s.
pub(super) struct Native {
    pub(super) along: Vec<f64>,
    pub(super) cross: Vec<f64>,
    pub(super) dt: f64,
}

pub(super) fn native(wind: &[WindAt], mean: [f64; 4]) -> Native {
    let [un, ue, mn, me] = mean;
    let (mut along, mut cross) = (Vec::with_capacity(wind.len()), Vec::with_capacity(wind.len()));
    for w in wind {
        let (n, e) = (w.north_mps - mn, w.east_mps - me);
        along.push(n * un + e * ue);
        cross.push(-n * ue + e * un);
    }
    let mut gaps: Vec<f64> = wind.windows(2).map(|p| p[1].t_s - p[0].t_s).collect();
    gaps.sort_by(f64::total_cmp);
    let dt = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
    Native { along, cross, dt }
}

/// The mean square difference of successive samples.
pub(super) fn step_square(v: &[f64]) -> f64 {
    v.windows(2).map(|p| (p[1] - p[0]).powi(2)).sum::<f64>() / v.len().saturating_sub(1).max(1) as f64
}

/// The white noise each component of a series carries whose noise is
/// white from sample to sample (the accelerometers'): half the mean square
/// difference of successive samples, less what the turbulence itself adds
/// over that lag (the structure function's, from `eps` where there is
/// one). Interpolating such a series onto the grid would mix the noise of
/// neighbouring samples, so it is measured, and its variances taken, at
/// the series' own rate.
pub(super) fn white_noise(x: &Native, speed: f64, eps: Option<f64>) -> [f64; 2] {
    // The turbulence's share of one sample's step: the structure
    // functions at that separation.
    let d = |c2: f64| eps.map_or(0.0, |e| c2 * (e * speed * x.dt).powf(2.0 / 3.0));
    [
        (0.5 * (step_square(&x.along) - d(C2_LONGITUDINAL))).max(0.0),
        (0.5 * (step_square(&x.cross) - d(C2_TRANSVERSE))).max(0.0),
    ]
}

pub(super) fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Variance about the mean of a zero-mean series.
pub(super) fn variance(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64
}

/// The integral time scale: the autocorrelation summed to its first zero.
/// `noise` is the variance of a noise white from sample to sample in `x`:
/// it is in the lag-zero term alone, so the correlations are taken against
/// the variance without it. Counted against the whole variance, a series
/// that is mostly noise (light air) would have the noise's integral time,
/// one sample, whatever the air's.
pub(super) fn integral_time_s(x: &[f64], dt: f64, noise: f64) -> f64 {
    let var = variance(x) - noise;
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

/// The integral time of the air in a series at interval `dt` whose noise
/// has variance `noise` and is correlated over `noise_s` (one sample for
/// the accelerometers', the difference's window for the velocity's): taken
/// on half-second means, over which the noise is all but white and a
/// fraction of its own.
pub(super) fn air_integral_time_s(x: &[f64], dt: f64, noise: f64, noise_s: f64) -> f64 {
    let per = ((SLOW_BLOCK_S / dt).round() as usize).max(1);
    let block = per as f64 * dt;
    let slow: Vec<f64> = x.chunks_exact(per).map(mean).collect();
    if slow.len() < 4 {
        return integral_time_s(x, dt, 0.0);
    }
    integral_time_s(&slow, block, noise * (noise_s.max(dt) / block).min(1.0))
}

/// A variance's standard error over a window of `duration_s` with
/// integral scale `t_int`: var sqrt(2 / N), N = duration / (2 t_int)
/// independent samples (Lenschow, Mann and Kristensen 1994).
pub(super) fn variance_se(var: f64, duration_s: f64, t_int: f64) -> f64 {
    let n = (duration_s / (2.0 * t_int)).max(1.0);
    var.abs() * (2.0 / n).sqrt()
}

/// The second-order structure function at lags 1..=max_lag samples.
pub(super) fn structure(x: &[f64], max_lag: usize) -> Vec<(usize, f64)> {
    (1..=max_lag.min(x.len().saturating_sub(1)))
        .map(|k| {
            let d = x.iter().zip(&x[k..]).map(|(a, b)| (b - a) * (b - a)).sum::<f64>() / (x.len() - k) as f64;
            (k, d)
        })
        .collect()
}

/// Least squares of D = a + b r^(2/3) over `points` (r, D): (a, b).
pub(super) fn fit_two_thirds(points: &[(f64, f64)]) -> Option<(f64, f64)> {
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

/// Least squares of D = b r^(2/3) over `points` (r, D): b, for a
/// structure function whose noise is known and taken out.
pub(super) fn fit_two_thirds_through_zero(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 3 {
        return None;
    }
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(sxy, sxx), (r, d)| {
        let x = r.powf(2.0 / 3.0);
        (sxy + x * d, sxx + x * x)
    });
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The lags (in samples at `dt`) whose separation U tau lies within
/// `range_m`, the ones [`Fit::dissipation`] fits over, with their separations;
/// none beyond a series of `len` samples (in a calm the range is
/// thousands of samples long).
pub(super) fn fitted_lags(
    dt: f64,
    speed: f64,
    range_m: [f64; 2],
    len: usize,
) -> impl Iterator<Item = (usize, f64)> {
    let max_lag = ((range_m[1] / (speed * dt)).floor() as usize).min(len.saturating_sub(1));
    (1..=max_lag)
        .map(move |k| (k, k as f64 * dt * speed))
        .filter(move |(_, r)| *r >= range_m[0] && *r <= range_m[1])
}

/// A stretch of series as the EDR's fit sees it: its along- and
/// cross-wind components at interval `dt`, the mean wind `speed` that
/// turns their lags into separations (Taylor's hypothesis), the
/// separations fitted over, m, and the white noise known in each
/// component, (m/s)^2.
#[derive(Debug, Clone, Copy)]
struct Fit<'a> {
    along: &'a [f64],
    cross: &'a [f64],
    dt: f64,
    speed: f64,
    range_m: [f64; 2],
    noise: Option<[f64; 2]>,
}

impl Fit<'_> {
    /// The same fit with this noise known.
    fn knowing(self, noise: Option<[f64; 2]>) -> Self {
        Fit { noise, ..self }
    }

    /// The same fit over these separations, m.
    fn over(self, range_m: [f64; 2]) -> Self {
        Fit { range_m, ..self }
    }

    /// The same fit over these samples of the series.
    fn stretch(self, r: std::ops::Range<usize>) -> Self {
        Fit {
            along: &self.along[r.clone()],
            cross: &self.cross[r],
            ..self
        }
    }

    /// Epsilon from the along- and cross-wind structure functions, fitted
    /// over lags whose separation U tau lies within `range_m`; and twice
    /// the noise variance: the fit's intercept, or, where each
    /// component's white `noise` is known, that, taken out before a fit
    /// through zero.
    fn dissipation(&self) -> Option<(f64, f64)> {
        let Fit {
            along,
            cross,
            dt,
            speed,
            range_m,
            noise,
        } = *self;
        if dt.is_nan() || dt <= 0.0 {
            return None;
        }
        let lags: Vec<(usize, f64)> = fitted_lags(dt, speed, range_m, along.len().min(cross.len())).collect();
        let max_lag = lags.last().map_or(0, |l| l.0);
        // `structure` gives lags 1..=max_lag in order: lag k is its (k-1)-th.
        let pick = |d: Vec<(usize, f64)>, floor: f64| -> Vec<(f64, f64)> {
            lags.iter()
                .filter_map(|(k, r)| d.get(k - 1).map(|(_, v)| (*r, v - floor)))
                .collect()
        };
        let ((a_l, b_l), (a_t, b_t)) = match noise {
            Some([na, nc]) => (
                (
                    2.0 * na,
                    fit_two_thirds_through_zero(&pick(structure(along, max_lag), 2.0 * na))?,
                ),
                (
                    2.0 * nc,
                    fit_two_thirds_through_zero(&pick(structure(cross, max_lag), 2.0 * nc))?,
                ),
            ),
            None => (
                fit_two_thirds(&pick(structure(along, max_lag), 0.0))?,
                fit_two_thirds(&pick(structure(cross, max_lag), 0.0))?,
            ),
        };
        if b_l <= 0.0 || b_t <= 0.0 {
            return None;
        }
        // D_LL = C2 eps^(2/3) r^(2/3), D_NN = 4/3 of it.
        let eps_l = (b_l / C2_LONGITUDINAL).powf(1.5);
        let eps_t = (b_t / C2_TRANSVERSE).powf(1.5);
        Some(((eps_l * eps_t).sqrt(), 0.5 * (a_l + a_t)))
    }
}

/// The turbulence of a point's wind series, trusted up to its `top_hz`. None
/// when it is too short to say anything (under 10 s, or no mean wind
/// direction to resolve along).
pub fn turbulence(series: &WindSeries) -> Option<Turbulence> {
    let (wind, top_hz) = (&series.wind, series.top_hz);
    let (g, speed, mean_ne) = grid(wind)?;
    let duration = g.along.len() as f64 * g.dt;
    if duration < 10.0 || top_hz.is_nan() || top_hz <= 0.0 {
        return None;
    }
    let f_top = top_hz.min(0.5 / g.dt);
    let band_hz = [1.0 / duration, f_top];
    let r_min = speed / (2.0 * f_top);
    let range_m = [r_min, MAX_EDR_SEPARATION_M.max(3.0 * r_min)];
    // The series the statistics are taken on, and the noise known in it.
    // The accelerometers' noise is white at their own rate: the series is
    // theirs, and the noise is measured from successive samples, their
    // turbulence's share over that lag taken out with a first fit's EDR.
    // The differentiated velocity's noise is correlated over the
    // difference's window: there the grid serves, and the structure
    // function's intercept, twice the noise variance, measures it.
    let native = (series.drag_from == DragFrom::Accelerometers).then(|| native(wind, mean_ne));
    let (along, cross, dt) = match &native {
        Some(x) => (&x.along[..], &x.cross[..], x.dt),
        None => (&g.along[..], &g.cross[..], g.dt),
    };
    let fit = Fit {
        along,
        cross,
        dt,
        speed,
        range_m,
        noise: None,
    };
    let noise = native.as_ref().map(|x| {
        let first = fit.knowing(Some(white_noise(x, speed, None))).dissipation();
        white_noise(x, speed, first.map(|w| w.0))
    });
    let fit = fit.knowing(noise);
    let whole = fit.dissipation();
    let [na, nc] = noise.unwrap_or_else(|| {
        let n = whole.map_or(0.0, |(_, a)| (0.5 * a).max(0.0));
        [n, n]
    });
    let eps = whole.map(|(e, _)| e);
    let ([var_along, var_cross], noise_se) = match &native {
        Some(x) => {
            // How well the noise lets the EDR's fit know the within term:
            // the relative error of eps^(2/3), half the slopes' in
            // quadrature.
            let within_rel = eps
                .and_then(|e| noise_slope_errors(&fit, e))
                .map_or(0.0, |[l, t]| 0.5 * l.hypot(t));
            block_variances(x, eps.map(|e| (e, within_rel)), speed, f_top, [na, nc])
        }
        None => velocity_variances(along, cross, duration, [na, nc]),
    };
    let noise_var = 0.5 * (na + nc);
    // The air's integral times, which the share below and the variances'
    // standard errors both want: the noise's own would be a sample's.
    let noise_s = if native.is_some() {
        dt
    } else {
        2.0 * ACCEL_HALF_WINDOW_S
    };
    let t_along = air_integral_time_s(along, dt, na, noise_s);
    let t_cross = air_integral_time_s(cross, dt, nc, noise_s);
    // What went round with the heading goes back, with its share of the
    // noise (`heading_share`).
    let part = &series.heading_part;
    let back = heading_share(
        part,
        0.5 * (t_along + t_cross),
        f_top,
        duration,
        (0.5 * (var_along + var_cross)).max(0.0),
        noise_var,
        along.len(),
    );
    // Held non-negative only now: the noise taken out of a light air's
    // variance, and the share put back, each err either way.
    let (var_along, var_cross) = ((var_along + back).max(0.0), (var_cross + back).max(0.0));
    // What the body-fixed fit took beyond its prior's expectation may be
    // the air's: the TKE may be short by all of it, each variance by as
    // much (sqrt 2 of it in each makes the TKE's standard error carry it
    // whole).
    let unexplained = std::f64::consts::SQRT_2 * part.unexplained;
    let se_along = variance_se(var_along, duration, t_along)
        .hypot(noise_se[0])
        .hypot(back)
        .hypot(unexplained);
    let se_cross = variance_se(var_cross, duration, t_cross)
        .hypot(noise_se[1])
        .hypot(back)
        .hypot(unexplained);
    let sum_se = se_along.hypot(se_cross);
    let intensity = (speed > 0.0).then(|| (0.5 * (var_along + var_cross)).sqrt() / speed);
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
        drag_from: Some(series.drag_from),
        edr_range_m: None,
        noise_var,
        heading_part_var: (part.removed > 0.0).then_some(part.removed),
        heading_part_turbulence: (part.removed > 0.0).then_some(back),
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
    } else if let Some(intensity) = intensity.filter(|i| *i > MAX_TAYLOR_INTENSITY) {
        Some(format!(
            "turbulence intensity {intensity:.2}, too high for Taylor's hypothesis"
        ))
    } else if whole.is_none() {
        Some("the structure function does not grow over the separations resolved".into())
    } else {
        None
    };
    if let (None, Some((eps, _))) = (&out.edr_missing, whole) {
        match edr_se_factor(&fit, eps) {
            Some(factor) => {
                out.edr = Some(eps.cbrt());
                out.edr_range_m = Some(range_m);
                out.edr_se_factor = Some(factor);
            }
            None => out.edr_missing = Some(
                "the structure function grows in too few stretches of the window to say how sure the EDR is"
                    .into(),
            ),
        }
    }
    // A value that is not finite (arithmetic on a series no check above
    // caught) would make the results file's line unreadable, JSON having
    // no NaN: no statistics rather than those.
    out.is_finite().then_some(out)
}

impl Turbulence {
    /// Every figure finite.
    fn is_finite(&self) -> bool {
        let with_se = [self.var_along, self.var_cross, self.tke_horizontal, self.tke];
        let optional = [
            self.intensity,
            self.edr,
            self.edr_se_factor,
            self.heading_part_var,
            self.heading_part_turbulence,
        ];
        with_se.iter().all(|w| w.value.is_finite() && w.se.is_finite())
            && optional.iter().flatten().all(|v| v.is_finite())
            && self
                .band_hz
                .iter()
                .chain(self.edr_range_m.iter().flatten())
                .all(|v| v.is_finite())
            && self.noise_var.is_finite()
            && self.duration_s.is_finite()
    }
}

/// The accelerometers' variances are taken on block means: the white
/// noise in them falls by the block's length, and with it the error of
/// taking it out, which in light air is most of the error. What the
/// blocks average away of the turbulence itself is their mean variance
/// within, from the structure function the EDR fit gives, known to
/// about half (`WITHIN_UNCERTAINTY`). Where the noise leaves the fit's
/// slope unsure (`eps` carries eps and that relative error r of
/// eps^(2/3)), the term is shrunk by 1 / (1 + r^2) and its error widened
/// by r: a fit through a noise tens of times the air's reads eps as high
/// as the noise's error lets it, and the within term, always added,
/// would carry that into every variance (on the turbulence bench with
/// 0.6 m/s^2 of accelerometer noise, light air read +117 % without the
/// shrinking, +87 % with it). The block is as long as half a period of
/// the band's top, or 2, 5 or 10 times that where the noise it saves
/// outweighs what the within term's error costs (light air), with 16
/// blocks at least.
///
/// Returns the two variances and their noise's standard errors, (m/s)^2.
pub(super) fn block_variances(
    x: &Native,
    eps: Option<(f64, f64)>,
    speed: f64,
    f_top: f64,
    [na, nc]: [f64; 2],
) -> ([f64; 2], [f64; 2]) {
    let total = x.along.len().max(1);
    let within = |n: usize, c2: f64| {
        eps.map_or(0.0, |(e, rel)| {
            let w = (1..n)
                .map(|k| (n - k) as f64 * c2 * (e * k as f64 * x.dt * speed).powf(2.0 / 3.0))
                .sum::<f64>()
                / (n * n) as f64;
            w / (1.0 + rel * rel)
        })
    };
    let within_u = eps.map_or(WITHIN_UNCERTAINTY, |(_, rel)| WITHIN_UNCERTAINTY.hypot(rel));
    // The noise's two errors, through the blocks: its estimate's
    // (successive differences share a sample, so about sqrt(3 / N)
    // of the noise variance), and what the blocks' own noise
    // happened to be (a variance over M blocks: sqrt(2 / M) of
    // it). Successive differences are mostly within a block, the
    // blocks' variance is of their means: the two are all but
    // independent. In light air the second is most of the error.
    let noise_se = |n: usize, v: f64| {
        let m = (total / n).max(1) as f64;
        v / n as f64 * (3.0 / total as f64 + 2.0 / m).sqrt()
    };
    let errors = |n: usize| {
        [
            noise_se(n, na).hypot(within_u * within(n, C2_LONGITUDINAL)),
            noise_se(n, nc).hypot(within_u * within(n, C2_TRANSVERSE)),
        ]
    };
    let n0 = ((0.5 / (f_top * x.dt)).round() as usize).clamp(1, total);
    let n = [1, 2, 5, 10]
        .into_iter()
        .map(|k| k * n0)
        .filter(|&n| n == n0 || total / n >= MIN_BLOCKS)
        .min_by(|&a, &b| {
            let (ea, eb) = (errors(a), errors(b));
            ea[0].hypot(ea[1]).total_cmp(&eb[0].hypot(eb[1]))
        })
        .unwrap_or(n0);
    let blocks = |v: &[f64]| -> Vec<f64> { v.chunks_exact(n).map(mean).collect() };
    let nb = n as f64;
    let (ba, bc) = (blocks(&x.along), blocks(&x.cross));
    // Noise that is not white (correlated over a few samples, as
    // an airframe's own buffeting is) is more in the blocks than
    // the successive samples say. Successive blocks say how much
    // more, less what the turbulence puts between them (the
    // structure function at a block's separation): what they see
    // beyond the white noise widens the standard errors.
    let excess = |b: &[f64], white: f64, c2: f64| {
        let d = step_square(b);
        let turb = eps.map_or(0.0, |(e, _)| c2 * (e * nb * x.dt * speed).powf(2.0 / 3.0));
        (0.5 * (d - turb) - white / nb).max(0.0)
    };
    let [ea, ec] = errors(n);
    (
        [
            variance(&ba) - na / nb + within(n, C2_LONGITUDINAL),
            variance(&bc) - nc / nb + within(n, C2_TRANSVERSE),
        ],
        [
            ea.hypot(excess(&ba, na, C2_LONGITUDINAL)),
            ec.hypot(excess(&bc, nc, C2_TRANSVERSE)),
        ],
    )
}

/// The differentiated velocity's variances: its noise is correlated over
/// the difference's window, M windows' worth of it over the series.
fn velocity_variances(
    along: &[f64],
    cross: &[f64],
    duration: f64,
    [na, nc]: [f64; 2],
) -> ([f64; 2], [f64; 2]) {
    let m = (duration / (2.0 * ACCEL_HALF_WINDOW_S)).max(1.0);
    let real = |v: f64| v * (2.0 / m).sqrt();
    ([variance(along) - na, variance(cross) - nc], [real(na), real(nc)])
}

/// What went round with the heading and came out before took the
/// turbulence's share at its frequencies with it, and the noise's: it
/// goes back into both variances (a pattern that turns with the vehicle
/// has no direction of its own), and widens their standard errors by
/// its own size (it stands for the air's share of a pattern of a few
/// degrees of freedom, whose spread is about its mean). The
/// turbulence's share is the patterns' part of a von Karman spectrum at
/// the series' integral time over the band's bins; the noise's, its
/// white level over the patterns' bins.
///
/// `tke_after` is the horizontal TKE the variances give without it,
/// `t_int` the air's integral time, s, over `samples` samples.
fn heading_share(
    part: &HeadingPart,
    t_int: f64,
    f_top: f64,
    duration: f64,
    tke_after: f64,
    noise_var: f64,
    samples: usize,
) -> f64 {
    if part.patterns.is_empty() {
        0.0
    } else {
        let shape = |f: f64| (1.0 + 70.8 * (f * t_int).powi(2)).powf(-5.0 / 6.0);
        let band: f64 = (1..=((f_top * duration).floor() as usize).max(1))
            .map(|j| shape(j as f64 / duration))
            .sum();
        let taken: f64 = part.patterns.iter().map(|p| p.bins * shape(p.hz)).sum();
        let bins: f64 = part.patterns.iter().map(|p| p.bins).sum();
        let share = (taken / band).clamp(0.0, 0.5);
        share / (1.0 - share) * tke_after + bins * 2.0 * noise_var / samples.max(1) as f64
    }
}

/// The EDR's standard error as a factor: the spread of its fits over the
/// window's quarters (or halves), with what every stretch shares (the
/// white noise's estimate) and what the 2/3 law misses over the
/// separations fitted. None where too few stretches give a fit.
fn edr_se_factor(fit: &Fit, eps: f64) -> Option<f64> {
    let Fit { along, range_m, .. } = *fit;
    // The EDR's spread from four quarters of the window, each fitted
    // on its own: the structure function's lags overlap within a
    // stretch, so a formula for independent samples would understate it.
    // Where fewer than three quarters give a fit (their structure
    // function does not grow), the two halves serve.
    let stretches = |k: usize| -> Vec<f64> {
        let q = along.len() / k;
        (0..k)
            .filter_map(|i| fit.stretch(i * q..(i + 1) * q).dissipation())
            .map(|(e, _)| e.ln() / 3.0)
            .collect()
    };
    let mut logs = stretches(4);
    if logs.len() < 3 {
        logs = stretches(2);
    }
    // The spread of two, three or four is itself uncertain: Student's
    // t at its degrees of freedom makes the factor cover 68 % as a
    // normal's one sigma would.
    let t = match logs.len() {
        2 => T_ONE_SIGMA_1_DOF,
        3 => T_ONE_SIGMA_2_DOF,
        _ => T_ONE_SIGMA_3_DOF,
    };
    let spread = (logs.len() >= 2).then(|| {
        let m = mean(&logs);
        let sd = (logs.iter().map(|l| (l - m) * (l - m)).sum::<f64>() / (logs.len() - 1) as f64).sqrt();
        t * sd / (logs.len() as f64).sqrt()
    });
    // What every stretch shares, and so no spread shows: the white
    // noise's estimate, whose error moves both slopes
    // (`noise_slope_errors`); with EDR = (b_l b_t)^(1/4) / C, its log
    // moves by a quarter of each relative error.
    let common = noise_slope_errors(fit, eps).map_or(0.0, |[l, t]| 0.25 * l.hypot(t));
    // What the 2/3 law misses over the separations fitted, which every
    // stretch misses alike: where the integral scale is not much
    // longer than the range, the structure function bends over inside
    // it and the fit, which the far separations weigh most, reads low.
    // The near half's fit (to the range's geometric middle) and the
    // far half's disagree by about as much: their difference in log
    // EDR is taken as that error's 1-sigma.
    let model = {
        let mid = (range_m[0] * range_m[1]).sqrt();
        let near = fit.over([range_m[0], mid]).dissipation();
        let far = fit.over([mid, range_m[1]]).dissipation();
        match (near, far) {
            (Some((a, _)), Some((b, _))) => (a.ln() - b.ln()).abs() / 3.0,
            _ => 0.0,
        }
    };
    spread.map(|spread| spread.hypot(common).hypot(model).exp())
}

/// The relative errors of the along- and cross-wind structure functions'
/// fitted slopes that the white noise's estimate brings, where it is
/// known: taken out of the structure function at every lag, its error
/// (about sqrt(3 / n) of the noise, as in the variances) moves a slope b
/// by 2 dn sum(x) / sum(x^2), x = r^(2/3) over the fit's lags, against b =
/// C2 eps^(2/3). Every stretch of the series shares it, so no spread
/// between stretches shows it.
fn noise_slope_errors(fit: &Fit, eps: f64) -> Option<[f64; 2]> {
    let [na, nc] = fit.noise?;
    let xs: Vec<f64> = fitted_lags(fit.dt, fit.speed, fit.range_m, fit.along.len())
        .map(|(_, r)| r.powf(2.0 / 3.0))
        .collect();
    let (sx, sxx) = (xs.iter().sum::<f64>(), xs.iter().map(|x| x * x).sum::<f64>());
    if sxx <= 0.0 {
        return None;
    }
    let n = fit.along.len().max(1) as f64;
    let slope_error =
        |noise: f64, c2: f64| 2.0 * noise * (3.0 / n).sqrt() * sx / sxx / (c2 * eps.powf(2.0 / 3.0));
    Some([slope_error(na, C2_LONGITUDINAL), slope_error(nc, C2_TRANSVERSE)])
}
