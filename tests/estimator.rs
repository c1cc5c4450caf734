//! Estimator tests: the paper's table as a test vector, physical invariants
//! (proptest), and a steady wind pushed through drag physics written here,
//! independently of the estimator's own formulas.

use std::path::Path;

use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

use windhover::airframe::{motor_preset, Airframe, DirectionMethod, HarderSide, Motor, SpeedModel};
use windhover::estimator::circular::{circular_mean, wrap_180};
use windhover::estimator::direction::{predicted_scores, ranking_string, table_sector};
use windhover::estimator::{estimate, Options};
use windhover::samples::StepSample;

const G: f64 = 9.80665;

/// The paper's table (METHOD.md section 3), as groups of equal motors,
/// strongest first.
const PAPER_TABLE: [(f64, &str); 16] = [
    (0.0, "W2 = W4 > W1 = W3"),
    (22.5, "W2 > W4 > W3 > W1"),
    (45.0, "W2 > W3 = W4 > W1"),
    (67.5, "W2 > W3 > W4 > W1"),
    (90.0, "W3 = W2 > W1 = W4"),
    (112.5, "W3 > W2 > W1 > W4"),
    (135.0, "W3 > W1 = W2 > W4"),
    (157.5, "W3 > W1 > W2 > W4"),
    (180.0, "W1 = W3 > W2 = W4"),
    (202.5, "W1 > W3 > W4 > W2"),
    (225.0, "W1 > W3 = W4 > W2"),
    (247.5, "W1 > W4 > W3 > W2"),
    (270.0, "W1 = W4 > W3 = W2"),
    (292.5, "W4 > W1 > W2 > W3"),
    (315.0, "W4 > W1 = W2 > W3"),
    (337.5, "W4 > W2 > W1 > W3"),
];

/// "W2 = W4 > W1 = W3" -> [[2, 4], [1, 3]] with each group sorted.
fn groups(ranking: &str) -> Vec<Vec<u8>> {
    ranking
        .split('>')
        .map(|g| {
            let mut v: Vec<u8> = g
                .split('=')
                .map(|w| w.trim().trim_start_matches('W').parse().unwrap())
                .collect();
            v.sort();
            v
        })
        .collect()
}

/// Powers that realise a ranking: each group gets a level, equal within.
fn powers_for(ranking: &str, n: usize) -> Vec<f64> {
    let mut p = vec![0.0; n];
    let g = groups(ranking);
    for (level, group) in g.iter().enumerate() {
        for &m in group {
            p[usize::from(m) - 1] = 200.0 - 10.0 * level as f64;
        }
    }
    p
}

fn check_table(motors: &[Motor], harder: HarderSide) {
    for (k, (beta, ranking)) in PAPER_TABLE.iter().enumerate() {
        // Geometry predicts the paper's row...
        let scores = predicted_scores(motors, harder, *beta);
        assert_eq!(
            groups(&ranking_string(&scores, 1e-9)),
            groups(ranking),
            "row {beta}: prediction"
        );
        // ...and powers ranked as the paper says pick that row back.
        let found = table_sector(motors, harder, &powers_for(ranking, 4), 0.15, None);
        assert_eq!(found, Some((k, *beta)), "row {beta} ({ranking})");
    }
}

#[test]
fn paper_table_from_ardupilot_quad_x_downwind() {
    check_table(&motor_preset("quad-x-ardupilot").unwrap(), HarderSide::Downwind);
}

#[test]
fn paper_table_from_mirrored_numbering_upwind() {
    // M1 rear-left, M2 front-right, M3 rear-right, M4 front-left.
    let motors: Vec<Motor> = [225.0, 45.0, 135.0, 315.0]
        .iter()
        .enumerate()
        .map(|(i, &a)| Motor {
            number: i as u8 + 1,
            azimuth_deg: a,
        })
        .collect();
    check_table(&motors, HarderSide::Upwind);
}

#[test]
fn table_reading_is_wrong_with_the_wrong_side() {
    // The same powers read with the other harder side land 180 deg away:
    // the option matters, so the test above can fail.
    let motors = motor_preset("quad-x-ardupilot").unwrap();
    let p = powers_for(PAPER_TABLE[1].1, 4);
    let (_, beta) = table_sector(&motors, HarderSide::Upwind, &p, 0.15, None).unwrap();
    assert_eq!(beta, 202.5);
}

#[test]
fn near_ties_within_tolerance_read_as_ties() {
    let motors = motor_preset("quad-x-ardupilot").unwrap();
    // Row N with 3 % of the spread between the "equal" motors.
    let p = [100.0, 120.3, 100.0, 119.7];
    assert_eq!(
        table_sector(&motors, HarderSide::Downwind, &p, 0.15, None),
        Some((0, 0.0))
    );
}

fn airframe(text: &str) -> Airframe {
    Airframe::from_str(Path::new("test.toml"), text).unwrap()
}

fn quad_drag(harmonics: &str) -> Airframe {
    airframe(&format!(
        "mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\n[speed.drag]\ncd_area_m2 = 0.05\nlinear_coeff = 0.25\n{harmonics}"
    ))
}

/// An independent model of a vehicle hovering in a steady wind: drag
/// 1/2 rho CdA(psi) V^2 + k V along the air's motion, thrust balancing it
/// and the weight. Returns roll and pitch (degrees) for a given heading,
/// checked against nalgebra's rotation so a sign slip cannot hide.
struct Truth {
    speed: f64,
    from_deg: f64,
    rho: f64,
    cd_area: f64,
    linear: f64,
    mass: f64,
    /// (order, cos, sin) relative CdA harmonics in psi = wind-from relative to the nose.
    harmonics: Vec<(f64, f64, f64)>,
}

impl Truth {
    /// The test airframe's body (CdA 0.05, k 0.25, 2 kg, round) at sea-level-ish density.
    fn steady(speed: f64, from_deg: f64) -> Truth {
        Truth {
            speed,
            from_deg,
            rho: 1.2,
            cd_area: 0.05,
            linear: 0.25,
            mass: 2.0,
            harmonics: vec![],
        }
    }

    fn attitude(&self, heading_deg: f64) -> (f64, f64) {
        let psi = (self.from_deg - heading_deg).to_radians();
        let rel: f64 = self
            .harmonics
            .iter()
            .map(|(n, c, s)| c * (n * psi).cos() + s * (n * psi).sin())
            .sum();
        let cda = self.cd_area * (1.0 + rel);
        let drag = 0.5 * self.rho * cda * self.speed.powi(2) + self.linear * self.speed;
        let to = (self.from_deg + 180.0).to_radians();
        // Thrust = -(drag + gravity), NED: drag along the air's motion, gravity +z.
        let thrust = -Vector3::new(drag * to.cos(), drag * to.sin(), self.mass * G);
        let t = thrust.normalize();
        // In the heading frame, R(-e3) = -(s(th) c(ph), -s(ph), c(th) c(ph)).
        let h = Rotation3::from_axis_angle(&Vector3::z_axis(), -heading_deg.to_radians()) * t;
        let roll = h.y.asin();
        let pitch = (-h.x).atan2(-h.z);
        let r = Rotation3::from_euler_angles(roll, pitch, heading_deg.to_radians());
        let back = r * Vector3::new(0.0, 0.0, -1.0);
        assert!((back - t).norm() < 1e-9, "attitude construction is wrong");
        (roll.to_degrees(), pitch.to_degrees())
    }

    fn samples(&self, headings: &[f64], dt: f64) -> Vec<StepSample> {
        headings
            .iter()
            .enumerate()
            .map(|(i, &h)| {
                let (roll, pitch) = self.attitude(h);
                StepSample {
                    t_s: i as f64 * dt,
                    heading_deg: h,
                    roll_deg: roll,
                    pitch_deg: pitch,
                    power: vec![100.0; 4],
                    // rho = p / (R T) with R = 287.05.
                    pressure_pa: Some(self.rho * 287.05287 * 288.15),
                    temperature_c: Some(15.0),
                    vn_mps: None,
                    ve_mps: None,
                    alt_m_msl: None,
                }
            })
            .collect()
    }
}

fn turn(n: usize, first: f64) -> Vec<f64> {
    (0..n)
        .map(|i| (first + i as f64 * 360.0 / n as f64) % 360.0)
        .collect()
}

fn drag_tilt() -> Options {
    Options {
        speed_model: SpeedModel::Drag,
        direction_method: DirectionMethod::Tilt,
    }
}

#[test]
fn paper_speed_scales_with_step_time() {
    // Eq. 11 integrates the "acceleration" over the step: twice the dwell,
    // twice the speed. This is the paper's formula, kept on purpose.
    let a = quad_drag("");
    let truth = Truth::steady(6.0, 240.0);
    let one = estimate(&a, &truth.samples(&turn(16, 0.0), 3.0), drag_tilt()).unwrap();
    let two = estimate(&a, &truth.samples(&turn(16, 0.0), 6.0), drag_tilt()).unwrap();
    assert!(one.paper.speed_mps > 0.0);
    assert!((two.paper.speed_mps / one.paper.speed_mps - 2.0).abs() < 1e-9);
    // The drag model does not care how long a step takes.
    assert!((two.speed_mps - one.speed_mps).abs() < 1e-9);
}

#[test]
fn heading_dependent_windage_is_removed() {
    let a = quad_drag("harmonics = [{ order = 2, cos = 0.15, sin = 0.05 }, { order = 1, cos = 0.05 }]\n");
    let truth = Truth {
        speed: 7.0,
        from_deg: 100.0,
        rho: 1.15,
        cd_area: 0.05,
        linear: 0.25,
        mass: 2.0,
        harmonics: vec![(2.0, 0.15, 0.05), (1.0, 0.05, 0.0)],
    };
    for n in [4, 16] {
        let e = estimate(&a, &truth.samples(&turn(n, 10.0), 3.0), drag_tilt()).unwrap();
        assert!(
            (e.speed_mps - 7.0).abs() < 0.02 * 7.0,
            "{n} steps: {}",
            e.speed_mps
        );
        assert!(
            wrap_180(e.from_deg - 100.0).abs() < 0.5,
            "{n} steps: {}",
            e.from_deg
        );
    }
}

#[test]
fn drift_correction_adds_ground_velocity() {
    let a = quad_drag("");
    let truth = Truth::steady(5.0, 0.0);
    let mut s = truth.samples(&turn(16, 0.0), 3.0);
    // The vehicle drifts south at 1 m/s while its tilt says 5 m/s
    // air-relative from the north: the air moves south at 6 m/s.
    for x in &mut s {
        x.vn_mps = Some(-1.0);
        x.ve_mps = Some(0.0);
    }
    let e = estimate(&a, &s, drag_tilt()).unwrap();
    assert!((e.speed_mps - 6.0).abs() < 1e-6, "{}", e.speed_mps);
    assert!((e.wind_n_mps + 6.0).abs() < 1e-6);
}

#[test]
fn power_direction_falls_back_to_tilt_without_esc_data() {
    let a = quad_drag("");
    let truth = Truth::steady(5.0, 30.0);
    let mut s = truth.samples(&turn(4, 0.0), 3.0);
    for x in &mut s {
        x.power = vec![f64::NAN; 4];
    }
    let e = estimate(
        &a,
        &s,
        Options {
            speed_model: SpeedModel::Drag,
            direction_method: DirectionMethod::Table,
        },
    )
    .unwrap();
    assert_eq!(e.direction_method, windhover::airframe::DirectionMethod::Tilt);
    assert!(e.direction_fallback.is_some());
    assert!(wrap_180(e.from_deg - 30.0).abs() < 1e-6);
}

#[test]
fn nan_steps_are_rejected_and_counted() {
    let a = quad_drag("");
    let truth = Truth::steady(5.0, 30.0);
    let mut s = truth.samples(&turn(16, 0.0), 3.0);
    s[3].roll_deg = f64::NAN;
    s[7].pitch_deg = f64::INFINITY;
    let e = estimate(&a, &s, drag_tilt()).unwrap();
    assert_eq!((e.steps_used, e.steps_rejected), (14, 2));
    assert!((e.speed_mps - 5.0).abs() < 0.05);
    assert!(estimate(&a, &s[..1], drag_tilt()).is_err());
}

#[test]
fn table_direction_with_physical_powers() {
    // Powers that rise toward the downwind side, as the controller's moment
    // balance makes them, through the full estimator.
    let a = quad_drag("");
    let motors = motor_preset("quad-x-ardupilot").unwrap();
    let from = 250.0;
    let truth = Truth::steady(6.0, from);
    let mut s = truth.samples(&turn(16, 0.0), 3.0);
    for x in &mut s {
        let downwind = from + 180.0 - x.heading_deg;
        x.power = motors
            .iter()
            .map(|m| 100.0 + 4.0 * (m.azimuth_deg - downwind).to_radians().cos())
            .collect();
    }
    for method in [DirectionMethod::Table, DirectionMethod::PowerVector] {
        let e = estimate(
            &a,
            &s,
            Options {
                speed_model: SpeedModel::Drag,
                direction_method: method,
            },
        )
        .unwrap();
        assert_eq!(e.direction_method, method);
        // Sectors are 22.5 deg wide; over a turn the error averages down.
        assert!(
            wrap_180(e.from_deg - from).abs() < 6.0,
            "{method:?}: {}",
            e.from_deg
        );
    }
}

proptest! {
    #[test]
    fn zero_tilt_gives_zero_wind(first in 0.0..360.0f64, n in 2usize..20, p in 50.0..300.0f64) {
        let a = quad_drag("");
        let s: Vec<StepSample> = turn(n, first).iter().enumerate().map(|(i, &h)| StepSample {
            t_s: i as f64 * 2.0, heading_deg: h, roll_deg: 0.0, pitch_deg: 0.0, power: vec![p; 4],
            pressure_pa: None, temperature_c: None, vn_mps: None, ve_mps: None, alt_m_msl: None,
        }).collect();
        let e = estimate(&a, &s, drag_tilt()).unwrap();
        prop_assert!(e.speed_mps.abs() < 1e-12);
        prop_assert!(e.paper.speed_mps.abs() < 1e-12);
        prop_assert!(e.wind_n_mps.abs() < 1e-12 && e.wind_e_mps.abs() < 1e-12);
    }

    #[test]
    fn rotating_headings_rotates_the_answer(
        roll in proptest::collection::vec(-8.0..8.0f64, 16),
        pitch in proptest::collection::vec(-8.0..8.0f64, 16),
        d in -360.0..360.0f64,
    ) {
        let a = quad_drag("");
        let base: Vec<StepSample> = (0..16).map(|i| StepSample {
            t_s: i as f64 * 3.0, heading_deg: i as f64 * 22.5, roll_deg: roll[i], pitch_deg: pitch[i],
            power: vec![100.0; 4], pressure_pa: None, temperature_c: None, vn_mps: None, ve_mps: None, alt_m_msl: None,
        }).collect();
        let rotated: Vec<StepSample> = base.iter().map(|s| StepSample { heading_deg: s.heading_deg + d, ..s.clone() }).collect();
        let e0 = estimate(&a, &base, drag_tilt()).unwrap();
        let e1 = estimate(&a, &rotated, drag_tilt()).unwrap();
        prop_assert!((e0.speed_mps - e1.speed_mps).abs() < 1e-9);
        if e0.speed_mps > 0.05 {
            prop_assert!(wrap_180(e1.from_deg - e0.from_deg - d).abs() < 1e-6, "{} {} {}", e0.from_deg, e1.from_deg, d);
        }
    }

    #[test]
    fn steady_wind_comes_back_within_one_percent(
        speed in 0.5..15.0f64,
        from in 0.0..360.0f64,
        first in 0.0..360.0f64,
        rho in 0.9..1.3f64,
        steps in prop_oneof![Just(4usize), Just(16usize)],
    ) {
        let a = quad_drag("");
        let truth = Truth { speed, from_deg: from, rho, cd_area: 0.05, linear: 0.25, mass: 2.0, harmonics: vec![] };
        let e = estimate(&a, &truth.samples(&turn(steps, first), 3.0), drag_tilt()).unwrap();
        prop_assert!((e.speed_mps - speed).abs() < 0.01 * speed, "{} vs {}", e.speed_mps, speed);
        prop_assert!(wrap_180(e.from_deg - from).abs() < 0.1);
        prop_assert!((e.density_kg_m3 - rho).abs() < 1e-3);
    }

    #[test]
    fn directions_average_across_north(center in -20.0..20.0f64, spread in 0.0..30.0f64) {
        let angles = [center - spread, center + spread, center - spread / 2.0, center + spread / 2.0]
            .map(|a| a.rem_euclid(360.0));
        let m = circular_mean(&angles).unwrap();
        prop_assert!(wrap_180(m.mean_deg - center).abs() < 1e-6);
    }
}

#[test]
fn eq14_as_written_fails_across_north_and_circular_does_not() {
    // A wind from the north: the table's theta_i fall either side of 0.
    let a = quad_drag("");
    let motors = motor_preset("quad-x-ardupilot").unwrap();
    let truth = Truth::steady(6.0, 0.0);
    let mut s = truth.samples(&turn(16, 11.0), 3.0);
    for x in &mut s {
        let downwind = 180.0 - x.heading_deg;
        x.power = motors
            .iter()
            .map(|m| 100.0 + 4.0 * (m.azimuth_deg - downwind).to_radians().cos())
            .collect();
    }
    let e = estimate(&a, &s, drag_tilt()).unwrap();
    let circ = e.paper.from_deg_circular.unwrap();
    let arith = e.paper.from_deg.unwrap();
    assert!(wrap_180(circ).abs() < 12.0, "circular {circ}");
    assert!(wrap_180(arith).abs() > 90.0, "eq. 14 as written gave {arith}");
}
