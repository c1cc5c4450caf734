//! Physics against first-principles expectations, in the sim's own variables.

mod common;

use common::{cmd, GCS};
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage};
use nalgebra::{UnitQuaternion, Vector3};
use windhover_sitl::atmosphere::{Dryden, G};
use windhover_sitl::scenario::{EffectsConfig, Flavour, WindConfig};
use windhover_sitl::{Scenario, Sim, TruthState};

/// A scenario without turbulence or sensor errors, so steady states are exact.
fn quiet(wind_mps: f64, from_deg: f64) -> Scenario {
    Scenario::default().steady(wind_mps, from_deg)
}

/// Runs for `seconds`, draining messages, and returns the truth every 0.1 s.
fn run(sim: &mut Sim, seconds: f64) -> Vec<TruthState> {
    let mut out = Vec::new();
    for _ in 0..(seconds * 10.0).round() as usize {
        sim.step(0.1);
        while sim.poll_outgoing().is_some() {}
        out.push(sim.truth());
    }
    out
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

/// Direction the thrust axis leans towards (deg from north) and tilt (deg).
fn lean(t: &TruthState) -> (f64, f64) {
    let q = UnitQuaternion::from_euler_angles(
        t.roll_deg.to_radians(),
        t.pitch_deg.to_radians(),
        t.yaw_deg.to_radians(),
    );
    // The thrust axis points up along -z of the body; NED z is down.
    let up = -(q * Vector3::z());
    (
        up.y.atan2(up.x).to_degrees().rem_euclid(360.0),
        (-up.z).clamp(-1.0, 1.0).acos().to_degrees(),
    )
}

#[test]
fn hover_thrust_equals_weight() {
    let s = quiet(0.0, 0.0);
    let weight = s.vehicle.mass_kg * G;
    let mut sim = Sim::new(s).unwrap();
    let tr = run(&mut sim, 20.0);
    let last = tr.last().unwrap();
    let thrust: f64 = last.motor_thrust_n.iter().sum();
    assert!(
        (thrust - weight).abs() / weight < 1e-3,
        "thrust {thrust} N vs weight {weight} N"
    );
    assert!(last.tilt_deg < 0.01, "tilt {}", last.tilt_deg);
    assert!((last.alt_m_rel - 20.0).abs() < 0.01, "alt {}", last.alt_m_rel);
    // All four rotors share the load equally in calm air.
    for t in &last.motor_thrust_n {
        assert!(
            (t - weight / 4.0).abs() < 1e-3 * weight,
            "{:?}",
            last.motor_thrust_n
        );
    }
}

/// Only the legacy single-formula body, every effect off.
fn legacy(mut s: Scenario) -> Scenario {
    let v = &mut s.vehicle;
    v.effects = EffectsConfig::none();
    v.body_area_m2 = [0.0; 3];
    v.leg_cd_area_m2 = 0.0;
    v.arm_cd_area_m2 = 0.0;
    v.cd_area_m2 = 0.05;
    v.cd_area_vertical_m2 = 0.12;
    v.linear_drag = 0.3;
    s
}

/// Nothing but the rotors: no body, arms or legs, no lumped yaw terms.
fn rotors_only(mut s: Scenario) -> Scenario {
    let v = &mut s.vehicle;
    v.body_area_m2 = [0.0; 3];
    v.leg_cd_area_m2 = 0.0;
    v.arm_cd_area_m2 = 0.0;
    v.rotor_wake_yaw_nm_per_mps = 0.0;
    v.side_force_upstream_m = 0.0;
    s
}

/// Horizontal aerodynamic force the tilt carries, m g tan(tilt), over
/// 1/2 rho v^2 (an effective C_D A) and over v (an effective linear
/// coefficient), after `secs` of steady wind.
fn effective(s: Scenario, secs: f64) -> (f64, f64, TruthState) {
    let m = s.vehicle.mass_kg;
    let mut sim = Sim::new(s).unwrap();
    let t = run(&mut sim, secs).pop().unwrap();
    let v = (t.wind_n_mps - t.vn_mps).hypot(t.wind_e_mps - t.ve_mps);
    let f = m * G * t.tilt_deg.to_radians().tan();
    (f / (0.5 * t.air_density_kg_m3 * v * v), f / v, t)
}

/// The legacy body: m g tan(alpha) = 1/2 rho CdA V^2 + k V. The balance
/// neglects terms of order tilt^2 (drag is computed in the tilted body
/// frame and the vertical drag area sees part of the flow), so 3 %.
#[test]
fn legacy_body_tilt_matches_its_force_balance() {
    for wind in [3.0, 6.0, 10.0] {
        let s = legacy(quiet(wind, 240.0));
        let (m, cda, k) = (s.vehicle.mass_kg, s.vehicle.cd_area_m2, s.vehicle.linear_drag);
        let (_, _, t) = effective(s, 40.0);
        let v = (t.wind_n_mps - t.vn_mps).hypot(t.wind_e_mps - t.ve_mps);
        let expect = (0.5 * t.air_density_kg_m3 * cda * v * v + k * v) / (m * G);
        let got = t.tilt_deg.to_radians().tan();
        assert!(
            (got - expect).abs() / expect < 0.03,
            "wind {wind}: tan(tilt) {got:.4} vs balance {expect:.4}"
        );
        let (dir, _) = lean(&t);
        assert!(angle_diff_deg(dir, 240.0).abs() < 0.5, "lean towards {dir}");
    }
}

/// Rotor drag (H-force and flapping) is linear in airspeed, but its
/// coefficient goes with rotor speed: a heavier vehicle on the same
/// propellers spins them faster and has more; thinner air takes more rpm
/// for the thrust but the force per rpm falls with density, and the net is less.
#[test]
fn rotor_drag_coefficient_changes_with_mass_and_density() {
    let k = |mass: f64, alt_msl: f64| {
        let mut s = rotors_only(quiet(4.0, 0.0));
        // The same propellers and motors: the same maximum thrust.
        let max_thrust = s.vehicle.thrust_to_weight * s.vehicle.mass_kg;
        s.vehicle.thrust_to_weight = max_thrust / mass;
        s.vehicle.mass_kg = mass;
        s.start.alt_m_msl = alt_msl;
        effective(s, 20.0).1
    };
    let base = k(2.0, 0.0);
    let heavy = k(3.0, 0.0);
    let high = k(2.0, 3000.0);
    eprintln!("rotor drag: {base:.4} N/(m/s) at 2 kg, {heavy:.4} at 3 kg, {high:.4} at 3000 m");
    assert!((0.05..0.5).contains(&base), "{base}");
    assert!(heavy > 1.1 * base, "{heavy} vs {base}");
    assert!(high < 0.95 * base, "{high} vs {base}");
    // Linear in speed: the same coefficient at 8 m/s within a few percent.
    let (_, k8, _) = effective(rotors_only(quiet(8.0, 0.0)), 20.0);
    assert!((k8 / base - 1.0).abs() < 0.1, "{k8} vs {base}");
}

/// Flapping leans each rotor's thrust back from the flow: the body tilts
/// further into the wind than the force on it points, by a fraction of a
/// degree per m/s; without flapping (and without the H-force, which is
/// in-plane too) the two agree.
#[test]
fn flapping_leans_the_thrust_off_the_body_axis() {
    let lean_gap = |flapping: bool| {
        let mut s = rotors_only(quiet(6.0, 0.0));
        s.vehicle.effects.flapping = flapping;
        s.vehicle.effects.h_force = false;
        let (_, _, t) = effective(s, 20.0);
        t.tilt_deg - t.thrust_tilt_deg
    };
    let on = lean_gap(true);
    let off = lean_gap(false);
    eprintln!("tilt minus thrust tilt at 6 m/s: {on:.3} deg with flapping, {off:.4} without");
    assert!((0.05 * 6.0..0.8 * 6.0).contains(&on), "{on}");
    assert!(off.abs() < 0.01, "{off}");
}

/// Translational lift (momentum theory with Glauert's inflow): at moderate
/// wind the same thrust takes less power and fewer rpm than in hover; on
/// the static thrust curve rpm can only grow with the thrust the tilt needs.
#[test]
fn translational_lift_lowers_power_and_rpm_at_moderate_wind() {
    let at = |wind: f64, inflow: bool| {
        let mut s = quiet(wind, 0.0);
        s.vehicle.effects.inflow = inflow;
        let mut sim = Sim::new(s).unwrap();
        let t = run(&mut sim, 20.0).pop().unwrap();
        (
            t.motor_power_w.iter().sum::<f64>(),
            mean(t.motor_rpm.iter().copied()),
        )
    };
    let (p0, r0) = at(0.0, true);
    let (p6, r6) = at(6.0, true);
    eprintln!("inflow: hover {p0:.1} W {r0:.0} rpm, 6 m/s {p6:.1} W {r6:.0} rpm");
    assert!(p6 < 0.92 * p0, "{p6} vs {p0}");
    assert!(r6 < 0.99 * r0, "{r6} vs {r0}");
    let (_, s0) = at(0.0, false);
    let (_, s6) = at(6.0, false);
    eprintln!("static curve: hover {s0:.0} rpm, 6 m/s {s6:.0} rpm");
    assert!(s6 >= 0.999 * s0, "static curve: {s6} vs {s0}");
}

/// Downwind rotors take in the upwind rotors' wash and need more power for
/// their thrust: with the wind on the nose the rear pair works harder even
/// when nothing pitches the vehicle (no body, rotor plane at the CG).
#[test]
fn wake_interference_loads_the_downwind_rotors() {
    let rear_minus_front = |wake: bool| {
        let mut s = rotors_only(quiet(9.0, 0.0));
        s.vehicle.rotor_above_cg_m = 0.0;
        s.vehicle.effects.wake_interference = wake;
        let mut sim = Sim::new(s).unwrap();
        let t = run(&mut sim, 20.0).pop().unwrap();
        let p = &t.motor_power_w;
        // M1 (45) and M3 (315) are in front, M2 (225) and M4 (135) behind.
        ((p[1] + p[3]) - (p[0] + p[2])) / p.iter().sum::<f64>()
    };
    let on = rear_minus_front(true);
    let off = rear_minus_front(false);
    eprintln!("rear minus front power share at 9 m/s: {on:.4} with wake interference, {off:.4} without");
    assert!(on > 0.02, "{on}");
    assert!(off.abs() < 0.005, "{off}");
}

/// The body's drag follows its attitude: as the tilt grows with the wind
/// the top area turns into the flow, so the effective C_D A is not a
/// constant; taken level, it is.
/// Effective C_D A at `fast` over that at `slow` for a body of one part
/// (every effect off but those `setup` turns on).
fn part_cda_ratio(fast: f64, slow: f64, setup: impl Fn(&mut windhover_sitl::scenario::VehicleConfig)) -> f64 {
    let cda = |wind: f64| {
        let mut s = quiet(wind, 0.0);
        let v = &mut s.vehicle;
        v.effects = EffectsConfig::none();
        v.body_area_m2 = [0.0; 3];
        v.leg_cd_area_m2 = 0.0;
        v.arm_cd_area_m2 = 0.0;
        setup(v);
        effective(s, 20.0).0
    };
    cda(fast) / cda(slow)
}

#[test]
fn tilting_turns_the_top_area_into_the_flow() {
    let ratio = |tilt_area: bool| {
        part_cda_ratio(12.0, 4.0, |v| {
            v.effects.tilt_area = tilt_area;
            v.body_area_m2 = [0.03, 0.03, 0.08];
        })
    };
    let on = ratio(true);
    let off = ratio(false);
    eprintln!("effective CdA 12 m/s over 4 m/s: {on:.4} with tilt_area, {off:.4} without");
    // A light body tilts only 8 deg at 12 m/s, so the effect is small:
    // the front area falls with cos^3 of the tilt, the top area rises with sin^3.
    assert!((on - 1.0).abs() > 0.005, "{on}");
    assert!((off - 1.0).abs() < 0.001, "{off}");
}

/// Arms' drag coefficient follows their Reynolds number (White's cylinder
/// correlation): higher at low speed.
#[test]
fn reynolds_number_changes_the_arms_drag_coefficient() {
    let ratio = |reynolds: bool| {
        part_cda_ratio(3.0, 10.0, |v| {
            v.effects.reynolds = reynolds;
            v.arm_cd_area_m2 = 0.02;
        })
    };
    let on = ratio(true);
    let off = ratio(false);
    eprintln!("arms' effective CdA 3 m/s over 10 m/s: {on:.4} with reynolds, {off:.4} without");
    assert!(on > 1.015, "{on}");
    assert!((off - 1.0).abs() < 0.005, "{off}");
}

/// Unit vector sum of motor azimuths weighted by power: where the harder
/// working side is, deg clockwise from the nose.
fn power_vector_deg(t: &TruthState, azimuths: &[f64]) -> f64 {
    let mean_p = mean(t.motor_power_w.iter().copied());
    let (mut x, mut y) = (0.0, 0.0);
    for (p, a) in t.motor_power_w.iter().zip(azimuths) {
        x += (p - mean_p) * a.to_radians().cos();
        y += (p - mean_p) * a.to_radians().sin();
    }
    y.atan2(x).to_degrees().rem_euclid(360.0)
}

const QUAD: [f64; 4] = [45.0, 225.0, 315.0, 135.0];

/// The paper's observation (METHOD.md section 3), an outcome of the
/// physics rather than an input: with the defaults the motors on the
/// downwind side draw more power. Nothing sets which side: the drag of
/// the body above the CG and of the rotors, the legs below it and the
/// wash of the upwind rotors each push one way.
#[test]
fn downwind_motors_draw_more_power_with_the_defaults() {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    let tr = run(&mut sim, 60.0);
    let p: Vec<f64> = (0..4)
        .map(|i| mean(tr[200..].iter().map(|t| t.motor_power_w[i])))
        .collect();
    // Wind from 240 at heading 0: downwind is 60 deg, nearest M1 (45).
    let max = p.iter().copied().fold(f64::MIN, f64::max);
    let min = p.iter().copied().fold(f64::MAX, f64::min);
    assert_eq!(max, p[0], "mean power per motor {p:?}");
    assert!((max - min) / min > 0.05, "power difference too small: {p:?}");
    let dir = power_vector_deg(tr.last().unwrap(), &QUAD);
    assert!(
        angle_diff_deg(dir, 60.0).abs() < 25.0,
        "power vector towards {dir}"
    );
}

/// The paper's table ranks motors by closeness to the downwind direction.
/// On a yaw-symmetric frame (a square box, no lumped yaw moments) its rows without
/// ties come out of the physics exactly; with the defaults, yaw moments
/// load one spin direction, and the power vector still points downwind.
#[test]
fn power_ranking_follows_the_papers_table() {
    // (relative wind from, ranking strongest first, motor numbers)
    let rows: [(f64, [usize; 4]); 8] = [
        (22.5, [2, 4, 3, 1]),
        (67.5, [2, 3, 4, 1]),
        (112.5, [3, 2, 1, 4]),
        (157.5, [3, 1, 2, 4]),
        (202.5, [1, 3, 4, 2]),
        (247.5, [1, 4, 3, 2]),
        (292.5, [4, 1, 2, 3]),
        (337.5, [4, 2, 1, 3]),
    ];
    for (from, want) in rows {
        let mut s = quiet(6.0, from);
        s.vehicle.body_area_m2 = [0.03, 0.03, 0.05];
        s.vehicle.side_force_upstream_m = 0.0;
        s.vehicle.rotor_wake_yaw_nm_per_mps = 0.0;
        let mut sim = Sim::new(s).unwrap();
        let t = run(&mut sim, 15.0).pop().unwrap();
        let mut order: Vec<usize> = (0..4).collect();
        order.sort_by(|a, b| t.motor_power_w[*b].total_cmp(&t.motor_power_w[*a]));
        let got: Vec<usize> = order.iter().map(|i| i + 1).collect();
        assert_eq!(got, want, "wind from {from}: power {:?}", t.motor_power_w);

        let mut sim = Sim::new(quiet(6.0, from)).unwrap();
        let t = run(&mut sim, 15.0).pop().unwrap();
        let dir = power_vector_deg(&t, &QUAD);
        let downwind = (from + 180.0).rem_euclid(360.0);
        assert!(
            angle_diff_deg(dir, downwind).abs() < 30.0,
            "defaults, wind from {from}: power vector towards {dir}, power {:?}",
            t.motor_power_w
        );
    }
}

/// A body whose drag differs along its axes leans off the wind and tilts
/// more or less as its aspect to the wind changes; a round body does not.
#[test]
fn windage_changes_lean_direction_and_tilt_with_heading() {
    let spread = |shaped: bool| {
        let (mut dev_max, mut tilts) = (0.0f64, Vec::new());
        for k in 0..8 {
            let mut s = quiet(6.0, 240.0);
            if !shaped {
                // Round: only the legs (vertical cylinders) and the top area.
                s.vehicle.body_area_m2 = [0.0, 0.0, 0.05];
                s.vehicle.leg_cd_area_m2 = 0.04;
                s.vehicle.arm_cd_area_m2 = 0.0;
            }
            s.start.heading_deg = 45.0 * f64::from(k);
            let mut sim = Sim::new(s).unwrap();
            let t = run(&mut sim, 15.0).pop().unwrap();
            let (dir, tilt) = lean(&t);
            dev_max = dev_max.max(angle_diff_deg(dir, 240.0).abs());
            tilts.push(tilt);
        }
        let m = mean(tilts.iter().copied());
        let var = tilts.iter().map(|t| (t - m).abs() / m).fold(0.0, f64::max);
        (dev_max, var)
    };
    let (dev, var) = spread(true);
    eprintln!(
        "windage: lean wobble {dev:.2} deg, tilt wobble {:.1} %",
        100.0 * var
    );
    assert!((1.0..=6.0).contains(&dev), "lean direction wobble {dev:.2} deg");
    assert!((0.02..=0.10).contains(&var), "tilt wobble {:.1} %", 100.0 * var);
    let (dev, var) = spread(false);
    assert!(
        dev < 0.3 && var < 0.005,
        "round body: {dev:.2} deg, {:.2} %",
        100.0 * var
    );
}

fn yaw_command(angle: f32, rate: f32, dir: f32, relative: f32) -> MavMessage {
    cmd(
        MavCmd::MAV_CMD_CONDITION_YAW,
        [angle, rate, dir, relative, 0.0, 0.0, 0.0],
    )
}

/// A 90 deg step at the default 60 deg/s: no more than 2 deg overshoot,
/// within 1 deg of its steady heading by 90/60 + 3.5 s and staying there.
#[test]
fn yaw_step_response_is_bounded() {
    let mut s = quiet(6.0, 240.0);
    s.wind.turbulence_sd_mps = 0.3;
    let mut sim = Sim::new(s).unwrap();
    run(&mut sim, 5.0);
    let t0 = sim.time_s();
    sim.handle_message(GCS, yaw_command(90.0, 0.0, 0.0, 0.0));
    let tr = run(&mut sim, 10.0);
    let overshoot = tr
        .iter()
        .map(|t| angle_diff_deg(t.yaw_deg, 90.0))
        .fold(f64::MIN, f64::max);
    assert!(overshoot < 2.0, "overshoot {overshoot:.2} deg");
    // It settles on the steady heading the windage yaw moment leaves (about
    // 1.3 deg off in 6 m/s from 150 deg off the nose), and stays there.
    let steady = 90.0 + mean(tr[80..].iter().map(|t| angle_diff_deg(t.yaw_deg, 90.0)));
    assert!(
        angle_diff_deg(steady, 90.0).abs() < 2.0,
        "steady heading {steady:.2}"
    );
    let settle = 90.0 / 60.0 + 3.5;
    for t in tr.iter().filter(|t| t.t_s - t0 >= settle) {
        assert!(
            angle_diff_deg(t.yaw_deg, steady).abs() < 1.0,
            "t {:.1}: yaw {:.2}, steady {steady:.2}",
            t.t_s - t0,
            t.yaw_deg
        );
    }
    // The slew runs at the commanded rate: half way after 0.75 s, not sooner.
    let mid = tr.iter().find(|t| t.t_s - t0 >= 0.75).unwrap();
    assert!(
        (20.0..60.0).contains(&mid.yaw_deg),
        "yaw after 0.75 s {:.1}",
        mid.yaw_deg
    );
}

/// Relative turns with a forced direction go the long way when told to.
#[test]
fn relative_counter_clockwise_turn() {
    let mut sim = Sim::new(quiet(0.0, 0.0)).unwrap();
    run(&mut sim, 1.0);
    // 270 deg counter-clockwise from north ends at 90 deg, passing 270 and 180.
    sim.handle_message(GCS, yaw_command(270.0, 90.0, -1.0, 1.0));
    let tr = run(&mut sim, 6.0);
    assert!(
        tr.iter().any(|t| (angle_diff_deg(t.yaw_deg, 180.0)).abs() < 5.0),
        "never passed 180"
    );
    assert!(angle_diff_deg(tr.last().unwrap().yaw_deg, 90.0).abs() < 1.0);
}

/// Autocorrelation of the Dryden processes, the Fourier pair of their
/// spectra: longitudinal exp(-tau V/L), transverse (1 - tau V/(2L)) exp(-tau V/L).
/// 20 000 s of samples; tolerances 10 % on variance and 0.05 on correlation.
#[test]
fn dryden_turbulence_matches_its_spectrum() {
    let cfg = WindConfig {
        turbulence_sd_mps: 1.5,
        turbulence_vertical_sd_mps: Some(0.8),
        turbulence_length_m: 50.0,
        turbulence_vertical_length_m: 20.0,
        ..Default::default()
    };
    let mean_wind = Vector3::new(-6.0, 0.0, 0.0); // from the north
    let dt = 0.05;
    let n = 400_000;
    let mut d = Dryden::new(&cfg, 7);
    let mut u = Vec::with_capacity(n);
    let mut v = Vec::with_capacity(n);
    let mut w = Vec::with_capacity(n);
    for _ in 0..n {
        let x = d.step(dt, &mean_wind);
        u.push(x.x);
        v.push(x.y);
        w.push(x.z);
    }
    let acf = |x: &[f64], lag: usize| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let c0: f64 = x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / x.len() as f64;
        let c: f64 =
            x.windows(lag + 1).map(|p| (p[0] - m) * (p[lag] - m)).sum::<f64>() / (x.len() - lag) as f64;
        (c0, c / c0)
    };
    let t_h = 50.0 / 6.0;
    let t_w = 20.0 / 6.0;
    let lag = |t: f64| (t / dt).round() as usize;
    let (var_u, r_u) = acf(&u, lag(t_h));
    assert!((var_u / 2.25 - 1.0).abs() < 0.1, "var u {var_u}");
    assert!((r_u - (-1f64).exp()).abs() < 0.05, "rho_u(T) {r_u}");
    let (var_v, r_v) = acf(&v, lag(t_h));
    assert!((var_v / 2.25 - 1.0).abs() < 0.1, "var v {var_v}");
    assert!((r_v - 0.5 * (-1f64).exp()).abs() < 0.05, "rho_v(T) {r_v}");
    let (_, r_v2) = acf(&v, lag(2.0 * t_h));
    assert!(r_v2.abs() < 0.05, "rho_v(2T) {r_v2}");
    let (var_w, r_w) = acf(&w, lag(t_w));
    assert!((var_w / 0.64 - 1.0).abs() < 0.1, "var w {var_w}");
    assert!((r_w - 0.5 * (-1f64).exp()).abs() < 0.05, "rho_w(T) {r_w}");
}

#[test]
fn runs_repeat_exactly_for_a_seed() {
    let go = |seed: u64| {
        let mut s = Scenario::default();
        s.run.seed = seed;
        let mut sim = Sim::new(s).unwrap();
        sim.handle_message(GCS, yaw_command(45.0, 0.0, 0.0, 0.0));
        let mut msgs = Vec::new();
        for _ in 0..200 {
            sim.step(0.1);
            while let Some((h, m)) = sim.poll_outgoing() {
                msgs.push(format!("{h:?}{m:?}"));
            }
        }
        (sim.truth(), msgs)
    };
    let (a, ma) = go(1);
    let (b, mb) = go(1);
    assert_eq!(a, b);
    assert_eq!(ma, mb);
    let (c, _) = go(2);
    assert_ne!(a.north_m, c.north_m);
}

#[test]
fn layered_wind_is_felt_at_each_height() {
    let text = r#"
[wind]
turbulence_sd_mps = 0.0
[[wind.layer]]
alt_m = 10
speed_mps = 2
from_deg = 180
[[wind.layer]]
alt_m = 30
speed_mps = 8
from_deg = 270
[start]
airborne_alt_m = 20
"#;
    let s = Scenario::from_toml_str(text, "layers.toml").unwrap();
    let mut sim = Sim::new(s).unwrap();
    let t = run(&mut sim, 5.0).pop().unwrap();
    // Interpolated between the layers' vectors (2 m/s north-going at 10 m,
    // 8 m/s east-going at 30 m) at the height the vehicle really is.
    let f = (t.alt_m_rel - 10.0) / 20.0;
    assert!((f - 0.5).abs() < 0.05, "height {}", t.alt_m_rel);
    let (n, e) = (2.0 * (1.0 - f), 8.0 * f);
    assert!(
        (t.wind_n_mps - n).abs() < 1e-3 && (t.wind_e_mps - e).abs() < 1e-3,
        "{} {}",
        t.wind_n_mps,
        t.wind_e_mps
    );
}

#[test]
fn example_scenarios_load_and_fly() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
            let mut sim = Sim::new(s).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            run(&mut sim, 2.0);
            n += 1;
        }
    }
    assert!(n >= 4, "only {n} example scenarios");
}

/// A centre of pressure behind the CG makes the body weathervane; holding
/// the heading takes a yaw moment, i.e. CW and CCW rotors working unequally,
/// which is why the default (a symmetric frame) leaves it at zero.
#[test]
fn weathervane_moment_loads_one_spin_direction() {
    let pair_gap = |behind: f64| {
        let mut s = quiet(8.0, 270.0);
        s.vehicle.cop_behind_cg_m = behind;
        let mut sim = Sim::new(s).unwrap();
        let t = run(&mut sim, 15.0).pop().unwrap();
        let p = &t.motor_thrust_n;
        // M1, M2 spin CCW; M3, M4 spin CW.
        ((p[0] + p[1]) - (p[2] + p[3]), t.yaw_deg)
    };
    let (gap0, yaw0) = pair_gap(0.0);
    let (gap, yaw) = pair_gap(0.02);
    assert!(gap0.abs() < 1e-3, "symmetric frame: CCW-CW thrust gap {gap0}");
    // Wind from the left (270 at heading 0) pushes the tail right and the
    // nose left (counter-clockwise); holding it needs a clockwise moment,
    // which CCW rotors give.
    assert!(gap > 0.05, "CCW-CW thrust gap {gap}");
    // The soft yaw loop gives way a little: the nose turns towards the wind
    // (left, negative) by the moment over the loop's stiffness, about 8 deg
    // for 2 cm in 8 m/s; with the wind abeam the 180 deg-period windage
    // moments are zero, so the symmetric frame holds its heading.
    assert!(angle_diff_deg(yaw0, 0.0).abs() < 0.1, "{yaw0}");
    assert!((-12.0..-4.0).contains(&angle_diff_deg(yaw, 0.0)), "{yaw}");
}

/// The heading the yaw loop holds against the windage yaw moment, minus
/// the commanded heading, after 20 s in steady wind `wind_mps` coming from
/// `rel_deg` clockwise of the nose.
fn heading_offset(flavour: Flavour, wind_mps: f64, rel_deg: f64) -> f64 {
    let mut s = quiet(wind_mps, 30.0 + rel_deg);
    s.start.heading_deg = 30.0;
    s.autopilot.flavour = flavour;
    let mut sim = Sim::new(s).unwrap();
    let tr = run(&mut sim, 20.0);
    mean(tr[150..].iter().map(|t| angle_diff_deg(t.yaw_deg, 30.0)))
}

/// ArduCopter holds a steady offset from its heading target that grows with
/// the wind (measured against its own SITL: about 0.4 deg at 3 m/s, 2.4 deg
/// at 9 m/s, 4 deg at 11-12 m/s) and repeats every 180 deg of heading: the
/// windage yaw moment against a yaw loop whose integrator cannot carry it
/// all. PX4's is of the same order, a little smaller.
#[test]
fn the_yaw_loop_leaves_a_wind_dependent_heading_offset() {
    for (flavour, scale) in [(Flavour::Ardupilot, 1.0), (Flavour::Px4, 0.75)] {
        for (v, want) in [(3.0, 0.4), (9.0, 2.4), (12.0, 4.0)] {
            let got = heading_offset(flavour, v, 45.0).abs();
            eprintln!("{flavour:?} {v} m/s: offset {got:.2} deg");
            let want = want * scale;
            assert!(
                (got - want).abs() < 0.25 * want + 0.1,
                "{flavour:?} {v} m/s: offset {got:.2} deg, want about {want}"
            );
        }
        // 180 deg period: the same from behind, the other sign across,
        // none with the wind on the nose or abeam.
        let a = heading_offset(flavour, 9.0, 45.0);
        let b = heading_offset(flavour, 9.0, 225.0);
        let c = heading_offset(flavour, 9.0, 135.0);
        let d = heading_offset(flavour, 9.0, 90.0);
        eprintln!("{flavour:?} 9 m/s at 45/225/135/90: {a:.2} {b:.2} {c:.2} {d:.2}");
        assert!((a - b).abs() < 0.2 * a.abs(), "{a} {b}");
        assert!((a + c).abs() < 0.2 * a.abs(), "{a} {c}");
        assert!(d.abs() < 0.3, "abeam {d}");
    }
}

/// Tilt (deg) and lean off the wind (deg) in steady hover at `heading`.
fn lean_at(mut s: Scenario, heading: f64) -> (f64, f64) {
    s.start.heading_deg = heading;
    let mut sim = Sim::new(s).unwrap();
    let t = run(&mut sim, 15.0).pop().unwrap();
    let (dir, tilt) = lean(&t);
    (tilt, angle_diff_deg(dir, 240.0))
}

#[test]
fn arm_windage_has_the_frames_symmetry() {
    // Only the arms make the body's drag depend on the flow angle here.
    let frame = |motors: &str| {
        let mut s = quiet(9.0, 240.0);
        // No box sides (a square box's drag has a 90 deg period of its
        // own): only the arms depend on the flow angle.
        s.vehicle.body_area_m2 = [0.0, 0.0, 0.05];
        s.vehicle.leg_cd_area_m2 = 0.03;
        s.vehicle.motors = windhover_sitl::scenario::MotorsSpec::Preset(motors.into());
        s
    };
    for (motors, period) in [("quad-x-ardupilot", 90.0), ("hexa-x", 60.0)] {
        let s = frame(motors);
        let (t0, d0) = lean_at(s.clone(), 240.0);
        let (t1, d1) = lean_at(s.clone(), 240.0 + period);
        let (th, dh) = lean_at(s.clone(), 240.0 + period / 2.0);
        let (tq, dq) = lean_at(s.clone(), 240.0 + period / 4.0);
        eprintln!(
            "{motors}: tilt {t0:.3} / {t1:.3} one period on, {th:.3} half a period on; lean off the wind {d0:+.2} / {d1:+.2} / {dh:+.2}, quarter period {dq:+.2} deg, tilt {tq:.3}"
        );
        // Periodic with the frame's symmetry... (a hexa's spin directions
        // repeat only every 120 deg, so its yaw moments, and the heading
        // offset they leave, do not: 0.3 deg.)
        assert!((t0 - t1).abs() < 0.03 && (d0 - d1).abs() < 0.3, "{motors}");
        // ...and not constant within a period: the tilt changes and, off
        // the symmetry axes, the force leans off the flow.
        // (Three arm axes average out more than two.)
        let (dt, dd) = if period == 90.0 { (0.25, 0.6) } else { (0.03, 0.1) };
        assert!((t0 - th).abs() > dt, "{motors}: tilt {t0} vs {th}");
        assert!((dq - d0).abs() > dd, "{motors}: lean {dq} vs {d0}");
    }
}
