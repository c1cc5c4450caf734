//! The simulated vehicle's apparent drag curve: hovering in steady wind,
//! no turbulence and no sensor errors, m g tan(tilt) against the air
//! speed, each the mean over eight wind directions 45 deg apart (as a
//! turn through every heading averages it) and over the last 10 s of 40.
//!
//! `cargo run --release -p windhover-sitl --example drag_curve -- SCENARIO.toml`
//! prints "air_speed_mps force_n" lines, 1 to 15 m/s.
//! `tools/drag_curve_fit.py` fits the drag model's forms to them
//! (docs/src/validation.md, "The drag model's form").

use windhover_sitl::atmosphere::G;
use windhover_sitl::{Scenario, Sim};

const SPEEDS: [f64; 16] = [
    1.0, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0,
];
const DIRECTIONS: u32 = 8;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: drag_curve SCENARIO.toml")?;
    let base = Scenario::load(&path)?;
    for &v in &SPEEDS {
        let (mut force, mut air) = (0.0, 0.0);
        for d in 0..DIRECTIONS {
            let s = base
                .clone()
                .steady(v, 360.0 * f64::from(d) / f64::from(DIRECTIONS) + 11.25);
            let m = s.vehicle.mass_kg;
            let mut sim = Sim::new(s)?;
            let (mut f, mut a, mut n) = (0.0, 0.0, 0.0);
            for i in 0..400 {
                sim.step(0.1);
                while sim.poll_outgoing().is_some() {}
                if i >= 300 {
                    let t = sim.truth();
                    f += m * G * t.tilt_deg.to_radians().tan();
                    a += (t.wind_n_mps - t.vn_mps).hypot(t.wind_e_mps - t.ve_mps);
                    n += 1.0;
                }
            }
            force += f / n;
            air += a / n;
        }
        let k = f64::from(DIRECTIONS);
        println!("{:.3} {:.5}", air / k, force / k);
    }
    Ok(())
}
