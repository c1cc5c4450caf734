//! Bad bytes on the link: 100,000 seeded random and corrupted frames
//! (bad CRCs, truncation, unknown ids, MAVLink 1, NaN fields, floods of
//! commands) through the receive path with no panic and no memory growth;
//! and the same kind of flood at the real daemon's UDP socket.

mod common;

use std::time::Duration;

use mavlink::dialects::ardupilotmega as apm;
use mavlink::{MavHeader, MavlinkVersion};
use windhover::daemon::{feed_bytes, Core, RunMode};

use common::*;

use common::rng::Rng;

/// A float that is often not one: NaN, infinite, huge, or small and plain.
fn random_f32(r: &mut Rng) -> f32 {
    match r.below(8) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => -1e30,
        _ => (r.next() as f64 / u64::MAX as f64 * 20.0 - 10.0) as f32,
    }
}

fn random_message(r: &mut Rng) -> apm::MavMessage {
    use apm::MavMessage as M;
    match r.below(7) {
        0 => M::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: r.below(20) as u32,
            mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
            autopilot: if r.below(2) == 0 {
                apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
            } else {
                apm::MavAutopilot::MAV_AUTOPILOT_PX4
            },
            base_mode: apm::MavModeFlag::from_bits_truncate(r.below(256) as u8),
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }),
        1 => M::ATTITUDE(apm::ATTITUDE_DATA {
            time_boot_ms: r.next() as u32,
            roll: random_f32(r),
            pitch: random_f32(r),
            yaw: random_f32(r),
            rollspeed: random_f32(r),
            pitchspeed: random_f32(r),
            yawspeed: random_f32(r),
        }),
        2 => M::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
            time_boot_ms: r.next() as u32,
            lat: r.next() as i32,
            lon: r.next() as i32,
            alt: r.next() as i32,
            relative_alt: r.next() as i32,
            vx: r.next() as i16,
            vy: r.next() as i16,
            vz: r.next() as i16,
            hdg: r.next() as u16,
        }),
        3 => M::ESC_TELEMETRY_1_TO_4(apm::ESC_TELEMETRY_1_TO_4_DATA {
            voltage: [r.next() as u16; 4],
            current: [r.next() as u16, r.next() as u16, 0, u16::MAX],
            totalcurrent: [0; 4],
            rpm: [r.next() as u16; 4],
            count: [0; 4],
            temperature: [0; 4],
        }),
        4 => M::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: random_f32(r),
            command: if r.below(2) == 0 {
                apm::MavCmd::MAV_CMD_USER_1
            } else {
                apm::MavCmd::MAV_CMD_DO_SET_SERVO
            },
            target_system: 1,
            target_component: 191,
            ..Default::default()
        }),
        5 => M::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            command: apm::MavCmd::MAV_CMD_CONDITION_YAW,
            result: apm::MavResult::MAV_RESULT_DENIED,
            ..Default::default()
        }),
        _ => M::SCALED_PRESSURE(apm::SCALED_PRESSURE_DATA {
            time_boot_ms: r.next() as u32,
            press_abs: random_f32(r),
            press_diff: random_f32(r),
            temperature: r.next() as i16,
            ..Default::default()
        }),
    }
}

/// One frame, then maybe damaged: flipped bytes (bad CRC), truncated, an
/// unknown message id, or plain garbage.
fn random_frame(r: &mut Rng, out: &mut Vec<u8>) {
    let version = if r.below(4) == 0 {
        MavlinkVersion::V1
    } else {
        MavlinkVersion::V2
    };
    let header = MavHeader {
        system_id: if r.below(8) == 0 { 2 } else { 1 },
        component_id: 1,
        sequence: r.next() as u8,
    };
    let mut frame = Vec::new();
    let _ = mavlink::write_versioned_msg(&mut frame, version, header, &random_message(r));
    if frame.is_empty() {
        // MAVLink 1 cannot carry ids above 255: send garbage instead.
        frame = (0..1 + r.below(40)).map(|_| r.next() as u8).collect();
    }
    match r.below(6) {
        0 => {
            let i = r.below(frame.len() as u64) as usize;
            frame[i] ^= 1 << r.below(8);
        }
        1 => frame.truncate(r.below(frame.len() as u64) as usize),
        2 if version == MavlinkVersion::V2 && frame.len() > 9 => {
            frame[7] = 0xfe; // message id nobody knows
            frame[8] = 0xff;
        }
        3 => frame = (0..r.below(40)).map(|_| r.next() as u8).collect(),
        _ => {}
    }
    out.extend_from_slice(&frame);
}

fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

#[test]
fn a_hundred_thousand_bad_frames_no_panic_no_growth() {
    let cfg = daemon_config(
        &base_config(4),
        include_str!("../config/airframes/sitl-quad.toml"),
    );
    let mut core = Core::new(&cfg, RunMode::Daemon);
    let mut rng = Rng(0x5eed_0001);
    let (mut ok, mut bad, mut frames) = (0, 0, 0);
    let mut baseline = 0;
    let mut t = Duration::ZERO;
    for round in 0..100 {
        let mut bytes = Vec::new();
        for _ in 0..1000 {
            random_frame(&mut rng, &mut bytes);
            frames += 1;
        }
        t += Duration::from_millis(100);
        let (o, b) = feed_bytes(&mut core, t, &bytes);
        ok += o;
        bad += b;
        core.handle_tick(t);
        // The shell drains these after every message; so does this test.
        while core.poll_transmit().is_some() {}
        while core.poll_record().is_some() {}
        if round == 10 {
            baseline = rss_kb();
        }
    }
    assert_eq!(frames, 100_000);
    eprintln!(
        "{ok} messages handled, {bad} frames rejected, RSS {} -> {} kB",
        baseline,
        rss_kb()
    );
    assert!(ok > 30_000, "most frames should still parse: {ok}");
    // The reader drops damaged frames itself (bad CRC, unknown id) and
    // resynchronises; about half of what was sent was damaged.
    assert!(
        ok < 70_000,
        "damaged frames got through: {ok} handled, {bad} reported"
    );
    let growth = rss_kb().saturating_sub(baseline);
    assert!(growth < 4096, "RSS grew {growth} kB over 90,000 frames");
}

#[test]
fn the_daemon_survives_a_flood_at_its_socket() {
    let dir = temp_dir("flood");
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let cfg = write_daemon_config(&dir, &format!("udpin:127.0.0.1:{port}"), 4, "");
    let mut child = Killer(
        std::process::Command::new(env!("CARGO_BIN_EXE_windhover"))
            .args(["run", "--config"])
            .arg(&cfg)
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(300));
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut rng = Rng(0x5eed_0002);
    for i in 0..5000 {
        let mut bytes = Vec::new();
        for _ in 0..5 {
            random_frame(&mut rng, &mut bytes);
        }
        let _ = sock.send_to(&bytes, ("127.0.0.1", port));
        if i % 200 == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        child.0.try_wait().unwrap().is_none(),
        "the daemon died under the flood"
    );
    let _ = std::process::Command::new("kill")
        .arg("-TERM")
        .arg(child.0.id().to_string())
        .status();
    let status = child.0.wait().unwrap();
    assert!(status.success(), "{status:?}");
}

/// Kills the child if the test fails before it is stopped.
struct Killer(std::process::Child);

impl Drop for Killer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
