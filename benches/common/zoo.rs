//! The zoo: the simulator's four airframes (`sitl/scenarios/zoo/`), each
//! with the user's tape-measure guess and the calibration shipped for it
//! (`config/airframes/`); the two-thread runner the benches fly their
//! cases with; and one exchange of messages between the daemon's core and
//! the simulator. Shared by the accuracy and turbulence benches; each uses
//! a part of it.
#![allow(dead_code)]

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use windhover::daemon::Core;
use windhover_sitl::Sim;

/// One airframe of the zoo.
pub struct Zoo {
    /// Its name.
    pub name: &'static str,
    /// The simulator scenario.
    pub scenario: &'static str,
    /// The user's guess.
    pub uncalibrated: &'static str,
    /// The calibration `windhover calibrate` fitted on the simulator.
    pub calibrated: &'static str,
}

/// Every zoo airframe.
pub const ZOO: [Zoo; 4] = [
    Zoo {
        name: "quad-5inch",
        scenario: include_str!("../../sitl/scenarios/zoo/quad-5inch.toml"),
        uncalibrated: include_str!("../../config/airframes/quad-5inch-uncalibrated.toml"),
        calibrated: include_str!("../../config/airframes/quad-5inch.toml"),
    },
    Zoo {
        name: "x500-ardupilot",
        scenario: include_str!("../../sitl/scenarios/zoo/x500-ardupilot.toml"),
        uncalibrated: include_str!("../../config/airframes/x500-ardupilot-uncalibrated.toml"),
        calibrated: include_str!("../../config/airframes/x500-ardupilot.toml"),
    },
    Zoo {
        name: "x500-px4",
        scenario: include_str!("../../sitl/scenarios/zoo/x500-px4.toml"),
        uncalibrated: include_str!("../../config/airframes/x500-px4-uncalibrated.toml"),
        calibrated: include_str!("../../config/airframes/x500-px4.toml"),
    },
    Zoo {
        name: "hexa-6kg",
        scenario: include_str!("../../sitl/scenarios/zoo/hexa-6kg.toml"),
        uncalibrated: include_str!("../../config/airframes/hexa-6kg-uncalibrated.toml"),
        calibrated: include_str!("../../config/airframes/hexa-6kg.toml"),
    },
];

/// Run `cases` on two threads; results in case order (deterministic).
pub fn run_parallel<T: Send, C: Sync>(cases: &[C], work: impl Fn(&C) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<T>>> = Mutex::new((0..cases.len()).map(|_| None).collect());
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()).min(2);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= cases.len() {
                    break;
                }
                let r = work(&cases[i]);
                out.lock().unwrap()[i] = Some(r);
            });
        }
    });
    out.into_inner()
        .unwrap()
        .into_iter()
        .map(|r| r.expect("every case ran"))
        .collect()
}

/// After a simulator step to `t` (s): what the simulator sent, to the
/// core; the core's 1 Hz tick when `next_tick` (s) is due; what the core
/// sends, to the simulator.
pub fn exchange(sim: &mut Sim, core: &mut Core, t: f64, next_tick: &mut f64) {
    let now = Duration::from_secs_f64(t);
    while let Some((h, m)) = sim.poll_outgoing() {
        core.handle_message(now, h, m);
    }
    if t >= *next_tick {
        core.handle_tick(now);
        *next_tick += 1.0;
    }
    let header = core.header();
    while let Some(m) = core.poll_transmit() {
        sim.handle_message(header, m);
    }
}
