//! Calibration as a user does it: fly turns in known winds, hand the step
//! CSVs and a reference file to `windhover calibrate`, then measure a
//! different wind with the calibrated airframe.

mod common;

use std::process::Command;

use common::*;
use windhover::daemon::RunMode;
use windhover_sitl::Scenario;

const UNCALIBRATED: &str = include_str!("../config/airframes/sitl-quad-uncalibrated.toml");

fn fly(
    airframe: &str,
    speed: f64,
    from: f64,
    seed: u64,
    steps: usize,
) -> (
    windhover::point::Record,
    Vec<windhover::samples::StepSample>,
    (f64, f64),
) {
    let mut s = Scenario::default();
    s.wind.speed_mps = speed;
    s.wind.from_deg = from;
    s.wind.turbulence_sd_mps = 0.3;
    s.run.seed = seed;
    let cfg = daemon_config(&base_config(steps), airframe);
    let mut p = Pair::new(&cfg, RunMode::MeasureOnce, s);
    assert!(p.run_until(300.0, |p| !p.records.is_empty()));
    let (r, samples) = p.records.remove(0);
    assert_eq!(r.status, windhover::point::Status::Ok);
    let (n, e) = p.mean_true_wind(r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
    (r, samples.steps, speed_from(n, e))
}

#[test]
fn calibrate_in_one_wind_measure_in_another() {
    let dir = temp_dir("calibrate");
    // Any drag numbers will do for flying the calibration turns: calibration
    // uses only the raw steps and the reference.
    let guess = format!("{UNCALIBRATED}\n[speed.drag]\ncd_area_m2 = 0.3\n");
    let mut reference = String::from("file,speed_mps,from_deg\n");
    let mut files = Vec::new();
    for (i, (speed, from)) in [(3.0, 10.0), (6.0, 130.0), (9.0, 250.0), (12.0, 300.0)]
        .iter()
        .enumerate()
    {
        let (_, samples, (ts, tf)) = fly(&guess, *speed, *from, 500 + i as u64, 16);
        let name = format!("cal{i}.csv");
        std::fs::write(dir.join(&name), windhover::samples::to_csv(&samples)).unwrap();
        reference.push_str(&format!("{name},{ts},{tf}\n"));
        files.push(dir.join(&name));
    }
    std::fs::write(dir.join("ref.csv"), &reference).unwrap();
    let air = dir.join("uncalibrated.toml");
    std::fs::write(&air, UNCALIBRATED).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["calibrate", "--airframe"])
        .arg(&air)
        .arg("--reference")
        .arg(dir.join("ref.csv"))
        .args(&files)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // Four turns 9 m/s apart: the model is chosen by cross-validation,
    // from the table of candidates it prints.
    assert!(stderr.contains("candidate model"), "{stderr}");
    assert!(stderr.contains("<- chosen"), "{stderr}");
    assert!(
        stderr.contains("chosen by leave-one-turn-out cross-validation"),
        "{stderr}"
    );
    assert!(!stderr.contains("too few"), "{stderr}");
    let calibrated = String::from_utf8(out.stdout).unwrap();
    // The output is an airframe file that loads.
    let af = windhover::airframe::Airframe::from_str(std::path::Path::new("calibrated.toml"), &calibrated)
        .unwrap_or_else(|e| panic!("{e}\n{calibrated}"));
    assert!(af.drag.as_ref().unwrap().cd_area_m2 > 0.0);
    // A model forced, or a tilt term out of range.
    let with = |extra: &[&str], files: &[std::path::PathBuf]| {
        Command::new(env!("CARGO_BIN_EXE_windhover"))
            .args(["calibrate", "--airframe"])
            .arg(&air)
            .arg("--reference")
            .arg(dir.join("ref.csv"))
            .args(extra)
            .args(files)
            .output()
            .unwrap()
    };
    let stdout = |o: std::process::Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let cross = stdout(with(&["--model", "cross_flow"], &files));
    assert!(cross.contains("tilt_coeff = -1.0"), "{cross}");
    let plain = stdout(with(&["--tilt-coeff", "0"], &files));
    assert!(!plain.contains("tilt_coeff"), "{plain}");
    assert_ne!(plain, cross);
    let bad = with(&["--tilt-coeff", "-3"], &files);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--tilt-coeff -3"));
    // Two turns: said to be too few, fitted as quadratic plus linear, and
    // the airframe's model_sd_mps is not the error of extrapolating from one
    // turn to the other.
    let two = with(&[], &[files[0].clone(), files[2].clone()]);
    let two_err = String::from_utf8_lossy(&two.stderr).to_string();
    let two = stdout(two);
    assert!(two_err.contains("too few to judge"), "{two_err}");
    assert!(two_err.contains("fly at least 4 turns"), "{two_err}");
    let af2 = windhover::airframe::Airframe::from_str(std::path::Path::new("two.toml"), &two).unwrap();
    let d2 = af2.drag.unwrap();
    assert!(d2.harmonics.is_empty() && d2.tilt_coeff == 0.0, "{two}");
    assert!(d2.model_sd_mps > 0.0 && d2.model_sd_mps < 0.5, "{two}");
    // A wind none of the calibration turns saw.
    let (r, _, (ts, tf)) = fly(&calibrated, 7.5, 45.0, 900, 16);
    let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
    eprintln!("calibrated: {s:.2} m/s from {f:.1}; truth {ts:.2} from {tf:.1}");
    assert!((s - ts).abs() < 0.3, "{s} vs {ts}");
    assert!(angle_diff(f, tf).abs() < 5.0, "{f} vs {tf}");
    // And the guess it started from would have been far off.
    let (rg, _, _) = fly(&guess, 7.5, 45.0, 900, 16);
    assert!(
        (rg.speed_mps.unwrap() - ts).abs() > 1.0,
        "the test would pass without calibrating"
    );
}

#[test]
fn calibrate_refuses_a_turn_without_a_reference_row() {
    let dir = temp_dir("calibrate-missing");
    let air = dir.join("a.toml");
    std::fs::write(&air, UNCALIBRATED).unwrap();
    std::fs::write(dir.join("ref.csv"), "file,speed_mps,from_deg\nother.csv,3,10\n").unwrap();
    std::fs::write(
        dir.join("t.csv"),
        "t_s,heading_deg,roll_deg,pitch_deg,p1,p2,p3,p4\n0,0,1,1,1,1,1,1\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["calibrate", "--airframe"])
        .arg(&air)
        .arg("--reference")
        .arg(dir.join("ref.csv"))
        .arg(dir.join("t.csv"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no row for t.csv"));
}
