//! `windhover replay --config` hands the daemon's own tlog to the
//! daemon's own core and gets the records the daemon wrote, every number
//! to 1e-9 (same samples, same code), for both autopilot flavours, 16 and
//! 4 steps, over a real socket against `windhover-sitl`.

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;
use windhover_sitl::scenario::Flavour;

/// Every number in `got` within 1e-9 (relative) of `want`'s, every other
/// value equal; `time_utc`, `samples_file` and `wind_file` aside (the wall clock and
/// the files the daemon wrote).
fn same(got: &serde_json::Value, want: &serde_json::Value, path: &str, diffs: &mut Vec<String>) {
    use serde_json::Value as V;
    match (got, want) {
        (V::Number(a), V::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            if (a - b).abs() > 1e-9 * b.abs().max(1.0) {
                diffs.push(format!("{path}: {a} against {b}"));
            }
        }
        (V::Object(a), V::Object(b)) => {
            for (k, bv) in b {
                if path.is_empty() && (k == "time_utc" || k == "samples_file" || k == "wind_file") {
                    continue;
                }
                match a.get(k) {
                    Some(av) => same(av, bv, &format!("{path}.{k}"), diffs),
                    None => diffs.push(format!("{path}.{k}: missing")),
                }
            }
            for k in a.keys().filter(|k| !b.contains_key(*k)) {
                diffs.push(format!("{path}.{k}: not in the daemon's record"));
            }
        }
        (V::Array(a), V::Array(b)) if a.len() == b.len() => {
            for (i, (av, bv)) in a.iter().zip(b).enumerate() {
                same(av, bv, &format!("{path}[{i}]"), diffs);
            }
        }
        (a, b) if a == b => {}
        (a, b) => diffs.push(format!("{path}: {a} against {b}")),
    }
}

fn replays_exactly(flavour: Flavour, steps: usize, name: &str) {
    let dir = temp_dir(name);
    let mut sc = light_wind(flavour, 6.0, 230.0, 13);
    sc.run.speedup = 15.0;
    let sim = SimServer::start(sc, "udpin:127.0.0.1:0", &dir);
    let cfg = write_daemon_config(
        &dir,
        &format!("udpout:{}", sim.addr),
        steps,
        "tlog = \"link.tlog\"",
    );
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["measure", "--config"]).arg(&cfg);
    let (code, _, err) = run_with_limit(cmd, Duration::from_secs(120));
    assert_eq!(code, Some(0), "{err}");
    let written = std::fs::read_to_string(dir.join("results.jsonl")).unwrap();
    let want: Vec<serde_json::Value> = written
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(want.len(), 1, "{written}");
    assert_eq!(want[0]["status"], "ok");

    let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["replay", "--config"])
        .arg(&cfg)
        .arg(dir.join("link.tlog"));
    let (code, out, err) = run_with_limit(cmd, Duration::from_secs(60));
    assert_eq!(code, Some(0), "{err}");
    let got: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(got.len(), 1, "{out}");
    let mut diffs = Vec::new();
    same(&got[0], &want[0], "", &mut diffs);
    assert!(diffs.is_empty(), "{flavour:?} {steps} steps: {diffs:#?}");
    // Not vacuous: the record has its steps and its wind.
    assert_eq!(got[0]["steps"].as_array().map(Vec::len), Some(steps));
    assert!(got[0]["speed_mps"].as_f64().unwrap() > 3.0);
}

#[test]
fn ardupilot_sixteen_steps_replay_to_the_daemon_s_numbers() {
    replays_exactly(Flavour::Ardupilot, 16, "rerun-ap16");
}

#[test]
fn ardupilot_four_steps_replay_to_the_daemon_s_numbers() {
    replays_exactly(Flavour::Ardupilot, 4, "rerun-ap4");
}

#[test]
fn px4_sixteen_steps_replay_to_the_daemon_s_numbers() {
    replays_exactly(Flavour::Px4, 16, "rerun-px16");
}

#[test]
fn px4_four_steps_replay_to_the_daemon_s_numbers() {
    replays_exactly(Flavour::Px4, 4, "rerun-px4");
}
