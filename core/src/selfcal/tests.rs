//! The self-calibration's unit tests. Legs are made from a known drag and
//! wind: the drag must be recovered with the winds known, the tilt term
//! chosen within the noise, and the wind speed's error cover its misses.

use super::*;
use crate::airframe::tilt_factor;
use crate::estimator::direction::attitude_of_tilt;
use crate::estimator::speed::G;
use crate::samples::StepSample;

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
