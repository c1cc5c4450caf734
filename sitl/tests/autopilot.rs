//! The autopilot's MAVLink behaviour, driven in memory on simulated time.

mod common;

use common::{ack_of, cmd, drain, heartbeat, run, GCS};

use mavlink::dialects::ardupilotmega::*;
use windhover_sitl::{Scenario, Sim};

/// ArduCopter's DO_SET_MODE with a custom mode (param1 1 = custom), its ACK.
fn set_mode(sim: &mut Sim, custom_mode: f32) -> MavResult {
    ack_of(
        sim,
        cmd(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, custom_mode, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    )
}

fn heartbeats(msgs: &[MavMessage]) -> Vec<HEARTBEAT_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .collect()
}

fn ground_scenario() -> Scenario {
    Scenario::from_toml_str(
        "[start]\nalt_m_msl = 150\n[wind]\nturbulence_sd_mps = 0.1\n",
        "ground.toml",
    )
    .unwrap()
}

#[test]
fn ardupilot_heartbeat_and_mode_changes() {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    let hb = heartbeats(&run(&mut sim, 2.5));
    assert!(hb.len() >= 2, "1 Hz heartbeat");
    let h = &hb[0];
    assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(h.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(h.custom_mode, 4, "GUIDED");
    assert!(h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert!(h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));

    for (mode, name) in [(5, "LOITER"), (16, "POSHOLD"), (17, "BRAKE"), (4, "GUIDED")] {
        let r = set_mode(&mut sim, mode as f32);
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(sim.truth().mode, name);
        let hb = heartbeats(&run(&mut sim, 1.1));
        assert_eq!(hb.last().unwrap().custom_mode, mode);
    }
    // AUTO (3) is not simulated; without the custom-mode flag nothing maps.
    let r = set_mode(&mut sim, 3.0);
    assert_eq!(r, MavResult::MAV_RESULT_FAILED);
    let r = ack_of(
        &mut sim,
        cmd(MavCmd::MAV_CMD_DO_SET_MODE, [0.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    );
    assert_eq!(r, MavResult::MAV_RESULT_UNSUPPORTED);
    assert_eq!(sim.truth().mode, "GUIDED");
    // Events record what was received and answered.
    let ev = sim.take_truth_events();
    assert!(ev
        .iter()
        .any(|e| e.command == "MAV_CMD_DO_SET_MODE" && e.result == "MAV_RESULT_FAILED"));
}

#[test]
fn condition_yaw_params_are_checked_and_acted_on_only_in_guided() {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    run(&mut sim, 1.0);
    let yaw = |a: f32, r: f32| cmd(MavCmd::MAV_CMD_CONDITION_YAW, [a, 0.0, 0.0, r, 0.0, 0.0, 0.0]);
    assert_eq!(ack_of(&mut sim, yaw(361.0, 0.0)), MavResult::MAV_RESULT_FAILED);
    assert_eq!(ack_of(&mut sim, yaw(-1.0, 0.0)), MavResult::MAV_RESULT_FAILED);
    assert_eq!(ack_of(&mut sim, yaw(90.0, 2.0)), MavResult::MAV_RESULT_FAILED);
    assert_eq!(ack_of(&mut sim, yaw(f32::NAN, 0.0)), MavResult::MAV_RESULT_FAILED);

    // In LOITER ArduCopter accepts it but the pilot (absent) keeps the heading.
    assert_eq!(set_mode(&mut sim, 5.0), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(ack_of(&mut sim, yaw(90.0, 0.0)), MavResult::MAV_RESULT_ACCEPTED);
    run(&mut sim, 4.0);
    let y = sim.truth().yaw_deg;
    assert!(!(5.0..355.0).contains(&y), "yaw moved in LOITER: {y}");

    // In GUIDED it turns; a new command replaces the one in progress.
    assert_eq!(set_mode(&mut sim, 4.0), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(ack_of(&mut sim, yaw(90.0, 0.0)), MavResult::MAV_RESULT_ACCEPTED);
    run(&mut sim, 0.5);
    let slow = cmd(
        MavCmd::MAV_CMD_CONDITION_YAW,
        [200.0, 30.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(ack_of(&mut sim, slow), MavResult::MAV_RESULT_ACCEPTED);
    let msgs = run(&mut sim, 12.0);
    let att: Vec<f32> = msgs
        .iter()
        .filter_map(|m| match m {
            MavMessage::ATTITUDE(a) => Some(a.yaw),
            _ => None,
        })
        .collect();
    let last = f64::from(*att.last().unwrap()).to_degrees().rem_euclid(360.0);
    // ATTITUDE reports the autopilot's estimate, which the loop drives to the
    // target, less the steady offset the windage yaw moment leaves in 6 m/s
    // (`physics::the_yaw_loop_leaves_a_wind_dependent_heading_offset`).
    assert!((last - 200.0).abs() < 2.0, "reported heading {last}");
    // ATTITUDE.yaw is -pi..pi.
    assert!(att
        .iter()
        .all(|y| (-std::f32::consts::PI..=std::f32::consts::PI).contains(y)));
}

#[test]
fn arming_needs_a_position_estimate_then_takeoff_climbs() {
    let mut sim = Sim::new(ground_scenario()).unwrap();
    assert!(sim.truth().on_ground && !sim.truth().armed);
    assert_eq!(sim.truth().mode, "LOITER");
    let arm = cmd(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    drain(&mut sim);
    sim.handle_message(GCS, arm.clone());
    let out = drain(&mut sim);
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::COMMAND_ACK(a) if a.result == MavResult::MAV_RESULT_FAILED)));
    assert!(out.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").starts_with("Arm: Need Position Estimate"))));
    // GUIDED needs a position too.
    assert_eq!(set_mode(&mut sim, 4.0), MavResult::MAV_RESULT_FAILED);

    run(&mut sim, 9.0);
    assert_eq!(set_mode(&mut sim, 4.0), MavResult::MAV_RESULT_ACCEPTED);
    let takeoff = cmd(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0]);
    assert_eq!(
        ack_of(&mut sim, takeoff.clone()),
        MavResult::MAV_RESULT_FAILED,
        "not armed"
    );
    assert_eq!(ack_of(&mut sim, arm), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(ack_of(&mut sim, takeoff.clone()), MavResult::MAV_RESULT_ACCEPTED);
    run(&mut sim, 15.0);
    let t = sim.truth();
    assert!((t.alt_m_rel - 10.0).abs() < 0.5, "alt {}", t.alt_m_rel);
    assert!(!t.on_ground && t.armed);
    assert_eq!(
        ack_of(&mut sim, takeoff),
        MavResult::MAV_RESULT_FAILED,
        "already flying"
    );
    // Disarming in flight is refused unless forced.
    let disarm = cmd(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(ack_of(&mut sim, disarm), MavResult::MAV_RESULT_FAILED);

    // LAND comes down and disarms on the ground.
    assert_eq!(set_mode(&mut sim, 9.0), MavResult::MAV_RESULT_ACCEPTED);
    run(&mut sim, 30.0);
    let t = sim.truth();
    assert!(t.on_ground && !t.armed, "alt {} armed {}", t.alt_m_rel, t.armed);
}

#[test]
fn armed_on_the_ground_without_takeoff_disarms_itself() {
    let mut sim = Sim::new(ground_scenario()).unwrap();
    run(&mut sim, 9.0);
    let arm = cmd(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(ack_of(&mut sim, arm), MavResult::MAV_RESULT_ACCEPTED);
    run(&mut sim, 5.0);
    assert!(sim.truth().armed);
    run(&mut sim, 6.0);
    assert!(!sim.truth().armed);
}

#[test]
fn message_intervals_change_rates() {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    let count = |msgs: &[MavMessage], id: u32| {
        msgs.iter()
            .filter(|m| mavlink::Message::message_id(*m) == id)
            .count()
    };
    let msgs = run(&mut sim, 10.0);
    assert!(
        (38..=42).contains(&count(&msgs, 30)),
        "ATTITUDE default 4 Hz: {}",
        count(&msgs, 30)
    );
    assert_eq!(count(&msgs, 11030), 0, "ESC telemetry off by default");
    let set = |id: f32, us: f32| {
        cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id, us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    assert_eq!(
        ack_of(&mut sim, set(30.0, 20_000.0)),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        ack_of(&mut sim, set(11030.0, 100_000.0)),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let msgs = run(&mut sim, 10.0);
    assert!(
        (498..=502).contains(&count(&msgs, 30)),
        "ATTITUDE 50 Hz: {}",
        count(&msgs, 30)
    );
    assert!(
        (99..=101).contains(&count(&msgs, 11030)),
        "ESC 10 Hz: {}",
        count(&msgs, 11030)
    );
    let esc = msgs.iter().rev().find_map(|m| match m {
        MavMessage::ESC_TELEMETRY_1_TO_4(e) => Some(e.clone()),
        _ => None,
    });
    let esc = esc.unwrap();
    for i in 0..4 {
        // A 4S pack in cV, a few amps in cA, thousands of rpm.
        assert!((1400..1700).contains(&esc.voltage[i]), "{:?}", esc.voltage);
        assert!((100..800).contains(&esc.current[i]), "{:?}", esc.current);
        assert!((3000..9000).contains(&esc.rpm[i]), "{:?}", esc.rpm);
    }
    assert_eq!(ack_of(&mut sim, set(30.0, -1.0)), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(count(&run(&mut sim, 3.0), 30), 0, "ATTITUDE disabled");
    assert_eq!(ack_of(&mut sim, set(30.0, 0.0)), MavResult::MAV_RESULT_ACCEPTED);
    assert!(
        (11..=13).contains(&count(&run(&mut sim, 3.0), 30)),
        "back to the default"
    );
    assert_eq!(
        ack_of(&mut sim, set(12345.0, 1000.0)),
        MavResult::MAV_RESULT_DENIED
    );
    // REQUEST_MESSAGE sends one after the ACK.
    drain(&mut sim);
    sim.handle_message(
        GCS,
        cmd(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    let out = drain(&mut sim);
    assert!(matches!(out[0], MavMessage::COMMAND_ACK(ref a) if a.result == MavResult::MAV_RESULT_ACCEPTED));
    assert!(matches!(out[1], MavMessage::HOME_POSITION(_)));
}

#[test]
fn constant_esc_current_mimics_ardupilot_sitl() {
    let mut s = Scenario::default();
    s.autopilot.esc_current = windhover_sitl::scenario::EscCurrent::Constant;
    let mut sim = Sim::new(s).unwrap();
    ack_of(
        &mut sim,
        cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [11030.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    let msgs = run(&mut sim, 5.0);
    let escs: Vec<ESC_TELEMETRY_1_TO_4_DATA> = msgs
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::ESC_TELEMETRY_1_TO_4(e) => Some(e),
            _ => None,
        })
        .collect();
    assert!(escs.len() > 40);
    let first = &escs[0];
    assert!(escs
        .iter()
        .all(|e| e.voltage == first.voltage && e.current == first.current));
    assert!(first.current.iter().all(|c| *c == first.current[0]));
    assert!(escs.iter().any(|e| e.rpm != first.rpm), "rpm must still move");
}

#[test]
fn px4_is_silent_until_it_hears_a_heartbeat() {
    let s = Scenario::from_toml_str("[autopilot]\nflavour = \"px4\"\n", "px4.toml").unwrap();
    let mut sim = Sim::new(s).unwrap();
    assert!(run(&mut sim, 5.0).is_empty());
    sim.handle_message(GCS, heartbeat());
    let msgs = run(&mut sim, 3.0);
    let hb = heartbeats(&msgs);
    assert!(hb.len() >= 2);
    assert_eq!(hb[0].autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb[0].custom_mode, (4 << 16) | (3 << 24), "AUTO.LOITER (HOLD)");
    assert_eq!(sim.truth().mode, "HOLD");
}

#[test]
fn px4_set_mode_esc_status_and_reposition_yaw() {
    let s = Scenario::from_toml_str(
        "[autopilot]\nflavour = \"px4\"\n[wind]\nturbulence_sd_mps = 0.1\n",
        "px4.toml",
    )
    .unwrap();
    let mut sim = Sim::new(s).unwrap();
    sim.handle_message(GCS, heartbeat());
    // POSCTL (main 3), then back to HOLD (main 4, sub 3).
    let set_mode =
        |main: f32, sub: f32| cmd(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, main, sub, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(
        ack_of(&mut sim, set_mode(3.0, 0.0)),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(sim.truth().mode, "POSCTL");
    assert_eq!(
        ack_of(&mut sim, set_mode(4.0, 3.0)),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(sim.truth().mode, "HOLD");
    // CONDITION_YAW is ArduCopter's; PX4 does not support it.
    assert_eq!(
        ack_of(
            &mut sim,
            cmd(
                MavCmd::MAV_CMD_CONDITION_YAW,
                [90.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )
        ),
        MavResult::MAV_RESULT_UNSUPPORTED
    );

    assert_eq!(
        ack_of(
            &mut sim,
            cmd(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [291.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )
        ),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        ack_of(
            &mut sim,
            cmd(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [11030.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )
        ),
        MavResult::MAV_RESULT_DENIED,
        "no ESC_TELEMETRY on PX4"
    );
    let nan = f32::NAN;
    let yaw_rad = std::f32::consts::FRAC_PI_2;
    let r = ack_of(
        &mut sim,
        cmd(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [-1.0, 0.0, 0.0, yaw_rad, nan, nan, nan],
        ),
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let before = sim.truth();
    let msgs = run(&mut sim, 8.0);
    let esc: Vec<&ESC_STATUS_DATA> = msgs
        .iter()
        .filter_map(|m| match m {
            MavMessage::ESC_STATUS(e) => Some(e),
            _ => None,
        })
        .collect();
    assert!((78..=82).contains(&esc.len()), "ESC_STATUS 10 Hz: {}", esc.len());
    assert!(esc[0].rpm.iter().all(|r| (3000..9000).contains(r)) && esc[0].current.iter().all(|c| *c > 1.0));
    assert!(esc.iter().all(|e| !msgs.is_empty() && e.index == 0));
    let t = sim.truth();
    // Within the windage offset (about 1.5 deg for PX4 in 6 m/s).
    assert!((t.yaw_deg - 90.0).abs() < 2.0, "yaw {}", t.yaw_deg);
    // NaN position = stay where you are.
    assert!((t.north_m - before.north_m).abs() < 0.5 && (t.east_m - before.east_m).abs() < 0.5);
    assert!(!msgs
        .iter()
        .any(|m| matches!(m, MavMessage::ESC_TELEMETRY_1_TO_4(_))));
}

#[test]
fn commands_for_others_are_ignored_and_unknown_ones_unsupported() {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    drain(&mut sim);
    let mut other = COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        param1: 1.0,
        param2: 5.0,
        target_system: 7,
        target_component: 1,
        ..Default::default()
    };
    sim.handle_message(GCS, MavMessage::COMMAND_LONG(other.clone()));
    assert!(drain(&mut sim).is_empty());
    assert_eq!(sim.truth().mode, "GUIDED");
    other.target_system = 0; // broadcast
    assert_eq!(
        ack_of(&mut sim, MavMessage::COMMAND_LONG(other)),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        ack_of(&mut sim, cmd(MavCmd::MAV_CMD_DO_FLIGHTTERMINATION, [0.0; 7])),
        MavResult::MAV_RESULT_UNSUPPORTED
    );
}

#[test]
fn scripted_faults() {
    let text = r#"
[wind]
turbulence_sd_mps = 0.0
[[fault]]
at_s = 2
kind = "deny_command"
command = "CONDITION_YAW"
duration_s = 3
[[fault]]
at_s = 6
kind = "link_drop"
duration_s = 2
[[fault]]
at_s = 9
kind = "mode_change"
mode = "LOITER"
[[fault]]
at_s = 10
kind = "gps_glitch"
north_m = 20
duration_s = 3
[[fault]]
at_s = 14
kind = "esc_telemetry_off"
"#;
    let mut sim = Sim::new(Scenario::from_toml_str(text, "faults.toml").unwrap()).unwrap();
    let yaw = cmd(
        MavCmd::MAV_CMD_CONDITION_YAW,
        [10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    ack_of(
        &mut sim,
        cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [11030.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    run(&mut sim, 2.5);
    assert_eq!(ack_of(&mut sim, yaw.clone()), MavResult::MAV_RESULT_DENIED);
    run(&mut sim, 3.0);
    assert_eq!(ack_of(&mut sim, yaw.clone()), MavResult::MAV_RESULT_ACCEPTED);
    run(&mut sim, 1.0);
    // Link down from 6 to 8 s: nothing out, nothing in.
    assert!(sim.link_down());
    assert!(run(&mut sim, 1.4).is_empty());
    sim.handle_message(GCS, yaw.clone());
    run(&mut sim, 0.7);
    assert!(!sim.link_down());
    assert!(sim.take_truth_events().iter().all(|e| e.t_s < 6.0 || e.t_s > 8.0));
    run(&mut sim, 1.0);
    assert_eq!(sim.truth().mode, "LOITER");
    // The glitch moves the reported position; the vehicle chases it.
    let msgs = run(&mut sim, 2.0);
    let ekf_glitch = msgs.iter().any(|m| matches!(m, MavMessage::EKF_STATUS_REPORT(e) if e.flags.contains(EkfStatusFlags::EKF_GPS_GLITCHING)));
    assert!(ekf_glitch);
    assert!(
        sim.truth().north_m < -3.0,
        "vehicle should move away from the false position: {}",
        sim.truth().north_m
    );
    let msgs = run(&mut sim, 6.0);
    let esc_after: Vec<_> = msgs
        .iter()
        .filter(|m| matches!(m, MavMessage::ESC_TELEMETRY_1_TO_4(_)))
        .collect();
    assert!(
        esc_after.len() < 25,
        "ESC telemetry should stop at 14 s: {}",
        esc_after.len()
    );
    assert_eq!(
        ack_of(
            &mut sim,
            cmd(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [11030.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )
        ),
        MavResult::MAV_RESULT_FAILED
    );
}

#[test]
fn guided_setpoints_move_the_vehicle() {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    run(&mut sim, 2.0);
    let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: 5.0,
        y: -3.0,
        z: -25.0,
        yaw: std::f32::consts::PI,
        type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    };
    sim.handle_message(GCS, MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp));
    run(&mut sim, 20.0);
    let t = sim.truth();
    assert!(
        (t.north_m - 5.0).abs() < 0.7 && (t.east_m + 3.0).abs() < 0.7 && (t.alt_m_rel - 25.0).abs() < 0.5,
        "{} {} {}",
        t.north_m,
        t.east_m,
        t.alt_m_rel
    );
    // The soft yaw loop leaves the windage's heading offset (about 2.5 deg
    // in the default 6 m/s, 60 deg off the nose, with turbulence).
    assert!((t.yaw_deg - 180.0).abs() < 3.5, "yaw {}", t.yaw_deg);
    let ev = sim.take_truth_events();
    assert!(ev
        .iter()
        .any(|e| e.command == "SET_POSITION_TARGET_LOCAL_NED" && e.result == "APPLIED"));
}

#[test]
fn hexa_and_octo_fly_and_report_all_escs() {
    for (preset, n, ty) in [
        ("hexa-x", 6, MavType::MAV_TYPE_HEXAROTOR),
        ("octo-x", 8, MavType::MAV_TYPE_OCTOROTOR),
    ] {
        let mut s = Scenario::default();
        s.vehicle.motors = windhover_sitl::scenario::MotorsSpec::Preset(preset.into());
        s.vehicle.mass_kg = 4.0;
        let mut sim = Sim::new(s).unwrap();
        ack_of(
            &mut sim,
            cmd(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [11030.0, 200_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        let msgs = run(&mut sim, 10.0);
        assert_eq!(heartbeats(&msgs)[0].mavtype, ty);
        assert!(msgs
            .iter()
            .any(|m| matches!(m, MavMessage::ESC_TELEMETRY_5_TO_8(e) if e.rpm[n - 5] > 1000)));
        let t = sim.truth();
        assert_eq!(t.motor_power_w.len(), n);
        assert!((t.alt_m_rel - 20.0).abs() < 1.0, "{preset} alt {}", t.alt_m_rel);
    }
}

#[test]
#[allow(deprecated)] // REQUEST_DATA_STREAM: superseded, still sent by ground stations
fn legacy_request_data_stream_sets_group_rates() {
    let mut sim = Sim::new(Scenario::default()).unwrap();
    sim.handle_message(
        GCS,
        MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 10,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA1,
            start_stop: 1,
        }),
    );
    assert!((sim.message_interval_s(30).unwrap() - 0.1).abs() < 1e-9);
    sim.handle_message(
        GCS,
        MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 5,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_POSITION,
            start_stop: 0,
        }),
    );
    assert_eq!(sim.message_interval_s(33), None);
    assert_eq!(sim.take_truth_events().len(), 2);
}

#[test]
fn twelve_motors_report_in_three_esc_blocks() {
    let mut s = Scenario::default();
    let motors = (0..12)
        .map(|k| windhover_sitl::scenario::MotorSpec {
            azimuth_deg: 15.0 + 30.0 * f64::from(k),
            spin: if k % 2 == 0 {
                windhover_sitl::scenario::Spin::Cw
            } else {
                windhover_sitl::scenario::Spin::Ccw
            },
        })
        .collect();
    s.vehicle.motors = windhover_sitl::scenario::MotorsSpec::List(motors);
    s.vehicle.mass_kg = 6.0;
    let mut sim = Sim::new(s).unwrap();
    ack_of(
        &mut sim,
        cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [11030.0, 200_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    let msgs = run(&mut sim, 5.0);
    let blocks = |id: u32| {
        msgs.iter()
            .filter(|m| mavlink::Message::message_id(*m) == id)
            .count()
    };
    assert!(blocks(11030) >= 20 && blocks(11031) == blocks(11030) && blocks(11032) == blocks(11030));
    assert!(msgs
        .iter()
        .any(|m| matches!(m, MavMessage::ESC_TELEMETRY_9_TO_12(e) if e.rpm.iter().all(|r| *r > 1000))));
    assert!((sim.truth().alt_m_rel - 20.0).abs() < 1.0);
}

/// Flies north at 5 m/s in GUIDED (a velocity target refreshed every
/// 0.5 s), then switches to `mode` and keeps stepping: the largest tilt
/// after the switch, how far it went on, and how far it drifted from where
/// it stopped over the next 10 s.
fn brake_into(mode: u32) -> (f64, f64, f64) {
    let mut calm = Scenario::default();
    calm.wind.speed_mps = 0.0;
    calm.wind.turbulence_sd_mps = 0.0;
    let mut sim = Sim::new(calm).unwrap();
    run(&mut sim, 2.0);
    let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
        vx: 5.0,
        type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    };
    for _ in 0..20 {
        sim.handle_message(GCS, MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp.clone()));
        run(&mut sim, 0.5);
    }
    assert!((sim.truth().vn_mps - 5.0).abs() < 0.3, "{}", sim.truth().vn_mps);
    let from = sim.truth().north_m;
    let r = set_mode(&mut sim, mode as f32);
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let mut tilt: f64 = 0.0;
    let mut stopped = None;
    for _ in 0..1500 {
        sim.step(0.01);
        drain(&mut sim);
        let t = sim.truth();
        tilt = tilt.max(t.roll_deg.abs().max(t.pitch_deg.abs()));
        if stopped.is_none() && t.vn_mps < 0.05 {
            stopped = Some(t.north_m);
        }
    }
    let stopped = stopped.expect("never stopped");
    (tilt, stopped - from, (sim.truth().north_m - stopped).abs())
}

/// A hold entered at speed brakes as the autopilots shape it: LOITER at
/// LOIT_BRK_ACCEL (2.5 m/s^2: 5 m on from 5 m/s), and holds where it
/// stopped; BRAKE stops hard.
#[test]
fn a_hold_entered_at_speed_brakes_gently_and_holds_where_it_stopped() {
    let (tilt, went_on, drift) = brake_into(5);
    // 14 deg for the deceleration, more for the loops' lag on its onset
    // (no jerk limit): 19.7 when written; BRAKE 38.5.
    assert!(tilt < 22.0, "LOITER braking leaned {tilt:.1} deg");
    assert!((4.0..7.0).contains(&went_on), "LOITER went {went_on:.1} m on");
    assert!(drift < 1.0, "LOITER moved {drift:.1} m after stopping");
    let (hard, short, _) = brake_into(17);
    assert!(
        hard > tilt + 10.0 && short < went_on - 1.5,
        "BRAKE {hard:.1} deg, {short:.1} m"
    );
}
