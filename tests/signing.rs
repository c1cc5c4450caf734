//! MAVLink 2 signing end to end: the simulator accepts only correctly
//! signed frames, so a measurement succeeds only when the daemon signs.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::process::Command;
use std::time::Duration;

use common::*;
use windhover_sitl::Scenario;

const KEY_HEX: &str = "3f9a6c01d2e4b5a79c8e0f1122334455667788990aabbccddeeff00112233445";

fn signed_scenario() -> Scenario {
    let mut s = Scenario::default();
    s.autopilot.signing_key_hex = Some(KEY_HEX.into());
    s.run.speedup = 15.0;
    s.run.seed = 31;
    s
}

fn measure(
    dir: &std::path::Path,
    addr: std::net::SocketAddr,
    link_extra: &str,
) -> (Option<i32>, String, String) {
    let cfg = write_daemon_config(dir, &format!("udpout:{addr}"), 4, "");
    // Put the signing keys into [link].
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replacen("[link]\n", &format!("[link]\n{link_extra}"), 1),
    )
    .unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["measure", "--config"]).arg(&cfg);
    run_with_limit(cmd, Duration::from_secs(90))
}

#[test]
fn a_signing_daemon_measures_against_a_signing_autopilot() {
    let dir = temp_dir("signed");
    let key = dir.join("signing.key");
    std::fs::write(&key, KEY_HEX).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let sim = SimServer::start(signed_scenario(), "udpin:127.0.0.1:0", &dir);
    let (code, out, err) = measure(
        &dir,
        sim.addr,
        "signing_key_file = \"signing.key\"\nrequire_signing = true\n",
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("\"status\":\"ok\""), "{out}");
    // The timestamp was kept for the next start.
    let ts: u64 = std::fs::read_to_string(dir.join("signing-timestamp"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(ts > 0);
}

#[test]
fn an_unsigned_daemon_is_ignored_by_a_signing_autopilot() {
    let dir = temp_dir("unsigned");
    let sim = SimServer::start(signed_scenario(), "udpin:127.0.0.1:0", &dir);
    let (code, _out, err) = measure(&dir, sim.addr, "");
    assert_ne!(
        code,
        Some(0),
        "measured although every command was unsigned: {err}"
    );
    // Its commands are ignored: the first step that needs one is never reached.
    assert!(err.contains("not reached"), "{err}");
}

#[test]
fn a_world_readable_key_stops_startup() {
    let dir = temp_dir("loosekey");
    let key = dir.join("signing.key");
    std::fs::write(&key, KEY_HEX).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let cfg = write_daemon_config(&dir, "udpout:127.0.0.1:9", 4, "");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replacen("[link]\n", "[link]\nsigning_key_file = \"signing.key\"\n", 1),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["check-config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("chmod 600"));
}

#[test]
fn require_signing_ignores_an_unsigned_autopilot() {
    let dir = temp_dir("requiresign");
    let key = dir.join("signing.key");
    std::fs::write(&key, KEY_HEX).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let mut s = Scenario::default();
    s.run.speedup = 15.0;
    let sim = SimServer::start(s, "udpin:127.0.0.1:0", &dir);
    let cfg = write_daemon_config(
        &dir,
        &format!("udpout:{}", sim.addr),
        4,
        "[trigger]\non_start = true\n",
    );
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replacen(
            "[link]\n",
            "[link]\nsigning_key_file = \"signing.key\"\nrequire_signing = true\n",
            1,
        ),
    )
    .unwrap();
    let child = spawn_daemon(&cfg);
    std::thread::sleep(Duration::from_secs(4));
    let status = terminate(child);
    assert!(status.success());
    // The unsigned autopilot was never taken for one: not a single command
    // (not even a stream request) reached it, and nothing was measured.
    let truth = std::fs::read_to_string(&sim.truth).unwrap_or_default();
    let commands = truth
        .lines()
        .filter(|l| l.contains("\"kind\":\"command\""))
        .count();
    assert_eq!(commands, 0);
    assert!(!dir.join("results.jsonl").exists());
}
