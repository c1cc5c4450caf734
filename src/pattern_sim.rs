//! A self-calibration pattern flown against the bundled simulator in
//! memory by a minimal ground-station loop (GUIDED / OFFBOARD velocity
//! targets with a heading, streamed at 5 Hz), each leg averaged by the
//! daemon's own `pattern::LegAccumulator`. For the accuracy bench and the
//! fit's tests, where any leg list is wanted and a pattern must be flown
//! many times fast; the daemon's own flight is `Trigger::SelfCalibrate`.
//! It reads only what the autopilot reports, never the simulator's
//! parameters (the truth it returns is for judging).

use mavlink::dialects::ardupilotmega::{
    MavFrame, MavMessage, PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MavHeader;
use windhover_sitl::Sim;

pub use crate::pattern::Leg;
use crate::pattern::{plan, LegAccumulator, PatternConfig};
use crate::samples::StepSample;
use crate::telemetry::Telemetry;

fn velocity(vn: f32, ve: f32, yaw_deg: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        vx: vn,
        vy: ve,
        vz: 0.0,
        yaw: yaw_deg.to_radians(),
        type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

fn heartbeat() -> MavMessage {
    use mavlink::dialects::ardupilotmega::{MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA};
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Wall-clock origin of the tlog's timestamps (2026-06-01).
const EPOCH_US: u64 = 1_780_315_200_000_000;

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

/// Fly `legs` from a hover, each averaged after its first 5 s; returns one
/// segment per leg, and the mean true wind over the pattern (north, east:
/// where the air goes).
pub fn fly_pattern(sim: &mut Sim, legs: &[Leg]) -> (Vec<StepSample>, (f64, f64)) {
    fly_pattern_logged(sim, legs, None)
}

/// [`fly_pattern`], also writing every frame both ways to `tlog` (the
/// .tlog format: 8-byte big-endian microseconds, then the MAVLink frame).
pub fn fly_pattern_logged(
    sim: &mut Sim,
    legs: &[Leg],
    tlog: Option<&mut Vec<u8>>,
) -> (Vec<StepSample>, (f64, f64)) {
    fly_pattern_spun(sim, legs, 0.0, tlog)
}

/// [`fly_pattern_logged`] with the nose turning at `spin_dps` through the
/// whole pattern instead of each leg's heading (the daemon's default,
/// `PatternConfig::spin`); its legs come out turned (0: not).
pub fn fly_pattern_spun(
    sim: &mut Sim,
    legs: &[Leg],
    spin_dps: f64,
    mut tlog: Option<&mut Vec<u8>>,
) -> (Vec<StepSample>, (f64, f64)) {
    let mut log = |sim: &Sim, header: MavHeader, msg: &MavMessage| {
        if let Some(out) = tlog.as_deref_mut() {
            let us = EPOCH_US + (sim.time_s() * 1e6).round() as u64;
            out.extend_from_slice(&us.to_be_bytes());
            let _ = mavlink::write_v2_msg(out, header, msg);
        }
    };
    // A ground station's setpoint stream, 5 Hz: ArduPilot keeps a velocity
    // target 3 s, PX4 leaves OFFBOARD when setpoints come slower than 2 Hz.
    let period = PatternConfig::default().setpoint_period_s;
    if sim.scenario().autopilot.flavour == windhover_sitl::scenario::Flavour::Px4 {
        // PX4 enters OFFBOARD (main mode 6) only once setpoints are streaming.
        sim.handle_message(GCS, heartbeat());
        sim.handle_message(GCS, velocity(0.0, 0.0, 0.0));
        sim.step(0.1);
        sim.handle_message(GCS, velocity(0.0, 0.0, 0.0));
        sim.handle_message(
            GCS,
            MavMessage::COMMAND_LONG(mavlink::dialects::ardupilotmega::COMMAND_LONG_DATA {
                command: mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_DO_SET_MODE,
                param1: 1.0,
                param2: 6.0,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
        );
    }
    let mut segments = Vec::new();
    // The spin starts from north, where the first hover's heading is.
    let spin_from = (sim.time_s(), 0.0);
    let (mut tn, mut te, mut tk) = (0.0, 0.0, 0.0);
    let mut last_hb = f64::NEG_INFINITY;
    for leg in legs {
        let start = sim.time_s();
        let mut acc = LegAccumulator::default();
        let mut last_cmd = f64::NEG_INFINITY;
        while sim.time_s() < start + leg.secs {
            let t = sim.time_s();
            if t - last_hb >= 1.0 {
                // PX4 is silent until it hears a ground station.
                log(sim, GCS, &heartbeat());
                sim.handle_message(GCS, heartbeat());
                last_hb = t;
            }
            if t - last_cmd >= period - 1e-9 {
                let heading = if spin_dps > 0.0 {
                    (spin_from.1 + spin_dps * (t - spin_from.0)).rem_euclid(360.0)
                } else {
                    leg.heading_deg
                };
                let m = velocity(leg.vn_mps as f32, leg.ve_mps as f32, heading as f32);
                log(sim, GCS, &m);
                sim.handle_message(GCS, m);
                last_cmd = t;
            }
            sim.step(0.02);
            let steady = sim.time_s() > start + leg.settle_s;
            let now_ms = (sim.time_s() * 1000.0).round() as u64;
            while let Some((h, m)) = sim.poll_outgoing() {
                log(sim, h, &m);
                match crate::telemetry::from_mavlink(&m) {
                    Some(Telemetry::Attitude(a)) if steady => acc.attitude(&a),
                    Some(Telemetry::Position(p)) if steady => acc.position(now_ms, &p),
                    Some(Telemetry::Pressure {
                        pressure_pa,
                        temperature_c,
                    }) if steady => acc.pressure(pressure_pa, temperature_c),
                    _ => {}
                }
            }
            let tr = sim.truth();
            tn += tr.wind_n_mps;
            te += tr.wind_e_mps;
            tk += 1.0;
        }
        let now_ms = (sim.time_s() * 1000.0).round() as u64;
        if let Some(seg) = acc.segment(now_ms, 4, spin_dps > 0.0) {
            segments.push(seg);
        }
    }
    (segments, (tn / tk, te / tk))
}

/// The daemon's default pattern (`pattern::plan`): 14 legs, 168 s.
pub fn pattern() -> Vec<Leg> {
    plan(&PatternConfig::default())
}
