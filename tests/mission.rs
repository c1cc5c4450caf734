//! `[trigger] mission`: a vertical profile planned as mission
//! waypoints. At each waypoint reached in AUTO / AUTO.MISSION the daemon
//! takes control, measures, and gives the vehicle back to the mission,
//! which goes on to the next waypoint and finishes. The daemon core and
//! the simulator in memory, both autopilot flavours; the `windhover run`
//! daemon over a real socket at the end.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

const FLAVOURS: [Flavour; 2] = [Flavour::Ardupilot, Flavour::Px4];

/// Three waypoints straight up (10, 20, 30 m, 2 s hold each), then RTL.
const PROFILE: &str = r#"
[[mission]]
command = "waypoint"
alt_m = 10.0
hold_s = 2.0
[[mission]]
command = "waypoint"
alt_m = 20.0
hold_s = 2.0
[[mission]]
command = "waypoint"
alt_m = 30.0
hold_s = 2.0
[[mission]]
command = "rtl"
"#;

fn mission_mode(flavour: Flavour) -> &'static str {
    match flavour {
        Flavour::Ardupilot => "AUTO",
        Flavour::Px4 => "MISSION",
    }
}

/// The vehicle hovering at 5 m in the mission mode with `mission` loaded.
fn scenario(flavour: Flavour, mission: &str, extra: &str) -> Scenario {
    let fl = if flavour == Flavour::Px4 {
        "px4"
    } else {
        "ardupilot"
    };
    let text = format!(
        "[autopilot]\nflavour = \"{fl}\"\n[run]\nseed = 43\n[wind]\nspeed_mps = 4.0\nfrom_deg = 250.0\n\
         [start]\nairborne_alt_m = 5.0\nmode = \"{}\"\n{mission}\n{extra}",
        mission_mode(flavour)
    );
    Scenario::from_toml_str(&text, "mission test").unwrap_or_else(|e| panic!("{e}"))
}

fn pair(flavour: Flavour, mission: &str, trigger: &str, extra: &str) -> Pair {
    let text = base_config(4) + "[trigger]\n" + trigger;
    Pair::new(
        &daemon_config(&text, GUESS_AIRFRAME),
        RunMode::Daemon,
        scenario(flavour, mission, extra),
    )
}

/// ArduPilot numbers its first item after home 1, PX4 its first 0.
fn first_item(flavour: Flavour) -> u16 {
    match flavour {
        Flavour::Ardupilot => 1,
        Flavour::Px4 => 0,
    }
}

/// The whole profile: a point at each waypoint's height, each `ok`, the
/// mission resumed after each and finished (home, landed, disarmed).
#[test]
fn three_height_mission_measures_at_each_waypoint_and_finishes() {
    for flavour in FLAVOURS {
        let mut p = pair(flavour, PROFILE, "mission = true\n", "");
        let landed = p.run_until(600.0, |p| {
            let t = p.sim.truth();
            t.on_ground && !t.armed
        });
        let texts = p.status_texts();
        assert!(landed, "{flavour:?}: mission never finished: {texts:?}");
        let recs: Vec<_> = p.records.iter().map(|(r, _)| r).collect();
        assert_eq!(recs.len(), 3, "{flavour:?}: {texts:?}");
        for (r, want) in recs.iter().zip([10.0, 20.0, 30.0]) {
            assert_eq!(r.status, windhover::point::Status::Ok, "{flavour:?} at {want} m");
            assert!(
                (r.alt_m_rel - want).abs() < 2.0,
                "{flavour:?}: point at {} m, waypoint at {want} m",
                r.alt_m_rel
            );
            assert_eq!(r.steps.len(), 4);
        }
        // After each point the mission mode came back.
        let restored = texts
            .iter()
            .filter(|t| t.contains(&format!("restoring {}", mission_mode(flavour))))
            .count();
        assert_eq!(restored, 3, "{flavour:?}: {texts:?}");
        let t = p.sim.truth();
        assert!(
            t.north_m.hypot(t.east_m) < 3.0,
            "{flavour:?}: landed {:.1} m from home",
            t.north_m.hypot(t.east_m)
        );
        // The RTL item ends the mission: nothing measured there.
        assert!(
            !texts.iter().any(|t| t.contains("ends the mission")),
            "{flavour:?}: {texts:?}"
        );
    }
}

/// `mission = [N]`: only that item is measured; the others fly past.
#[test]
fn listed_items_only() {
    for flavour in FLAVOURS {
        let second = first_item(flavour) + 1;
        let mut p = pair(flavour, PROFILE, &format!("mission = [{second}]\n"), "");
        assert!(
            p.run_until(600.0, |p| !p.sim.truth().armed),
            "{flavour:?}: {:?}",
            p.status_texts()
        );
        assert_eq!(p.records.len(), 1, "{flavour:?}");
        let r = &p.records[0].0;
        assert_eq!(r.status, windhover::point::Status::Ok);
        assert!((r.alt_m_rel - 20.0).abs() < 2.0, "{flavour:?}: {}", r.alt_m_rel);
    }
}

/// A waypoint the preconditions refuse (here: below `min_alt_m`) is
/// skipped with one STATUSTEXT saying why (PX4 repeats MISSION_ITEM_REACHED
/// ten times; a repeat is not a new waypoint), the mission flies on
/// untouched, and the later waypoints are measured.
#[test]
fn refused_waypoint_is_skipped_once_and_the_mission_goes_on() {
    for flavour in FLAVOURS {
        let trigger = "mission = true\n[safety]\nmin_alt_m = 15.0\n";
        let mut p = pair(flavour, PROFILE, trigger, "");
        assert!(
            p.run_until(600.0, |p| !p.sim.truth().armed),
            "{flavour:?}: {:?}",
            p.status_texts()
        );
        let texts = p.status_texts();
        let refused: Vec<_> = texts.iter().filter(|t| t.contains("below min_alt_m")).collect();
        assert_eq!(refused.len(), 1, "{flavour:?}: {texts:?}");
        assert!(
            refused[0].contains(&format!("item {}", first_item(flavour))),
            "{flavour:?}: {refused:?}"
        );
        let alts: Vec<f64> = p.records.iter().map(|(r, _)| r.alt_m_rel.round()).collect();
        assert_eq!(alts, vec![20.0, 30.0], "{flavour:?}: {texts:?}");
    }
}

/// A waypoint that is the mission's last item gets no point: ArduCopter
/// would start the finished mission again from its first item when given
/// AUTO back, and PX4 would only loiter. The vehicle stays with its mission.
#[test]
fn no_point_at_the_last_item() {
    let single = "[[mission]]\ncommand = \"waypoint\"\nalt_m = 12.0\nhold_s = 1.0\n";
    for flavour in FLAVOURS {
        let mut p = pair(flavour, single, "mission = true\n", "");
        p.run_for(60.0);
        let texts = p.status_texts();
        assert!(p.records.is_empty(), "{flavour:?}: {texts:?}");
        assert!(
            texts.iter().any(|t| t.contains("ends the mission")),
            "{flavour:?}: {texts:?}"
        );
        // Nobody took the vehicle: ArduCopter loiters in AUTO, PX4 in HOLD.
        let want = match flavour {
            Flavour::Ardupilot => "AUTO",
            Flavour::Px4 => "HOLD",
        };
        let t = p.sim.truth();
        assert_eq!(t.mode, want, "{flavour:?}");
        assert!((t.alt_m_rel - 12.0).abs() < 1.5, "{flavour:?}: {}", t.alt_m_rel);
        assert!(
            !p.sent.iter().any(|(_, m)| matches!(
                m,
                mavlink::dialects::ardupilotmega::MavMessage::COMMAND_LONG(c)
                    if c.command == mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_DO_SET_MODE
            )),
            "{flavour:?}: the daemon changed the mode"
        );
    }
}

fn wp(alt: f64) -> String {
    format!("[[mission]]\ncommand = \"waypoint\"\nalt_m = {alt}\nhold_s = 2.0\n")
}

const DO_ITEM: &str = "[[mission]]\ncommand = \"do_change_speed\"\n";

/// DO items, which the autopilots report reached too, get no point (the
/// daemon downloads the mission up to the item and reads its command);
/// and a waypoint followed only by DO items is the mission's end: no point.
#[test]
fn do_items_and_the_last_navigation_item_get_no_point() {
    for flavour in FLAVOURS {
        let mission =
            wp(10.0) + DO_ITEM + &wp(20.0) + &wp(30.0) + DO_ITEM + "[[mission]]\ncommand = \"rtl\"\n";
        let mut p = pair(flavour, &mission, "mission = true\n", "");
        assert!(
            p.run_until(600.0, |p| !p.sim.truth().armed),
            "{flavour:?}: {:?}",
            p.status_texts()
        );
        let alts: Vec<f64> = p.records.iter().map(|(r, _)| r.alt_m_rel.round()).collect();
        assert_eq!(
            alts,
            vec![10.0, 20.0, 30.0],
            "{flavour:?}: {:?}",
            p.status_texts()
        );
        assert!(p.records.iter().all(|(r, _)| r.status.is_ok()));

        let tail = wp(10.0) + &wp(20.0) + DO_ITEM;
        let mut p = pair(flavour, &tail, "mission = true\n", "");
        p.run_for(120.0);
        let texts = p.status_texts();
        let alts: Vec<f64> = p.records.iter().map(|(r, _)| r.alt_m_rel.round()).collect();
        assert_eq!(alts, vec![10.0], "{flavour:?}: {texts:?}");
        let ends = texts.iter().filter(|t| t.contains("ends the mission")).count();
        assert_eq!(ends, 1, "{flavour:?}: {texts:?}");
    }
}

/// The pilot switches to a position mode mid-point: the point stops at
/// once, the mode is not taken back, and the mission does not resume.
#[test]
fn pilot_mode_change_mid_point_wins_over_the_mission() {
    for flavour in FLAVOURS {
        let pilot = match flavour {
            Flavour::Ardupilot => "LOITER",
            Flavour::Px4 => "POSCTL",
        };
        let mut p = pair(flavour, PROFILE, "mission = true\n", "");
        // Into the first point's turn.
        assert!(
            p.run_until(120.0, |p| p.status_texts().iter().any(|t| t.contains("turn of"))),
            "{flavour:?}: {:?}",
            p.status_texts()
        );
        p.run_for(3.0);
        let mode = windhover_sitl::modes::Mode::from_name(flavour, pilot).expect("mode");
        let (main, sub) = match flavour {
            Flavour::Ardupilot => (mode.custom_mode as f32, 0.0),
            Flavour::Px4 => (
                ((mode.custom_mode >> 16) & 0xff) as f32,
                (mode.custom_mode >> 24) as f32,
            ),
        };
        p.sim.handle_message(
            mavlink::MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: 0,
            },
            mavlink::dialects::ardupilotmega::MavMessage::COMMAND_LONG(
                mavlink::dialects::ardupilotmega::COMMAND_LONG_DATA {
                    command: mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_DO_SET_MODE,
                    param1: 1.0,
                    param2: main,
                    param3: sub,
                    target_system: 1,
                    target_component: 1,
                    ..Default::default()
                },
            ),
        );
        p.run_for(60.0);
        assert_eq!(p.records.len(), 1, "{flavour:?}");
        assert!(
            p.records[0].0.status.to_string().contains("pilot has control"),
            "{flavour:?}: {}",
            p.records[0].0.status
        );
        let t = p.sim.truth();
        assert_eq!(t.mode, pilot, "{flavour:?}");
        assert!(t.armed && !t.on_ground, "{flavour:?}");
    }
}

/// Over a real socket: the `windhover run` daemon flies the three-height
/// mission with the simulator as ArduPilot and as PX4.
#[test]
fn mission_over_udp_with_the_daemon() {
    use std::time::Duration;
    for (flavour, name) in [(Flavour::Ardupilot, "mission-ap"), (Flavour::Px4, "mission-px4")] {
        let dir = temp_dir(name);
        let mut sc = scenario(flavour, PROFILE, "");
        sc.run.speedup = 10.0;
        let sim = SimServer::start(sc, "udpin:127.0.0.1:0", &dir);
        let cfg = write_daemon_config(
            &dir,
            &format!("udpout:{}", sim.addr),
            4,
            "[trigger]\nmission = true\n",
        );
        let child = spawn_daemon(&cfg);
        let recs = wait_for_records(&dir.join("results.jsonl"), 3, Duration::from_secs(90));
        // Let the mission's RTL land the vehicle.
        let landed = (0..600).any(|_| {
            std::thread::sleep(Duration::from_millis(100));
            last_truth(&sim.truth).is_some_and(|v| v["armed"] == false && v["on_ground"] == true)
        });
        let status = terminate(child);
        assert!(status.success(), "{flavour:?}: exit after SIGTERM: {status:?}");
        assert_eq!(recs.len(), 3, "{flavour:?}: {recs:?}");
        for (r, want) in recs.iter().zip([10.0, 20.0, 30.0]) {
            assert_eq!(r.status, windhover::point::Status::Ok, "{flavour:?}");
            assert!((r.alt_m_rel - want).abs() < 2.0, "{flavour:?}: {}", r.alt_m_rel);
        }
        assert!(landed, "{flavour:?}: the mission did not finish");
    }
}

fn last_truth(path: &std::path::Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines().rev().find_map(|l| {
        serde_json::from_str::<serde_json::Value>(l)
            .ok()
            .filter(|v| v.get("armed").is_some())
    })
}
