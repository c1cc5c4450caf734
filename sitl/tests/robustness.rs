//! Whatever arrives, the simulator answers or ignores it; it never panics
//! and its state stays finite.

use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkVersion, Message};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use windhover_sitl::{Scenario, Sim};

const COMMANDS: [MavCmd; 14] = [
    MavCmd::MAV_CMD_DO_SET_MODE,
    MavCmd::MAV_CMD_CONDITION_YAW,
    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
    MavCmd::MAV_CMD_NAV_TAKEOFF,
    MavCmd::MAV_CMD_NAV_LAND,
    MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MavCmd::MAV_CMD_DO_REPOSITION,
    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
    MavCmd::MAV_CMD_REQUEST_MESSAGE,
    MavCmd::MAV_CMD_DO_CHANGE_SPEED,
    MavCmd::MAV_CMD_NAV_WAYPOINT,
    MavCmd::MAV_CMD_DO_FLIGHTTERMINATION,
    MavCmd::MAV_CMD_MISSION_START,
    MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION,
];

/// Random floats, heavy on the awkward ones.
fn param(rng: &mut StdRng) -> f32 {
    match rng.gen_range(0..8) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => -f32::INFINITY,
        3 => f32::from_bits(rng.gen()),
        4 => rng.gen_range(-2.0..2.0),
        5 => rng.gen_range(0..20) as f32,
        6 => rng.gen_range(-400.0..400.0),
        _ => rng.gen_range(-1e7..1e7),
    }
}

fn random_message(rng: &mut StdRng) -> MavMessage {
    let target = if rng.gen_bool(0.8) { 1 } else { rng.gen() };
    match rng.gen_range(0..6) {
        0 => MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: COMMANDS[rng.gen_range(0..COMMANDS.len())],
            param1: param(rng),
            param2: param(rng),
            param3: param(rng),
            param4: param(rng),
            param5: param(rng),
            param6: param(rng),
            param7: param(rng),
            target_system: target,
            target_component: if rng.gen_bool(0.5) { 1 } else { 0 },
            confirmation: rng.gen(),
        }),
        1 => MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: COMMANDS[rng.gen_range(0..COMMANDS.len())],
            param1: param(rng),
            param2: param(rng),
            param3: param(rng),
            param4: param(rng),
            x: rng.gen(),
            y: rng.gen(),
            z: param(rng),
            target_system: target,
            target_component: 1,
            ..Default::default()
        }),
        2 => MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: param(rng),
            y: param(rng),
            z: param(rng),
            vx: param(rng),
            vy: param(rng),
            vz: param(rng),
            yaw: param(rng),
            yaw_rate: param(rng),
            type_mask: PositionTargetTypemask::from_bits_truncate(rng.gen()),
            target_system: target,
            target_component: 1,
            coordinate_frame: [
                MavFrame::MAV_FRAME_LOCAL_NED,
                MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
                MavFrame::MAV_FRAME_GLOBAL,
            ][rng.gen_range(0..3)],
            ..Default::default()
        }),
        3 => MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: rng.gen(),
            lon_int: rng.gen(),
            alt: param(rng),
            vx: param(rng),
            vy: param(rng),
            vz: param(rng),
            yaw: param(rng),
            yaw_rate: param(rng),
            type_mask: PositionTargetTypemask::from_bits_truncate(rng.gen()),
            target_system: target,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            ..Default::default()
        }),
        4 => MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        _ => {
            // Any message id with random payload bytes, if the dialect can decode it.
            let id = rng.gen_range(0..400);
            let payload: Vec<u8> = (0..rng.gen_range(0..64)).map(|_| rng.gen()).collect();
            MavMessage::parse(MavlinkVersion::V2, id, &payload)
                .unwrap_or(MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
        }
    }
}

#[test]
fn random_input_never_panics_and_state_stays_finite() {
    for (seed, flavour) in [(1u64, "ardupilot"), (2, "px4")] {
        let text = format!("[autopilot]\nflavour = \"{flavour}\"\n");
        let mut sim = Sim::new(Scenario::from_toml_str(&text, "fuzz.toml").unwrap()).unwrap();
        let mut rng = StdRng::seed_from_u64(seed);
        let header = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let mut acks = 0;
        for _ in 0..3000 {
            sim.handle_message(header, random_message(&mut rng));
            sim.step(0.02);
            while let Some((_, m)) = sim.poll_outgoing() {
                acks += usize::from(matches!(m, MavMessage::COMMAND_ACK(_)));
            }
            let t = sim.truth();
            let nums = [
                t.north_m,
                t.east_m,
                t.alt_m_rel,
                t.roll_deg,
                t.pitch_deg,
                t.yaw_deg,
                t.battery_v,
            ];
            assert!(
                nums.iter().all(|x| x.is_finite()),
                "{flavour}: non-finite state {t:?}"
            );
        }
        assert!(acks > 500, "{flavour}: commands must be answered ({acks} ACKs)");
    }
}
