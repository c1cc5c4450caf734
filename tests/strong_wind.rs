//! Strong wind: ArduCopter and PX4 hold a steady heading offset
//! from the yaw target that grows with the wind (the simulator reproduces
//! it: `sitl/tests/physics.rs`), and gusts push the vehicle off its point
//! for a while. Neither is a reason to throw a point away: the estimator
//! uses the measured heading, and the dwell waits for the vehicle to come
//! back. In memory on simulated time, then the binary over a real socket.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover::point::Record;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

const AIRFRAME: &str = include_str!("../config/airframes/sitl-quad.toml");

fn strong(flavour: Flavour, speed: f64, from: f64, turbulence: f64, seed: u64) -> Scenario {
    let mut s = Scenario::default();
    s.autopilot.flavour = flavour;
    s.wind.speed_mps = speed;
    s.wind.from_deg = from;
    s.wind.turbulence_sd_mps = turbulence;
    s.run.seed = seed;
    s
}

/// The default manoeuvre (heading_tolerance_deg 2, step_timeout_s 15) as
/// `config/ardupilot.toml` flies it.
fn config_text() -> String {
    daemon_text(
        "udpout:127.0.0.1:14550",
        16,
        "/nonexistent/never-written.jsonl",
        "",
    )
}

fn fly(flavour: Flavour, speed: f64, from: f64, turbulence: f64, seed: u64) -> (Pair, Record) {
    let cfg = daemon_config(&config_text(), AIRFRAME);
    let mut pair = Pair::new(
        &cfg,
        RunMode::MeasureOnce,
        strong(flavour, speed, from, turbulence, seed),
    );
    assert!(
        pair.run_until(400.0, |p| !p.records.is_empty()),
        "no record after 400 s simulated"
    );
    let r = pair.records[0].0.clone();
    (pair, r)
}

fn check(pair: &Pair, r: &Record, what: &str) {
    check_within(pair, r, what, 0.3);
}

fn check_within(pair: &Pair, r: &Record, what: &str, speed_tol: f64) {
    assert_eq!(r.status, windhover::point::Status::Ok, "{what}: {r:?}");
    assert_eq!(r.steps.len(), 16, "{what}");
    let t_end = r.vehicle_time_s;
    let (n, e) = pair.mean_true_wind(t_end - r.duration_s, t_end);
    let (ts, tf) = speed_from(n, e);
    let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
    eprintln!(
        "{what}: {s:.2} m/s from {f:.1} (truth {ts:.2} from {tf:.1}), {:.1} s",
        r.duration_s
    );
    assert!((s - ts).abs() <= speed_tol, "{what}: speed {s} vs truth {ts}");
    assert!(
        angle_diff(f, tf).abs() <= 5.0,
        "{what}: direction {f} vs truth {tf}"
    );
    // The offset is recorded per step.
    assert_eq!(r.heading_offsets_deg.len(), 16, "{what}");
    let offs: Vec<f64> = r.heading_offsets_deg.iter().map(|o| o.unwrap()).collect();
    let worst = offs.iter().fold(0.0_f64, |a, o| a.max(o.abs()));
    eprintln!("{what}: heading offsets {offs:.1?}, worst {worst:.1} deg");
}

/// Status texts the daemon sent.
fn texts(pair: &Pair) -> Vec<String> {
    use mavlink::dialects::ardupilotmega::MavMessage;
    pair.sent
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect()
}

/// 11 m/s from 225: at the first heading (0) the wind is 45 deg off the
/// nose, where the windage yaw moment is largest, and the autopilot holds
/// the heading 3-4 deg (ArduPilot) / 2.5-3 deg (PX4) short of the target.
/// A step waits only for the heading to stop within heading_bound_deg: a
/// rule that asked for the heading within 2 deg of the target would abort
/// the ArduPilot point at the fifth step (heading 90, where the offset is
/// largest again).
#[test]
fn a_steady_heading_offset_in_11_mps_does_not_abort_the_point() {
    for (flavour, seed) in [(Flavour::Ardupilot, 41), (Flavour::Px4, 42)] {
        let (pair, r) = fly(flavour, 11.0, 225.0, 0.3, seed);
        check(&pair, &r, &format!("{flavour:?}"));
        let worst = r
            .heading_offsets_deg
            .iter()
            .fold(0.0_f64, |a, o| a.max(o.unwrap().abs()));
        assert!(worst > 2.0 && worst < 6.0, "{flavour:?}: worst offset {worst}");
    }
}

/// The `windhover measure` binary against the simulator over loopback UDP,
/// simulated time at 15x: (exit code, the record, stderr).
fn measure_over_udp(sim: &SimServer, dir: &std::path::Path) -> (Option<i32>, Option<Record>, String) {
    let cfg = write_daemon_config(dir, &format!("udpout:{}", sim.addr), 16, "");
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["measure", "--config"]).arg(&cfg);
    let (code, out, err) = run_with_limit(cmd, std::time::Duration::from_secs(150));
    (code, serde_json::from_str(out.trim()).ok(), err)
}

/// Strong wind's acceptance bound: 16 steps in 10-12 m/s over a real socket
/// end `ok` within 0.3 m/s and 5 deg of the truth, for both flavours.
#[test]
fn strong_wind_over_udp_both_flavours() {
    for (flavour, speed, from, seed) in [
        (Flavour::Ardupilot, 11.5, 200.0, 61),
        (Flavour::Px4, 11.0, 315.0, 62),
        (Flavour::Ardupilot, 10.0, 60.0, 63),
    ] {
        let what = format!("{flavour:?} {speed} m/s from {from}");
        let dir = temp_dir(&format!("strong-{seed}"));
        let mut s = strong(flavour, speed, from, 0.3, seed);
        s.run.speedup = 15.0;
        let sim = SimServer::start(s, "udpin:127.0.0.1:0", &dir);
        let (code, r, err) = measure_over_udp(&sim, &dir);
        let r = r.unwrap_or_else(|| panic!("{what}: no record; stderr:\n{err}"));
        assert_eq!(code, Some(0), "{what}: {}\nstderr:\n{err}", r.status);
        assert_eq!(r.status, windhover::point::Status::Ok, "{what}");
        assert_eq!(r.steps.len(), 16, "{what}");
        let (ts, tf) = sim.mean_truth(r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
        let (sp, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
        let worst = r
            .heading_offsets_deg
            .iter()
            .fold(0.0_f64, |a, o| a.max(o.unwrap_or(0.0).abs()));
        eprintln!(
            "{what}: {sp:.2} m/s from {f:.1} (truth {ts:.2} from {tf:.1}), {:.1} s, worst heading offset {worst:.1} deg",
            r.duration_s
        );
        assert!((sp - ts).abs() <= 0.3, "{what}: speed {sp} vs truth {ts}");
        assert!(
            angle_diff(f, tf).abs() <= 5.0,
            "{what}: direction {f} vs truth {tf}"
        );
        assert!(
            worst > 1.5,
            "{what}: the steady heading offset did not show ({worst})"
        );
    }
}

/// 11.5 m/s, turbulence 0.8 m/s and a 1 - cos gust of 9 m/s more over 6 s:
/// the gust carries the vehicle past max_drift_m (8) until the autopilot
/// brings it back. The step pauses rather than aborting the point (which
/// would end `aborted: drifted 8.1 m > max_drift_m`), and the point still
/// measures the wind.
#[test]
fn a_gust_that_pushes_the_vehicle_off_pauses_the_step() {
    for (flavour, seed, gust) in [(Flavour::Ardupilot, 71, 11.0), (Flavour::Px4, 72, 14.0)] {
        // Gusts to 22-25 m/s lean the vehicle past the default 30 deg tilt
        // limit, which is right; a vehicle flown in such wind has it raised.
        let text = config_text() + "[safety]\nmax_tilt_deg = 40.0\n";
        let cfg = daemon_config(&text, AIRFRAME);
        let mut s = strong(flavour, 11.5, 250.0, 0.8, seed);
        s.wind.gusts = vec![windhover_sitl::scenario::Gust {
            at_s: 30.0,
            duration_s: 6.0,
            speed_mps: gust,
            from_deg: None,
        }];
        let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, s);
        assert!(pair.run_until(400.0, |p| !p.records.is_empty()));
        let r = pair.records[0].0.clone();
        let t = texts(&pair);
        eprintln!("{flavour:?}: {} {t:?}", r.status);
        // The paused step skipped the gust, so the speed is checked against
        // the mean true wind outside it (the whole turn's mean, gust
        // included, is 0.7 m/s higher).
        let t_end = r.vehicle_time_s;
        let t0 = t_end - r.duration_s;
        let (n1, e1) = pair.mean_true_wind(t0, 30.0);
        let (n2, e2) = pair.mean_true_wind(36.0, t_end);
        let (w1, w2) = (30.0 - t0, t_end - 36.0);
        let (ts, _) = speed_from((n1 * w1 + n2 * w2) / (w1 + w2), (e1 * w1 + e2 * w2) / (w1 + w2));
        let s = r.speed_mps.unwrap();
        eprintln!("{flavour:?} gust: {s:.2} m/s, truth outside the gust {ts:.2}");
        assert!((s - ts).abs() <= 0.4, "{flavour:?} gust: {s} vs {ts}");
        check_within(&pair, &r, &format!("{flavour:?} gust"), 1.0);
        assert!(t.iter().any(|t| t.contains("pausing")), "{flavour:?}: {t:?}");
        assert!(t.iter().any(|t| t.contains("resuming")), "{flavour:?}: {t:?}");
    }
}
