//! What the daemon sends, decoded by an independent MAVLink implementation
//! (pymavlink from PyPI): a UDP relay between the daemon and the simulator
//! keeps every datagram the daemon sent; pymavlink parses them and must
//! find our HEARTBEAT, WIND and WIND_COV with the values of the record.
//! Skips with a message when pymavlink is missing, unless
//! WINDHOVER_REQUIRE_PYMAVLINK=1 (as .ci/run sets).

mod common;

use std::net::UdpSocket;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::*;
use windhover::point::Record;
use windhover_sitl::Scenario;

const DECODER: &str = r#"
import json, sys
from pymavlink.dialects.v20 import ardupilotmega as apm
data = open(sys.argv[1], 'rb').read()
m = apm.MAVLink(None)
m.robust_parsing = True
out = {"heartbeat": None, "wind": [], "wind_cov": [], "statustext": [], "bad": 0}
for msg in m.parse_buffer(data) or []:
    t = msg.get_type()
    if t == 'BAD_DATA':
        out["bad"] += 1
    elif t == 'HEARTBEAT':
        out["heartbeat"] = {"type": msg.type, "autopilot": msg.autopilot, "src": [msg.get_srcSystem(), msg.get_srcComponent()]}
    elif t == 'WIND':
        out["wind"].append({"direction": msg.direction, "speed": msg.speed, "speed_z": msg.speed_z})
    elif t == 'WIND_COV':
        nan = lambda x: None if x != x else x
        out["wind_cov"].append({"wind_x": msg.wind_x, "wind_y": msg.wind_y, "var_horiz": nan(msg.var_horiz), "horiz_accuracy": msg.horiz_accuracy, "wind_alt": msg.wind_alt})
    elif t == 'STATUSTEXT':
        out["statustext"].append(msg.text)
print(json.dumps(out))
"#;

fn have_pymavlink() -> bool {
    have_python_module("pymavlink", "WINDHOVER_REQUIRE_PYMAVLINK")
}

#[test]
fn pymavlink_decodes_our_wind() {
    if !have_pymavlink() {
        return;
    }
    let dir = temp_dir("pymav");
    let mut s = Scenario::default();
    s.run.speedup = 15.0;
    s.run.seed = 21;
    let sim = SimServer::start(s, "udpin:127.0.0.1:0", &dir);

    // The relay: daemon <-> relay <-> simulator, keeping the daemon's bytes.
    let relay = UdpSocket::bind("127.0.0.1:0").unwrap();
    relay.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let relay_addr = relay.local_addr().unwrap();
    let captured = Arc::new(Mutex::new(Vec::<u8>::new()));
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (cap, stop2, sim_addr) = (captured.clone(), stop.clone(), sim.addr);
    let relay_thread = std::thread::spawn(move || {
        let mut daemon = None;
        let mut buf = [0u8; 2048];
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            let Ok((n, from)) = relay.recv_from(&mut buf) else {
                continue;
            };
            if from == sim_addr {
                if let Some(d) = daemon {
                    let _ = relay.send_to(&buf[..n], d);
                }
            } else {
                daemon = Some(from);
                cap.lock().unwrap().extend_from_slice(&buf[..n]);
                let _ = relay.send_to(&buf[..n], sim_addr);
            }
        }
    });

    let cfg = write_daemon_config(&dir, &format!("udpout:{relay_addr}"), 4, "");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["measure", "--config"]).arg(&cfg);
    let (code, out, err) = run_with_limit(cmd, Duration::from_secs(120));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    relay_thread.join().unwrap();
    assert_eq!(code, Some(0), "{err}");
    let r: Record = serde_json::from_str(out.trim()).unwrap();

    let bytes_path = dir.join("daemon-sent.bin");
    std::fs::write(&bytes_path, &*captured.lock().unwrap()).unwrap();
    let py = Command::new("python3")
        .args(["-c", DECODER])
        .arg(&bytes_path)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let v: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    eprintln!("{v}");
    assert_eq!(v["bad"], 0, "pymavlink found bad data in what we sent");
    // MAV_TYPE_ONBOARD_CONTROLLER = 18, MAV_AUTOPILOT_INVALID = 8, from component 191.
    assert_eq!(v["heartbeat"]["type"], 18);
    assert_eq!(v["heartbeat"]["autopilot"], 8);
    assert_eq!(v["heartbeat"]["src"][1], 191);
    let wind = &v["wind"][0];
    let speed = r.speed_mps.unwrap();
    let from = r.from_deg.unwrap();
    assert!((wind["speed"].as_f64().unwrap() - speed).abs() < 1e-4);
    // WIND.direction is where the wind comes from, in -180..180 as ArduPilot sends it.
    let dir_sent = wind["direction"].as_f64().unwrap();
    assert!((-180.0..=180.0).contains(&dir_sent));
    assert!(angle_diff(dir_sent, from).abs() < 1e-3);
    assert_eq!(wind["speed_z"], 0.0);
    let cov = &v["wind_cov"][0];
    assert!((cov["wind_x"].as_f64().unwrap() - r.wind_n_mps.unwrap()).abs() < 1e-4);
    assert!((cov["wind_y"].as_f64().unwrap() - r.wind_e_mps.unwrap()).abs() < 1e-4);
    // The estimate's 1-sigma, and the wind's own variability from the
    // point's turbulence.
    let accuracy = cov["horiz_accuracy"].as_f64().unwrap();
    assert!(
        (accuracy - r.var_horiz.unwrap().sqrt()).abs() < 1e-4,
        "{accuracy}"
    );
    let t = r.turbulence.as_ref().expect("the point's turbulence");
    let variability = cov["var_horiz"].as_f64().expect("a variability");
    assert!(
        (variability - (t.var_along.value + t.var_cross.value).sqrt()).abs() < 1e-4,
        "{variability}"
    );
    assert!((cov["wind_alt"].as_f64().unwrap() - r.alt_m_msl).abs() < 0.01);
    let texts: Vec<&str> = v["statustext"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t.as_str())
        .collect();
    assert!(texts.iter().any(|t| t.starts_with("WIND ")), "{texts:?}");
}

/// What MAVProxy sends for `set target_component 191` then `long
/// MAV_CMD_USER_1 P` (its cmdlong module's `command_long_send` to the
/// target system and component), sent by pymavlink over real UDP to the
/// `windhover run` daemon: each gets its COMMAND_ACK and a STATUSTEXT
/// with the reason, decoded by pymavlink.
const GCS: &str = r#"
import json, sys, time
from pymavlink import mavutil
m = mavutil.mavlink_connection(sys.argv[1], source_system=255, source_component=190, dialect='ardupilotmega')
out = {}
for p1 in [0.0, 7.0]:
    got, texts, end = None, [], time.time() + 20
    while got is None and time.time() < end:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m.mav.command_long_send(1, 191, mavutil.mavlink.MAV_CMD_USER_1, 0, p1, 0, 0, 0, 0, 0, 0)
        t0 = time.time()
        while time.time() - t0 < 1.0:
            msg = m.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == 'COMMAND_ACK' and msg.command == mavutil.mavlink.MAV_CMD_USER_1:
                got = msg.result
            elif msg.get_type() == 'STATUSTEXT':
                texts.append(msg.text)
    out[str(p1)] = {"result": got, "texts": texts}
print(json.dumps(out))
"#;

#[test]
fn a_mavproxy_style_command_is_answered() {
    if !have_pymavlink() {
        return;
    }
    let dir = temp_dir("mavproxy");
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let cfg = write_daemon_config(&dir, &format!("udpin:127.0.0.1:{port}"), 4, "");
    let mut daemon = spawn_daemon(&cfg);
    let script = dir.join("gcs.py");
    std::fs::write(&script, GCS).unwrap();
    let out = Command::new("python3")
        .arg(&script)
        .arg(format!("udpout:127.0.0.1:{port}"))
        .output()
        .unwrap();
    let _ = daemon.kill();
    let _ = daemon.wait();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{v}");
    // No autopilot on this link: "try later", with the reason.
    assert_eq!(v["0.0"]["result"], 1, "MAV_RESULT_TEMPORARILY_REJECTED: {v}");
    let texts = v["0.0"]["texts"].to_string();
    assert!(texts.contains("no autopilot heard yet"), "{texts}");
    // An unknown param1 is refused, never guessed at.
    assert_eq!(v["7.0"]["result"], 2, "MAV_RESULT_DENIED: {v}");
    assert!(v["7.0"]["texts"].to_string().contains("param1 7"), "{v}");
}
