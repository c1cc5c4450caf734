//! A self-calibration pattern flown against the bundled simulator in
//! memory, by a minimal ground-station loop: GUIDED velocity targets with a
//! heading, refreshed every second as ArduPilot needs, and the reported
//! attitude and velocity averaged over each leg's steady part. For the
//! tests and the accuracy bench, until the daemon flies the pattern itself
//! (issue 11); it reads only what the autopilot reports, never the
//! simulator's parameters (the truth it returns is for judging).

use mavlink::dialects::ardupilotmega::{
    MavFrame, MavMessage, PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MavHeader;
use windhover_sitl::Sim;

use crate::samples::StepSample;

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

/// Reported telemetry accumulated over a leg's steady part.
#[derive(Default)]
struct Acc {
    /// (time, velocity) at the first and last steady sample.
    first: Option<(f64, (f64, f64))>,
    last: Option<(f64, (f64, f64))>,
    n: f64,
    roll: f64,
    pitch: f64,
    hs: f64,
    hc: f64,
    vn: f64,
    ve: f64,
    k: f64,
}

/// A leg: ground velocity north, east (m/s), heading (deg), seconds.
pub type Leg = (f64, f64, f64, f64);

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
    mut tlog: Option<&mut Vec<u8>>,
) -> (Vec<StepSample>, (f64, f64)) {
    let mut log = |sim: &Sim, header: MavHeader, msg: &MavMessage| {
        if let Some(out) = tlog.as_deref_mut() {
            let us = EPOCH_US + (sim.time_s() * 1e6).round() as u64;
            out.extend_from_slice(&us.to_be_bytes());
            let _ = mavlink::write_v2_msg(out, header, msg);
        }
    };
    if sim.scenario().autopilot.flavour == windhover_sitl::scenario::Flavour::Px4 {
        // PX4 follows setpoints in OFFBOARD (main mode 6), entered once
        // they are streaming.
        sim.handle_message(GCS, heartbeat());
        sim.handle_message(GCS, velocity(0.0, 0.0, 0.0));
        sim.step(0.1);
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
    let (mut tn, mut te, mut tk) = (0.0, 0.0, 0.0);
    for &(vn, ve, yaw, secs) in legs {
        let start = sim.time_s();
        let mut acc = Acc::default();
        let mut last_cmd = f64::NEG_INFINITY;
        let mut v_now = (0.0, 0.0);
        while sim.time_s() < start + secs {
            let t = sim.time_s();
            if t - last_cmd >= 1.0 {
                // A ground station's heartbeat (PX4 is silent until it hears
                // one) and the setpoint, refreshed.
                for m in [heartbeat(), velocity(vn as f32, ve as f32, yaw as f32)] {
                    log(sim, GCS, &m);
                    sim.handle_message(GCS, m);
                }
                last_cmd = t;
            }
            sim.step(0.02);
            let steady = sim.time_s() > start + 5.0;
            while let Some((h, m)) = sim.poll_outgoing() {
                log(sim, h, &m);
                match m {
                    MavMessage::ATTITUDE(a) if steady => {
                        acc.roll += f64::from(a.roll).to_degrees();
                        acc.pitch += f64::from(a.pitch).to_degrees();
                        let y = f64::from(a.yaw);
                        acc.hs += y.sin();
                        acc.hc += y.cos();
                        acc.n += 1.0;
                        acc.vn += v_now.0;
                        acc.ve += v_now.1;
                        acc.k += 1.0;
                        let t = sim.time_s();
                        if acc.first.is_none() {
                            acc.first = Some((t, v_now));
                        }
                        acc.last = Some((t, v_now));
                    }
                    MavMessage::LOCAL_POSITION_NED(p) => v_now = (f64::from(p.vx), f64::from(p.vy)),
                    // PX4 streams GLOBAL_POSITION_INT by default (cm/s).
                    MavMessage::GLOBAL_POSITION_INT(p) => {
                        v_now = (f64::from(p.vx) / 100.0, f64::from(p.vy) / 100.0)
                    }
                    _ => {}
                }
            }
            let tr = sim.truth();
            tn += tr.wind_n_mps;
            te += tr.wind_e_mps;
            tk += 1.0;
        }
        let heading = acc.hs.atan2(acc.hc).to_degrees().rem_euclid(360.0);
        let (mut roll, mut pitch) = (acc.roll / acc.n, acc.pitch / acc.n);
        if let (Some((t0, v0)), Some((t1, v1))) = (acc.first, acc.last) {
            if t1 - t0 > 1.0 {
                let a = ((v1.0 - v0.0) / (t1 - t0), (v1.1 - v0.1) / (t1 - t0));
                (roll, pitch) = crate::selfcal::without_acceleration(roll, pitch, heading, a);
            }
        }
        segments.push(StepSample {
            t_s: sim.time_s(),
            heading_deg: heading,
            roll_deg: roll,
            pitch_deg: pitch,
            power: vec![f64::NAN; 4],
            pressure_pa: None,
            temperature_c: None,
            vn_mps: Some(acc.vn / acc.k),
            ve_mps: Some(acc.ve / acc.k),
            alt_m_msl: Some(sim.scenario().start.alt_m_msl + 20.0),
        });
    }
    (segments, (tn / tk, te / tk))
}

/// Three axes 120 deg apart, out and back at 2 and 4 m/s, 12 s a leg, the
/// nose turned 135 deg from leg to leg (eight headings 45 deg apart, so a
/// quad's 90 deg windage does not alias), and a hover at each end: 168 s.
pub fn pattern() -> Vec<Leg> {
    let mut legs = vec![(0.0, 0.0, 0.0, 12.0)];
    let mut heading = 0.0;
    for speed in [2.5, 5.0] {
        for axis in [0.0_f64, 120.0, 240.0] {
            let (s, c) = axis.to_radians().sin_cos();
            heading += 135.0;
            legs.push((speed * c, speed * s, heading % 360.0, 12.0));
            heading += 135.0;
            legs.push((-speed * c, -speed * s, heading % 360.0, 12.0));
        }
    }
    legs.push((0.0, 0.0, 90.0, 12.0));
    legs
}
