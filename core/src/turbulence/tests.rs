use super::series::*;
use super::stats::*;
use super::*;
use crate::estimator::direction::tilt_vector_ne;
use crate::estimator::speed::G;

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
    let series =
        |bias: f64| wind_series(&af, &hover_with(10.0, 40.0, Some([0.0, 0.0]), [bias, -bias]), 1.2).unwrap();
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
                let (u, v) = ks
                    .iter()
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
        truth += horizontal_tke(&wind);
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

/// What a log or a glitching autopilot can hand the series: a report with
/// a NaN, an infinity or an absurd value in any field, a time stamp out of
/// order or repeated, reports missing, a density of zero or NaN.
#[derive(Debug, Clone, Copy)]
enum Glitch {
    RollNan(usize),
    HeadingInfinite(usize),
    VelocityHuge(usize),
    ForceInfinite(usize),
    TimeNan(usize),
    TimeRepeated(usize),
    TimeShifted(usize, f64),
    Dropped(usize),
}

fn glitch() -> impl proptest::strategy::Strategy<Value = Glitch> {
    use proptest::prelude::*;
    let i = 0usize..1500;
    prop_oneof![
        i.clone().prop_map(Glitch::RollNan),
        i.clone().prop_map(Glitch::HeadingInfinite),
        i.clone().prop_map(Glitch::VelocityHuge),
        i.clone().prop_map(Glitch::ForceInfinite),
        i.clone().prop_map(Glitch::TimeNan),
        i.clone().prop_map(Glitch::TimeRepeated),
        (i.clone(), -3.0..3.0f64).prop_map(|(i, dt)| Glitch::TimeShifted(i, dt)),
        i.prop_map(Glitch::Dropped),
    ]
}

fn apply(series: &mut Series, g: Glitch) {
    let n = series.attitude.len().max(1);
    match g {
        Glitch::RollNan(i) => {
            if let Some(a) = series.attitude.get_mut(i % n) {
                a.roll_deg = f64::NAN;
            }
        }
        Glitch::HeadingInfinite(i) => {
            if let Some(a) = series.attitude.get_mut(i % n) {
                a.heading_deg = f64::INFINITY;
            }
        }
        Glitch::VelocityHuge(i) => {
            let m = series.velocity.len().max(1);
            if let Some(v) = series.velocity.get_mut(i % m) {
                v.vn_mps = 1e300;
            }
        }
        Glitch::ForceInfinite(i) => {
            let m = series.specific_force.len().max(1);
            if let Some(f) = series.specific_force.get_mut(i % m) {
                f.forward_mps2 = f64::NEG_INFINITY;
            }
        }
        Glitch::TimeNan(i) => {
            if let Some(a) = series.attitude.get_mut(i % n) {
                a.t_s = f64::NAN;
            }
        }
        Glitch::TimeRepeated(i) => {
            let i = i % n;
            if i > 0 && i < series.attitude.len() {
                series.attitude[i].t_s = series.attitude[i - 1].t_s;
            }
        }
        Glitch::TimeShifted(i, dt) => {
            let m = series.specific_force.len().max(1);
            if let Some(f) = series.specific_force.get_mut(i % m) {
                f.t_s += dt;
            }
            if let Some(a) = series.attitude.get_mut(i % n) {
                a.t_s += dt;
            }
        }
        Glitch::Dropped(i) => {
            if i % n < series.attitude.len() {
                series.attitude.remove(i % n);
            }
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

    /// Whatever the telemetry, the series and its statistics come out or
    /// do not, without a panic, and what comes out is finite and goes into
    /// the results file and back (JSON has no NaN and no infinity: one
    /// there would make the whole line unreadable).
    #[test]
    fn any_telemetry_gives_statistics_that_survive_the_results_file(
        heading in 0.0..360.0f64,
        secs in 0.0..50.0f64,
        accelerometers in proptest::bool::ANY,
        continuous in proptest::bool::ANY,
        glitches in proptest::collection::vec(glitch(), 0..12),
        rho in proptest::prop_oneof![
            proptest::strategy::Just(0.0),
            proptest::strategy::Just(f64::NAN),
            proptest::strategy::Just(-1.0),
            0.3..1.5f64,
        ],
    ) {
        let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
        let mut series = hover(heading, secs, accelerometers.then_some([0.05, -0.03]));
        for g in glitches {
            apply(&mut series, g);
        }
        if let Some(mut s) = wind_series(&af, &series, rho) {
            for w in &s.wind {
                proptest::prop_assert!(
                    w.t_s.is_finite() && w.north_mps.is_finite() && w.east_mps.is_finite(),
                    "{w:?}"
                );
            }
            if continuous {
                let part = remove_heading_harmonics(&mut s.wind, 4);
                s.heading_part = std::mem::take(&mut s.heading_part).and(part);
            }
            if let Some(t) = turbulence(&s) {
                let line = serde_json::to_string(&t).expect("serialises");
                let back: Result<Turbulence, _> = serde_json::from_str(&line);
                proptest::prop_assert!(back.is_ok(), "{line}: {back:?}");
            }
        }
    }
}

/// Gusts about a mean wind of exactly nothing: the statistics have no
/// mean wind to divide by (no intensity, no Taylor's hypothesis), and
/// what they give still reads back from the results file.
#[test]
fn gusts_about_no_mean_wind_give_statistics_that_read_back() {
    let wind: Vec<WindAt> = (0..1500)
        .map(|i| {
            let g = if (i / 50) % 2 == 0 { 1.0 } else { -1.0 };
            WindAt {
                t_s: i as f64 * 0.04,
                north_mps: g,
                east_mps: -g,
                heading_deg: i as f64 * 0.5,
            }
        })
        .collect();
    let t = turbulence(&WindSeries {
        wind,
        drag_from: DragFrom::Velocity,
        top_hz: 1.25,
        heading_part: HeadingPart::default(),
    })
    .expect("statistics");
    assert!(t.var_along.value + t.var_cross.value > 1.0, "{t:?}");
    let line = serde_json::to_string(&t).unwrap();
    let back: Turbulence = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{line}: {e}"));
    assert!(back.edr.is_none() && back.edr_missing.is_some(), "{line}");
}

/// A fit through a noise many times the air's reads eps as high as the
/// noise's error lets it. The variance the blocks average away, which
/// that eps sizes, is shrunk by how unsure the fit says it is: taken
/// whole, its error would keep the blocks short, and a window of noise
/// alone would be read through blocks that leave several times the
/// noise in it.
#[test]
fn a_window_of_noise_alone_reads_nil_through_long_blocks_however_high_the_edr_reads() {
    let mut normal = normals(0x0bad_cafe_f00d_d00d);
    let (n, noise): (usize, f64) = (1350, 10.0);
    let (mut read, mut se) = (0.0, 0.0);
    for _ in 0..20 {
        let x = Native {
            along: (0..n).map(|_| noise.sqrt() * normal()).collect(),
            cross: (0..n).map(|_| noise.sqrt() * normal()).collect(),
            dt: 0.04,
        };
        // eps 0.03 read where the noise leaves eps^(2/3) unsure by five
        // times itself; the air has none.
        let ([along, cross], errors) = block_variances(&x, Some((0.03, 5.0)), 6.0, 6.25, [noise, noise]);
        read += 0.5 * (along + cross) / 20.0;
        se += 0.5 * errors[0].hypot(errors[1]) / 20.0;
    }
    // Blocks of 0.8 s (ten times the shortest) leave the noise's
    // estimate an error of noise / 20 * sqrt(3 / N + 2 / M), 0.09 here.
    assert!(
        read.abs() < 0.5 * se && se < 0.1,
        "noise alone read {read:.3} (m/s)^2 with a se of {se:.3}"
    );
}

/// A vehicle holding still at 16 headings, 2.5 s each at 25 Hz, visited
/// in `order` (indices of 22.5 deg steps), in a wind whose north part
/// climbs by 2 m/s over the point (a slow eddy's trend) in about 4 m/s
/// from the south-east; no accelerometers, no velocity, no body-fixed
/// force.
/// The series, and the trend's own horizontal TKE, (m/s)^2.
fn stepped_in_a_trend(order: &[usize]) -> (WindSeries, f64) {
    let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
    let d = af.drag.as_ref().unwrap();
    let (rho, weight) = (1.2, af.mass_kg * G);
    let per_step = 2.5 * 25.0;
    let n = order.len() * per_step as usize;
    let span = n as f64 / 25.0;
    let wind = |t: f64| [2.8 + 2.0 * (t / span - 0.5), -2.8];
    let attitude = (0..n)
        .map(|i| {
            let t = i as f64 / 25.0;
            let heading = order[i / per_step as usize] as f64 * 22.5;
            let [wn, we] = wind(t);
            let v = wn.hypot(we);
            // Held still: the thrust leans into the wind by the drag.
            let drag = 0.5 * rho * d.cd_area_m2 * v * v + d.linear_coeff * v;
            let (tn, te) = (-wn / v * drag / weight, -we / v * drag / weight);
            let (roll_deg, pitch_deg) = crate::estimator::direction::attitude_of_tilt(tn, te, heading);
            AttitudeAt {
                t_s: t,
                roll_deg,
                pitch_deg,
                heading_deg: heading,
            }
        })
        .collect();
    let velocity = (0..n / 5)
        .map(|i| VelocityAt {
            t_s: (5 * i) as f64 / 25.0,
            vn_mps: 0.0,
            ve_mps: 0.0,
        })
        .collect();
    let series = Series {
        attitude,
        velocity,
        specific_force: Vec::new(),
    };
    // A ramp of 2 m/s has a variance of 2^2 / 12 in its component.
    (wind_series(&af, &series, rho).unwrap(), 0.5 * 4.0 / 12.0)
}

/// Over one pass in order, a force fixed in the body turns once in the
/// point's length, as a slow eddy's trend does, and the body-fixed fit
/// takes a large share of the trend for it; over four passes the force
/// turns four times and the trend stays in the series.
#[test]
fn a_slow_eddy_stays_in_the_series_of_a_turn_in_four_passes() {
    let in_order: Vec<usize> = (0..16).collect();
    // 0, 90, 180, 270 deg, then back from 292.5 to 22.5, on from 45:
    // the order `ManoeuvreConfig::step_heading_deg` flies in four passes
    // (the manoeuvre's tests pin it there).
    let passes = [0, 4, 8, 12, 13, 9, 5, 1, 2, 6, 10, 14, 15, 11, 7, 3];
    let kept = |s: &WindSeries| horizontal_tke(&s.wind);
    let (one, trend) = stepped_in_a_trend(&in_order);
    let (four, _) = stepped_in_a_trend(&passes);
    let (k1, k4) = (kept(&one) / trend, kept(&four) / trend);
    // What the series lost of the trend: a share over one pass, a few
    // hundredths over four.
    assert!(k1 < 0.9, "one pass keeps {k1:.3} of the trend");
    assert!(k4 > 0.95, "four passes keep {k4:.3} of the trend");
    assert!(
        four.heading_part.removed < 0.2 * one.heading_part.removed,
        "{:?} against {:?}",
        four.heading_part,
        one.heading_part
    );
}

/// Half the summed variances of a series' north and east winds about
/// their means, (m/s)^2.
fn horizontal_tke(w: &[WindAt]) -> f64 {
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
}
