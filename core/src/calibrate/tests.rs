//! The calibration's unit tests. Turns are made from a known drag: its form
//! must be recovered and chosen by them, and the one-standard-error rule
//! must rank as it says.

use super::fit::steepest_lean_deg;
use super::*;
use crate::airframe::{tilt_factor, Airframe};
use crate::estimator::density;
use crate::estimator::direction::attitude_of_tilt;
use crate::estimator::speed::G;

/// 16-step turns in `winds` (speed m/s, from deg), each step's tilt (north,
/// east, tan of the lean) from `tilt(step, speed, from)`, no noise.
fn turns_with(
    winds: &[(f64, f64)],
    tilt: impl Fn(&StepSample, f64, f64) -> (f64, f64),
    heading_offset_deg: f64,
) -> Vec<RefTurn> {
    winds
        .iter()
        .map(|&(v, from)| {
            let steps = (0..16)
                .map(|i| {
                    let mut s = StepSample {
                        t_s: f64::from(i),
                        heading_deg: 22.5 * f64::from(i) + heading_offset_deg,
                        roll_deg: 0.0,
                        pitch_deg: 0.0,
                        power: vec![f64::NAN; 4],
                        pressure_pa: None,
                        temperature_c: None,
                        vn_mps: Some(0.0),
                        ve_mps: Some(0.0),
                        alt_m_msl: None,
                    };
                    let (n, e) = tilt(&s, v, from);
                    let (roll, pitch) = attitude_of_tilt(n, e, s.heading_deg);
                    s.roll_deg = roll;
                    s.pitch_deg = pitch;
                    s
                })
                .collect();
            RefTurn {
                name: format!("{v}"),
                steps,
                speed_mps: v,
                from_deg: from,
            }
        })
        .collect()
}

/// 16-step turns in winds of 3 to 12 m/s from a drag whose area falls
/// with the tilt as the cross-flow term says (gamma = -1), no noise.
fn turns(af: &Airframe, cda: f64, k: f64, gamma: f64) -> Vec<RefTurn> {
    let weight = af.mass_kg * G;
    let winds = [
        (3.0, 20.0),
        (5.0, 140.0),
        (8.0, 260.0),
        (10.0, 75.0),
        (12.0, 300.0),
    ];
    turns_with(
        &winds,
        |s, v, from| {
            let rho = density::density(af.air_density, s);
            // Solve m g tan(a) = 1/2 rho CdA (1 + gamma tan^2 a) V^2 + k V.
            let mut t = 0.0;
            for _ in 0..50 {
                t = (0.5 * rho * cda * tilt_factor(gamma, t) * v * v + k * v) / weight;
            }
            // The vehicle leans into the wind, towards where it comes from.
            let f = from.to_radians();
            (t * f.cos(), t * f.sin())
        },
        0.0,
    )
}

#[test]
fn the_held_tilt_term_recovers_a_drag_of_its_form_and_the_plain_model_does_not() {
    let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
    let set = turns(&af, 0.05, 0.16, CROSS_FLOW_TILT_COEFF);
    let spec = |tilt| FitSpec::new(Vec::new(), tilt);
    let held = calibrate_spec(&af, &set, &spec(TiltTerm::Held(CROSS_FLOW_TILT_COEFF))).unwrap();
    assert!((held.drag.cd_area_m2 - 0.05).abs() < 1e-6, "{:?}", held.drag);
    assert!((held.drag.linear_coeff - 0.16).abs() < 1e-5, "{:?}", held.drag);
    assert_eq!(held.drag.tilt_coeff, CROSS_FLOW_TILT_COEFF);
    // Left out, every turn within the others' leans reads exactly; the
    // fastest, beyond them, reads with the term held at the steepest
    // lean of the rest: the price of not extrapolating a term where it
    // was not judged, 0.2 m/s at 12 m/s from turns up to 10 m/s when
    // the drag truly has that form (against 0.6-0.75 m/s saved on
    // ArduCopter SITL, whose drag does not).
    let (inside, fastest) = held.leave_one_out.split_at(set.len() - 1);
    assert!(speed_rms(inside) < 1e-3, "{}", speed_rms(inside));
    let off = (fastest[0].speed_mps - fastest[0].ref_speed_mps).abs();
    assert!(off > 1e-3 && off < 0.25, "{off}");
    let steepest = steepest_lean_deg(&set.iter().collect::<Vec<_>>()).unwrap();
    assert_eq!(held.drag.tilt_judged_deg, Some(steepest));
    // The default is the held cross-flow term.
    let default = calibrate_orders(&af, &set, &[]).unwrap();
    assert_eq!(default.drag, held.drag);
    // Quadratic plus linear bends C_D A and k to fit the same turns
    // and leaves a speed error of its own.
    let plain = calibrate_spec(&af, &set, &spec(TiltTerm::Held(0.0))).unwrap();
    assert_eq!(plain.drag.tilt_coeff, 0.0);
    assert!((plain.drag.cd_area_m2 - 0.05).abs() > 0.003, "{:?}", plain.drag);
    assert!(
        speed_rms(&plain.leave_one_out) > 0.02,
        "{}",
        speed_rms(&plain.leave_one_out)
    );
}

/// The same turns with each step's lean jittered by `sd_deg` (a fixed
/// pseudo-random sequence), as turbulence and sensor noise would.
fn jittered(mut set: Vec<RefTurn>, sd_deg: f64) -> Vec<RefTurn> {
    let mut x = 0x2545_f491_u64;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x % 10_000) as f64 / 10_000.0 - 0.5
    };
    for t in &mut set {
        for s in &mut t.steps {
            s.roll_deg += sd_deg * 3.46 * next();
            s.pitch_deg += sd_deg * 3.46 * next();
        }
    }
    set
}

#[test]
fn selection_finds_the_form_the_turns_were_made_with() {
    let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
    let chosen = |gamma: f64, k: f64, jitter: f64| {
        let set = jittered(turns(&af, 0.05, k, gamma), jitter);
        let (cal, sel) = select(&af, &set).unwrap();
        assert_eq!(sel.criterion, Criterion::CrossValidation);
        assert!(sel.too_few.is_none());
        (sel.scores[sel.chosen].spec.clone(), cal)
    };
    // Quadratic plus linear: the quadratic alone is far off, the
    // richer forms earn nothing beyond one standard error.
    let (spec, cal) = chosen(0.0, 0.16, 0.02);
    assert_eq!(spec.tilt, TiltTerm::Held(0.0), "{}", spec.label());
    assert!(spec.linear, "{}", spec.label());
    assert!((cal.drag.cd_area_m2 - 0.05).abs() < 0.002, "{:?}", cal.drag);
    // The cross-flow form: quadratic plus linear leaves an error of its own.
    let (spec, cal) = chosen(CROSS_FLOW_TILT_COEFF, 0.16, 0.02);
    assert_ne!(spec.tilt, TiltTerm::Held(0.0), "{}", spec.label());
    assert!((cal.drag.cd_area_m2 - 0.05).abs() < 0.004, "{:?}", cal.drag);
}

#[test]
fn two_turns_fit_what_they_determine_and_write_no_extrapolation_error() {
    let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
    let all = jittered(turns(&af, 0.05, 0.16, CROSS_FLOW_TILT_COEFF), 0.05);
    let two: Vec<RefTurn> = vec![all[0].clone(), all[4].clone()];
    let why = too_few(&two).expect("two turns are too few");
    assert!(why.contains("2 turns") && why.contains("9.0 m/s apart"), "{why}");
    assert!(candidates(&two)
        .iter()
        .all(|c| c.linear && c.tilt == TiltTerm::Held(0.0)));
    let (cal, sel) = select(&af, &two).unwrap();
    assert_eq!(sel.criterion, Criterion::WhatTheTurnsDetermine);
    assert_eq!(sel.scores.len(), 1);
    // Leaving one of two out extrapolates from a single wind: its error
    // is large, and not what the airframe's later points should carry.
    let loo = speed_rms(&cal.leave_one_out);
    let sd = cal.drag.model_sd_mps;
    assert!(sd > 0.0 && sd < 0.25, "model_sd_mps {sd}");
    assert!(loo > 2.0 * sd, "leave-one-out {loo} against model_sd_mps {sd}");
    // The same two turns at one speed cannot tell the linear term.
    let mut same = two.clone();
    same[1].speed_mps = same[0].speed_mps + 0.5;
    let one = candidates(&same);
    assert!(one.len() == 1 && !one[0].linear && one[0].even_split, "{one:?}");
    // Its drag halves the quadratic's area and puts the other half of
    // the force in the linear term.
    let (cal, _) = select(&af, &same).unwrap();
    let quad = calibrate_spec(&af, &same, &one[0].clone().with_linear(false).with_split(false)).unwrap();
    assert!((cal.drag.cd_area_m2 - 0.5 * quad.drag.cd_area_m2).abs() < 1e-9);
    assert!(cal.drag.linear_coeff > 0.0 && quad.drag.linear_coeff == 0.0);
    // One turn is too few as well.
    assert!(too_few(&two[..1]).unwrap().starts_with("1 turn with"));
}

#[test]
fn the_one_standard_error_rule_takes_the_simplest_within_the_best_ones_noise() {
    let r = |index, value, se, parameters, fit| Ranked {
        index,
        value,
        se,
        parameters,
        fit,
        errors: Vec::new(),
    };
    let s = [
        r(0, 0.30, 0.02, 1, 0.2),
        r(1, 0.12, 0.03, 2, 0.1),
        r(2, 0.10, 0.03, 3, 0.1),
        r(3, 0.14, 0.01, 4, 0.1),
    ];
    assert_eq!(one_se_rule(&s), Some((1, 2)));
    let tight = [
        r(0, 0.30, 0.02, 1, 0.2),
        r(1, 0.12, 0.03, 2, 0.1),
        r(2, 0.10, 0.01, 3, 0.1),
    ];
    assert_eq!(one_se_rule(&tight), Some((2, 2)));
    // As rich as each other: the later only if better both fitted and left out.
    let mixed = [r(0, 0.11, 0.03, 2, 0.06), r(1, 0.12, 0.03, 2, 0.05)];
    assert_eq!(one_se_rule(&mixed), Some((0, 0)));
    let both = [r(0, 0.12, 0.03, 2, 0.06), r(1, 0.11, 0.03, 2, 0.05)];
    assert_eq!(one_se_rule(&both), Some((1, 1)));
    // Turn by turn: a gain within its own noise keeps the plainer, one
    // beyond it does not.
    let with = |mut x: Ranked, e: &[f64]| {
        x.errors = e.to_vec();
        x
    };
    let noisy = [
        with(r(0, 0.12, 0.03, 2, 0.06), &[0.10, 0.14, 0.12, 0.12]),
        with(r(1, 0.11, 0.03, 2, 0.05), &[0.13, 0.10, 0.09, 0.12]),
    ];
    assert_eq!(one_se_rule(&noisy), Some((0, 1)));
    let steady = [
        with(r(0, 0.12, 0.03, 2, 0.06), &[0.12, 0.12, 0.12, 0.12]),
        with(r(1, 0.11, 0.03, 2, 0.05), &[0.11, 0.11, 0.10, 0.11]),
    ];
    assert_eq!(one_se_rule(&steady), Some((1, 1)));
    assert_eq!(one_se_rule(&[r(0, f64::NAN, 0.0, 1, 0.1)]), None);
    let (rms, se) = rms_and_se(&[0.1, -0.1, 0.1, -0.1]).unwrap();
    assert!((rms - 0.1).abs() < 1e-12 && se.abs() < 1e-12);
    let (_, se) = rms_and_se(&[0.0, 0.2, 0.0, 0.2]).unwrap();
    assert!(se > 0.01, "{se}");
}

/// 16-step turns of a box-shaped body, whose drag along each body axis
/// goes with that axis' own flow (F_x = 1/2 rho A_x V_x |V_x|, the same in
/// y), and rotors whose drag k V lies along the flow: the force leans off
/// the flow wherever the flow is off an axis.
fn box_turns(af: &Airframe, area_x: f64, area_y: f64, k: f64) -> Vec<RefTurn> {
    let weight = af.mass_kg * G;
    turns_with(
        &[(4.0, 20.0), (7.0, 140.0), (10.0, 260.0), (12.0, 75.0)],
        |s, v, from| {
            let rho = density::density(af.air_density, s);
            let psi = (from - s.heading_deg).to_radians();
            let (sp, cp) = psi.sin_cos();
            let (q, lin) = (0.5 * rho * v * v / weight, k * v / weight);
            // The tilt that answers the force, body frame, then north-east.
            let (fx, fy) = (
                q * area_x * cp * cp.abs() + lin * cp,
                q * area_y * sp * sp.abs() + lin * sp,
            );
            let (sh, ch) = s.heading_deg.to_radians().sin_cos();
            (fx * ch - fy * sh, fx * sh + fy * ch)
        },
        5.0,
    )
}

#[test]
fn a_box_bodys_side_force_is_fitted_and_the_wind_series_leans_back_onto_the_flow() {
    use crate::turbulence::{wind_series, AttitudeAt, Series, VelocityAt};
    let af = crate::airframe::test_quad("cd_area_m2 = 0.04");
    let set = box_turns(&af, 0.04, 0.055, 0.2);
    let cal = calibrate_spec(&af, &set, &FitSpec::new(vec![2, 4], TiltTerm::Held(0.0))).unwrap();
    let d = &cal.drag;
    assert_eq!(
        d.side_harmonics.iter().map(|h| h.order).collect::<Vec<_>>(),
        vec![1, 2, 4]
    );
    // The lean the fit predicts against the box's own at every step.
    let (mut worst, mut largest) = (0.0f64, 0.0f64);
    for t in &set {
        for s in &t.steps {
            let psi = (t.from_deg - s.heading_deg).to_radians();
            let (sp, cp) = psi.sin_cos();
            let rho = density::density(af.air_density, s);
            let (q, lin) = (0.5 * rho * t.speed_mps * t.speed_mps, 0.2 * t.speed_mps);
            let (fx, fy) = (
                q * 0.04 * cp * cp.abs() + lin * cp,
                q * 0.055 * sp * sp.abs() + lin * sp,
            );
            let truth = (-fx * sp + fy * cp).atan2(fx * cp + fy * sp);
            let lean = d.lean_rad(psi.rem_euclid(std::f64::consts::TAU), t.speed_mps, rho, 1.0);
            worst = worst.max((lean - truth).abs());
            largest = largest.max(truth.abs());
        }
    }
    assert!(
        largest.to_degrees() > 5.0,
        "the box leans {:.1} deg",
        largest.to_degrees()
    );
    assert!(worst < 0.15 * largest, "lean off by {worst} of {largest} rad");
    // A turn's wind series, from the steps' tilts at 5 Hz, with and
    // without the side force: the lean goes round with the heading
    // unless it is taken out.
    let turn = &set[2];
    let mut series = Series::default();
    for (i, s) in turn.steps.iter().enumerate() {
        for k in 0..10 {
            let t_s = 2.0 * i as f64 + 0.2 * f64::from(k);
            series.attitude.push(AttitudeAt {
                t_s,
                roll_deg: s.roll_deg,
                pitch_deg: s.pitch_deg,
                heading_deg: s.heading_deg,
            });
            series.velocity.push(VelocityAt {
                t_s,
                vn_mps: 0.0,
                ve_mps: 0.0,
            });
        }
    }
    let rho = density::density(af.air_density, &turn.steps[0]);
    let spread = |drag: &DragParams| {
        let mut a = af.clone();
        a.drag = Some(drag.clone());
        let w = wind_series(&a, &series, rho).unwrap().wind;
        let dirs: Vec<f64> = w
            .iter()
            .map(|w| (-w.east_mps).atan2(-w.north_mps).to_degrees())
            .collect();
        dirs.iter()
            .map(|d| crate::estimator::circular::angle_diff(*d, turn.from_deg).abs())
            .fold(0.0, f64::max)
    };
    let without = DragParams {
        side_harmonics: Vec::new(),
        ..d.clone()
    };
    let (with, without) = (spread(d), spread(&without));
    assert!(without > 5.0, "without the side force {without} deg off");
    assert!(with < 0.2 * without, "with it {with} deg off, without {without}");
}
