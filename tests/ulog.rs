//! PX4 ULog files. The fixture `tests/data/px4-sih-16step.ulg`
//! was written by real PX4 SIH (bfb48ad17e) while windhover measured one
//! 16-step point in 6 m/s from 240 deg (EKF2 estimating wind from its drag
//! model), cut to that point and thinned to 10 Hz per topic with
//! `ulog::excerpt` (every message kept byte for byte);
//! `px4-sih-16step.expected.json` is the daemon's own record of it. Both
//! made by `cargo test --test firmware -- --ignored record_ulog_fixture`.

mod common;

use std::process::Command;

use proptest::prelude::*;
use windhover::airframe::Airframe;
use windhover::estimator::Options;
use windhover::replay::{replay, LogFormat};
use windhover::ulog::{Item, Reader};

fn data(name: &str) -> std::path::PathBuf {
    common::test_data(name)
}

fn fixture() -> Vec<u8> {
    std::fs::read(data("px4-sih-16step.ulg")).unwrap()
}

fn airframe() -> Airframe {
    common::config_airframe("px4-sih-quadx.toml")
}

#[test]
fn the_firmware_s_log_replays_as_the_daemon_measured_it() {
    // The same turn from the log's 10 Hz attitude instead of the link's
    // stream (measured: 6.188 from 230.80 against 6.013 from 231.14);
    // PX4's own wind (the `wind` topic) beside it.
    common::replays_as_the_daemon_measured_it(&common::FirmwareFixture {
        log: "px4-sih-16step.ulg",
        expected: "px4-sih-16step.expected.json",
        airframe: "px4-sih-quadx.toml",
        format: LogFormat::Ulog,
        label: "ULog (EKF2)",
        tol: (0.2, 3.0, 1.0),
        truth: (6.0, 240.0),
        autopilot_tol: (1.5, 15.0),
    });
}

/// pyulog (PX4's own Python reader) on the same file: per topic, the count
/// and the sum of some fields.
const PY_SUMS: &str = r#"
import json, sys
from pyulog import ULog
u = ULog(sys.argv[1])
want = {
    "vehicle_attitude": ["timestamp", "q[0]", "q[1]", "q[2]", "q[3]"],
    "vehicle_global_position": ["lat", "lon", "alt"],
    "vehicle_local_position": ["vx", "vy", "z"],
    "vehicle_air_data": ["baro_pressure_pa"],
    "esc_status": ["esc_count", "esc[0].esc_rpm", "esc[3].esc_voltage"],
    "actuator_outputs": ["output[0]", "output[3]"],
    "wind": ["windspeed_north", "windspeed_east"],
}
out = {}
for d in u.data_list:
    if d.name in want and d.multi_id == 0:
        out[d.name] = {"n": len(d.data["timestamp"]),
                       "sum": {f: float(sum(float(x) for x in d.data[f])) for f in want[d.name]}}
out["_strings"] = [m.message for m in u.logged_messages if "windhover" in m.message or m.message.startswith("WIND")]
print(json.dumps(out))
"#;

#[test]
fn the_reader_agrees_with_pyulog() {
    if !common::have_python_module("pyulog", "WINDHOVER_REQUIRE_PYULOG") {
        return;
    }
    let path = data("px4-sih-16step.ulg");
    let py = Command::new("python3")
        .arg("-c")
        .arg(PY_SUMS)
        .arg(&path)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let theirs: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    let bytes = fixture();
    let mut r = Reader::new(&bytes).unwrap();
    let mut counts: std::collections::BTreeMap<String, u64> = Default::default();
    let mut sums: std::collections::BTreeMap<(String, String), f64> = Default::default();
    let mut strings = Vec::new();
    while let Some(item) = r.next() {
        match item {
            Item::Data { msg_id, payload } => {
                let (name, multi) = r.subscriptions[&msg_id].clone();
                let Some(fields) = theirs.get(&name).filter(|_| multi == 0) else {
                    continue;
                };
                *counts.entry(name.clone()).or_default() += 1;
                for f in fields["sum"].as_object().unwrap().keys() {
                    let v = r
                        .locate(msg_id, f)
                        .and_then(|l| l.get(payload))
                        .unwrap_or_else(|| panic!("{name}.{f} not found"));
                    *sums.entry((name.clone(), f.clone())).or_default() += v;
                }
            }
            Item::Text { text, .. } => {
                let t = String::from_utf8_lossy(text).into_owned();
                if t.contains("windhover") || t.starts_with("WIND") {
                    strings.push(t);
                }
            }
        }
    }
    assert_eq!(counts.len(), 7, "{counts:?}");
    for (name, n) in &counts {
        assert_eq!(theirs[name]["n"].as_u64(), Some(*n), "{name}: count");
    }
    for ((name, f), s) in &sums {
        let t = theirs[name]["sum"][f].as_f64().unwrap();
        assert!(
            (s - t).abs() <= 1e-9 * t.abs().max(1.0),
            "{name}.{f}: {s} against {t}"
        );
    }
    let theirs_s: Vec<String> = serde_json::from_value(theirs["_strings"].clone()).unwrap();
    assert_eq!(strings, theirs_s);
    assert!(
        strings
            .iter()
            .any(|s| s.starts_with("windhover: turn of 16 steps")),
        "{strings:?}"
    );
}

#[test]
fn damage_is_skipped_and_counted_and_the_turn_still_found() {
    let good = fixture();
    let af = airframe();
    let opts = Options::from_airframe(&af);
    // A message's header mid-turn overwritten (its
    // size now runs past the end: the reader finds the logger's next sync
    // message), and the last message cut short.
    let mut bytes = good[..good.len() - 9].to_vec();
    let mut at = 16;
    while at < good.len() / 2 {
        at += 3 + usize::from(u16::from_le_bytes([good[at], good[at + 1]]));
    }
    bytes[at..at + 3].copy_from_slice(&[0xFF, 0xFF, b'D']);
    let out = replay(&bytes, &af, opts).unwrap_or_else(|e| panic!("{e}"));
    assert!((1..=3).contains(&out.bad_frames), "{}", out.bad_frames);
    assert_eq!(out.records.len(), 1);
    assert_eq!(out.records[0].status, windhover::point::Status::Ok);
    for cut in [0, 1, 7, 16, 17, 19, 500, good.len() / 3, good.len() / 2] {
        let _ = replay(&good[..cut], &af, opts);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// Any bytes after the magic, or the fixture with bytes overwritten:
    /// an error or records, never a panic.
    #[test]
    fn arbitrary_bytes_never_panic(
        junk in proptest::collection::vec(any::<u8>(), 0..2000),
        at in 0usize..860_000,
    ) {
        let af = airframe();
        let opts = Options::from_airframe(&af);
        let mut b = windhover::ulog::MAGIC.to_vec();
        b.extend([1, 0, 0, 0, 0, 0, 0, 0, 0]);
        b.extend(&junk);
        let _ = replay(&b, &af, opts);
        let mut f = fixture();
        let at = at.min(f.len());
        let end = (at + junk.len()).min(f.len());
        f[at..end].copy_from_slice(&junk[..end - at]);
        let _ = replay(&f, &af, opts);
    }
}
