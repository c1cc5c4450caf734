//! The wind's time series during a point and its turbulence statistics:
//! the air's force on the vehicle at every accelerometer report (or,
//! without them, every attitude report's force balance with the
//! acceleration differentiated from the velocity), inverted through the
//! calibrated drag with its heading harmonics and side force, the force
//! fixed in the body frame taken out; then the along- and
//! cross-wind variances, turbulence intensity, TKE and the eddy dissipation
//! rate from the second-order structure function under Taylor's
//! hypothesis, each with its standard error and the band it covers.
//!
//! Why the accelerometers and no Kalman filter: their body-frame specific
//! force is the air's force at that instant (the thrust acts along the
//! body's z axis alone), so neither the attitude and position loops' lag
//! nor the vehicle's acceleration needs a model. Their bias is taken out
//! against the tilt over the turn, their white noise measured from
//! successive samples. The differentiated velocity, the fallback, leaves a
//! residual correlated over seconds, several times a light turbulence's
//! variance (the turbulence bench, docs/src/validation.md).
//!
//! What limits it (the same bench): in light air, the accelerometers'
//! noise and what the calibration still misses of the windage, a wind
//! error that goes with the heading, which one turn's statistics cannot
//! tell from the air's own variance at the turn's period (its floor
//! table: a few hundredths of (m/s)^2).

use crate::airframe::Airframe;
use crate::estimator::circular::angle_diff;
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

/// One accelerometer report during a point (SCALED_IMU): the specific
/// force's body-frame horizontal components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecificForceAt {
    /// Vehicle time, s.
    pub t_s: f64,
    /// Along the body's x axis (forward), m/s^2.
    pub forward_mps2: f64,
    /// Along the body's y axis (right), m/s^2.
    pub right_mps2: f64,
}

/// The raw telemetry of a point, in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Attitude reports.
    pub attitude: Vec<AttitudeAt>,
    /// Ground-velocity reports.
    pub velocity: Vec<VelocityAt>,
    /// Accelerometer reports, where the autopilot sends them.
    pub specific_force: Vec<SpecificForceAt>,
}

pub use crate::samples::WindAt;

/// Where a wind series' drag comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DragFrom {
    /// The accelerometers' body-frame specific force: the air's force on
    /// the vehicle itself, the thrust (along the body's z axis) aside.
    Accelerometers,
    /// The tilt's horizontal thrust less the mass times the acceleration
    /// differentiated from the reported ground velocity.
    Velocity,
}

/// A point's wind series and what it is good for.
#[derive(Debug, Clone, PartialEq)]
pub struct WindSeries {
    /// The wind at each sample.
    pub wind: Vec<WindAt>,
    /// What the drag was read from.
    pub drag_from: DragFrom,
    /// The highest frequency the series is trusted to, Hz.
    pub top_hz: f64,
    /// What went round with the heading and was taken out of the series:
    /// the force fixed in the body frame, and whatever its caller takes
    /// out after ([`remove_heading_harmonics`]), added here.
    pub heading_part: HeadingPart,
}

/// What went round with the heading and was taken out of a wind series,
/// and where in the spectrum it took from. The air's own eddies fill any
/// pattern a little, and what came out with the pattern is put back into
/// the variances as its expectation (`turbulence`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HeadingPart {
    /// The horizontal TKE of what came out, (m/s)^2.
    pub removed: f64,
    /// The patterns taken out: each took about `bins` frequency bins'
    /// worth (1 / the series' span) of the series' spectrum at `hz`.
    pub patterns: Vec<Pattern>,
    /// The part of `removed` that the prior of what turns with the body
    /// cannot explain, (m/s)^2: the turbulence's, or a body-fixed force
    /// larger than the prior's; one point cannot tell which, so it widens
    /// the variances' standard errors and stays out of their values.
    pub unexplained: f64,
}

/// One pattern taken out of a series, where it sits in the spectrum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pattern {
    /// Its frequency in time, Hz.
    pub hz: f64,
    /// The share of one frequency bin of both components it takes: a sine
    /// and cosine pair fitted to each component takes one; a vector
    /// turning one way, half.
    pub bins: f64,
}

impl HeadingPart {
    /// Both parts together.
    pub fn and(mut self, other: HeadingPart) -> Self {
        self.removed += other.removed;
        self.unexplained += other.unexplained;
        self.patterns.extend(other.patterns);
        self
    }
}

/// Half the window of the central difference that gives the acceleration,
/// s. Its response sin(2 pi f h) / (2 pi f h) is 0.9 at f = 0.125 / h.
pub const ACCEL_HALF_WINDOW_S: f64 = 0.1;

/// The acceleration's response at the top of the trusted band.
#[cfg(test)]
const TRUSTED_RESPONSE: f64 = 0.9;

/// sin(x) / x = `TRUSTED_RESPONSE` at this x.
const TRUSTED_RESPONSE_X: f64 = 0.7867;

/// The rate the series is resampled to for its statistics, Hz.
pub const GRID_HZ: f64 = 10.0;

/// The accelerometers' series is trusted to a quarter of the grid's rate
/// (or of their own, if lower): linear interpolation onto the grid passes
/// 0.9 of the amplitude there.
const ACCEL_TOP_SHARE: f64 = 0.25;

/// The accelerometers serve the series when they cover this share of the
/// attitude's span at this rate or more; else the differentiated velocity
/// does (a link too slow for them brings them to a fraction of a hertz).
const ACCEL_MIN_COVER: f64 = 0.9;
const ACCEL_MIN_RATE_HZ: f64 = 5.0;

/// Two attitude reports further apart than this, s, are not interpolated
/// between (a gap in the link).
const MAX_ATTITUDE_GAP_S: f64 = 0.5;

/// Kolmogorov's constant of the longitudinal second-order structure
/// function, D_LL(r) = C2 (eps r)^(2/3) (Pope, *Turbulent Flows*, 6.2);
/// the transverse one is 4/3 of it.
const C2_LONGITUDINAL: f64 = 2.0;
const C2_TRANSVERSE: f64 = C2_LONGITUDINAL * 4.0 / 3.0;

/// Shortest point that gives an EDR, s: the structure function needs lags
/// up to a few seconds and enough of them to average.
pub const MIN_EDR_DURATION_S: f64 = 30.0;

/// Lightest mean wind for Taylor's hypothesis, m/s, and the largest
/// turbulence intensity it stands (beyond it eddies pass the vehicle at
/// speeds unlike the mean's).
const MIN_TAYLOR_WIND_MPS: f64 = 1.5;
const MAX_TAYLOR_INTENSITY: f64 = 0.5;

/// Student's t at the normal's one-sigma quantile (0.8413), one, two and
/// three degrees of freedom: the EDR's spread from two halves, or three
/// or four quarters.
const T_ONE_SIGMA_1_DOF: f64 = 1.8373;
const T_ONE_SIGMA_2_DOF: f64 = 1.3213;
const T_ONE_SIGMA_3_DOF: f64 = 1.1966;

/// How well the turbulence within a block is known, relative: the 2/3
/// law at the band's top (a few metres, near the vehicle's own size) and
/// the EDR it takes (within a factor of 1.5 on the turbulence bench).
const WITHIN_UNCERTAINTY: f64 = 0.5;

/// The fewest blocks a longer block leaves the variances.
const MIN_BLOCKS: usize = 16;

/// The means the air's integral time is taken on, s.
const SLOW_BLOCK_S: f64 = 0.5;

/// The largest separation the EDR's fit uses, m: well inside the
/// inertial subrange of a boundary layer whose integral scales are tens to
/// hundreds of metres.
const MAX_EDR_SEPARATION_M: f64 = 20.0;

/// The instantaneous wind through the point: the drag at each sample,
/// inverted through the calibrated drag area at that sample's flow angle
/// (every harmonic: the windage the vehicle's heading adds), plus the
/// ground velocity. The drag comes from the accelerometers where they
/// cover the turn, else from the force balance m a = T_h + D with the
/// acceleration differentiated from the velocity. `rho` is the point's air
/// density. None without a drag calibration or with fewer than two
/// velocities.
pub fn wind_series(airframe: &Airframe, series: &Series, rho: f64) -> Option<WindSeries> {
    let d = airframe.drag.as_ref()?;
    // A report that carries a NaN or an infinity (an autopilot's glitch, a
    // log's corrupt record) is dropped here: interpolated between, it would
    // spoil the samples either side, and in the accelerometers' bias, a mean
    // over the turn, every sample.
    fn finite<T: Copy, const N: usize>(v: &[T], fields: impl Fn(&T) -> [f64; N]) -> Vec<T> {
        v.iter()
            .filter(|s| fields(s).iter().all(|x| x.is_finite()))
            .copied()
            .collect()
    }
    let series = &Series {
        attitude: finite(&series.attitude, |a| {
            [a.t_s, a.roll_deg, a.pitch_deg, a.heading_deg]
        }),
        velocity: finite(&series.velocity, |v| [v.t_s, v.vn_mps, v.ve_mps]),
        specific_force: finite(&series.specific_force, |f| [f.t_s, f.forward_mps2, f.right_mps2]),
    };
    let v = &series.velocity;
    if v.len() < 2 || !(rho.is_finite() && rho > 0.0) {
        return None;
    }
    let weight = airframe.mass_kg * G;
    // The wind from the force toward where the air comes from (-D,
    // north and east, N) at heading `heading` deg and time `t`.
    let wind_at = |t: f64, heading: f64, fn_: f64, fe: f64| -> Option<WindAt> {
        let (vn, ve) = velocity_at(v, t)?;
        let force = fn_.hypot(fe);
        if !force.is_finite() {
            return None;
        }
        if force <= 0.0 {
            return Some(WindAt {
                t_s: t,
                north_mps: vn,
                east_mps: ve,
                heading_deg: heading,
            });
        }
        // Where the air comes from is the force's direction less the
        // calibrated side force's lean, which depends on the flow angle
        // and speed it gives: psi + lean(psi) = the force's angle, solved
        // by Newton's method (the lean's slope kept above -0.8, where the
        // force's direction hardly follows the flow's). Without side
        // harmonics the lean is zero and the first step is the answer.
        let toward = fe.atan2(fn_);
        let tilt = d.tilt_factor(force / weight);
        let psi_force = toward - heading.to_radians();
        let speed_at = |psi: f64, lean: f64| {
            invert_drag(force * lean.cos(), rho, d.cd_area_at(psi) * tilt, d.linear_coeff)
        };
        let mut psi = psi_force;
        let mut air = speed_at(psi, 0.0);
        if !d.side_harmonics.is_empty() {
            for _ in 0..6 {
                let lean = d.lean_rad(psi, air, rho, tilt);
                let slope = (d.lean_rad(psi + 1e-4, air, rho, tilt) - lean) / 1e-4;
                psi -= (psi + lean - psi_force) / (1.0 + slope.max(-0.8));
                air = speed_at(psi, lean);
            }
        }
        let (ue, un) = (psi + heading.to_radians()).sin_cos();
        Some(WindAt {
            t_s: t,
            north_mps: vn - air * un,
            east_mps: ve - air * ue,
            heading_deg: heading,
        })
    };
    let (t0, t1) = (v[0].t_s, v[v.len() - 1].t_s);
    // The air's force at each sample, toward where the air comes from
    // (north, east, N), and where the series' drag came from.
    let (mut forces, drag_from, top_hz): (Vec<ForceAt>, DragFrom, f64) =
        if let Some(top_hz) = accelerometer_top_hz(series) {
            let at: Vec<(&SpecificForceAt, (f64, f64, f64))> = series
                .specific_force
                .iter()
                .filter(|f| f.t_s >= t0 && f.t_s <= t1)
                .filter_map(|f| Some((f, attitude_at(&series.attitude, f.t_s)?)))
                .collect();
            // The accelerometers' bias, body frame: their mean over the turn
            // less what the tilt says they read (-g in the body frame, the
            // vehicle's acceleration averaging out over a turn that starts
            // and ends at rest). Left in, a bias turns with the heading and
            // reads as a wind that goes round with the vehicle; taken out,
            // the accelerometers' drag has the tilt's mean, the steps' own.
            let n = at.len().max(1) as f64;
            let (bx, by) = at.iter().fold((0.0, 0.0), |(bx, by), (f, (roll, pitch, _))| {
                let (sphi, _) = roll.to_radians().sin_cos();
                let (sth, cth) = pitch.to_radians().sin_cos();
                (
                    bx + (f.forward_mps2 - G * sth) / n,
                    by + (f.right_mps2 + G * cth * sphi) / n,
                )
            });
            let forces = at
                .iter()
                .map(|(f, (roll, pitch, yaw))| {
                    let heading = yaw + airframe.heading_correction_deg;
                    let [dn, de] = drag_ne(f.forward_mps2 - bx, f.right_mps2 - by, *roll, *pitch, heading);
                    ForceAt {
                        t_s: f.t_s,
                        heading_deg: heading,
                        north_n: -airframe.mass_kg * dn,
                        east_n: -airframe.mass_kg * de,
                    }
                })
                .collect();
            (forces, DragFrom::Accelerometers, top_hz)
        } else {
            let h = ACCEL_HALF_WINDOW_S;
            let forces = series
                .attitude
                .iter()
                .filter(|a| a.t_s - h >= t0 && a.t_s + h <= t1)
                .filter_map(|a| {
                    let heading = a.heading_deg + airframe.heading_correction_deg;
                    let [tn, te] = tilt_vector_ne(a.roll_deg, a.pitch_deg, heading);
                    let (n0, e0) = velocity_at(v, a.t_s - h)?;
                    let (n1, e1) = velocity_at(v, a.t_s + h)?;
                    let (an, ae) = ((n1 - n0) / (2.0 * h), (e1 - e0) / (2.0 * h));
                    Some(ForceAt {
                        t_s: a.t_s,
                        heading_deg: heading,
                        north_n: weight * tn - airframe.mass_kg * an,
                        east_n: weight * te - airframe.mass_kg * ae,
                    })
                })
                .collect();
            (
                forces,
                DragFrom::Velocity,
                TRUSTED_RESPONSE_X / (2.0 * std::f64::consts::PI * h),
            )
        };
    let winds = |forces: &[ForceAt]| -> Vec<WindAt> {
        forces
            .iter()
            .filter_map(|f| wind_at(f.t_s, f.heading_deg, f.north_n, f.east_n))
            .collect()
    };
    let before = winds(&forces);
    let (wind, heading_part) =
        match remove_body_offset(&mut forces, BODY_OFFSET_PRIOR_MPS2 * airframe.mass_kg) {
            Some((k, unexplained)) => {
                let wind = winds(&forces);
                // The mean square wind of what came out: the same samples
                // invert (or not) with and without it.
                let square = if wind.len() == before.len() && !wind.is_empty() {
                    wind.iter()
                        .zip(&before)
                        .map(|(a, b)| (a.north_mps - b.north_mps).powi(2) + (a.east_mps - b.east_mps).powi(2))
                        .sum::<f64>()
                        / wind.len() as f64
                } else {
                    0.0
                };
                // The body-fixed pattern turns once a turn: half a bin at the
                // turn's rate, shrunk as it was taken out (the posterior's
                // mean square of the turbulence's part of it is (1 - k)^2 b^2
                // + k var_b: k var_b is what the series lost).
                let patterns = turn_rate_hz(&wind)
                    .map(|hz| Pattern { hz, bins: 0.5 * k })
                    .into_iter()
                    .collect();
                (
                    wind,
                    HeadingPart {
                        removed: 0.5 * square,
                        patterns,
                        unexplained: 0.5 * square * unexplained,
                    },
                )
            }
            None => (before, HeadingPart::default()),
        };
    Some(WindSeries {
        wind,
        drag_from,
        top_hz,
        heading_part,
    })
}

/// The air's force on the vehicle at one sample.
#[derive(Debug, Clone, Copy)]
struct ForceAt {
    t_s: f64,
    heading_deg: f64,
    /// Toward where the air comes from, north and east, N.
    north_n: f64,
    east_n: f64,
}

/// The prior 1-sigma of a force per unit mass fixed in the body frame
/// that no calibration or bias estimate sees, m/s^2: an attitude
/// estimate's steady tilt error of 0.1-0.5 deg (g times it, 0.02-0.09)
/// and what is left of an accelerometer's bias after its calibration.
const BODY_OFFSET_PRIOR_MPS2: f64 = 0.05;

/// Take out of the force series the part fixed in the body frame: a
/// constant body-frame force b turned by each sample's heading, fitted
/// with the mean force by least squares (D(t) = D0 + R(psi) b) and shrunk
/// toward zero by what the series' own fluctuation could put into the fit
/// (the posterior mean under a prior of `prior_n` per axis: b_ls
/// prior^2 / (prior^2 + var(b_ls)), var(b_ls) from the force's variance
/// over its independent samples, or from the pattern that turns against
/// the heading where that is larger). An attitude estimate's tilt
/// error, or an accelerometer bias the tilt took for the air's, is such a
/// force: over a full turn it averages out of the mean wind, but in the
/// series it goes round with the heading, a variance that a clean
/// airframe in light air reads as several times the turbulence's. The
/// turbulence's own share at the turn's period is what the shrinking
/// keeps: the posterior mean of the turbulence's part of the pattern is
/// (1 - k) b, and its mean square (1 - k)^2 b^2 + k var(b_ls), so k
/// var(b_ls) per axis is what the turbulence is expected to have lost.
/// Returns k where anything was taken out, and the share of b's mean
/// square beyond what the prior and var(b_ls) expect of it (prior^2 +
/// var(b_ls) per axis): a slow eddy that went round with the turn, which
/// the integral time seen inside one turn underrates, or a larger
/// body-fixed force than the prior's.
fn remove_body_offset(forces: &mut [ForceAt], prior_n: f64) -> Option<(f64, f64)> {
    let n = forces.len();
    if n < 8 {
        return None;
    }
    // Normal equations of [D0n, D0e, bx, by, cx, cy]: rows n = D0n + bx c
    // - by s + cx c + cy s, e = D0e + bx s + by c - cx s + cy c. The c
    // pattern turns against the heading: nothing fixed in the body or in
    // the air makes it, but the turbulence fills it as it fills b's, at
    // the same frequency, so it measures what the turbulence puts into b.
    let mut ata = nalgebra::Matrix6::<f64>::zeros();
    let mut atb = nalgebra::Vector6::<f64>::zeros();
    for f in forces.iter() {
        let (s, c) = f.heading_deg.to_radians().sin_cos();
        let rn = nalgebra::Vector6::new(1.0, 0.0, c, -s, c, s);
        let re = nalgebra::Vector6::new(0.0, 1.0, s, c, -s, c);
        ata += rn * rn.transpose() + re * re.transpose();
        atb += rn * f.north_n + re * f.east_n;
    }
    let inv = ata.try_inverse()?;
    let x = inv * atb;
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let (bx, by, cx, cy) = (x[2], x[3], x[4], x[5]);
    // b turned to a sample's heading: its north and east parts.
    let turned = |f: &ForceAt| {
        let (s, c) = f.heading_deg.to_radians().sin_cos();
        (bx * c - by * s, bx * s + by * c)
    };
    // What b's variance is judged on: the force less its mean and b's
    // pattern, the counter-turning one left in: taken out too, it would
    // take with it the slow turbulence that fills b as much as it fills
    // c (over one turn the slowest eddies are most of it).
    let (rn, re): (Vec<f64>, Vec<f64>) = forces
        .iter()
        .map(|f| {
            let (n, e) = turned(f);
            (f.north_n - x[0] - n, f.east_n - x[1] - e)
        })
        .unzip();
    let span = forces[n - 1].t_s - forces[0].t_s;
    if span.is_nan() || span <= 0.0 {
        return None;
    }
    let dt = span / (n - 1) as f64;
    // b's variance: the residual's, per sample, through the normal
    // equations' inverse, times the samples one independent sample spans
    // (2 t_int / dt). Over a whole turn that is var 2 t_int / span; a
    // turn that does not go round cannot tell b from the mean, and its
    // inverse says so. The residual's white noise (the accelerometers')
    // would make its integral time that of the noise: the slow part, its
    // one-second means, gives the turbulence's, and the noise adds its
    // own variance over every sample.
    let per = (1.0 / dt).round().max(1.0) as usize;
    let per_sample = [&rn, &re]
        .iter()
        .map(|r| {
            let slow: Vec<f64> = r.chunks(per).map(mean).collect();
            let var_slow = variance(&slow);
            let white = (variance(r) - var_slow).max(0.0);
            // What of the white noise is left in a one-second mean.
            let white_slow = white / (per as f64 - 1.0).max(1.0);
            white + var_slow * 2.0 * integral_time_s(&slow, dt * per as f64, white_slow) / dt
        })
        .sum::<f64>()
        / 2.0;
    // The formula's integral time is short-sighted over one turn (the
    // mean and the turbulence's slowest part are one), so the
    // counter-turning pattern's own size, its two components' mean
    // square, stands in where it is the larger.
    let var_b = (per_sample * 0.5 * (inv[(2, 2)] + inv[(3, 3)])).max(0.5 * (cx * cx + cy * cy));
    let k = prior_n * prior_n / (prior_n * prior_n + var_b);
    if !(k.is_finite() && k > 0.0) {
        return None;
    }
    for f in forces.iter_mut() {
        let (n, e) = turned(f);
        f.north_n -= k * n;
        f.east_n -= k * e;
    }
    let b_square = 0.5 * (bx * bx + by * by);
    let unexplained = if b_square > 0.0 {
        (1.0 - (prior_n * prior_n + var_b) / b_square).max(0.0)
    } else {
        0.0
    };
    Some((k, unexplained))
}

/// How fast a series' heading turned, turns a second over its span (the
/// way it went, out and back alike); None where it did not.
fn turn_rate_hz(wind: &[WindAt]) -> Option<f64> {
    let span = wind.last()?.t_s - wind.first()?.t_s;
    let turned: f64 = wind
        .windows(2)
        .map(|p| angle_diff(p[1].heading_deg, p[0].heading_deg).abs())
        .sum();
    (span > 0.0 && turned > 0.0).then(|| turned / 360.0 / span)
}

/// Take the part of a continuous turn's wind that goes with the heading
/// out of it: `orders` harmonics of the heading (and a mean, which stays),
/// fitted to each component by least squares. In a continuous turn the
/// windage the calibration misses goes round with the vehicle once a turn,
/// and reads as a variance of a few tenths of (m/s)^2; what comes out with
/// it is the turbulence at the turn's harmonics, which cannot be told from
/// it one by one. Returns the horizontal TKE of what came out, and where
/// in the spectrum it came from, for [`turbulence`] to put the air's
/// expected share of it back.
pub fn remove_heading_harmonics(wind: &mut [WindAt], orders: usize) -> HeadingPart {
    use nalgebra::{DMatrix, DVector};
    let cols = 1 + 2 * orders;
    if wind.len() <= 4 * cols {
        return HeadingPart::default();
    }
    let mut removed = 0.0;
    let a = DMatrix::from_fn(wind.len(), cols, |i, j| {
        let h = wind[i].heading_deg.to_radians();
        match j {
            0 => 1.0,
            j => {
                let k = j.div_ceil(2) as f64;
                if j % 2 == 1 {
                    (k * h).cos()
                } else {
                    (k * h).sin()
                }
            }
        }
    });
    let svd = a.clone().svd(true, true);
    for comp in 0..2 {
        let b = DVector::from_iterator(
            wind.len(),
            wind.iter()
                .map(|w| if comp == 0 { w.north_mps } else { w.east_mps }),
        );
        let Ok(x) = svd.solve(&b, 1e-9) else {
            return HeadingPart {
                removed,
                patterns: Vec::new(),
                unexplained: 0.0,
            };
        };
        // The mean stays: only the harmonics come out.
        let mut fit = &a * &x;
        fit.add_scalar_mut(-x[0]);
        removed += 0.5 * fit.iter().map(|f| f * f).sum::<f64>() / wind.len() as f64;
        for (w, f) in wind.iter_mut().zip(fit.iter()) {
            if comp == 0 {
                w.north_mps -= f;
            } else {
                w.east_mps -= f;
            }
        }
    }
    // The k-th harmonic of a turn at f turns a second is a pattern at k f
    // in time (out and back, the sine's half spreads over the bins beside
    // it): a pair on each component, a bin's worth each.
    let patterns = turn_rate_hz(wind)
        .map(|rate| {
            (1..=orders)
                .map(|k| Pattern {
                    hz: k as f64 * rate,
                    bins: 1.0,
                })
                .collect()
        })
        .unwrap_or_default();
    HeadingPart {
        removed,
        patterns,
        unexplained: 0.0,
    }
}

/// The accelerometers' trusted top frequency, Hz, where they cover the
/// attitude's span; None where they do not (then the velocity serves).
fn accelerometer_top_hz(series: &Series) -> Option<f64> {
    let (f, a) = (&series.specific_force, &series.attitude);
    let (f0, f1) = (f.first()?, f.last()?);
    let (a0, a1) = (a.first()?, a.last()?);
    let span = a1.t_s - a0.t_s;
    let cover = f1.t_s.min(a1.t_s) - f0.t_s.max(a0.t_s);
    if f.len() < 2 || span <= 0.0 || cover < ACCEL_MIN_COVER * span {
        return None;
    }
    let rate = (f.len() - 1) as f64 / (f1.t_s - f0.t_s);
    (rate >= ACCEL_MIN_RATE_HZ).then(|| ACCEL_TOP_SHARE * rate.min(GRID_HZ))
}

/// The air's force on the vehicle per unit mass, north and east, m/s^2,
/// from the accelerometers' body-frame horizontal specific force: the
/// thrust acts along the body's z axis alone, so the body x and y
/// components are the drag's, and with the drag horizontal, x_b . D = f_x
/// and y_b . D = f_y (x_b, y_b the body axes in NED, ZYX Euler) solve for
/// it; the determinant is cos(pitch) cos(roll). Hovering still, where the
/// accelerometers read -g in the body frame, this is minus the weight's
/// share of the tilt (`tilt_vector_ne`): the force balance's own drag.
pub fn drag_ne(forward: f64, right: f64, roll_deg: f64, pitch_deg: f64, heading_deg: f64) -> [f64; 2] {
    let (sphi, cphi) = roll_deg.to_radians().sin_cos();
    let (sth, cth) = pitch_deg.to_radians().sin_cos();
    let (spsi, cpsi) = heading_deg.to_radians().sin_cos();
    let (xn, xe) = (cpsi * cth, spsi * cth);
    let (yn, ye) = (cpsi * sth * sphi - spsi * cphi, spsi * sth * sphi + cpsi * cphi);
    let det = xn * ye - xe * yn;
    [
        (forward * ye - right * xe) / det,
        (xn * right - yn * forward) / det,
    ]
}

/// Roll, pitch and heading (deg) at `t`, linearly between the reports on
/// either side (the heading the short way round); None outside them or
/// across a gap.
fn attitude_at(a: &[AttitudeAt], t: f64) -> Option<(f64, f64, f64)> {
    let i = a.partition_point(|s| s.t_s <= t);
    let p = a.get(i.checked_sub(1)?)?;
    let Some(q) = a.get(i) else {
        return (p.t_s == t).then_some((p.roll_deg, p.pitch_deg, p.heading_deg));
    };
    let span = q.t_s - p.t_s;
    if span > MAX_ATTITUDE_GAP_S {
        return None;
    }
    let w = if span > 0.0 { (t - p.t_s) / span } else { 0.0 };
    let dh = crate::estimator::circular::wrap_180(q.heading_deg - p.heading_deg);
    Some((
        p.roll_deg + w * (q.roll_deg - p.roll_deg),
        p.pitch_deg + w * (q.pitch_deg - p.pitch_deg),
        p.heading_deg + w * dh,
    ))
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
    /// ([`remove_heading_harmonics`]), as the series carries it
    /// ([`WindSeries::heading_part`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_part_var: Option<f64>,
    /// The turbulence's expected share of `heading_part_var`, (m/s)^2,
    /// put back into the variances (each gets it whole, and so the
    /// horizontal TKE) and into their standard errors ([`HeadingPart`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_part_turbulence: Option<f64>,
    /// Seconds of series.
    pub duration_s: f64,
}

/// The wind resampled on a regular grid, along and across the mean wind.
struct Grid {
    along: Vec<f64>,
    cross: Vec<f64>,
    dt: f64,
}

/// The grid, the mean wind speed and the mean wind's unit vector and
/// components (north, east).
fn grid(wind: &[WindAt]) -> Option<(Grid, f64, [f64; 4])> {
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
struct Native {
    along: Vec<f64>,
    cross: Vec<f64>,
    dt: f64,
}

fn native(wind: &[WindAt], mean: [f64; 4]) -> Native {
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
fn step_square(v: &[f64]) -> f64 {
    v.windows(2).map(|p| (p[1] - p[0]).powi(2)).sum::<f64>() / v.len().saturating_sub(1).max(1) as f64
}

/// The white noise each component of a series carries whose noise is
/// white from sample to sample (the accelerometers'): half the mean square
/// difference of successive samples, less what the turbulence itself adds
/// over that lag (the structure function's, from `eps` where there is
/// one). Interpolating such a series onto the grid would mix the noise of
/// neighbouring samples, so it is measured, and its variances taken, at
/// the series' own rate.
fn white_noise(x: &Native, speed: f64, eps: Option<f64>) -> [f64; 2] {
    // The turbulence's share of one sample's step: the structure
    // functions at that separation.
    let d = |c2: f64| eps.map_or(0.0, |e| c2 * (e * speed * x.dt).powf(2.0 / 3.0));
    [
        (0.5 * (step_square(&x.along) - d(C2_LONGITUDINAL))).max(0.0),
        (0.5 * (step_square(&x.cross) - d(C2_TRANSVERSE))).max(0.0),
    ]
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Variance about the mean of a zero-mean series.
fn variance(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64
}

/// The integral time scale: the autocorrelation summed to its first zero.
/// `noise` is the variance of a noise white from sample to sample in `x`:
/// it is in the lag-zero term alone, so the correlations are taken against
/// the variance without it. Counted against the whole variance, a series
/// that is mostly noise (light air) would have the noise's integral time,
/// one sample, whatever the air's.
fn integral_time_s(x: &[f64], dt: f64, noise: f64) -> f64 {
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
fn air_integral_time_s(x: &[f64], dt: f64, noise: f64, noise_s: f64) -> f64 {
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

/// Least squares of D = b r^(2/3) over `points` (r, D): b, for a
/// structure function whose noise is known and taken out.
fn fit_two_thirds_through_zero(points: &[(f64, f64)]) -> Option<f64> {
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
/// `range_m`, the ones [`dissipation`] fits over, with their separations;
/// none beyond a series of `len` samples (in a calm the range is
/// thousands of samples long).
fn fitted_lags(dt: f64, speed: f64, range_m: [f64; 2], len: usize) -> impl Iterator<Item = (usize, f64)> {
    let max_lag = ((range_m[1] / (speed * dt)).floor() as usize).min(len.saturating_sub(1));
    (1..=max_lag)
        .map(move |k| (k, k as f64 * dt * speed))
        .filter(move |(_, r)| *r >= range_m[0] && *r <= range_m[1])
}

/// Epsilon from the along- and cross-wind structure functions of one
/// stretch of series at interval `dt`, fitted over lags whose separation
/// U tau lies within `range_m`; and twice the noise variance: the fit's
/// intercept, or, where each component's white `noise` is known, that,
/// taken out before a fit through zero.
fn dissipation(
    along: &[f64],
    cross: &[f64],
    dt: f64,
    speed: f64,
    range_m: [f64; 2],
    noise: Option<[f64; 2]>,
) -> Option<(f64, f64)> {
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
    let noise = native.as_ref().map(|x| {
        let first = dissipation(
            along,
            cross,
            dt,
            speed,
            range_m,
            Some(white_noise(x, speed, None)),
        );
        white_noise(x, speed, first.map(|w| w.0))
    });
    let whole = dissipation(along, cross, dt, speed, range_m, noise);
    let [na, nc] = noise.unwrap_or_else(|| {
        let n = whole.map_or(0.0, |(_, a)| (0.5 * a).max(0.0));
        [n, n]
    });
    // The accelerometers' variances are taken on block means: the white
    // noise in them falls by the block's length, and with it the error of
    // taking it out, which in light air is most of the error. What the
    // blocks average away of the turbulence itself is their mean variance
    // within, from the structure function the EDR fit gives, known to
    // about half (`WITHIN_UNCERTAINTY`). The block is as long as half a
    // period of the band's top, or 2, 5 or 10 times that where the noise
    // it saves outweighs what the within term's error costs (light air),
    // with 16 blocks at least.
    let eps = whole.map(|(e, _)| e);
    let (var_along, var_cross, noise_se) = match &native {
        Some(x) => {
            let total = x.along.len().max(1);
            let within = |n: usize, c2: f64| {
                eps.map_or(0.0, |e| {
                    (1..n)
                        .map(|k| (n - k) as f64 * c2 * (e * k as f64 * x.dt * speed).powf(2.0 / 3.0))
                        .sum::<f64>()
                        / (n * n) as f64
                })
            };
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
                    noise_se(n, na).hypot(WITHIN_UNCERTAINTY * within(n, C2_LONGITUDINAL)),
                    noise_se(n, nc).hypot(WITHIN_UNCERTAINTY * within(n, C2_TRANSVERSE)),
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
            let (ba, bc) = (blocks(along), blocks(cross));
            // Noise that is not white (correlated over a few samples, as
            // an airframe's own buffeting is) is more in the blocks than
            // the successive samples say. Successive blocks say how much
            // more, less what the turbulence puts between them (the
            // structure function at a block's separation): what they see
            // beyond the white noise widens the standard errors.
            let excess = |b: &[f64], white: f64, c2: f64| {
                let d = step_square(b);
                let turb = eps.map_or(0.0, |e| c2 * (e * nb * x.dt * speed).powf(2.0 / 3.0));
                (0.5 * (d - turb) - white / nb).max(0.0)
            };
            let [ea, ec] = errors(n);
            (
                variance(&ba) - na / nb + within(n, C2_LONGITUDINAL),
                variance(&bc) - nc / nb + within(n, C2_TRANSVERSE),
                [
                    ea.hypot(excess(&ba, na, C2_LONGITUDINAL)),
                    ec.hypot(excess(&bc, nc, C2_TRANSVERSE)),
                ],
            )
        }
        // The differentiated velocity's noise is correlated over the
        // difference's window: M windows' worth of it over the series.
        None => {
            let m = (duration / (2.0 * ACCEL_HALF_WINDOW_S)).max(1.0);
            let real = |v: f64| v * (2.0 / m).sqrt();
            (variance(along) - na, variance(cross) - nc, [real(na), real(nc)])
        }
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
    // What went round with the heading and came out before took the
    // turbulence's share at its frequencies with it, and the noise's: it
    // goes back into both variances (a pattern that turns with the vehicle
    // has no direction of its own), and widens their standard errors by
    // its own size (it stands for the air's share of a pattern of a few
    // degrees of freedom, whose spread is about its mean). The
    // turbulence's share is the patterns' part of a von Karman spectrum at
    // the series' integral time over the band's bins; the noise's, its
    // white level over the patterns' bins.
    let part = &series.heading_part;
    let back = if part.patterns.is_empty() {
        0.0
    } else {
        let t_int = 0.5 * (t_along + t_cross);
        let shape = |f: f64| (1.0 + 70.8 * (f * t_int).powi(2)).powf(-5.0 / 6.0);
        let band: f64 = (1..=((f_top * duration).floor() as usize).max(1))
            .map(|j| shape(j as f64 / duration))
            .sum();
        let taken: f64 = part.patterns.iter().map(|p| p.bins * shape(p.hz)).sum();
        let bins: f64 = part.patterns.iter().map(|p| p.bins).sum();
        let share = (taken / band).clamp(0.0, 0.5);
        let tke_after = (0.5 * (var_along + var_cross)).max(0.0);
        share / (1.0 - share) * tke_after + bins * 2.0 * noise_var / along.len().max(1) as f64
    };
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
        // Where fewer than three quarters give a fit (their structure
        // function does not grow), the two halves serve.
        let stretches = |k: usize| -> Vec<f64> {
            let q = along.len() / k;
            (0..k)
                .filter_map(|i| {
                    let r = i * q..(i + 1) * q;
                    dissipation(&along[r.clone()], &cross[r], dt, speed, range_m, noise)
                })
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
        // noise's estimate, taken out of the structure function at every
        // lag. Its error (about sqrt(3 / n) of the noise, as in the
        // variances) moves the fit's slope b by 2 dn sum(x) / sum(x^2), x
        // = r^(2/3) over the fit's lags; with EDR = (b_l b_t)^(1/4) / C,
        // its log moves by a quarter of each relative error.
        let common = noise.map_or(0.0, |[na, nc]| {
            let xs: Vec<f64> = fitted_lags(dt, speed, range_m, along.len())
                .map(|(_, r)| r.powf(2.0 / 3.0))
                .collect();
            let (sx, sxx) = (xs.iter().sum::<f64>(), xs.iter().map(|x| x * x).sum::<f64>());
            if sxx <= 0.0 {
                return 0.0;
            }
            let n = along.len().max(1) as f64;
            let slope_error =
                |noise: f64, c2: f64| 2.0 * noise * (3.0 / n).sqrt() * sx / sxx / (c2 * eps.powf(2.0 / 3.0));
            0.25 * slope_error(na, C2_LONGITUDINAL).hypot(slope_error(nc, C2_TRANSVERSE))
        });
        // What the 2/3 law misses over the separations fitted, which every
        // stretch misses alike: where the integral scale is not much
        // longer than the range, the structure function bends over inside
        // it and the fit, which the far separations weigh most, reads low.
        // The near half's fit (to the range's geometric middle) and the
        // far half's disagree by about as much: their difference in log
        // EDR is taken as that error's 1-sigma.
        let model = {
            let mid = (range_m[0] * range_m[1]).sqrt();
            let near = dissipation(along, cross, dt, speed, [range_m[0], mid], noise);
            let far = dissipation(along, cross, dt, speed, [mid, range_m[1]], noise);
            match (near, far) {
                (Some((a, _)), Some((b, _))) => (a.ln() - b.ln()).abs() / 3.0,
                _ => 0.0,
            }
        };
        match spread {
            Some(spread) => {
                out.edr = Some(eps.cbrt());
                out.edr_range_m = Some(range_m);
                out.edr_se_factor = Some(spread.hypot(common).hypot(model).exp());
            }
            None => out.edr_missing = Some(
                "the structure function grows in too few stretches of the window to say how sure the EDR is"
                    .into(),
            ),
        }
    }
    Some(out)
}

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
        let series = |wind: &[WindAt]| WindSeries {
            wind: wind.to_vec(),
            drag_from: DragFrom::Velocity,
            top_hz: 1.25,
            heading_part: HeadingPart::default(),
        };
        let t = turbulence(&series(&wind)).unwrap();
        assert!(t.var_along.value.abs() < 1e-12 && t.var_cross.value.abs() < 1e-12);
        assert!(t.edr.is_none());
        assert!(
            t.edr_missing.as_deref().unwrap().contains("under 30 s"),
            "{:?}",
            t.edr_missing
        );
        assert!(turbulence(&series(&wind[..100])).is_none(), "4 s is too short");
    }

    /// Hovering still the accelerometers read -g in the body frame: the
    /// drag they give is the force balance's, minus the weight's tilt.
    #[test]
    fn the_accelerometers_drag_at_rest_is_the_tilts() {
        for (roll, pitch, heading) in [(3.0, -4.0, 0.0), (-8.0, 6.5, 130.0), (12.0, 9.0, 287.0)] {
            let sphi = f64::to_radians(roll).sin();
            let (sth, cth) = f64::to_radians(pitch).sin_cos();
            let (fx, fy) = (G * sth, -G * cth * sphi);
            let [dn, de] = drag_ne(fx, fy, roll, pitch, heading);
            let [tn, te] = tilt_vector_ne(roll, pitch, heading);
            assert!(
                (dn + G * tn).abs() < 1e-9 && (de + G * te).abs() < 1e-9,
                "{dn} {de} against {tn} {te}"
            );
        }
    }

    #[test]
    fn the_attitude_is_interpolated_the_short_way_round_and_not_across_gaps() {
        let at = |t_s, heading_deg| AttitudeAt {
            t_s,
            roll_deg: 2.0 * t_s,
            pitch_deg: 0.0,
            heading_deg,
        };
        let a = [at(0.0, 350.0), at(0.1, 10.0), at(1.0, 20.0)];
        let (roll, _, heading) = attitude_at(&a, 0.05).unwrap();
        assert!(
            (roll - 0.1).abs() < 1e-9 && (heading - 360.0).abs() < 1e-9,
            "{roll} {heading}"
        );
        assert!(attitude_at(&a, 0.5).is_none(), "a 0.9 s gap");
        assert!(attitude_at(&a, -0.1).is_none() && attitude_at(&a, 1.1).is_none());
    }

    /// A vehicle hovering still in a steady wind (its tilt fixed in the
    /// north-east frame) while it turns from `heading` through 12.5 deg/s,
    /// for `secs` at 25 Hz: its attitude, its (zero) velocity, and, with
    /// `accel_bias`, accelerometers biased by it; `attitude_bias` (roll,
    /// pitch, deg) is added to every attitude report.
    fn hover_with(heading: f64, secs: f64, accel_bias: Option<[f64; 2]>, attitude_bias: [f64; 2]) -> Series {
        let n = (secs * 25.0) as usize;
        let t = |i: usize| i as f64 / 25.0;
        let tilt = tilt_vector_ne(2.0, -3.0, heading);
        let true_att = |i: usize| {
            let h = heading + 0.5 * i as f64;
            let (roll, pitch) = crate::estimator::direction::attitude_of_tilt(tilt[0], tilt[1], h);
            (roll, pitch, h)
        };
        Series {
            attitude: (0..n)
                .map(|i| {
                    let (roll, pitch, h) = true_att(i);
                    AttitudeAt {
                        t_s: t(i),
                        roll_deg: roll + attitude_bias[0],
                        pitch_deg: pitch + attitude_bias[1],
                        heading_deg: h,
                    }
                })
                .collect(),
            velocity: (0..n / 2)
                .map(|i| VelocityAt {
                    t_s: t(2 * i),
                    vn_mps: 0.0,
                    ve_mps: 0.0,
                })
                .collect(),
            specific_force: accel_bias
                .map(|[bx, by]| {
                    (0..n)
                        .map(|i| {
                            let (roll, pitch, _) = true_att(i);
                            let sphi = roll.to_radians().sin();
                            let (sth, cth) = pitch.to_radians().sin_cos();
                            SpecificForceAt {
                                t_s: t(i),
                                forward_mps2: G * sth + bx,
                                right_mps2: -G * cth * sphi + by,
                            }
                        })
                        .collect()
                })
                .unwrap_or_default(),
        }
    }

    fn hover(heading: f64, secs: f64, accel_bias: Option<[f64; 2]>) -> Series {
        hover_with(heading, secs, accel_bias, [0.0, 0.0])
    }

    #[test]
    fn an_attitude_error_fixed_in_the_body_comes_out_of_the_series() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let truth = wind_series(&af, &hover(10.0, 40.0, Some([0.0, 0.0])), 1.2).unwrap();
        // The wind itself stays: nothing turns with the body.
        assert!(truth.heading_part.removed < 1e-12, "{:?}", truth.heading_part);
        let spread = |s: &WindSeries| {
            let w = &s.wind;
            let (mn, me) = (
                w.iter().map(|w| w.north_mps).sum::<f64>() / w.len() as f64,
                w.iter().map(|w| w.east_mps).sum::<f64>() / w.len() as f64,
            );
            let sd = (w
                .iter()
                .map(|w| (w.north_mps - mn).powi(2) + (w.east_mps - me).powi(2))
                .sum::<f64>()
                / w.len() as f64)
                .sqrt();
            (sd, mn, me)
        };
        let (sd0, n0, e0) = spread(&truth);
        assert!(sd0 < 1e-6, "{sd0}");
        // An attitude estimate 0.5 deg off in roll and pitch: the
        // accelerometers' bias estimate takes it up and turns it with
        // the heading; the body-fixed fit takes it back out.
        for accel in [Some([0.0, 0.0]), None] {
            let biased = wind_series(&af, &hover_with(10.0, 40.0, accel, [0.5, -0.5]), 1.2).unwrap();
            let (sd, n, e) = spread(&biased);
            assert!(
                biased.heading_part.removed > 0.01,
                "{accel:?}: {:?}",
                biased.heading_part
            );
            assert!(sd < 0.02, "{accel:?}: the series spreads {sd} m/s");
            assert!(
                (n - n0).abs() < 0.05 && (e - e0).abs() < 0.05,
                "{accel:?}: {n} {e} against {n0} {e0}"
            );
        }
    }

    /// A report that carries a NaN (an autopilot's glitch, a log's
    /// corrupt record) costs the series that one sample, not the point:
    /// left in, it would reach the accelerometers' bias, their mean over
    /// the turn, and every sample after it.
    #[test]
    fn a_nan_in_one_report_costs_one_sample_not_the_series() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let clean = hover(10.0, 40.0, Some([0.02, -0.01]));
        let whole = wind_series(&af, &clean, 1.2).unwrap();
        let mut bad = [clean.clone(), clean.clone(), clean.clone(), clean];
        bad[0].attitude[300].roll_deg = f64::NAN;
        bad[1].attitude[400].heading_deg = f64::NAN;
        bad[2].specific_force[500].forward_mps2 = f64::NAN;
        bad[3].velocity[200].vn_mps = f64::INFINITY;
        for (i, series) in bad.iter().enumerate() {
            let got = wind_series(&af, series, 1.2).unwrap_or_else(|| panic!("case {i}: no series"));
            assert!(
                got.wind.len() + 3 >= whole.wind.len(),
                "case {i}: {} samples against {}",
                got.wind.len(),
                whole.wind.len()
            );
            assert!(
                got.wind
                    .iter()
                    .all(|w| w.north_mps.is_finite() && w.east_mps.is_finite() && w.heading_deg.is_finite()),
                "case {i}: a non-finite wind"
            );
            let t = turbulence(&got).unwrap_or_else(|| panic!("case {i}: no statistics"));
            assert!(
                t.tke_horizontal.value.is_finite() && t.tke_horizontal.se.is_finite(),
                "case {i}: {t:?}"
            );
        }
    }

    #[test]
    fn a_body_fixed_force_beyond_its_prior_widens_the_standard_error_not_the_value() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let series = |bias: f64| {
            wind_series(&af, &hover_with(10.0, 40.0, Some([0.0, 0.0]), [bias, -bias]), 1.2).unwrap()
        };
        // A tenth of the prior's size: all of it is the prior's to explain.
        assert_eq!(series(0.05).heading_part.unexplained, 0.0);
        // 0.5 deg, nearly twice the prior's 1-sigma on each axis: one
        // point cannot tell it from a slow eddy that went round with the
        // turn, so the TKE's standard error carries what the prior does
        // not explain, and its value does not.
        let large = series(0.5);
        let part = &large.heading_part;
        assert!(part.unexplained > 0.3 * part.removed, "{part:?}");
        let t = turbulence(&large).unwrap();
        let mut told = large.clone();
        told.heading_part.unexplained = 0.0;
        let t0 = turbulence(&told).unwrap();
        assert_eq!(t.tke_horizontal.value, t0.tke_horizontal.value);
        assert!(
            t.tke_horizontal.se >= 0.99 * part.unexplained && t.tke_horizontal.se > t0.tke_horizontal.se,
            "{} against {}, unexplained {}",
            t.tke_horizontal.se,
            t0.tke_horizontal.se,
            part.unexplained
        );
    }

    #[test]
    fn the_accelerometers_serve_where_they_cover_the_turn_and_the_velocity_elsewhere() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let with = wind_series(&af, &hover(0.0, 40.0, Some([0.0, 0.0])), 1.2).unwrap();
        assert_eq!(with.drag_from, DragFrom::Accelerometers);
        assert!((with.top_hz - 2.5).abs() < 1e-9, "{}", with.top_hz);
        let without = wind_series(&af, &hover(0.0, 40.0, None), 1.2).unwrap();
        assert_eq!(without.drag_from, DragFrom::Velocity);
        let mut part = hover(0.0, 40.0, Some([0.0, 0.0]));
        part.specific_force.truncate(part.specific_force.len() / 2);
        assert_eq!(
            wind_series(&af, &part, 1.2).unwrap().drag_from,
            DragFrom::Velocity
        );
        let mut slow = hover(0.0, 40.0, Some([0.0, 0.0]));
        slow.specific_force = slow.specific_force.into_iter().step_by(10).collect();
        let slow = wind_series(&af, &slow, 1.2).unwrap();
        assert_eq!(slow.drag_from, DragFrom::Velocity, "2.5 Hz");
        // Hovering still, both read the same wind.
        let (a, b) = (
            &with.wind[with.wind.len() / 2],
            &without.wind[without.wind.len() / 2],
        );
        assert!(
            (a.north_mps - b.north_mps).abs() < 1e-6 && (a.east_mps - b.east_mps).abs() < 1e-6,
            "{a:?} {b:?}"
        );
    }

    /// A bias turns with the heading: left in, it would read as a wind
    /// going round with the vehicle.
    #[test]
    fn an_accelerometer_bias_does_not_turn_into_wind() {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let clean = wind_series(&af, &hover(10.0, 40.0, Some([0.0, 0.0])), 1.2).unwrap();
        let biased = wind_series(&af, &hover(10.0, 40.0, Some([0.3, -0.2])), 1.2).unwrap();
        assert_eq!(clean.wind.len(), biased.wind.len());
        for (a, b) in clean.wind.iter().zip(&biased.wind) {
            assert!(
                (a.north_mps - b.north_mps).abs() < 1e-9 && (a.east_mps - b.east_mps).abs() < 1e-9,
                "{a:?} {b:?}"
            );
        }
    }

    /// Standard normal draws from a seed: xorshift64 and Box-Muller.
    fn normals(mut state: u64) -> impl FnMut() -> f64 {
        move || {
            let mut uniform = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (u, v) = (uniform(), uniform());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
    }

    #[test]
    fn the_airs_integral_time_is_read_through_a_noise_many_times_its_variance() {
        // A Gauss-Markov air of 3 s and 0.1 (m/s)^2 under a white noise
        // of 1 (m/s)^2 at 25 Hz: light air through the accelerometers.
        let mut normal = normals(0x9e37_79b9_7f4a_7c15);
        let (dt, tau, n): (f64, f64, usize) = (0.04, 3.0, 25 * 600);
        let a = (-dt / tau).exp();
        let (air_var, noise): (f64, f64) = (0.1, 1.0);
        let mut air = 0.0;
        let mut x: Vec<f64> = (0..n)
            .map(|_| {
                air = a * air + (1.0 - a * a).sqrt() * normal();
                air * air_var.sqrt() + noise.sqrt() * normal()
            })
            .collect();
        let m = mean(&x);
        x.iter_mut().for_each(|v| *v -= m);
        let t = air_integral_time_s(&x, dt, noise, dt);
        assert!((t / tau - 1.0).abs() < 0.35, "{t} s against {tau}");
        // Against the whole variance, the air's correlations shrink by
        // the noise's share: a tenth of the time.
        let naive = integral_time_s(&x, dt, 0.0);
        assert!(naive < tau / 6.0, "{naive} s");
    }

    #[test]
    fn an_edr_read_through_a_heavy_noise_says_how_unsure_the_noise_makes_it() {
        // Windows of a Gauss-Markov air under a white noise seven times its
        // variance: each window's EDR against the same air's without the
        // noise. The noise's estimate is shared by the window's quarters,
        // so their spread alone does not show its error (it covers 90 %
        // of these within two); the factor must.
        let mut normal = normals(0x1234_5678_9abc_def1);
        let (dt, tau, n, air, noise): (f64, f64, usize, f64, f64) = (0.04, 2.0, 2500, 0.3, 2.0);
        let a = (-dt / tau).exp();
        let series = |wind: Vec<WindAt>| WindSeries {
            wind,
            drag_from: DragFrom::Accelerometers,
            top_hz: 6.25,
            heading_part: HeadingPart::default(),
        };
        let (mut covered, mut judged) = (0, 0);
        for _ in 0..40 {
            let (mut x, mut y) = (normal(), normal());
            let (mut clean, mut noisy) = (Vec::with_capacity(n), Vec::with_capacity(n));
            for i in 0..n {
                x = a * x + (1.0 - a * a).sqrt() * normal();
                y = a * y + (1.0 - a * a).sqrt() * normal();
                let at = |dn: f64, de: f64| WindAt {
                    t_s: i as f64 * dt,
                    north_mps: 6.0 + air.sqrt() * x + dn,
                    east_mps: air.sqrt() * y + de,
                    heading_deg: 0.0,
                };
                clean.push(at(0.0, 0.0));
                noisy.push(at(noise.sqrt() * normal(), noise.sqrt() * normal()));
            }
            let (Some(c), Some(t)) = (turbulence(&series(clean)), turbulence(&series(noisy))) else {
                panic!("a 100 s window gives its turbulence");
            };
            let (Some(e0), Some(e), Some(f)) = (c.edr, t.edr, t.edr_se_factor) else {
                continue;
            };
            judged += 1;
            covered += usize::from((e / e0).ln().abs() <= 2.0 * f.ln());
        }
        assert!(judged >= 30, "{judged} of 40 windows gave an EDR");
        let share = covered as f64 / judged as f64;
        assert!(share >= 0.95, "{covered} of {judged} within two standard errors");
    }

    /// A frozen von Kármán field (Hoblit's longitudinal and transverse
    /// spectra, a sum of 240 cosines with random phases) carried past at 6
    /// m/s, its length scale 8 m: its inertial range ends inside the
    /// separations the EDR is fitted over (to 20 m), where the 2/3 law the
    /// fit assumes bends over. The field's EDR is its spectrum's inertial
    /// limit. The quarters of a window all bend alike and do not show it;
    /// the factor must, from how the fit's near and far separations
    /// disagree.
    #[test]
    fn an_edr_fitted_where_the_inertial_range_bends_says_how_unsure_that_makes_it() {
        let mut normal = normals(0x5851_f42d_4c95_7f2d);
        let (dt, speed, n, sigma, length): (f64, f64, usize, f64, f64) = (0.04, 6.0, 2500, 1.0, 8.0);
        let a = 1.339 * length;
        // One-sided spectra over wavenumber (rad/m); each integrates to sigma^2.
        let f_u = |k: f64| {
            sigma * sigma * 2.0 * length / std::f64::consts::PI / (1.0 + (a * k).powi(2)).powf(5.0 / 6.0)
        };
        let f_v = |k: f64| {
            sigma * sigma * length / std::f64::consts::PI * (1.0 + 8.0 / 3.0 * (a * k).powi(2))
                / (1.0 + (a * k).powi(2)).powf(11.0 / 6.0)
        };
        // F_11 -> C1 eps^(2/3) k^(-5/3), C1 = C2 / 4.018 for D_LL = C2 (eps r)^(2/3).
        let c1 = C2_LONGITUDINAL / 4.0184;
        let eps = (sigma * sigma * 2.0 * length / std::f64::consts::PI * a.powf(-5.0 / 3.0) / c1).powf(1.5);
        let edr_true = eps.cbrt();
        let modes = 240;
        let (k_lo, k_hi) = (0.1 / (n as f64 * dt * speed), std::f64::consts::PI / (dt * speed));
        let step = (k_hi / k_lo).ln() / modes as f64;
        let ks: Vec<(f64, f64, f64)> = (0..modes)
            .map(|j| {
                let k = k_lo * ((j as f64 + 0.5) * step).exp();
                let dk = k * step;
                (k, (2.0 * f_u(k) * dk).sqrt(), (2.0 * f_v(k) * dk).sqrt())
            })
            .collect();
        let uniform_phase = |normal: &mut dyn FnMut() -> f64| normal().atan2(normal());
        let (mut covered, mut judged, mut bent) = (0, 0, 0);
        for _ in 0..40 {
            let phases: Vec<(f64, f64)> = ks
                .iter()
                .map(|_| (uniform_phase(&mut normal), uniform_phase(&mut normal)))
                .collect();
            let wind: Vec<WindAt> = (0..n)
                .map(|i| {
                    let x = i as f64 * dt * speed;
                    let (u, v) =
                        ks.iter()
                            .zip(&phases)
                            .fold((0.0, 0.0), |(u, v), ((k, au, av), (pu, pv))| {
                                (u + au * (k * x + pu).cos(), v + av * (k * x + pv).cos())
                            });
                    WindAt {
                        t_s: i as f64 * dt,
                        north_mps: speed + u + 0.2 * normal(),
                        east_mps: v + 0.2 * normal(),
                        heading_deg: 0.0,
                    }
                })
                .collect();
            let t = turbulence(&WindSeries {
                wind,
                drag_from: DragFrom::Accelerometers,
                top_hz: 2.5,
                heading_part: HeadingPart::default(),
            })
            .expect("a 100 s window gives its turbulence");
            let (Some(e), Some(f)) = (t.edr, t.edr_se_factor) else {
                continue;
            };
            judged += 1;
            bent += usize::from((e / edr_true).ln().abs() > 0.1);
            covered += usize::from((e / edr_true).ln().abs() <= 2.0 * f.ln());
        }
        assert!(judged >= 30, "{judged} of 40 windows gave an EDR");
        // The fit does read the bend: most windows are off by over 10 %.
        assert!(bent * 2 > judged, "{bent} of {judged} off by over 10 %");
        let share = covered as f64 / judged as f64;
        assert!(share >= 0.95, "{covered} of {judged} within two standard errors");
    }

    /// A continuous turn, out and back (8 s a turn), through a wind that
    /// knows nothing of the heading: a first-order Gauss-Markov process of
    /// 1 m/s and 3 s on each component, 25 samples a second, drawn by a
    /// small generator of its own. The heading's harmonics take part of
    /// the window's variance with them; put back as its expectation, the
    /// mean over many windows is the window's own, where without it it
    /// falls well short.
    #[test]
    fn the_turbulence_a_continuous_turns_harmonics_take_goes_back_in_expectation() {
        let mut normal = normals(0x2545_f491_4f6c_dd1d);
        let (dt, tau, n): (f64, f64, usize) = (0.04, 3.0, 400);
        let a = (-dt / tau).exp();
        let (mut with, mut without, mut truth) = (0.0, 0.0, 0.0);
        let windows = 200;
        for _ in 0..windows {
            let (mut x, mut y) = (normal(), normal());
            let mut wind: Vec<WindAt> = (0..n)
                .map(|i| {
                    x = a * x + (1.0 - a * a).sqrt() * normal();
                    y = a * y + (1.0 - a * a).sqrt() * normal();
                    // 360 deg out in the first half, back in the second.
                    let turned = if i < n / 2 { i } else { n - i } as f64 * 360.0 / (n / 2) as f64;
                    WindAt {
                        t_s: i as f64 * dt,
                        north_mps: 3.0 + x,
                        east_mps: 4.0 + y,
                        heading_deg: turned.rem_euclid(360.0),
                    }
                })
                .collect();
            let tke = |w: &[WindAt]| {
                let m = w.len() as f64;
                let (mn, me) = (
                    w.iter().map(|w| w.north_mps).sum::<f64>() / m,
                    w.iter().map(|w| w.east_mps).sum::<f64>() / m,
                );
                0.5 * w
                    .iter()
                    .map(|w| (w.north_mps - mn).powi(2) + (w.east_mps - me).powi(2))
                    .sum::<f64>()
                    / m
            };
            truth += tke(&wind);
            let part = remove_heading_harmonics(&mut wind, 4);
            assert_eq!(part.patterns.len(), 4);
            assert!(
                (part.patterns[0].hz - 0.125).abs() < 0.002,
                "{:?}",
                part.patterns[0]
            );
            let mut series = WindSeries {
                wind,
                drag_from: DragFrom::Accelerometers,
                top_hz: 2.5,
                heading_part: part,
            };
            with += turbulence(&series).unwrap().tke_horizontal.value;
            series.heading_part.patterns.clear();
            without += turbulence(&series).unwrap().tke_horizontal.value;
        }
        let (with, without) = (with / truth, without / truth);
        assert!(
            (with - 1.0).abs() < 0.12,
            "put back: {with} of the windows' TKE ({without} left out)"
        );
        assert!(without < 0.85, "left out: {without} of the windows' TKE");
    }

    /// A continuous turn's wind with a windage error that goes round with
    /// the heading: taken out, the mean stays and the error's variance is
    /// what is returned.
    #[test]
    fn a_heading_locked_error_comes_out_of_a_continuous_turn() {
        let mut wind: Vec<WindAt> = (0..400)
            .map(|i| {
                let h = (i as f64 * 1.8).to_radians();
                WindAt {
                    t_s: i as f64 * 0.04,
                    north_mps: -3.0 + 0.4 * (2.0 * h).cos(),
                    east_mps: -4.0 + 0.3 * (4.0 * h + 1.0).sin(),
                    heading_deg: i as f64 * 1.8,
                }
            })
            .collect();
        let removed = remove_heading_harmonics(&mut wind, 4).removed;
        let want = 0.5 * (0.4f64.powi(2) / 2.0 + 0.3f64.powi(2) / 2.0);
        assert!((removed - want).abs() < 1e-9, "{removed} against {want}");
        for w in &wind {
            assert!(
                (w.north_mps + 3.0).abs() < 1e-9 && (w.east_mps + 4.0).abs() < 1e-9,
                "{w:?}"
            );
        }
    }
}
