//! How many times faster than real time the simulation runs on one core.
//!
//! `cargo run --release -p windhover-sitl --example speed [-- SIM_SECONDS]`
//!
//! Runs the default scenario with the telemetry a wind-measuring companion
//! asks for (ATTITUDE 50 Hz, ESC telemetry 10 Hz, the rest at defaults),
//! draining and encoding every message as the server would.

use std::time::Instant;

use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, COMMAND_LONG_DATA};
use mavlink::{MavHeader, MavlinkVersion};
use windhover_sitl::{Scenario, Sim};

fn main() {
    let sim_s: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(600.0);
    let mut sim = match Sim::new(Scenario::default()) {
        Ok(sim) => sim,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let gcs = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    for (id, interval_us) in [(30.0, 20_000.0), (11030.0, 100_000.0), (36.0, 100_000.0)] {
        sim.handle_message(
            gcs,
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                param1: id,
                param2: interval_us,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
        );
    }
    let mut frame = Vec::with_capacity(300);
    let mut frames = 0u64;
    let mut bytes = 0usize;
    let start = Instant::now();
    let slice = 0.01;
    let steps = (sim_s / slice).round() as u64;
    for _ in 0..steps {
        sim.step(slice);
        while let Some((h, m)) = sim.poll_outgoing() {
            frame.clear();
            if mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, h, &m).is_ok() {
                frames += 1;
                bytes += frame.len();
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let t = sim.truth();
    println!(
        "simulated {:.0} s in {:.3} s wall: {:.0}x real time on one core ({} frames, {} bytes; final alt {:.1} m, mode {})",
        sim.time_s(),
        wall,
        sim.time_s() / wall,
        frames,
        bytes,
        t.alt_m_rel,
        t.mode
    );
}
