//! Helpers the test files share: the companion's identity and message builders.

#![allow(dead_code)] // each test file uses a different subset

use mavlink::dialects::ardupilotmega::*;
use mavlink::MavHeader;

/// The companion / GCS we play.
pub const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

/// A COMMAND_LONG to sysid 1, compid 1.
pub fn cmd(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command,
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

/// The companion's heartbeat.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

/// Everything the simulator has queued to send.
pub fn drain(sim: &mut windhover_sitl::Sim) -> Vec<MavMessage> {
    std::iter::from_fn(|| sim.poll_outgoing().map(|(_, m)| m)).collect()
}

/// Step `seconds` in 0.1 s slices; everything sent meanwhile.
pub fn run(sim: &mut windhover_sitl::Sim, seconds: f64) -> Vec<MavMessage> {
    let mut out = Vec::new();
    for _ in 0..(seconds * 10.0).round() as usize {
        sim.step(0.1);
        out.extend(drain(sim));
    }
    out
}

/// Sends a command and returns the result of its ACK (it must come at once).
pub fn ack_of(sim: &mut windhover_sitl::Sim, msg: MavMessage) -> MavResult {
    drain(sim);
    sim.handle_message(GCS, msg);
    let acks: Vec<MavResult> = drain(sim)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
        .collect();
    assert_eq!(acks.len(), 1, "exactly one ACK expected, got {acks:?}");
    acks[0]
}
