//! systemd's watchdog: `windhover run` under a fake service
//! manager (a NOTIFY_SOCKET of our own, WATCHDOG_USEC set as systemd sets
//! it for `WatchdogSec=`) says READY once its link is open, pings WATCHDOG
//! from its loop, and stops pinging when that loop is stuck (the debug
//! build's stall hook), which is what makes systemd restart it.

mod common;

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

use common::*;
use windhover_sitl::Scenario;

#[test]
fn ready_then_pings_which_stop_when_the_loop_hangs() {
    let dir = temp_dir("watchdog");
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    let sim = SimServer::start(Scenario::default(), "udpin:127.0.0.1:0", &dir);
    let cfg = write_daemon_config(&dir, &format!("udpout:{}", sim.addr), 4, "");
    let stall_after_s = 4.0;
    // systemd names the process the watchdog is for (WATCHDOG_PID); a
    // shell that execs the daemon keeps its own pid for it.
    let mut child = std::process::Command::new("sh")
        .arg("-c")
        .arg("WATCHDOG_PID=$$ exec \"$0\" run --config \"$1\"")
        .arg(env!("CARGO_BIN_EXE_windhover"))
        .arg(&cfg)
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "2000000")
        .env("WINDHOVER_DEBUG_STALL_AFTER_S", stall_after_s.to_string())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut got: Vec<(f64, String)> = Vec::new();
    let mut buf = [0u8; 512];
    while start.elapsed() < Duration::from_secs(9) {
        if let Ok(n) = sock.recv(&mut buf) {
            got.push((
                start.elapsed().as_secs_f64(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    let ready = got
        .iter()
        .position(|(_, m)| m.lines().any(|l| l == "READY=1"))
        .unwrap_or_else(|| panic!("no READY: {got:?}"));
    assert!(got[ready].1.contains("STATUS=link udpout:"), "{got:?}");
    let pings: Vec<f64> = got
        .iter()
        .filter(|(_, m)| m.lines().any(|l| l == "WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    // Before the stall: a ping about every second (the loop's tick),
    // within systemd's 2 s.
    let before: Vec<f64> = pings.iter().copied().filter(|t| *t < stall_after_s).collect();
    assert!(before.len() >= 2, "pings before the stall: {pings:?}");
    for w in before.windows(2) {
        assert!(
            w[1] - w[0] < 2.0,
            "gap of {:.2} s between pings: {pings:?}",
            w[1] - w[0]
        );
    }
    // After it: silence, while the process is still there.
    let last = pings.last().copied().unwrap_or(0.0);
    assert!(
        last < stall_after_s + 1.5,
        "pings went on after the loop stalled: {pings:?}"
    );
}
