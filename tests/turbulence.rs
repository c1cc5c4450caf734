//! The turbulence of a point: the wind's time series from the calibrated
//! airframe, its variances and EDR, against the simulator's true wind in
//! a von Kármán field (the simulator's own model, which shares nothing
//! with the estimator). The bench (`cargo bench --bench turbulence`)
//! sweeps the matrix; these pin one moderate case and the refusals.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover::turbulence::DragFrom;
use windhover_sitl::scenario::{Flavour, TurbulenceModel};
use windhover_sitl::{realised_turbulence, Scenario};

fn von_karman(speed: f64, sigma: f64, length_m: f64, seed: u64) -> Scenario {
    let mut s = light_wind(Flavour::Ardupilot, speed, 230.0, seed);
    s.wind.turbulence_model = TurbulenceModel::VonKarman;
    s.wind.turbulence_sd_mps = sigma;
    s.wind.turbulence_length_m = length_m;
    s
}

/// One 16-step point of the calibrated simulator quad in a von Kármán
/// field: the pair that flew it, and the horizontal TKE the vehicle met
/// over the point's window.
fn fly_point(speed: f64, sigma: f64, length_m: f64, seed: u64) -> (Pair, f64) {
    fly_point_with("", speed, sigma, length_m, seed)
}

/// The same with `manoeuvre` (keys of `[manoeuvre]`) added to the turn's.
fn fly_point_with(manoeuvre: &str, speed: f64, sigma: f64, length_m: f64, seed: u64) -> (Pair, f64) {
    let text = base_config(16).replacen("[manoeuvre]\n", &format!("[manoeuvre]\n{manoeuvre}"), 1);
    let cfg = daemon_config(&text, include_str!("../config/airframes/sitl-quad.toml"));
    let mut pair = Pair::new(
        &cfg,
        RunMode::MeasureOnce,
        von_karman(speed, sigma, length_m, seed),
    );
    assert!(pair.run_until(300.0, |p| !p.records.is_empty()));
    let r = &pair.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok);
    let (t1, t0) = (r.vehicle_time_s, r.vehicle_time_s - r.duration_s);
    let real = realised_turbulence(&pair.truth, t0, t1).expect("the truth over the point");
    let real_tke = 0.5 * (real.var_u_m2_s2 + real.var_v_m2_s2);
    (pair, real_tke)
}

/// The point gave an EDR, within a factor of 1.5 of the field's, and says
/// how sure it is.
fn an_edr_within_one_and_a_half_of(t: &windhover::turbulence::Turbulence, field: f64) {
    let edr = t.edr.unwrap_or_else(|| panic!("no EDR: {:?}", t.edr_missing));
    assert!(
        (1.0 / 1.5..=1.5).contains(&(edr / field)),
        "EDR {edr:.3} against {field:.3}"
    );
    assert!(t.edr_se_factor.is_some_and(|f| f > 1.0));
}

#[test]
fn a_sixteen_step_point_in_moderate_turbulence_reads_its_tke_and_edr() {
    let (pair, real_tke) = fly_point(6.0, 1.0, 100.0, 3);
    let field = pair.sim.turbulence_truth().expect("a von Karman field");
    let (r, samples) = &pair.records[0];
    let t = r.turbulence.as_ref().expect("a point's turbulence");
    eprintln!(
        "horizontal TKE {:.3} +- {:.3} (met {real_tke:.3}); EDR {:?} x {:?} (field {:.3}); band {:?} Hz",
        t.tke_horizontal.value, t.tke_horizontal.se, t.edr, t.edr_se_factor, field.edr_m23_s, t.band_hz
    );
    let rel = (t.tke_horizontal.value - real_tke) / real_tke;
    assert!(rel.abs() < 0.3, "horizontal TKE off by {:+.0} %", 100.0 * rel);
    assert!(t.tke_horizontal.se > 0.0 && t.tke.value > t.tke_horizontal.value);
    an_edr_within_one_and_a_half_of(t, field.edr_m23_s);
    assert_eq!(
        t.drag_from,
        Some(DragFrom::Accelerometers),
        "the simulator sends SCALED_IMU"
    );
    let [lo, hi] = t.edr_range_m.expect("the separations fitted");
    assert!(lo > 0.0 && hi > lo);
    // The series the statistics came from is the record's, at the
    // attitude rate.
    let per_s = samples.wind.len() as f64 / r.duration_s;
    assert!(per_s >= 5.0, "{per_s:.1} wind samples per second");
}

/// A light turbulence, under the accelerometers' white noise: its
/// variance is what is left once the noise measured sample to sample is
/// taken out.
#[test]
fn a_light_turbulence_reads_its_tke_under_the_accelerometers_noise() {
    let (pair, real_tke) = fly_point(6.0, 0.3, 100.0, 3);
    let t = pair.records[0]
        .0
        .turbulence
        .as_ref()
        .expect("a point's turbulence");
    eprintln!(
        "horizontal TKE {:.3} +- {:.3} (met {real_tke:.3}), noise {:.3}",
        t.tke_horizontal.value, t.tke_horizontal.se, t.noise_var
    );
    assert!(t.noise_var > 5.0 * real_tke, "the noise outweighs the turbulence");
    let rel = (t.tke_horizontal.value - real_tke) / real_tke;
    assert!(rel.abs() < 0.3, "horizontal TKE off by {:+.0} %", 100.0 * rel);
}

/// The point to fly for turbulence: a continuous turn of six turns. Its
/// window is long enough for an EDR, and what goes round with the heading
/// sits far above the window's slowest eddies.
#[test]
fn a_six_turn_continuous_point_reads_its_tke_and_edr() {
    let (pair, real_tke) = fly_point_with("mode = \"continuous\"\nturns = 6\n", 6.0, 1.0, 100.0, 3);
    let r = &pair.records[0].0;
    let field = pair.sim.turbulence_truth().expect("a von Karman field");
    let t = r.turbulence.as_ref().expect("a point's turbulence");
    eprintln!(
        "{:.0} s: horizontal TKE {:.3} +- {:.3} (met {real_tke:.3}); EDR {:?} x {:?} (field {:.3})",
        r.duration_s, t.tke_horizontal.value, t.tke_horizontal.se, t.edr, t.edr_se_factor, field.edr_m23_s
    );
    assert!(
        r.duration_s > 45.0,
        "six turns at 45 deg/s: {:.0} s",
        r.duration_s
    );
    // One point against the air it met: within its own two standard
    // errors, and within half (seeds 1 to 7 read -13 to +40 %).
    let err = t.tke_horizontal.value - real_tke;
    assert!(
        err.abs() <= 2.0 * t.tke_horizontal.se,
        "TKE off by {err:+.3}, se {:.3}",
        t.tke_horizontal.se
    );
    assert!(
        (err / real_tke).abs() < 0.5,
        "horizontal TKE off by {:+.0} %",
        100.0 * err / real_tke
    );
    an_edr_within_one_and_a_half_of(t, field.edr_m23_s);
}

#[test]
fn a_point_too_short_for_an_edr_says_so() {
    let (pair, _) = fly_point_with("mode = \"continuous\"\nturns = 2\n", 6.0, 1.0, 100.0, 5);
    let r = &pair.records[0].0;
    let t = r.turbulence.as_ref().expect("the variances of a short point");
    assert!(t.edr.is_none(), "{:?}", t.edr);
    // The part that went round with the heading came out first.
    assert!(
        t.heading_part_var.is_some_and(|v| v > 0.0),
        "{:?}",
        t.heading_part_var
    );
    let why = t.edr_missing.as_deref().unwrap_or_default();
    assert!(why.contains("under 30 s"), "{why}");
}

#[test]
fn a_light_wind_gives_no_edr_and_says_why() {
    let cfg = daemon_config(
        &base_config(16),
        include_str!("../config/airframes/sitl-quad.toml"),
    );
    let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, von_karman(0.8, 0.3, 100.0, 7));
    assert!(pair.run_until(300.0, |p| !p.records.is_empty()));
    let t = pair.records[0]
        .0
        .turbulence
        .clone()
        .expect("a point's turbulence");
    assert!(t.edr.is_none());
    let why = t.edr_missing.unwrap_or_default();
    assert!(why.contains("Taylor"), "{why}");
}
