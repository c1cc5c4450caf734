//! Writes the seed corpus for `decode_and_handle`: a few short, valid
//! link sessions (the frames an autopilot sends when the daemon may
//! measure, a GCS trigger, acks), so the fuzzer starts past the CRC check.
//!
//! `cargo run --manifest-path fuzz/Cargo.toml --bin make_seeds [DIR]`
//! (default DIR: fuzz/corpus/decode_and_handle).

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage as M};
use mavlink::{MavHeader, MavlinkVersion};

const AUTOPILOT: MavHeader = MavHeader {
    system_id: 1,
    component_id: 1,
    sequence: 0,
};
const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

fn heartbeat(autopilot: apm::MavAutopilot, custom_mode: u32, armed: bool) -> M {
    let mut base = apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base |= apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    M::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode,
        mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
        autopilot,
        base_mode: base,
        system_status: apm::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// What an airborne, armed vehicle at 20 m streams, at vehicle time `t_ms`.
fn telemetry(t_ms: u32, yaw_rad: f32) -> Vec<M> {
    vec![
        M::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
            fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
            satellites_visible: 14,
            ..Default::default()
        }),
        M::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
            time_boot_ms: t_ms,
            lat: 560_000_000,
            lon: 850_000_000,
            alt: 120_000,
            relative_alt: 20_000,
            ..Default::default()
        }),
        M::ATTITUDE(apm::ATTITUDE_DATA {
            time_boot_ms: t_ms,
            roll: 0.05,
            pitch: -0.04,
            yaw: yaw_rad,
            ..Default::default()
        }),
        M::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
            battery_remaining: 80,
            ..Default::default()
        }),
        M::ESC_TELEMETRY_1_TO_4(apm::ESC_TELEMETRY_1_TO_4_DATA {
            voltage: [1580; 4],
            current: [610, 590, 640, 575],
            rpm: [6100, 5950, 6300, 5900],
            ..Default::default()
        }),
        M::SCALED_PRESSURE(apm::SCALED_PRESSURE_DATA {
            time_boot_ms: t_ms,
            press_abs: 1000.0,
            temperature: 1500,
            ..Default::default()
        }),
    ]
}

fn user_1(param1: f32) -> M {
    M::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        command: apm::MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 191,
        param1,
        ..Default::default()
    })
}

fn ack(command: apm::MavCmd, result: apm::MavResult) -> M {
    M::COMMAND_ACK(apm::COMMAND_ACK_DATA { command, result })
}

fn encode(version: MavlinkVersion, frames: &[(MavHeader, M)]) -> Vec<u8> {
    let mut out = Vec::new();
    for (seq, (h, m)) in frames.iter().enumerate() {
        let h = MavHeader {
            sequence: seq as u8,
            ..*h
        };
        mavlink::write_versioned_msg(&mut out, version, h, m).expect("encodes");
    }
    out
}

fn main() {
    use apm::MavAutopilot::{MAV_AUTOPILOT_ARDUPILOTMEGA as AP, MAV_AUTOPILOT_PX4 as PX4};
    let dir = std::env::args().nth(1).map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus/decode_and_handle"),
        std::path::PathBuf::from,
    );
    std::fs::create_dir_all(&dir).unwrap();

    // ArduCopter in GUIDED (4), armed, at 20 m; a GCS asks for one point;
    // the yaw is accepted, the heading moves; then the pilot picks LOITER.
    let mut ap = vec![(AUTOPILOT, heartbeat(AP, 4, true))];
    ap.extend(telemetry(1000, 0.0).into_iter().map(|m| (AUTOPILOT, m)));
    ap.push((GCS, user_1(0.0)));
    ap.push((AUTOPILOT, heartbeat(AP, 4, true)));
    ap.push((
        AUTOPILOT,
        ack(
            apm::MavCmd::MAV_CMD_CONDITION_YAW,
            apm::MavResult::MAV_RESULT_ACCEPTED,
        ),
    ));
    ap.extend(telemetry(4000, 1.5).into_iter().map(|m| (AUTOPILOT, m)));
    ap.push((AUTOPILOT, heartbeat(AP, 5, true)));

    // PX4 in HOLD (AUTO.LOITER: main 4, sub 3), profile trigger, a denial.
    let px4_hold = (4 << 16) | (3 << 24);
    let mut px4 = vec![(AUTOPILOT, heartbeat(PX4, px4_hold, true))];
    px4.extend(telemetry(2000, -0.7).into_iter().map(|m| (AUTOPILOT, m)));
    px4.push((GCS, user_1(1.0)));
    px4.push((
        AUTOPILOT,
        ack(
            apm::MavCmd::MAV_CMD_DO_REPOSITION,
            apm::MavResult::MAV_RESULT_DENIED,
        ),
    ));
    px4.push((AUTOPILOT, heartbeat(PX4, px4_hold, true)));

    // Disarmed vehicle on the ground, in MAVLink 1 (no trigger may start).
    let mut v1 = vec![(AUTOPILOT, heartbeat(AP, 5, false))];
    // (MAVLink 1 carries only ids below 256: no ESC_TELEMETRY_1_TO_4.)
    v1.extend(
        telemetry(500, 0.3)
            .into_iter()
            .filter(|m| mavlink::Message::message_id(m) < 256)
            .map(|m| (AUTOPILOT, m)),
    );
    v1.push((GCS, user_1(0.0)));

    let seeds = [
        ("ardupilot-point", encode(MavlinkVersion::V2, &ap)),
        ("px4-profile-denied", encode(MavlinkVersion::V2, &px4)),
        ("mavlink1-disarmed", encode(MavlinkVersion::V1, &v1)),
        (
            "heartbeat-only",
            encode(MavlinkVersion::V2, &[(AUTOPILOT, heartbeat(AP, 4, true))]),
        ),
    ];
    for (name, bytes) in seeds {
        assert!(bytes.len() < 1024, "{name}: {} bytes", bytes.len());
        let p = dir.join(name);
        std::fs::write(&p, &bytes).unwrap();
        println!("{} ({} bytes)", p.display(), bytes.len());
    }
}
