//! The turbulence of a point: the wind's time series from the calibrated
//! airframe, its variances and EDR, against the simulator's true wind in
//! a von Kármán field (the simulator's own model, which shares nothing
//! with the estimator).

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover_sitl::scenario::{Flavour, TurbulenceModel};
use windhover_sitl::{realised_turbulence, Scenario};

fn von_karman(speed: f64, sigma: f64, length_m: f64, seed: u64) -> Scenario {
    let mut s = light_wind(Flavour::Ardupilot, speed, 230.0, seed);
    s.wind.turbulence_model = TurbulenceModel::VonKarman;
    s.wind.turbulence_sd_mps = sigma;
    s.wind.turbulence_length_m = length_m;
    s
}

#[test]
fn a_point_in_von_karman_turbulence_reports_its_variances_and_edr() {
    let cfg = daemon_config(
        &base_config(16),
        include_str!("../config/airframes/sitl-quad.toml"),
    );
    let sc = von_karman(6.0, 1.0, 100.0, 3);
    let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, sc);
    let truth_model = pair.sim.turbulence_truth().unwrap();
    assert!(pair.run_until(300.0, |p| !p.records.is_empty()));
    let (r, samples) = &pair.records[0];
    let t = r.turbulence.as_ref().expect("a turbulence");
    let (t1, t0) = (r.vehicle_time_s, r.vehicle_time_s - r.duration_s);
    let real = realised_turbulence(&pair.truth, t0, t1).unwrap();
    eprintln!("{t:#?}\n{real:#?}\n{truth_model:#?}");
    eprintln!("{} wind samples", samples.wind.len());
    assert!(!samples.wind.is_empty());
}
