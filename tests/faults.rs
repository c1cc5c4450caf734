//! Faults, injected through the simulator's `[[fault]]` entries or by the
//! in-memory link, and what the daemon does about each. The fault table
//! in docs/src/safety.md points here.

mod common;

use common::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use windhover::daemon::RunMode;
use windhover_sitl::Scenario;

const CALIBRATED: &str = include_str!("../config/airframes/sitl-quad.toml");

fn scenario_with(faults: &str, extra: &str) -> Scenario {
    let text = format!("[run]\nseed = 5\n{extra}\n{faults}");
    Scenario::from_toml_str(&text, "test scenario").unwrap_or_else(|e| panic!("{e}"))
}

fn pair(steps: usize, mode: RunMode, scenario: Scenario) -> Pair {
    Pair::new(&daemon_config(&base_config(steps), CALIBRATED), mode, scenario)
}

#[test]
fn pilot_mode_change_stops_commanding_at_once() {
    let s = scenario_with(
        "[[fault]]\nat_s = 25.0\nkind = \"mode_change\"\nmode = \"LOITER\"\n",
        "",
    );
    let mut p = pair(16, RunMode::MeasureOnce, s);
    assert!(p.run_until(120.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert!(r.status.to_string().contains("LOITER"), "{}", r.status);
    assert!(
        !p.records[0].1.is_empty() && p.records[0].1.len() < 16,
        "partial samples kept"
    );
    let i = abort_index(&p);
    // Seen within one HEARTBEAT period of the switch.
    assert!(p.sent[i].0 < 25.0 + 1.2, "abort at {}", p.sent[i].0);
    p.run_for(30.0);
    let after = commands_after(&p, i);
    assert!(after.is_empty(), "commands after the pilot took over: {after:?}");
    assert_eq!(p.sim.truth().mode, "LOITER");
}

#[test]
fn link_loss_mid_turn_aborts_and_keeps_partial_data() {
    let s = scenario_with(
        "[[fault]]\nat_s = 20.0\nkind = \"link_drop\"\nduration_s = 12.0\n",
        "",
    );
    let mut p = pair(16, RunMode::Daemon, s);
    p.run_for(3.0);
    p.deliver_from_gcs(user_1(0.0));
    assert!(p.run_until(60.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert!(r.status.to_string().contains("link"), "{}", r.status);
    assert!(!p.records[0].1.is_empty(), "partial samples kept");
    let i = abort_index(&p);
    // Nothing is commanded after the loss, even when the link is back.
    p.run_for(20.0);
    assert!(commands_after(&p, i).is_empty(), "{:?}", commands_after(&p, i));
    // A new trigger after the link returns checks afresh and measures.
    p.deliver_from_gcs(user_1(0.0));
    assert!(p.run_until(120.0, |p| p.records.len() == 2));
    assert_eq!(p.records[1].0.status, windhover::point::Status::Ok);
}

/// A radio's outage of a few seconds: nothing is sent meanwhile (the
/// autopilot holds the point), and the point goes on when the link is
/// back.
#[test]
fn a_short_link_outage_mid_turn_pauses_the_point() {
    let s = scenario_with(
        "[[fault]]\nat_s = 20.0\nkind = \"link_drop\"\nduration_s = 6.0\n",
        "",
    );
    let mut p = pair(16, RunMode::Daemon, s);
    p.run_for(3.0);
    p.deliver_from_gcs(user_1(0.0));
    assert!(p.run_until(200.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok, "{}", r.status);
    assert_eq!(r.steps.len(), 16);
    // Nothing but HEARTBEATs went out while the autopilot was silent
    // (from 3 s into the outage to its end).
    let during: Vec<_> = p
        .sent
        .iter()
        .filter(|(t, m)| *t > 23.5 && *t < 26.0 && !matches!(m, MavMessage::HEARTBEAT(_)))
        .map(|(t, m)| format!("{t:.2}: {m:?}"))
        .collect();
    assert!(during.is_empty(), "{during:?}");
}

#[test]
fn a_denied_yaw_is_retried_then_aborted_and_the_mode_restored() {
    let s = scenario_with(
        "[[fault]]\nat_s = 0.0\nkind = \"deny_command\"\ncommand = \"CONDITION_YAW\"\n",
        "[start]\nlat_deg = 56.0\nlon_deg = 85.0\nalt_m_msl = 100.0\nairborne_alt_m = 20.0\nmode = \"LOITER\"\n",
    );
    let mut p = pair(4, RunMode::MeasureOnce, s);
    assert!(p.run_until(60.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert!(
        r.status.to_string().contains("denied after 3 attempts"),
        "{}",
        r.status
    );
    let yaws = p
        .sent
        .iter()
        .filter(|(_, m)| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_CONDITION_YAW))
        .count();
    assert_eq!(yaws, 3);
    p.run_for(5.0);
    assert_eq!(p.sim.truth().mode, "LOITER", "handed back to the mode it found");
}

#[test]
fn esc_telemetry_off_falls_back_and_says_so() {
    let s = scenario_with("[[fault]]\nat_s = 0.0\nkind = \"esc_telemetry_off\"\n", "");
    let mut p = pair(4, RunMode::MeasureOnce, s);
    assert!(p.run_until(60.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(r.power_signal, windhover::point::PowerSignal::ServoPwm);
    assert!(
        r.power_fallback
            .as_deref()
            .unwrap_or("")
            .contains("esc_power missing"),
        "{:?}",
        r.power_fallback
    );
}

#[test]
fn constant_esc_current_like_ardupilot_sitl_falls_back_to_rpm() {
    let s = scenario_with("", "[autopilot]\nesc_current = \"constant\"\n");
    let mut p = pair(4, RunMode::MeasureOnce, s);
    assert!(p.run_until(60.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(
        r.power_signal,
        windhover::point::PowerSignal::EscRpm,
        "{:?}",
        r.power_fallback
    );
}

#[test]
fn a_gps_glitch_beyond_abort_drift_aborts() {
    let s = scenario_with(
        "[[fault]]\nat_s = 12.0\nkind = \"gps_glitch\"\nnorth_m = 20.0\n",
        "",
    );
    let mut p = pair(16, RunMode::MeasureOnce, s);
    assert!(p.run_until(60.0, |p| !p.records.is_empty()));
    assert!(
        p.records[0].0.status.to_string().contains("> abort_drift_m"),
        "{}",
        p.records[0].0.status
    );
}

/// A jump beyond max_drift_m (8) but within abort_drift_m (16): the
/// autopilot flies back to where it thinks the point is, the step pauses
/// meanwhile, and the point completes with no sample taken out there.
#[test]
fn a_gps_glitch_within_abort_drift_pauses_the_step_and_completes() {
    let s = scenario_with(
        "[[fault]]\nat_s = 12.0\nkind = \"gps_glitch\"\nnorth_m = 11.0\nduration_s = 4.0\n",
        "",
    );
    // Flying back 11 m into the wind leans the simulated quad past the
    // default 30 deg; this test is about the pause, so allow 40.
    let text = format!("{}[safety]\nmax_tilt_deg = 40.0\n", base_config(16));
    let mut p = Pair::new(&daemon_config(&text, CALIBRATED), RunMode::MeasureOnce, s);
    assert!(p.run_until(200.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(r.steps.len(), 16);
    let texts: Vec<String> = p
        .sent
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect();
    assert!(texts.iter().any(|t| t.contains("pausing")), "{texts:?}");
    assert!(texts.iter().any(|t| t.contains("resuming")), "{texts:?}");
}

#[test]
fn stale_attitude_aborts_and_hands_back() {
    let s = scenario_with("", "");
    let mut p = pair(16, RunMode::MeasureOnce, s);
    // From t = 15 s only HEARTBEATs reach the daemon.
    p.downlink = Box::new(|t, m| t > 15.0 && !matches!(m, MavMessage::HEARTBEAT(_)));
    assert!(p.run_until(60.0, |p| !p.records.is_empty()));
    assert!(
        p.records[0].0.status.to_string().contains("stale"),
        "{}",
        p.records[0].0.status
    );
}

#[test]
fn nan_telemetry_is_rejected_per_message_and_counted() {
    let s = scenario_with("", "");
    let mut p = pair(4, RunMode::MeasureOnce, s);
    let mut k = 0u32;
    p.downlink = Box::new(move |_, m| {
        if let MavMessage::ATTITUDE(a) = m {
            k += 1;
            if k % 10 == 0 {
                a.roll = f32::NAN;
            }
            if k % 17 == 0 {
                a.yawspeed = f32::INFINITY;
            }
        }
        false
    });
    assert!(p.run_until(60.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert!(r.rejected_messages > 10, "{}", r.rejected_messages);
    assert!(r.speed_mps.unwrap().is_finite());
}

#[test]
fn a_vehicle_on_the_ground_is_never_armed() {
    let s = scenario_with("", "[start]\nlat_deg = 56.0\nlon_deg = 85.0\nalt_m_msl = 100.0\n");
    let mut p = pair(4, RunMode::MeasureOnce, s);
    p.run_for(20.0);
    assert!(p.records.is_empty());
    let (_, why) = p.core.refused().expect("the trigger is refused");
    assert!(why.contains("not armed"), "{why}");
    let cmds: Vec<_> = p
        .sent
        .iter()
        .filter(|(_, m)| matches!(m, MavMessage::COMMAND_LONG(c) if c.command != mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL))
        .collect();
    assert!(cmds.is_empty(), "{cmds:?}");
    assert!(!p.sim.truth().armed);
}
