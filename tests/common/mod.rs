//! Test support: the daemon's core coupled to the simulator in memory, on
//! simulated time (quinn's `Pair` idea). Deterministic for a seed and far
//! faster than real time; real-socket tests are separate.

#![allow(dead_code)]

use std::path::Path;
use std::time::Duration;

use windhover::config::DaemonConfig;
use windhover::daemon::{Core, RunMode};
use windhover::point::Record;
use windhover::samples::StepSample;
use windhover_sitl::{Scenario, Sim, TruthState};

/// A daemon config from text, with the airframe given inline as text.
pub fn daemon_config(text: &str, airframe: &str) -> DaemonConfig {
    DaemonConfig::from_text(
        Path::new("test-config.toml"),
        text,
        Path::new("."),
        Some(airframe),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// Core + Sim, stepped together.
pub struct Pair {
    pub core: Core,
    pub sim: Sim,
    pub records: Vec<(Record, Vec<StepSample>)>,
    /// Truth sampled every 0.1 s of simulated time.
    pub truth: Vec<TruthState>,
    next_tick: f64,
    next_truth: f64,
    /// Drop everything the daemon sends while this returns true (fault injection).
    pub drop_uplink: Box<dyn FnMut(f64) -> bool>,
}

impl Pair {
    pub fn new(cfg: &DaemonConfig, mode: RunMode, scenario: Scenario) -> Pair {
        Pair {
            core: Core::new(cfg, mode),
            sim: Sim::new(scenario).unwrap_or_else(|e| panic!("{e}")),
            records: Vec::new(),
            truth: Vec::new(),
            next_tick: 0.0,
            next_truth: 0.0,
            drop_uplink: Box::new(|_| false),
        }
    }

    fn link_now(&self) -> Duration {
        Duration::from_secs_f64(self.sim.time_s())
    }

    /// Advance `seconds` of simulated time in 10 ms slices.
    pub fn run_for(&mut self, seconds: f64) {
        let end = self.sim.time_s() + seconds;
        while self.sim.time_s() < end {
            self.step();
        }
    }

    /// Advance until `done` holds or `limit_s` of simulated time passed; true if it held.
    pub fn run_until(&mut self, limit_s: f64, mut done: impl FnMut(&Pair) -> bool) -> bool {
        let end = self.sim.time_s() + limit_s;
        while self.sim.time_s() < end {
            self.step();
            if done(self) {
                return true;
            }
        }
        false
    }

    fn step(&mut self) {
        self.sim.step(0.01);
        let t = self.sim.time_s();
        if t >= self.next_truth {
            self.truth.push(self.sim.truth());
            self.next_truth += 0.1;
        }
        let now = self.link_now();
        while let Some((h, m)) = self.sim.poll_outgoing() {
            self.core.handle_message(now, h, m);
        }
        if t >= self.next_tick {
            self.core.handle_tick(now);
            self.next_tick += 1.0;
        }
        let header = self.core.header();
        while let Some(m) = self.core.poll_transmit() {
            if !(self.drop_uplink)(t) {
                self.sim.handle_message(header, m);
            }
        }
        while let Some(r) = self.core.poll_record() {
            self.records.push(r);
        }
    }

    /// Mean true wind (north, east) over simulated times [from_s, to_s].
    pub fn mean_true_wind(&self, from_s: f64, to_s: f64) -> (f64, f64) {
        let sel: Vec<&TruthState> = self
            .truth
            .iter()
            .filter(|s| s.t_s >= from_s && s.t_s <= to_s)
            .collect();
        let n = sel.len().max(1) as f64;
        (
            sel.iter().map(|s| s.wind_n_mps).sum::<f64>() / n,
            sel.iter().map(|s| s.wind_e_mps).sum::<f64>() / n,
        )
    }
}

/// Speed and from-direction of an air-motion vector.
pub fn speed_from(n: f64, e: f64) -> (f64, f64) {
    (n.hypot(e), (-e).atan2(-n).to_degrees().rem_euclid(360.0))
}

/// Signed smallest angle a - b, degrees.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

/// The daemon config the pair tests use: GUIDED already, quick steps.
pub fn base_config(steps: usize) -> String {
    format!(
        r#"
[link]
address = "udpout:127.0.0.1:14550"
[airframe]
file = "inline.toml"
[manoeuvre]
steps = {steps}
settle_s = 1.5
dwell_s = 3.0
[control]
take_control = true
[output]
results = "/nonexistent/never-written.jsonl"
"#
    )
}

/// An airframe for the simulator's default vehicle: the mass is weighed,
/// the drag numbers are whatever the caller calibrated.
pub fn sim_airframe(drag: &str) -> String {
    format!(
        r#"
mass_kg = 2.0
motors = "quad-x-ardupilot"
[speed.drag]
{drag}
"#
    )
}
