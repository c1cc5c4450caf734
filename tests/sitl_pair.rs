//! The daemon core against the simulator, in memory.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover_sitl::Scenario;

#[test]
fn a_sixteen_step_point_in_memory() {
    // The calibrated airframe, not the simulator's own body coefficients:
    // its arms' cross-flow drag is not in them, so handing the estimator
    // the simulator's numbers would be both cheating and wrong.
    let cfg = daemon_config(
        &base_config(16),
        include_str!("../config/airframes/sitl-quad.toml"),
    );
    let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, Scenario::default());
    let done = pair.run_until(300.0, |p| !p.records.is_empty());
    assert!(done, "no record after 300 s simulated");
    let (r, samples) = &pair.records[0];
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(samples.len(), 16);
    let t_end = pair.sim.time_s();
    let (n, e) = pair.mean_true_wind(t_end - r.duration_s, t_end);
    let (ts, tf) = speed_from(n, e);
    eprintln!("truth {ts:.2} m/s from {tf:.1}; duration {:.1}", r.duration_s);
    let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
    assert!((s - ts).abs() < 0.3, "{s} vs {ts}");
    assert!(angle_diff(f, tf).abs() < 5.0, "{f} vs {tf}");
    // Deterministic: the same seed flies the same point.
    let mut again = Pair::new(&cfg, RunMode::MeasureOnce, Scenario::default());
    assert!(again.run_until(300.0, |p| !p.records.is_empty()));
    assert_eq!(again.records[0].0.speed_mps, r.speed_mps);
}

#[test]
fn a_gcs_trigger_is_acknowledged_and_measured() {
    use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};
    let cfg = daemon_config(&base_config(4), GUESS_AIRFRAME);
    let mut pair = Pair::new(&cfg, RunMode::Daemon, Scenario::default());
    pair.run_for(5.0);
    assert!(pair.records.is_empty(), "the daemon measured without being asked");
    pair.deliver_from_gcs(user_1(0.0));
    pair.run_for(1.0);
    // Busy: a second trigger is temporarily rejected, with a reason.
    pair.deliver_from_gcs(user_1(0.0));
    pair.run_for(0.5);
    assert_eq!(
        pair.acks(MavCmd::MAV_CMD_USER_1),
        vec![
            MavResult::MAV_RESULT_ACCEPTED,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        ]
    );
    assert!(pair.run_until(120.0, |p| !p.records.is_empty()));
    assert_eq!(pair.records[0].0.status, windhover::point::Status::Ok);
    // Unknown commands to our component are answered too.
    use mavlink::dialects::ardupilotmega as apm;
    pair.deliver_from_gcs(apm::MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_DO_SET_SERVO,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    }));
    pair.run_for(0.1);
    assert_eq!(
        pair.acks(MavCmd::MAV_CMD_DO_SET_SERVO),
        vec![MavResult::MAV_RESULT_UNSUPPORTED]
    );
}

#[test]
fn an_unknown_trigger_is_denied_not_guessed() {
    use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};
    let cfg = daemon_config(&base_config(4), GUESS_AIRFRAME);
    let mut pair = Pair::new(&cfg, RunMode::Daemon, Scenario::default());
    pair.run_for(3.0);
    for p1 in [7.0, -3.0, 2.6, f32::NAN] {
        pair.deliver_from_gcs(user_1(p1));
        pair.run_for(0.5);
    }
    pair.run_for(30.0);
    assert_eq!(
        pair.acks(MavCmd::MAV_CMD_USER_1),
        vec![MavResult::MAV_RESULT_DENIED; 4]
    );
    assert!(pair.records.is_empty(), "nothing was measured");
}

#[test]
fn a_disabled_mavlink_trigger_is_denied() {
    use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};
    let text = base_config(4) + "[trigger]\nmavlink_command = false\n";
    let cfg = daemon_config(&text, GUESS_AIRFRAME);
    let mut pair = Pair::new(&cfg, RunMode::Daemon, Scenario::default());
    pair.run_for(3.0);
    pair.deliver_from_gcs(user_1(0.0));
    pair.run_for(30.0);
    assert_eq!(
        pair.acks(MavCmd::MAV_CMD_USER_1),
        vec![MavResult::MAV_RESULT_DENIED]
    );
    assert!(pair.records.is_empty());
}
