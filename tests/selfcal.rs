//! Self-calibration, the method: the daemon flies its own pattern (legs at
//! known ground velocities, `RunMode::SelfCalibrateOnce`) against the
//! simulator in memory, the fit finds wind and drag from the segments it
//! recorded, then turns in other winds are measured with the result.
//!
//! The daemon reads only what the autopilot reports, never the simulator's
//! parameters; the truth is for judging.

mod common;

use std::time::Duration;

use common::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use windhover::airframe::Airframe;
use windhover::config::DaemonConfig;
use windhover::daemon::{Core, RunMode};
use windhover::manoeuvre::Status;
use windhover::pattern::PatternData;
use windhover::samples::StepSample;
use windhover::selfcal::{self_calibrate, SelfCalError, SelfCalSpec};
use windhover_sitl::{Scenario, Sim};

const GUESS: &str = include_str!("../config/airframes/x500-ardupilot-uncalibrated.toml");
const ZOO_X500: &str = include_str!("../sitl/scenarios/zoo/x500-ardupilot.toml");

/// Simulated time a pattern must finish in, s: its legs keep to 180 s,
/// and taking control before them and the return after take a few more.
const PATTERN_LIMIT_S: f64 = 300.0;

fn zoo(speed: f64, from: f64, seed: u64) -> Scenario {
    let mut s = Scenario::from_toml_str(ZOO_X500, "x500-ardupilot.toml").unwrap();
    s.wind.speed_mps = speed;
    s.wind.from_deg = from;
    s.wind.turbulence_sd_mps = 0.3;
    s.run.seed = seed;
    s
}

fn guess() -> Airframe {
    Airframe::from_str(std::path::Path::new("guess.toml"), GUESS).unwrap()
}

/// The daemon config the patterns are flown with: the uncalibrated guess,
/// and the nose spinning through the pattern (`[calibration] spin`, the
/// default) or held at each leg's own heading. Everything else is the
/// daemon's default pattern.
fn pattern_config(spin: bool) -> DaemonConfig {
    daemon_config(
        &format!("{}[calibration]\nspin = {spin}\n", base_config(16)),
        GUESS,
    )
}

/// The daemon flies its pattern in `scenario` and completes it: what it
/// recorded, and the mean true wind (north, east: where the air goes)
/// from taking control to handing back.
fn fly(spin: bool, scenario: Scenario) -> (PatternData, (f64, f64)) {
    let mut pair = Pair::new(&pattern_config(spin), RunMode::SelfCalibrateOnce, scenario);
    assert!(
        pair.run_until(PATTERN_LIMIT_S, |p| !p.calibrations.is_empty()),
        "{:?}",
        pair.status_texts()
    );
    let c = pair.calibrations.remove(0);
    assert_eq!(c.pattern.status, Status::Ok, "{:?}", c.pattern.status);
    let wind = pair.mean_true_wind(
        c.pattern.started_ms as f64 / 1000.0,
        c.pattern.ended_ms as f64 / 1000.0,
    );
    (c.pattern, wind)
}

/// Wall-clock origin of the tlog's timestamps (2026-06-01).
const EPOCH_US: u64 = 1_780_315_200_000_000;

/// One .tlog frame: 8-byte big-endian microseconds, then the MAVLink frame.
fn push_frame(out: &mut Vec<u8>, t_s: f64, header: MavHeader, msg: &MavMessage) {
    let us = EPOCH_US + (t_s * 1e6).round() as u64;
    out.extend_from_slice(&us.to_be_bytes());
    mavlink::write_v2_msg(out, header, msg).unwrap();
}

/// [`fly`], with every frame on the link both ways written to a tlog, as a
/// ground station on the link records it (`Pair` keeps neither the
/// autopilot's headers nor one timeline of both directions, so the core
/// and the simulator are coupled here as `Pair` couples them): what the
/// daemon recorded, and the tlog from the start until it handed back.
fn fly_logged(spin: bool, scenario: Scenario) -> (PatternData, Vec<u8>) {
    let mut core = Core::new(&pattern_config(spin), RunMode::SelfCalibrateOnce);
    let mut sim = Sim::new(scenario).unwrap_or_else(|e| panic!("{e}"));
    let mut tlog = Vec::new();
    let mut next_tick = 0.0;
    while sim.time_s() < PATTERN_LIMIT_S {
        sim.step(0.01);
        let t = sim.time_s();
        let now = Duration::from_secs_f64(t);
        while let Some((h, m)) = sim.poll_outgoing() {
            push_frame(&mut tlog, t, h, &m);
            core.handle_message(now, h, m);
        }
        if t >= next_tick {
            core.handle_tick(now);
            next_tick += 1.0;
        }
        let header = core.header();
        while let Some(m) = core.poll_transmit() {
            push_frame(&mut tlog, t, header, &m);
            sim.handle_message(header, m);
        }
        if let Some(c) = core.poll_calibration() {
            assert_eq!(c.pattern.status, Status::Ok, "{:?}", c.pattern.status);
            return (c.pattern, tlog);
        }
    }
    panic!("no pattern finished in {PATTERN_LIMIT_S} s");
}

/// A segment's ground speed, m/s (NaN without a ground velocity).
fn ground_speed(s: &StepSample) -> f64 {
    s.vn_mps.unwrap_or(f64::NAN).hypot(s.ve_mps.unwrap_or(f64::NAN))
}

#[test]
fn the_pattern_finds_the_wind_and_a_drag_model_that_measures_other_winds() {
    pattern_finds_the_wind_and_the_drag(false);
}

#[test]
fn a_spinning_pattern_finds_the_wind_and_a_drag_model_that_measures_other_winds() {
    pattern_finds_the_wind_and_the_drag(true);
}

/// The pattern flown with its legs' headings or spinning; the fit; turns
/// in other winds measured with the result.
fn pattern_finds_the_wind_and_the_drag(spin: bool) {
    let (pattern, (wn, we)) = fly(spin, zoo(6.0, 240.0, 5));
    let segs = &pattern.segments;
    // Spinning, every leg is averaged over a turn, and the fit then has no
    // flow angle to give harmonics to.
    assert_eq!(segs.len(), pattern.legs_planned);
    assert!(segs.iter().all(|s| s.is_turned() == spin));
    let af = guess();
    let cal = self_calibrate(&af, segs, &SelfCalSpec::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cal.drag.harmonics.is_empty(), spin);
    let (ts, tf) = speed_from(wn, we);
    eprintln!(
        "self-calibration: wind {:.2} m/s from {:.1} (truth {ts:.2} from {tf:.1}); CdA {:.4} +- {:.4}, k {:.3} +- {:.3}, heading bias {:?}; normalised RMS {:.2}; leave-one-out {:.3} m/s; {} segments at {:?} m/s, {:.0} s",
        cal.wind_speed_mps,
        cal.wind_from_deg,
        cal.cd_area.value,
        cal.cd_area.se,
        cal.linear.value,
        cal.linear.se,
        cal.heading_bias_deg,
        cal.normalised_rms,
        windhover::selfcal::rms(&cal.leave_one_out),
        cal.segments,
        pattern.speeds_mps,
        (pattern.ended_ms - pattern.started_ms) as f64 / 1000.0,
    );
    // The wind within what the fit says it knows (3 standard errors of
    // its components; 0.2-0.3 m/s each in light turbulence).
    let se = cal.wind_n.se.hypot(cal.wind_e.se);
    eprintln!("wind standard error {se:.2} m/s");
    assert!(se < 0.5, "{se}");
    assert!(
        (cal.wind_speed_mps - ts).abs() < 3.0 * se,
        "wind speed {} vs {ts} (se {se:.2})",
        cal.wind_speed_mps
    );
    assert!(
        angle_diff(cal.wind_from_deg, tf).abs() < 5.0,
        "wind from {} vs {tf}",
        cal.wind_from_deg
    );
    // The standard errors are the fit's, not decoration.
    assert!(cal.cd_area.se > 0.0 && cal.cd_area.se < 0.3 * cal.cd_area.value);

    // Now measure 16-step turns in other winds with the self-calibrated airframe.
    let text = windhover::calibrate::airframe_toml_with(GUESS, &cal.drag).unwrap();
    let cfg = daemon_config(&base_config(16), &text);
    for (speed, from, seed) in [(3.0, 30.0, 11), (9.0, 120.0, 12)] {
        let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, zoo(speed, from, seed));
        assert!(pair.run_until(300.0, |p| !p.records.is_empty()));
        let r = &pair.records[0].0;
        let t = r.vehicle_time_s;
        let (n, e) = pair.mean_true_wind(t - r.duration_s, t);
        let (ts, tf) = speed_from(n, e);
        let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
        let se = r.speed_se_mps.unwrap();
        eprintln!("measured with it: {s:.2} m/s from {f:.1} +- {se:.2} (truth {ts:.2} from {tf:.1})");
        // The self-calibration's own uncertainty is in the point's
        // speed_se_mps (model_sd_mps): the error stays within 3 of them,
        // and far inside the uncalibrated guess's 1-2 m/s.
        assert!(
            (s - ts).abs() < 3.0 * se && (s - ts).abs() < 0.7,
            "{s} vs {ts} (se {se:.2})"
        );
        assert!(angle_diff(f, tf).abs() < 5.0, "{f} vs {tf}");
    }
}

#[test]
fn a_compass_bias_is_found_by_the_pattern() {
    let mut s = zoo(6.0, 240.0, 6);
    s.sensors.heading_error_deg = 5.0;
    let (pattern, _) = fly(false, s);
    let cal = self_calibrate(&guess(), &pattern.segments, &SelfCalSpec::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let b = cal.heading_bias_deg.expect("fitted");
    eprintln!(
        "heading bias {:.2} +- {:.2} deg (simulated compass error 5 deg)",
        b.value, b.se
    );
    // The simulator's reported heading is the true one plus the error, so
    // true minus reported is -5 deg: within two of the standard errors the
    // fit reports, and those small enough to correct a compass with.
    assert!((b.value + 5.0).abs() <= 2.0 * b.se, "{b:?}");
    assert!(b.se < 2.5, "{b:?}");
    // Legs referred through the gyros carry their integration error too:
    // the same value, a wider standard error.
    let mut referred = cal.clone();
    windhover::selfcal::fold_referral(&mut referred);
    let r = referred.heading_bias_deg.unwrap();
    assert_eq!(r.value, b.value);
    assert!(
        (r.se - b.se.hypot(windhover::yaw_track::REFERRAL_SD_DEG)).abs() < 1e-12,
        "{r:?}"
    );

    // Later points, with the same compass: the airframe carries the
    // correction, and the direction error falls.
    let with = windhover::selfcal::airframe_toml(GUESS, &cal).unwrap();
    assert!(with.contains("heading_correction_deg"), "{with}");
    let without = windhover::calibrate::airframe_toml_with(GUESS, &cal.drag).unwrap();
    let error = |airframe: &str| {
        let mut s = zoo(7.0, 150.0, 16);
        s.sensors.heading_error_deg = 5.0;
        let cfg = daemon_config(&base_config(16), airframe);
        let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, s);
        assert!(pair.run_until(300.0, |p| !p.records.is_empty()));
        let r = &pair.records[0].0;
        let t = r.vehicle_time_s;
        let (n, e) = pair.mean_true_wind(t - r.duration_s, t);
        angle_diff(r.from_deg.unwrap(), speed_from(n, e).1)
    };
    let (corrected, raw) = (error(&with), error(&without));
    eprintln!("direction error with the correction {corrected:+.1} deg, without {raw:+.1} deg");
    assert!(
        raw.abs() > 3.0,
        "the compass error shows without the correction: {raw}"
    );
    assert!(corrected.abs() < raw.abs() - 1.5, "{corrected} vs {raw}");
}

#[test]
fn a_hover_alone_is_refused() {
    let (pattern, _) = fly(false, zoo(6.0, 240.0, 7));
    // The pattern's hovers, at its start and its end: the legs at no
    // ground speed (its other legs fly 2.5 m/s or faster).
    let hovers: Vec<StepSample> = pattern
        .segments
        .iter()
        .filter(|s| ground_speed(s) < 0.5)
        .cloned()
        .collect();
    assert_eq!(hovers.len(), 2, "{:?}", pattern.segments);
    // The fit counts its segments before it judges their spread, and two
    // are too few for that: taken six times each, they stand for a long
    // hover averaged in as many segments as the pattern's other legs.
    let long: Vec<StepSample> = hovers.iter().cycle().take(12).cloned().collect();
    let e = self_calibrate(&guess(), &long, &SelfCalSpec::default()).unwrap_err();
    assert!(matches!(e, SelfCalError::NotSpread { .. }), "{e}");
    let e = self_calibrate(&guess(), &hovers, &SelfCalSpec::default()).unwrap_err();
    assert!(matches!(e, SelfCalError::TooFewSegments { .. }), "{e}");
}

#[test]
fn autopilot_parameters_follow_the_conversion() {
    let af = config_airframe("x500-ardupilot.toml");
    let d = af.drag.clone().unwrap();
    let text = windhover::selfcal::autopilot_params(af.mass_kg, &d);
    let value = |name: &str| -> f64 {
        text.lines()
            .find_map(|l| l.strip_prefix(name).map(|v| v.trim().parse::<f64>().unwrap()))
            .unwrap_or_else(|| panic!("{name} missing:\n{text}"))
    };
    // CdA = m / B, k = m * mu.
    assert!((af.mass_kg / value("EK3_DRAG_BCOEF_X ") - d.cd_area_at(0.0)).abs() < 1e-3);
    assert!((af.mass_kg * value("EKF2_MCOEF ") - d.linear_coeff).abs() < 2e-3);
    assert_eq!(value("EK3_DRAG_BCOEF_Y "), value("EKF2_BCOEF_Y "));
}

#[test]
fn calibrate_self_on_the_command_line_writes_the_airframe_and_the_autopilot_parameters() {
    let (pattern, _) = fly(false, zoo(6.0, 240.0, 8));
    let segs = pattern.segments;
    let dir = temp_dir("selfcal-cli");
    let csv = dir.join("pattern.csv");
    std::fs::write(&csv, windhover::samples::to_csv(&segs)).unwrap();
    let params = dir.join("drag.param");
    let (ok, toml, stderr) =
        calibrate_self(&dir, &["--params".as_ref(), params.as_os_str(), csv.as_os_str()]);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("wind during the pattern"), "{stderr}");
    assert!(stderr.contains("leave-one-out"), "{stderr}");
    let af =
        Airframe::from_str(std::path::Path::new("out.toml"), &toml).unwrap_or_else(|e| panic!("{e}\n{toml}"));
    let drag = af.drag.unwrap();
    assert!(drag.model_sd_mps > 0.0);
    // The tilt term is chosen by the legs (quadratic plus linear, or the
    // cross-flow value) from the table printed, and written as chosen, so
    // a measurement reads the drag the fit found.
    assert!(stderr.contains("candidate model"), "{stderr}");
    assert!(stderr.contains("leave-one-leg-out"), "{stderr}");
    let chosen = stderr
        .lines()
        .find(|l| l.ends_with("<- chosen"))
        .unwrap_or_else(|| panic!("{stderr}"));
    if chosen.starts_with("+ cross-flow tilt (-1)") {
        assert_eq!(drag.tilt_coeff, windhover::airframe::CROSS_FLOW_TILT_COEFF);
        assert!(toml.contains("tilt_coeff = -1.0"), "{toml}");
    } else {
        assert!(chosen.starts_with("quadratic + linear"), "{chosen}");
        assert_eq!(drag.tilt_coeff, 0.0);
        assert!(!toml.contains("tilt_coeff"), "{toml}");
    }
    let p = std::fs::read_to_string(&params).unwrap();
    for name in [
        "EK3_DRAG_BCOEF_X",
        "EK3_DRAG_BCOEF_Y",
        "EK3_DRAG_MCOEF",
        "EKF2_BCOEF_X",
        "EKF2_BCOEF_Y",
        "EKF2_MCOEF",
    ] {
        assert!(p.lines().any(|l| l.starts_with(name)), "{name} missing:\n{p}");
    }
    // A hover alone is refused with the reason, not a number.
    std::fs::write(&csv, windhover::samples::to_csv(&segs[..1])).unwrap();
    let (ok, _, stderr) = calibrate_self(&dir, &[csv.as_os_str()]);
    assert!(!ok);
    assert!(stderr.contains("usable segments"), "{stderr}");
}

#[test]
fn the_legs_of_a_logged_pattern_are_found_again_in_its_tlog() {
    legs_found_again_in_the_tlog(false);
}

#[test]
fn the_legs_of_a_logged_spinning_pattern_are_found_again_in_its_tlog() {
    legs_found_again_in_the_tlog(true);
}

/// A pattern flown (spinning or not) and logged; its legs found in the
/// tlog, turned where they were flown turned.
fn legs_found_again_in_the_tlog(spin: bool) {
    let (pattern, tlog) = fly_logged(spin, zoo(6.0, 240.0, 9));
    let flown = pattern.segments;
    let found = windhover::replay::pattern_segments(&tlog).unwrap();
    assert!(found.iter().all(|s| s.is_turned() == spin));
    eprintln!("{} legs flown, {} found in the tlog", flown.len(), found.len());
    // Every leg flown is found (legs of the same velocity back to back,
    // the two hovers, may merge), at the same ground velocity.
    assert!(
        found.len() >= flown.len() - 1 && found.len() <= flown.len(),
        "{}",
        found.len()
    );
    for f in &flown {
        let (vn, ve) = (f.vn_mps.unwrap(), f.ve_mps.unwrap());
        assert!(
            found
                .iter()
                .any(|g| (g.vn_mps.unwrap() - vn).abs() < 0.3 && (g.ve_mps.unwrap() - ve).abs() < 0.3),
            "leg at {vn:.2}, {ve:.2} not found"
        );
    }
    // And the self-calibration from the log agrees with the one from the legs.
    let a = self_calibrate(&guess(), &flown, &SelfCalSpec::default()).unwrap();
    let b = self_calibrate(&guess(), &found, &SelfCalSpec::default()).unwrap();
    eprintln!(
        "wind from the legs {:.2} from {:.1}, from the tlog {:.2} from {:.1}",
        a.wind_speed_mps, a.wind_from_deg, b.wind_speed_mps, b.wind_from_deg
    );
    assert!((a.wind_speed_mps - b.wind_speed_mps).abs() < 0.3);
    assert!(angle_diff(a.wind_from_deg, b.wind_from_deg).abs() < 3.0);

    // The same from the command line, given the tlog itself.
    let dir = temp_dir("selfcal-tlog");
    let path = dir.join("pattern.tlog");
    std::fs::write(&path, &tlog).unwrap();
    let (ok, _, stderr) = calibrate_self(&dir, &[path.as_os_str()]);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("14 steady legs"), "{stderr}");
}

/// `windhover calibrate --self --airframe <the guess, written to dir> ARGS`:
/// (success, stdout, stderr).
fn calibrate_self(dir: &std::path::Path, args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let guess = dir.join("guess.toml");
    std::fs::write(&guess, GUESS).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["calibrate", "--self", "--airframe"])
        .arg(&guess)
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A gust per leg in the fit (`SelfCalSpec::gust_sd_mps`): in light
/// turbulence the fast legs are the noisy ones, and weighing them less
/// brings the fitted drag closer to the anemometer-calibrated airframe's
/// (the accuracy bench shows the same on the points measured with it).
/// The same four patterns, fitted both ways.
#[test]
fn gusts_in_the_fit_bring_the_drag_closer_to_the_anemometer_calibration() {
    let reference = config_airframe("x500-ardupilot.toml");
    let d = reference.drag.clone().expect("a calibrated drag");
    let drag = |cda: f64, k: f64, v: f64| 0.5 * 1.2 * cda * v * v + k * v;
    let mut err = [0.0_f64; 2];
    for (speed, from, seed) in [
        (0.0, 0.0, 31),
        (3.0, 200.0, 32),
        (6.0, 70.0, 33),
        (9.0, 310.0, 34),
    ] {
        let (pattern, _) = fly(false, zoo(speed, from, seed));
        let segs = pattern.segments;
        for (i, gusts) in [None, SelfCalSpec::default().gust_sd_mps].into_iter().enumerate() {
            let spec = SelfCalSpec {
                gust_sd_mps: gusts,
                ..SelfCalSpec::default()
            };
            let c = self_calibrate(&guess(), &segs, &spec).unwrap_or_else(|e| panic!("{e}"));
            for v in [5.0, 10.0] {
                let want = drag(d.cd_area_m2, d.linear_coeff, v);
                let got = drag(c.drag.cd_area_m2, c.drag.linear_coeff, v);
                err[i] += ((got - want) / want).powi(2);
            }
        }
    }
    let rms = |e: f64| (e / 8.0).sqrt();
    eprintln!(
        "drag at 5 and 10 m/s against the anemometer's, RMS: {:.1} % with one wind, {:.1} % with a gust per leg",
        100.0 * rms(err[0]),
        100.0 * rms(err[1])
    );
    assert!(err[1] < err[0], "{err:?}");
}
