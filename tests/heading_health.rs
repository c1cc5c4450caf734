//! The direction is the autopilot's heading plus the lean we measure, so it
//! inherits the autopilot's heading error one for one (against PX4 SIH
//! the EKF's yaw was 6-13 deg off). The daemon cannot remove that
//! error by itself, so it says how large it may be: the EKF's own yaw
//! variance where the autopilot sends one (PX4 ODOMETRY), else a prior, is
//! folded into from_sd_deg, from_se_deg and WIND_COV, and recorded with the
//! autopilot's heading test ratio. In memory against the simulator with a
//! compass error switched on.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover::point::Record;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

const AIRFRAME: &str = include_str!("../config/airframes/sitl-quad.toml");

fn fly(flavour: Flavour, bias_deg: f64, deviation_deg: f64, claimed_sd_deg: f64) -> (Pair, Record) {
    let mut s = Scenario::default();
    s.autopilot.flavour = flavour;
    s.wind.speed_mps = 6.0;
    s.wind.from_deg = 240.0;
    s.wind.turbulence_sd_mps = 0.2;
    s.run.seed = 3;
    s.sensors.heading_error_deg = bias_deg;
    s.sensors.heading_deviation_deg = deviation_deg;
    s.sensors.heading_sd_reported_deg = claimed_sd_deg;
    let cfg = daemon_config(&base_config(16), AIRFRAME);
    let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, s);
    assert!(pair.run_until(300.0, |p| !p.records.is_empty()), "no record");
    let r = pair.records[0].0.clone();
    (pair, r)
}

fn direction_error(pair: &Pair, r: &Record) -> f64 {
    let t = r.vehicle_time_s;
    let (n, e) = pair.mean_true_wind(t - r.duration_s, t);
    let (_, tf) = speed_from(n, e);
    angle_diff(r.from_deg.unwrap(), tf)
}

#[test]
fn px4_heading_error_shows_in_the_direction_and_the_reported_uncertainty_covers_it() {
    let (pair, r) = fly(Flavour::Px4, 5.0, 2.0, 3.0);
    assert_eq!(r.status, windhover::point::Status::Ok, "{r:?}");
    assert_eq!(r.heading_sd_source.map(|s| s.to_string()).as_deref(), Some("ekf"));
    let h = r.heading_sd_deg.unwrap();
    assert!(
        (h - 3.0).abs() < 0.05,
        "the EKF's claim is what is folded in: {h}"
    );
    let err = direction_error(&pair, &r);
    let se = r.from_se_deg.unwrap();
    eprintln!("PX4, compass 5 deg + 2 deg deviation: direction off by {err:+.1} deg, from_se_deg {se:.1}");
    // The error is there (the daemon cannot see it by itself)...
    assert!(
        err.abs() > 3.0,
        "a 5 deg compass error moves the direction: {err}"
    );
    // ...and the uncertainty it reports covers it at 2 sigma.
    assert!(se >= h, "from_se_deg {se} includes the heading's {h}");
    assert!(err.abs() <= 2.0 * se, "{err} vs 2 x {se}");
    // WIND_COV's horizontal variance grew with it.
    let speed = r.speed_mps.unwrap();
    assert!(r.var_horiz.unwrap() >= (speed * h.to_radians()).powi(2));
}

#[test]
fn ardupilot_reports_a_test_ratio_and_the_prior_is_used() {
    let (pair, r) = fly(Flavour::Ardupilot, 0.5, 0.0, 3.0);
    assert_eq!(r.status, windhover::point::Status::Ok, "{r:?}");
    assert_eq!(
        r.heading_sd_source.map(|s| s.to_string()).as_deref(),
        Some("prior")
    );
    assert_eq!(r.heading_sd_deg, Some(3.0));
    let ratio = r
        .heading_test_ratio
        .expect("EKF_STATUS_REPORT's compass test ratio");
    assert!((0.0..0.5).contains(&ratio), "{ratio}");
    assert!(direction_error(&pair, &r).abs() <= 2.0 * r.from_se_deg.unwrap());
}

#[test]
fn a_turn_that_divides_the_frames_symmetry_is_labelled() {
    use windhover::point::aliased_order;
    assert_eq!(aliased_order(4, 4), Some(4), "the paper's 4-step turn on a quad");
    assert_eq!(aliased_order(5, 4), None);
    assert_eq!(aliased_order(16, 4), None);
    assert_eq!(aliased_order(4, 6), None, "4 steps on a hexa");
    assert_eq!(aliased_order(3, 6), Some(6));
    assert_eq!(aliased_order(4, 8), Some(8));
    let dir = temp_dir("alias");
    let cfg = write_daemon_config(&dir, "udpout:127.0.0.1:14550", 4, "");
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.arg("check-config").arg(&cfg);
    let (code, out, err) = run_with_limit(cmd, std::time::Duration::from_secs(20));
    assert_eq!(code, Some(0), "{err}");
    assert!(
        out.contains("harmonic 4 lands in the mean") && out.contains("5 steps avoid it"),
        "{out}"
    );
}

#[test]
fn calibration_fits_the_arms_harmonic_only_when_the_turns_resolve_it() {
    use windhover::airframe::Airframe;
    use windhover::calibrate::{default_orders, RefTurn};
    use windhover::samples::StepSample;
    let af = Airframe::from_str_uncalibrated(
        std::path::Path::new("quad.toml"),
        include_str!("../config/airframes/sitl-quad-uncalibrated.toml"),
    )
    .unwrap();
    let turn = |n: usize| RefTurn {
        name: format!("{n}"),
        steps: vec![StepSample::default(); n],
        speed_mps: 5.0,
        from_deg: 0.0,
    };
    assert_eq!(default_orders(&af, &[turn(16), turn(16)]), vec![1, 2, 4]);
    assert_eq!(
        default_orders(&af, &[turn(16), turn(5)]),
        vec![1, 2],
        "a 5-step turn cannot resolve order 4"
    );
}
