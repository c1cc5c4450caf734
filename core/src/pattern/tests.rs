//! The pattern's unit tests. They cover the plan within its limits and
//! time, the windage averaged out of every speed, the legs' averages, and
//! the speeds raised in light wind.

use super::*;

#[test]
fn the_ramp_slows_only_for_steps_that_lean_further_near_the_limit() {
    let lean = |deg: f64, toward_deg: f64| {
        let (s, c) = toward_deg.to_radians().sin_cos();
        let t = deg.to_radians().tan();
        [t * c, t * s]
    };
    // Far from the limit every step goes.
    assert!(ramp_full_rate(lean(15.0, 0.0), (1.0, 0.0), 30.0));
    // Within the margin, a step the way the thrust leans slows ...
    assert!(!ramp_full_rate(lean(23.0, 0.0), (1.0, 0.0), 30.0));
    assert!(!ramp_full_rate(lean(23.0, 0.0), (0.5, 0.8), 30.0));
    // ... one across it or back from it does not.
    assert!(ramp_full_rate(lean(23.0, 0.0), (0.0, 1.0), 30.0));
    assert!(ramp_full_rate(lean(23.0, 0.0), (-1.0, 0.3), 30.0));
    // The limit moves the threshold: 23 deg is far below 40.
    assert!(ramp_full_rate(lean(23.0, 0.0), (1.0, 0.0), 40.0));
    // No attitude (NaN): the ramp is not slowed by it.
    assert!(ramp_full_rate([f64::NAN, 0.0], (1.0, 0.0), 30.0));
}

#[test]
fn a_leg_carries_the_baro_it_heard() {
    use crate::input::{Attitude, Position};
    let fill = |baro: &[(f64, f64)]| {
        let mut acc = LegAccumulator::default();
        for i in 0..10 {
            acc.attitude(&Attitude {
                roll_deg: 1.0,
                pitch_deg: -2.0,
                yaw_deg: 90.0,
                rates_dps: [0.0; 3],
            });
            acc.position(
                1000 + 100 * i,
                &Position {
                    lat_deg: 0.0,
                    lon_deg: 0.0,
                    alt_msl_m: 120.0,
                    alt_rel_m: 20.0,
                    vel_ned_mps: [2.0, 0.0, 0.0],
                },
            );
        }
        for &(p, t) in baro {
            acc.pressure(p, t);
        }
        acc.segment(2000, 4, false).expect("a segment")
    };
    // Means of what was heard; a NaN reading is not one.
    let s = fill(&[(100_000.0, 24.0), (100_010.0, 26.0), (f64::NAN, 25.0)]);
    assert_eq!(s.pressure_pa, Some(100_005.0));
    assert_eq!(s.temperature_c, Some(25.0));
    // No baro: no air data, and the fit falls back to the ISA.
    let s = fill(&[]);
    assert_eq!((s.pressure_pa, s.temperature_c), (None, None));
}

#[test]
fn default_plan_fits_its_limits_and_time() {
    let c = PatternConfig::default();
    assert!(check(&c).is_ok(), "{:?}", check(&c));
    assert_eq!(plan(&c).len(), 14);
    assert!(duration_s(&c) <= 180.0);
    // Out and back: the plan's legs sum to no displacement.
    let (n, e) = plan(&c).iter().fold((0.0, 0.0), |(n, e), l| {
        (n + l.vn_mps * l.secs, e + l.ve_mps * l.secs)
    });
    assert!(n.abs() < 1e-9 && e.abs() < 1e-9);
}

#[test]
fn fast_legs_settle_for_as_long_as_their_ramp_takes() {
    // The default legs all ramp within leg_settle_s: nothing longer.
    let c = PatternConfig::default();
    assert!(plan(&c)
        .iter()
        .all(|l| l.secs == c.leg_s && l.settle_s == c.leg_settle_s));
    // 5 and 10 m/s: the 20 m/s reversals settle 9 s, those legs 16 s.
    let fast = PatternConfig {
        speeds_mps: vec![5.0, 10.0],
        ..c.clone()
    };
    let legs = plan(&fast);
    let mut before = (0.0, 0.0);
    for l in &legs {
        let dv = (l.vn_mps - before.0).hypot(l.ve_mps - before.1);
        assert!(l.settle_s >= dv / RAMP_MPS2 + RAMP_SETTLE_S - 1e-9, "{l:?}");
        assert!(
            (l.secs - l.settle_s - (c.leg_s - c.leg_settle_s)).abs() < 1e-9,
            "{l:?}"
        );
        before = (l.vn_mps, l.ve_mps);
    }
    assert_eq!(legs.iter().filter(|l| l.secs > c.leg_s + 1e-6).count(), 3);
    assert!((duration_s(&fast) - 180.0).abs() < 1e-9, "{}", duration_s(&fast));
}

#[test]
fn every_speed_averages_the_windage_harmonics_out() {
    let c = PatternConfig::default();
    let legs = plan(&c);
    for &speed in &c.speeds_mps {
        let at: Vec<&Leg> = legs
            .iter()
            .filter(|l| (l.vn_mps.hypot(l.ve_mps) - speed).abs() < 1e-9)
            .collect();
        assert_eq!(at.len(), 2 * c.axes);
        // The heading itself (strong wind: the air from one side) and
        // the heading less the leg's direction (calm: the air from ahead).
        let mean = |n: f64, f: &dyn Fn(&Leg) -> f64| {
            let (s, k) = at.iter().fold((0.0, 0.0), |(s, k), l| {
                let a = (n * f(l)).to_radians();
                (s + a.sin(), k + a.cos())
            });
            s.hypot(k) / at.len() as f64
        };
        let heading = |l: &Leg| l.heading_deg;
        let relative = |l: &Leg| l.heading_deg - l.ve_mps.atan2(l.vn_mps).to_degrees();
        for n in [1.0, 2.0, 4.0, 5.0] {
            assert!(mean(n, &heading) < 1e-9, "order {n}, {speed} m/s: headings");
            assert!(mean(n, &relative) < 1e-9, "order {n}, {speed} m/s: relative");
        }
    }
    // The two speeds see different headings, so the fit can tell the
    // orders apart: twelve relative headings in all.
    let mut rel: Vec<i64> = legs
        .iter()
        .filter(|l| l.vn_mps.hypot(l.ve_mps) > 0.0)
        .map(|l| {
            (l.heading_deg - l.ve_mps.atan2(l.vn_mps).to_degrees())
                .rem_euclid(360.0)
                .round() as i64
                % 360
        })
        .collect();
    rel.sort_unstable();
    rel.dedup();
    assert_eq!(rel.len(), 12, "{rel:?}");
    // An even number of axes keeps the 135 deg turn: never one heading.
    let four = PatternConfig {
        axes: 4,
        ..PatternConfig::default()
    };
    let mut h: Vec<i64> = plan(&four)
        .iter()
        .skip(1)
        .take(8)
        .map(|l| l.heading_deg.round() as i64)
        .collect();
    h.sort_unstable();
    h.dedup();
    assert_eq!(h.len(), 8, "{h:?}");
}

#[test]
fn a_turn_averages_the_tilt_vector_and_what_turns_with_the_body() {
    use crate::estimator::direction::tilt_vector_ne;
    // A body leaning 0.06 north, 0.03 east into the air, plus a 1 deg
    // roll offset of its own (turning with it) and a two-fold term
    // (windage along the body axes), sampled unevenly over a turn.
    let (n0, e0) = (0.06, 0.03);
    let mut turn = TurnBins::default();
    let mut yaw: f64 = 0.0;
    while yaw < 360.0 {
        let (s, c) = yaw.to_radians().sin_cos();
        // Body axes: forward (c, s), right (-s, c).
        let two_fold = 0.01 * (2.0 * yaw.to_radians()).cos();
        let fwd = (n0 + two_fold) * c + e0 * s;
        let right = -(n0 + two_fold) * s + e0 * c;
        let pitch = (-fwd).atan();
        let roll = (right * pitch.cos()).atan().to_degrees() + 1.0;
        turn.add(roll, pitch.to_degrees(), yaw);
        // Faster through the first half of the turn than the second.
        yaw += if yaw < 180.0 { 3.0 } else { 1.0 };
    }
    let [n, e] = turn.mean().unwrap();
    assert!((n - n0).abs() < 1e-3 && (e - e0).abs() < 1e-3, "{n} {e}");
    // Written as a body at heading 0, it reads back the same.
    let (roll, pitch) = turn.turned_attitude((0.0, 0.0)).unwrap();
    let back = tilt_vector_ne(roll, pitch, 0.0);
    assert!((back[0] - n).abs() < 1e-12 && (back[1] - e).abs() < 1e-12);
    // An acceleration north leans it north by a / g more: taken out.
    let a = 0.5;
    let (roll, pitch) = turn.turned_attitude((a, 0.0)).unwrap();
    let less = tilt_vector_ne(roll, pitch, 0.0);
    assert!((n - less[0] - a / crate::estimator::speed::G).abs() < 1e-12);
    // A quarter turn is no turn.
    let mut part = TurnBins::default();
    for k in 0..90 {
        part.add(1.0, -3.0, f64::from(k));
    }
    assert!(part.mean().is_none());
}

#[test]
fn limits_refuse_a_pattern_that_cannot_keep_them() {
    let small = PatternConfig {
        max_radius_m: 40.0,
        ..PatternConfig::default()
    };
    assert!(check(&small).unwrap_err().contains("max_radius_m"));
    let slow = PatternConfig {
        max_ground_speed_mps: 4.0,
        ..PatternConfig::default()
    };
    assert!(check(&slow).unwrap_err().contains("max_ground_speed_mps"));
    // One turn in a 3 s averaged part would be 120 deg/s.
    let quick = PatternConfig {
        leg_s: 8.0,
        ..PatternConfig::default()
    };
    assert!(check(&quick).unwrap_err().contains("spin"));
    assert!(check(&PatternConfig { spin: false, ..quick }).is_ok());
}

/// An X500's drag, about as calibrated: 2 kg, 0.046 m^2, 0.18 N/(m/s).
fn x500() -> HoverDrag {
    HoverDrag {
        weight_n: 2.0 * crate::estimator::speed::G,
        cd_area_m2: 0.046,
        linear_coeff: 0.18,
    }
}

#[test]
fn the_hover_reads_back_the_air_speed_its_drag_leans_it_by() {
    let d = x500();
    for v in [0.0, 3.0, 9.0] {
        assert!((d.air_speed(d.tan_tilt(v)) - v).abs() < 1e-9, "{v}");
    }
}

#[test]
fn legs_speed_up_in_light_wind_within_every_limit() {
    let roomy = PatternConfig {
        max_radius_m: 200.0,
        max_ground_speed_mps: 10.0,
        top_air_speed_mps: Some(TOP_AIR_SPEED_MPS),
        hover_drag: Some(x500()),
        ..PatternConfig::default()
    };
    // Calm: as fast as the limits allow, the ratio of the speeds kept;
    // here the plan's time is the limit (5 and 10 m/s would plan 180 s).
    let calm = adapted_speeds(&roomy, 0.0, 30.0);
    assert!(calm[1] > 8.0 && calm[1] < 10.0, "{calm:?}");
    assert!((calm[0] / calm[1] - 0.5).abs() < 1e-9);
    let calm_plan = duration_s(&PatternConfig {
        speeds_mps: calm.clone(),
        ..roomy.clone()
    });
    assert!(
        (calm_plan - (roomy.max_duration_s - ADAPT_OVERHEAD_S)).abs() < 1e-3,
        "{calm_plan}"
    );
    // Given more time, the ground speed limit caps them.
    let short = PatternConfig {
        max_duration_s: 300.0,
        ..roomy.clone()
    };
    let quick = adapted_speeds(&short, 0.0, 30.0);
    assert!((quick[1] - 10.0).abs() < 1e-9, "{quick:?}");
    assert!(check(&PatternConfig {
        speeds_mps: calm.clone(),
        ..roomy.clone()
    })
    .is_ok());
    // 6 m/s: the fastest leg's air speed brought to the top, 13 m/s.
    let six = adapted_speeds(&roomy, 6.0, 30.0);
    assert!((six[1] - (TOP_AIR_SPEED_MPS - 6.0)).abs() < 1e-9, "{six:?}");
    // 9 m/s: never below the configured speeds.
    assert_eq!(adapted_speeds(&roomy, 9.0, 30.0), roomy.speeds_mps);
    // The radius, less its margin, caps them ...
    let tight = PatternConfig {
        max_radius_m: 100.0,
        ..roomy.clone()
    };
    let v = adapted_speeds(&tight, 0.0, 30.0)[1];
    let reach = excursion_m(&PatternConfig {
        speeds_mps: vec![v],
        ..tight.clone()
    });
    assert!(
        v > 5.0 && (reach - (100.0 - ADAPT_RADIUS_MARGIN_M)).abs() < 1e-6,
        "{v} {reach}"
    );
    // ... and so does the lean the guessed drag gives at that air speed.
    let leaning = adapted_speeds(&short, 3.0, 25.0)[1];
    let tilt = x500().tan_tilt(3.0 + leaning).atan().to_degrees();
    assert!(
        leaning > 5.0 && (tilt - (25.0 - RAMP_TILT_MARGIN_DEG)).abs() < 1e-6,
        "{leaning} {tilt}"
    );
    // Nothing to adapt with: no drag, switched off, a wind not read.
    let none = PatternConfig {
        hover_drag: None,
        ..roomy.clone()
    };
    assert_eq!(adapted_speeds(&none, 0.0, 30.0), roomy.speeds_mps);
    let off = PatternConfig {
        top_air_speed_mps: None,
        ..roomy.clone()
    };
    assert_eq!(adapted_speeds(&off, 0.0, 30.0), roomy.speeds_mps);
    assert_eq!(adapted_speeds(&roomy, f64::NAN, 30.0), roomy.speeds_mps);
}

#[test]
fn stopping_distance_looks_ahead_along_the_velocity() {
    let d = stopping_distance_m((60.0, 0.0), (5.0, 0.0));
    assert!((d - (60.0 + 2.5 + 12.5)).abs() < 1e-9);
    // Flying back towards the centre brings the stop closer.
    assert!(stopping_distance_m((60.0, 0.0), (-5.0, 0.0)) < 60.0);
}
