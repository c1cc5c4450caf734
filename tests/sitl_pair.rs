//! The daemon core against the simulator, in memory.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover_sitl::Scenario;

#[test]
fn a_sixteen_step_point_in_memory() {
    let cfg = daemon_config(
        &base_config(16),
        &sim_airframe("cd_area_m2 = 0.05\nlinear_coeff = 0.3"),
    );
    let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, Scenario::default());
    let done = pair.run_until(300.0, |p| !p.records.is_empty());
    assert!(done, "no record after 300 s simulated");
    let (r, samples) = &pair.records[0];
    eprintln!("{}", serde_json::to_string_pretty(r).unwrap());
    assert_eq!(r.status, "ok");
    assert_eq!(samples.len(), 16);
    let t_end = pair.sim.time_s();
    let (n, e) = pair.mean_true_wind(t_end - r.duration_s, t_end);
    let (ts, tf) = speed_from(n, e);
    eprintln!("truth {ts:.2} m/s from {tf:.1}; duration {:.1}", r.duration_s);
}
