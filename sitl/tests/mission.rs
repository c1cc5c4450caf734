//! Missions: the upload and download protocol a ground station uses, and
//! how each flavour flies, interrupts, resumes and finishes a mission.

mod common;

use common::{cmd, drain, heartbeat, run, GCS};

use mavlink::dialects::ardupilotmega::*;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::{Scenario, Sim};

/// Hovering at 5 m in GUIDED / HOLD, no mission, no wind to speak of.
fn hovering(flavour: Flavour) -> Sim {
    let fl = if flavour == Flavour::Px4 {
        "px4"
    } else {
        "ardupilot"
    };
    let text = format!(
        "[autopilot]\nflavour = \"{fl}\"\n[wind]\nspeed_mps = 1.0\nturbulence_sd_mps = 0.05\n\
         [start]\nairborne_alt_m = 5.0\n"
    );
    let mut sim = Sim::new(Scenario::from_toml_str(&text, "mission.toml").unwrap()).unwrap();
    // PX4 talks once it has heard a heartbeat.
    sim.handle_message(GCS, heartbeat());
    sim
}

fn waypoint(seq: u16, alt_m: f32, hold_s: f32) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1: hold_s,
        // 0, 0: where the vehicle is (both firmwares take it so).
        x: 0,
        y: 0,
        z: alt_m,
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        autocontinue: 1,
        ..Default::default()
    }
}

/// Uploads `items` as a ground station does; returns the final MISSION_ACK.
fn upload(sim: &mut Sim, items: &[MISSION_ITEM_INT_DATA]) -> MavMissionResult {
    drain(sim);
    sim.handle_message(
        GCS,
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    for _ in 0..(items.len() + 5) {
        for m in drain(sim) {
            match m {
                MavMessage::MISSION_REQUEST_INT(r) => {
                    assert_eq!(
                        (r.target_system, r.target_component),
                        (255, 190),
                        "request goes to the sender"
                    );
                    sim.handle_message(
                        GCS,
                        MavMessage::MISSION_ITEM_INT(items[usize::from(r.seq)].clone()),
                    );
                }
                MavMessage::MISSION_ACK(a) => return a.mavtype,
                _ => {}
            }
        }
    }
    panic!("upload never ended");
}

/// ArduPilot: item 0 is home, then three waypoints up and RTL. PX4: the same without home.
fn profile(flavour: Flavour) -> Vec<MISSION_ITEM_INT_DATA> {
    let mut v = Vec::new();
    if flavour == Flavour::Ardupilot {
        v.push(waypoint(0, 0.0, 0.0));
    }
    for alt in [10.0, 15.0, 20.0] {
        v.push(waypoint(v.len() as u16, alt, 1.0));
    }
    let mut rtl = waypoint(v.len() as u16, 0.0, 0.0);
    rtl.command = MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH;
    v.push(rtl);
    v
}

fn set_mode(sim: &mut Sim, flavour: Flavour, name: &str) -> MavResult {
    let m = windhover_sitl::modes::Mode::from_name(flavour, name).unwrap();
    let (main, sub) = match flavour {
        Flavour::Ardupilot => (m.custom_mode as f32, 0.0),
        Flavour::Px4 => (
            ((m.custom_mode >> 16) & 0xff) as f32,
            (m.custom_mode >> 24) as f32,
        ),
    };
    drain(sim);
    sim.handle_message(
        GCS,
        cmd(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, main, sub, 0.0, 0.0, 0.0, 0.0]),
    );
    drain(sim)
        .into_iter()
        .find_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
        .expect("an ACK")
}

fn reached(msgs: &[MavMessage]) -> Vec<u16> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
            _ => None,
        })
        .collect()
}

/// Runs until MISSION_ITEM_REACHED for `seq`; the time it took.
fn run_until_reached(sim: &mut Sim, seq: u16, limit_s: f64) -> f64 {
    let t0 = sim.truth().t_s;
    for _ in 0..(limit_s * 10.0) as usize {
        if reached(&run(sim, 0.1)).contains(&seq) {
            return sim.truth().t_s - t0;
        }
    }
    panic!(
        "item {seq} not reached in {limit_s} s (mode {})",
        sim.truth().mode
    );
}

#[test]
fn upload_then_download_gives_the_mission_back() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let mut sim = hovering(flavour);
        let items = profile(flavour);
        assert_eq!(upload(&mut sim, &items), MavMissionResult::MAV_MISSION_ACCEPTED);
        sim.handle_message(
            GCS,
            MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
        );
        let count = drain(&mut sim)
            .into_iter()
            .find_map(|m| match m {
                MavMessage::MISSION_COUNT(c) => Some(c.count),
                _ => None,
            })
            .expect("MISSION_COUNT");
        assert_eq!(usize::from(count), items.len(), "{flavour:?}");
        let last = count - 1;
        let ask = |sim: &mut Sim, seq: u16| {
            sim.handle_message(
                GCS,
                MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                    seq,
                    target_system: 1,
                    target_component: 1,
                    ..Default::default()
                }),
            );
            drain(sim)
        };
        let item_of = |msgs: &[MavMessage]| {
            msgs.iter().find_map(|m| match m {
                MavMessage::MISSION_ITEM_INT(i) => Some(i.clone()),
                _ => None,
            })
        };
        let first_ask = ask(&mut sim, last);
        match flavour {
            // ArduPilot answers any item.
            Flavour::Ardupilot => {
                let item = item_of(&first_ask).expect("MISSION_ITEM_INT");
                assert_eq!(item.command, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH);
                assert_eq!(item.seq, last);
            }
            // PX4 only in order from 0: anything else aborts the transfer.
            Flavour::Px4 => {
                assert!(item_of(&first_ask).is_none());
                assert!(first_ask.iter().any(|m| matches!(
                    m,
                    MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_ERROR
                )));
                sim.handle_message(
                    GCS,
                    MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                        target_system: 1,
                        target_component: 1,
                        ..Default::default()
                    }),
                );
                drain(&mut sim);
                for seq in 0..=last {
                    let item = item_of(&ask(&mut sim, seq)).expect("in order, every item");
                    assert_eq!(item.seq, seq);
                    if seq == last {
                        assert_eq!(item.command, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH);
                    }
                }
            }
        }
    }
}

#[test]
fn bad_uploads_are_refused_and_a_silent_sender_times_out() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let mut sim = hovering(flavour);
        let mut items = profile(flavour);
        items[1].frame = MavFrame::MAV_FRAME_BODY_FRD;
        assert_eq!(
            upload(&mut sim, &items),
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME
        );
        // Entering the mission mode with no mission is refused.
        assert_ne!(
            set_mode(&mut sim, flavour, mission_name(flavour)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        // A count and then nothing: re-asked, then given up.
        sim.handle_message(
            GCS,
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: 3,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
        );
        let msgs = run(&mut sim, 8.0);
        let asks = msgs
            .iter()
            .filter(|m| matches!(m, MavMessage::MISSION_REQUEST_INT(r) if r.seq == 0))
            .count();
        assert!(asks >= 3, "{flavour:?}: asked {asks} times");
        assert!(msgs.iter().any(|m| matches!(
            m,
            MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
        )));
    }
    // PX4 checks every item; ArduCopter takes unknown ones and skips them in flight.
    let mut px4 = hovering(Flavour::Px4);
    let mut items = profile(Flavour::Px4);
    items[1].command = MavCmd::MAV_CMD_DO_WINCH;
    assert_eq!(
        upload(&mut px4, &items),
        MavMissionResult::MAV_MISSION_UNSUPPORTED
    );
    let mut ap = hovering(Flavour::Ardupilot);
    let mut items = profile(Flavour::Ardupilot);
    items[2].command = MavCmd::MAV_CMD_DO_WINCH;
    assert_eq!(upload(&mut ap, &items), MavMissionResult::MAV_MISSION_ACCEPTED);
}

fn mission_name(flavour: Flavour) -> &'static str {
    match flavour {
        Flavour::Ardupilot => "AUTO",
        Flavour::Px4 => "MISSION",
    }
}

fn hold_name(flavour: Flavour) -> &'static str {
    match flavour {
        Flavour::Ardupilot => "GUIDED",
        Flavour::Px4 => "HOLD",
    }
}

/// Reached is sent after the hold; leaving the mission mode stops the
/// mission, and coming back flies the next item, not the one reached.
#[test]
fn interrupted_mission_resumes_at_the_next_item() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let mut sim = hovering(flavour);
        let first = if flavour == Flavour::Ardupilot { 1 } else { 0 };
        assert_eq!(
            upload(&mut sim, &profile(flavour)),
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
        assert_eq!(
            set_mode(&mut sim, flavour, mission_name(flavour)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run_until_reached(&mut sim, first, 60.0);
        let alt = sim.truth().alt_m_rel;
        assert!((alt - 10.0).abs() < 1.0, "{flavour:?}: reached at {alt}");
        // The companion takes over for a while: the vehicle stays put.
        assert_eq!(
            set_mode(&mut sim, flavour, hold_name(flavour)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let msgs = run(&mut sim, 20.0);
        assert!(reached(&msgs).is_empty(), "{flavour:?}: the mission went on");
        assert!((sim.truth().alt_m_rel - 10.0).abs() < 1.5, "{flavour:?}");
        // Given back: on to the 15 m waypoint.
        assert_eq!(
            set_mode(&mut sim, flavour, mission_name(flavour)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run_until_reached(&mut sim, first + 1, 60.0);
        assert!((sim.truth().alt_m_rel - 15.0).abs() < 1.0, "{flavour:?}");
        // The rest, through RTL to the ground.
        run_until_reached(&mut sim, first + 3, 200.0);
        let t = sim.truth();
        assert!(t.on_ground && !t.armed, "{flavour:?}: {t:?}");
    }
}

/// A finished mission: ArduCopter loiters in AUTO and starts the mission
/// again from its first item when AUTO is entered anew; PX4 hands over to
/// HOLD and flies nothing more.
#[test]
fn finished_mission_restarts_on_ardupilot_and_not_on_px4() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let mut sim = hovering(flavour);
        let first: u16 = if flavour == Flavour::Ardupilot { 1 } else { 0 };
        let items: Vec<_> = profile(flavour)
            .into_iter()
            .take(usize::from(first) + 1)
            .collect();
        assert_eq!(upload(&mut sim, &items), MavMissionResult::MAV_MISSION_ACCEPTED);
        assert_eq!(
            set_mode(&mut sim, flavour, mission_name(flavour)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run_until_reached(&mut sim, first, 60.0);
        run(&mut sim, 2.0);
        let after = match flavour {
            Flavour::Ardupilot => "AUTO",
            Flavour::Px4 => "HOLD",
        };
        assert_eq!(sim.truth().mode, after, "{flavour:?}");
        assert_eq!(
            set_mode(&mut sim, flavour, hold_name(flavour)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        // Move off the waypoint so that flying it again shows.
        sim.handle_message(
            GCS,
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
                z: -16.0,
                type_mask: PositionTargetTypemask::from_bits_truncate(0b1111_1111_1000),
                target_system: 1,
                target_component: 1,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                ..Default::default()
            }),
        );
        if flavour == Flavour::Ardupilot {
            run(&mut sim, 10.0);
            assert!(sim.truth().alt_m_rel > 14.0);
            assert_eq!(
                set_mode(&mut sim, flavour, "AUTO"),
                MavResult::MAV_RESULT_ACCEPTED
            );
            let took = run_until_reached(&mut sim, first, 60.0);
            assert!(
                (sim.truth().alt_m_rel - 10.0).abs() < 1.0,
                "flew the first item again, in {took:.0} s"
            );
        } else {
            run(&mut sim, 2.0);
            let _ = set_mode(&mut sim, flavour, "MISSION");
            let msgs = run(&mut sim, 20.0);
            assert!(reached(&msgs).is_empty(), "PX4 flew a finished mission again");
            assert_eq!(sim.truth().mode, "HOLD");
        }
    }
}
