//! The `windhover` binary against the simulator over real loopback
//! sockets (UDP and TCP, both autopilot flavours), simulated time running
//! faster than real time.

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;
use windhover::point::Record;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

fn scenario(flavour: Flavour, speed: f64, from: f64, seed: u64) -> Scenario {
    let mut s = Scenario::default();
    s.autopilot.flavour = flavour;
    s.wind.speed_mps = speed;
    s.wind.from_deg = from;
    s.wind.turbulence_sd_mps = 0.3; // light
    s.run.seed = seed;
    s.run.speedup = 15.0;
    s
}

fn measure(dir: &std::path::Path, link: &str, steps: usize) -> (Option<i32>, String, String) {
    // Every test also records the link, as `[output] tlog` does on a vehicle.
    let cfg = write_daemon_config(dir, link, steps, "");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replace("[output]\n", "[output]\ntlog = \"link.tlog\"\n"),
    )
    .unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["measure", "--config"]).arg(&cfg);
    run_with_limit(cmd, Duration::from_secs(120))
}

/// The daemon's acceptance bound: within 0.3 m/s and 5 deg of the
/// truth in a steady 6 m/s wind with light turbulence, or within 3 of the
/// standard errors the point reports where they are wider (a 4-step
/// point on the honest simulator: 0.29 m/s RMS in the accuracy bench).
fn check_against_truth(sim: &SimServer, r: &Record) -> (f64, f64) {
    let speed_tol = r.speed_se_mps.map_or(0.3, |se| (3.0 * se).max(0.3));
    let dir_tol = r.from_se_deg.map_or(5.0, |se| (3.0 * se).max(5.0));
    check_within(sim, r, speed_tol, dir_tol)
}

fn check_within(sim: &SimServer, r: &Record, speed_tol: f64, dir_tol: f64) -> (f64, f64) {
    assert_eq!(r.status, windhover::point::Status::Ok, "{r:?}");
    let (ts, tf) = sim.mean_truth(r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
    let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
    eprintln!(
        "drag+tilt {s:.2} m/s from {f:.1}; paper {:.2} m/s from {:.1}; truth {ts:.2} from {tf:.1}",
        r.paper.speed_mps.unwrap_or(f64::NAN),
        r.paper.from_deg.unwrap_or(f64::NAN)
    );
    assert!((s - ts).abs() <= speed_tol, "speed {s} vs truth {ts}");
    assert!(angle_diff(f, tf).abs() <= dir_tol, "direction {f} vs truth {tf}");
    assert!(
        r.paper.speed_mps.is_some(),
        "the paper's answer is reported beside ours"
    );
    (ts, tf)
}

#[test]
fn sixteen_steps_ardupilot_over_udp() {
    let dir = temp_dir("ap16");
    let sim = SimServer::start(
        scenario(Flavour::Ardupilot, 6.0, 240.0, 11),
        "udpin:127.0.0.1:0",
        &dir,
    );
    let (code, out, err) = measure(&dir, &format!("udpout:{}", sim.addr), 16);
    assert_eq!(code, Some(0), "stderr:\n{err}");
    let r: Record = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(r.steps.len(), 16);
    assert_eq!(r.power_signal, windhover::point::PowerSignal::EscPower);
    check_against_truth(&sim, &r);
    // The results file has the same line, and its step CSV re-estimates offline.
    let lines = std::fs::read_to_string(dir.join("results.jsonl")).unwrap();
    let (recs, bad) = windhover::results::read_records(&lines);
    assert_eq!((recs.len(), bad), (1, 0));
    let csv = dir.join(recs[0].samples_file.as_ref().unwrap());
    let est = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["estimate", "--airframe"])
        .arg(dir.join("airframe.toml"))
        .arg(&csv)
        .output()
        .unwrap();
    assert!(est.status.success(), "{}", String::from_utf8_lossy(&est.stderr));
    let v: serde_json::Value = serde_json::from_slice(&est.stdout).unwrap();
    assert!((v["speed_mps"].as_f64().unwrap() - r.speed_mps.unwrap()).abs() < 1e-6);
    // The daemon's own tlog replays to the same point.
    let rep = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["replay", "--airframe"])
        .arg(dir.join("airframe.toml"))
        .arg("--samples-dir")
        .arg(dir.join("replayed"))
        .arg(dir.join("link.tlog"))
        .output()
        .unwrap();
    assert!(rep.status.success(), "{}", String::from_utf8_lossy(&rep.stderr));
    let lines: Vec<Record> = String::from_utf8_lossy(&rep.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert_eq!(lines[0].steps.len(), 16);
    assert!((lines[0].speed_mps.unwrap() - r.speed_mps.unwrap()).abs() < 0.3);
    assert!(angle_diff(lines[0].from_deg.unwrap(), r.from_deg.unwrap()).abs() < 5.0);
    assert!(std::path::Path::new(lines[0].samples_file.as_ref().unwrap()).exists());
}

#[test]
fn four_steps_px4_over_tcp() {
    let dir = temp_dir("px4");
    let sim = SimServer::start(scenario(Flavour::Px4, 6.0, 130.0, 12), "tcpin:127.0.0.1:0", &dir);
    let (code, out, err) = measure(&dir, &format!("tcpout:{}", sim.addr), 4);
    assert_eq!(code, Some(0), "stderr:\n{err}");
    let r: Record = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(r.steps.len(), 4);
    check_against_truth(&sim, &r);
}

#[test]
fn four_steps_ardupilot_and_sixteen_px4() {
    for (flavour, steps, seed) in [(Flavour::Ardupilot, 4, 13), (Flavour::Px4, 16, 14)] {
        let dir = temp_dir(&format!("mix{steps}"));
        let sim = SimServer::start(scenario(flavour, 6.0, 300.0, seed), "udpin:127.0.0.1:0", &dir);
        let (code, out, err) = measure(&dir, &format!("udpout:{}", sim.addr), steps);
        assert_eq!(code, Some(0), "stderr:\n{err}");
        let r: Record = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(r.steps.len(), steps);
        check_against_truth(&sim, &r);
    }
}

#[test]
fn a_three_height_profile() {
    let dir = temp_dir("profile");
    let mut s = scenario(Flavour::Ardupilot, 4.0, 200.0, 15);
    // Wind that strengthens and veers with height.
    s.wind.layers = vec![
        windhover_sitl::scenario::WindLayer {
            alt_m: 10.0,
            speed_mps: 5.0,
            from_deg: 200.0,
        },
        windhover_sitl::scenario::WindLayer {
            alt_m: 20.0,
            speed_mps: 7.0,
            from_deg: 220.0,
        },
        windhover_sitl::scenario::WindLayer {
            alt_m: 30.0,
            speed_mps: 9.0,
            from_deg: 240.0,
        },
    ];
    let sim = SimServer::start(s, "udpin:127.0.0.1:0", &dir);
    let cfg = write_daemon_config(
        &dir,
        &format!("udpout:{}", sim.addr),
        4,
        "[trigger]\non_start = true\nprofile_alts_m = [10.0, 20.0, 30.0]\n",
    );
    let child = spawn_daemon(&cfg);
    let recs = wait_for_records(&dir.join("results.jsonl"), 3, Duration::from_secs(120));
    // SIGTERM: the daemon hands back and exits 0.
    let status = terminate(child);
    assert_eq!(recs.len(), 3, "{recs:?}");
    assert!(status.success(), "exit after SIGTERM: {status:?}");
    let mut truths = Vec::new();
    for (r, alt) in recs.iter().zip([10.0, 20.0, 30.0]) {
        assert!(
            (r.alt_m_rel - alt).abs() < 1.0,
            "point at {} m, wanted {alt}",
            r.alt_m_rel
        );
        // Four-step points: the 4-step turn is allowed 1.5 times the 16-step error.
        truths.push(check_within(&sim, r, 0.45, 7.5));
    }
    assert!(
        truths[2].0 > truths[0].0 + 2.0,
        "the profile shows the wind growing with height"
    );
}
