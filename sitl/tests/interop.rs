//! Our frames decoded by an independent MAVLink implementation (pymavlink),
//! unsigned and signed. Skips with a message when pymavlink is missing,
//! unless WINDHOVER_REQUIRE_PYMAVLINK=1 (as CI sets).

use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkVersion, SigningConfig, SigningData};
use windhover_sitl::{Scenario, Sim};

const SCRIPT: &str = r#"
import collections, json, os, sys
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as apm
mav = apm.MAVLink(None)
mav.robust_parsing = True
if len(sys.argv) > 2:
    mav.signing.secret_key = bytes.fromhex(sys.argv[2])
    mav.signing.allow_unsigned_callback = lambda *_: False
data = open(sys.argv[1], "rb").read()
msgs = mav.parse_buffer(data) or []
last = {}
for m in msgs:
    last[m.get_type()] = m.to_dict()
print(json.dumps({
    "counts": collections.Counter(m.get_type() for m in msgs),
    "last": last,
    "bad_signatures": mav.signing.badsig_count if len(sys.argv) > 2 else 0,
    "good_signatures": mav.signing.goodsig_count if len(sys.argv) > 2 else 0,
}, default=str))
"#;

fn python_has_pymavlink() -> bool {
    std::process::Command::new("python3")
        .args(["-c", "import pymavlink"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// Ten simulated seconds of every stream we have, encoded.
fn capture(signing: Option<&SigningData>) -> Vec<u8> {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    let gcs = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    for id in [30.0, 36.0, 11030.0, 168.0] {
        sim.handle_message(
            gcs,
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                param1: id,
                param2: 100_000.0,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
        );
    }
    let mut bytes = Vec::new();
    for _ in 0..1000 {
        sim.step(0.01);
        while let Some((h, m)) = sim.poll_outgoing() {
            mavlink::write_versioned_msg_signed(&mut bytes, MavlinkVersion::V2, h, &m, signing).unwrap();
        }
    }
    bytes
}

fn decode_with_pymavlink(bytes: &[u8], key_hex: Option<&str>) -> Option<serde_json::Value> {
    if !python_has_pymavlink() {
        assert!(
            std::env::var("WINDHOVER_REQUIRE_PYMAVLINK").is_err(),
            "pymavlink is required (WINDHOVER_REQUIRE_PYMAVLINK is set) but not importable"
        );
        eprintln!("skipping: python3 with pymavlink not found");
        return None;
    }
    let dir = std::env::temp_dir().join(format!(
        "windhover-sitl-interop-{}-{}",
        std::process::id(),
        key_hex.is_some()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("capture.bin");
    std::fs::write(&path, bytes).unwrap();
    let mut cmd = std::process::Command::new("python3");
    cmd.args(["-c", SCRIPT, path.to_str().unwrap()]);
    if let Some(k) = key_hex {
        cmd.arg(k);
    }
    let out = cmd.output().unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert!(
        out.status.success(),
        "pymavlink failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

#[test]
fn pymavlink_decodes_everything_we_send() {
    let bytes = capture(None);
    let Some(v) = decode_with_pymavlink(&bytes, None) else {
        return;
    };
    let counts = &v["counts"];
    assert!(counts.get("BAD_DATA").is_none(), "undecodable bytes: {counts}");
    for (t, at_least) in [
        ("HEARTBEAT", 9),
        ("ATTITUDE", 95),
        ("ESC_TELEMETRY_1_TO_4", 95),
        ("SERVO_OUTPUT_RAW", 95),
        ("GLOBAL_POSITION_INT", 19),
        ("SCALED_PRESSURE", 9),
        ("SYS_STATUS", 9),
        ("BATTERY_STATUS", 9),
        ("EKF_STATUS_REPORT", 9),
        ("WIND", 95),
        ("STATUSTEXT", 1),
    ] {
        let n = counts[t].as_u64().unwrap_or(0);
        assert!(n >= at_least, "{t}: {n} decoded, expected at least {at_least}");
    }
    let last = &v["last"];
    assert_eq!(last["HEARTBEAT"]["custom_mode"], 4);
    assert_eq!(last["HEARTBEAT"]["autopilot"], 3);
    let rpm = last["ESC_TELEMETRY_1_TO_4"]["rpm"].as_array().unwrap();
    assert!(rpm.iter().all(|r| r.as_u64().unwrap() > 3000), "{rpm:?}");
    let p = last["SCALED_PRESSURE"]["press_abs"].as_f64().unwrap();
    assert!((990.0..1010.0).contains(&p), "press_abs {p} hPa at 140 m");
    let temp = last["SCALED_PRESSURE"]["temperature"].as_i64().unwrap();
    assert!((2300..2500).contains(&temp), "board temperature {temp} cdegC");
}

#[test]
fn pymavlink_verifies_our_signatures() {
    let key = [0x5au8; 32];
    let signing = SigningData::from_config(SigningConfig::new(key, 0, true, false));
    let bytes = capture(Some(&signing));
    let Some(v) = decode_with_pymavlink(&bytes, Some(&"5a".repeat(32))) else {
        return;
    };
    assert_eq!(v["bad_signatures"], 0);
    assert!(
        v["good_signatures"].as_u64().unwrap() > 500,
        "{}",
        v["good_signatures"]
    );
    let Some(v) = decode_with_pymavlink(&bytes, Some(&"00".repeat(32))) else {
        return;
    };
    assert_eq!(v["good_signatures"], 0, "a wrong key must not verify");
}
