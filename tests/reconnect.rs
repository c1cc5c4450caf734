//! A transport that stays open but goes silent is reopened: the daemon
//! reconnects by itself.

mod common;

use std::io::Write;
use std::net::TcpListener;
use std::time::{Duration, Instant};

use common::*;
use mavlink::dialects::ardupilotmega as apm;

fn heartbeat_frame() -> Vec<u8> {
    let mut buf = Vec::new();
    let hb = apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: 4,
        mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: apm::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let header = mavlink::MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    mavlink::write_v2_msg(&mut buf, header, &hb).unwrap();
    buf
}

#[test]
fn a_hung_tcp_peer_is_reopened() {
    let dir = temp_dir("reopen");
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let cfg = write_daemon_config(&dir, &format!("tcpout:{addr}"), 4, "");
    let mut child = spawn_daemon(&cfg);
    listener.set_nonblocking(true).unwrap();
    let start = Instant::now();
    let mut accepted = Vec::new();
    // The first connection hears 2 s of HEARTBEATs, then nothing, but stays open.
    while start.elapsed() < Duration::from_secs(25) && accepted.len() < 2 {
        if let Ok((s, _)) = listener.accept() {
            accepted.push((s, Instant::now()));
        }
        if let Some((s, t)) = accepted.first_mut() {
            if t.elapsed() < Duration::from_secs(2) {
                let _ = s.write_all(&heartbeat_frame());
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(accepted.len(), 2, "the daemon did not reopen a silent link");
    let gap = accepted[1].1.duration_since(accepted[0].1);
    // HEARTBEATs stop at 2 s; reopened after 10 s more of silence.
    assert!(
        gap > Duration::from_secs(11) && gap < Duration::from_secs(16),
        "reopened after {gap:?}"
    );
}
