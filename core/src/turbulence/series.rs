//! The wind's time series during a point: the air's force at every
//! accelerometer report (or every attitude report's force balance with the
//! differentiated velocity), inverted through the calibrated drag, and
//! what goes round with the heading taken out of it.

use super::stats::{integral_time_s, mean, variance};
use super::{
    AttitudeAt, DragFrom, HeadingPart, Pattern, Series, SpecificForceAt, VelocityAt, WindAt, WindSeries,
    ACCEL_HALF_WINDOW_S, GRID_HZ,
};
use crate::airframe::Airframe;
use crate::estimator::circular::angle_diff;
use crate::estimator::direction::tilt_vector_ne;
use crate::estimator::speed::{invert_drag, G};

/// The acceleration's response at the top of the trusted band.
#[cfg(test)]
pub(super) const TRUSTED_RESPONSE: f64 = 0.9;

/// sin(x) / x = `TRUSTED_RESPONSE` at this x.
pub(super) const TRUSTED_RESPONSE_X: f64 = 0.7867;

/// The accelerometers' series is trusted to a quarter of the grid's rate
/// (or of their own, if lower): linear interpolation onto the grid passes
/// 0.9 of the amplitude there.
pub(super) const ACCEL_TOP_SHARE: f64 = 0.25;

/// The accelerometers serve the series when they cover this share of the
/// attitude's span at this rate or more; else the differentiated velocity
/// does (a link too slow for them brings them to a fraction of a hertz).
pub(super) const ACCEL_MIN_COVER: f64 = 0.9;
pub(super) const ACCEL_MIN_RATE_HZ: f64 = 5.0;

/// Two attitude reports further apart than this, s, are not interpolated
/// between (a gap in the link).
pub(super) const MAX_ATTITUDE_GAP_S: f64 = 0.5;

/// The largest roll or pitch, ground speed and body-frame specific force a
/// report may carry, degrees, m/s and m/s^2: beyond them no hovering
/// multicopter is, and a value there is a glitch (16 g is the full scale
/// of the IMUs flight controllers carry).
pub(super) const MAX_TILT_DEG: f64 = 80.0;
pub(super) const MAX_VELOCITY_MPS: f64 = 100.0;
pub(super) const MAX_SPECIFIC_FORCE_MPS2: f64 = 16.0 * G;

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
    // A report that carries a NaN, an infinity or a value no hovering
    // multicopter reports (an autopilot's glitch, a log's corrupt record)
    // is dropped here: interpolated between, it would spoil the samples
    // either side, and in the accelerometers' bias, a mean over the turn,
    // every sample. What is left is put in time order (a log's records
    // need not be), the interpolations below assume it.
    fn plausible<T: Copy, const N: usize>(
        v: &[T],
        fields: impl Fn(&T) -> [(f64, f64); N],
        t: impl Fn(&T) -> f64,
    ) -> Vec<T> {
        let mut kept: Vec<T> = v
            .iter()
            .filter(|s| fields(s).iter().all(|(x, max)| x.is_finite() && x.abs() <= *max))
            .copied()
            .collect();
        kept.sort_by(|a, b| t(a).total_cmp(&t(b)));
        kept
    }
    let series = &Series {
        attitude: plausible(
            &series.attitude,
            |a| {
                [
                    (a.t_s, f64::MAX),
                    (a.roll_deg, MAX_TILT_DEG),
                    (a.pitch_deg, MAX_TILT_DEG),
                    (a.heading_deg, f64::MAX),
                ]
            },
            |a| a.t_s,
        ),
        velocity: plausible(
            &series.velocity,
            |v| {
                [
                    (v.t_s, f64::MAX),
                    (v.vn_mps, MAX_VELOCITY_MPS),
                    (v.ve_mps, MAX_VELOCITY_MPS),
                ]
            },
            |v| v.t_s,
        ),
        specific_force: plausible(
            &series.specific_force,
            |f| {
                [
                    (f.t_s, f64::MAX),
                    (f.forward_mps2, MAX_SPECIFIC_FORCE_MPS2),
                    (f.right_mps2, MAX_SPECIFIC_FORCE_MPS2),
                ]
            },
            |f| f.t_s,
        ),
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
pub(super) struct ForceAt {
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
pub(super) const BODY_OFFSET_PRIOR_MPS2: f64 = 0.05;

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
pub(super) fn remove_body_offset(forces: &mut [ForceAt], prior_n: f64) -> Option<(f64, f64)> {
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
pub(super) fn turn_rate_hz(wind: &[WindAt]) -> Option<f64> {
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
/// in the spectrum it came from, for [`turbulence`](super::turbulence) to put the air's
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
pub(super) fn accelerometer_top_hz(series: &Series) -> Option<f64> {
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
pub(super) fn attitude_at(a: &[AttitudeAt], t: f64) -> Option<(f64, f64, f64)> {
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
pub(super) fn velocity_at(v: &[VelocityAt], t: f64) -> Option<(f64, f64)> {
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
