//! Steady hover of a scenario's vehicle in its wind: how well it holds
//! position, how far it tilts, what each motor draws, and the rotor and
//! body forces, as the sitl README quotes them.
//!
//! `cargo run --release -p windhover-sitl --example hover [-- SCENARIO.toml [SECONDS]]`
//! (default: the built-in scenario, 120 s; the first 20 s are skipped).

use windhover_sitl::{Scenario, Sim};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenario = match args.get(1) {
        Some(path) => Scenario::load(path),
        None => Ok(Scenario::default()),
    };
    let scenario = scenario.unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    let secs: f64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(120.0);
    let mut sim = Sim::new(scenario).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    let (mut pos2, mut worst, mut tilt, mut tilt2, mut k) = (0.0, 0.0f64, 0.0, 0.0, 0.0);
    let mut power = Vec::new();
    let (mut body, mut rotor) = (0.0, 0.0);
    for i in 0..(secs * 10.0) as usize {
        sim.step(0.1);
        while sim.poll_outgoing().is_some() {}
        if i < 200 {
            continue;
        }
        let t = sim.truth();
        let d = t.north_m.hypot(t.east_m);
        pos2 += d * d;
        worst = worst.max(d);
        tilt += t.tilt_deg;
        tilt2 += t.tilt_deg * t.tilt_deg;
        power.resize(t.motor_power_w.len(), 0.0);
        for (p, w) in power.iter_mut().zip(&t.motor_power_w) {
            *p += w;
        }
        let l = sim.aero_loads();
        body += l.body_drag_b.xy().norm();
        rotor += l.rotor_drag_b.xy().norm();
        k += 1.0;
    }
    let s = sim.scenario();
    let mean_tilt = tilt / k;
    println!(
        "wind {} m/s from {} (turbulence sd {} m/s), {} s after the first 20:",
        s.wind.speed_mps,
        s.wind.from_deg,
        s.wind.turbulence_sd_mps,
        secs - 20.0
    );
    println!(
        "position held to {:.2} m RMS ({worst:.2} m worst), tilt {mean_tilt:.1} +- {:.1} deg",
        (pos2 / k).sqrt(),
        (tilt2 / k - mean_tilt * mean_tilt).max(0.0).sqrt()
    );
    println!(
        "mean motor power {}",
        power
            .iter()
            .enumerate()
            .map(|(i, p)| format!("M{} {:.1} W", i + 1, p / k))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "mean horizontal drag: body parts {:.2} N, rotors (H-force and flapping) {:.2} N",
        body / k,
        rotor / k
    );
}
