//! Electrical side of propulsion: motor efficiency, and a LiPo battery that
//! sags under load.

use crate::scenario::VehicleConfig;

/// Motor and ESC: shaft power to electrical power, and the rotor speed
/// that full throttle reaches.
#[derive(Debug, Clone)]
pub struct PowerModel {
    efficiency: f64,
    max_rpm: f64,
}

impl PowerModel {
    /// From `[vehicle]`.
    pub fn new(cfg: &VehicleConfig) -> Self {
        Self {
            efficiency: cfg.motor_efficiency,
            max_rpm: cfg.max_rpm,
        }
    }

    /// Electrical power drawn by motor and ESC for `shaft_w` at the shaft
    /// (the rotor's shaft power is in `physics::rotor`).
    pub fn electrical_w(&self, shaft_w: f64) -> f64 {
        shaft_w.max(0.0) / self.efficiency
    }

    /// Rotor speed at full thrust, rpm.
    pub fn max_rpm(&self) -> f64 {
        self.max_rpm
    }
}

/// Avionics load beside the motors (autopilot, GNSS, radio, companion), W.
const AVIONICS_W: f64 = 4.0;

/// A LiPo pack: open-circuit voltage falling with charge, sag through its internal resistance.
#[derive(Debug, Clone)]
pub struct Battery {
    cells: f64,
    capacity_ah: f64,
    resistance_ohm: f64,
    /// State of charge, 0..1.
    pub charge: f64,
    /// Terminal voltage, V.
    pub voltage_v: f64,
    /// Current drawn, A.
    pub current_a: f64,
    /// Charge used since start, mAh.
    pub consumed_mah: f64,
    /// Energy used since start, J.
    pub consumed_j: f64,
}

impl Battery {
    /// A pack from `[vehicle]`.
    pub fn new(cfg: &VehicleConfig) -> Self {
        let cells = f64::from(cfg.battery_cells);
        let mut b = Self {
            cells,
            capacity_ah: cfg.battery_capacity_mah / 1000.0,
            resistance_ohm: cfg.battery_internal_resistance_ohm,
            charge: cfg.battery_initial_charge,
            voltage_v: 0.0,
            current_a: 0.0,
            consumed_mah: 0.0,
            consumed_j: 0.0,
        };
        b.voltage_v = b.open_circuit_v();
        b
    }

    /// Open-circuit voltage: 3.5 V per cell empty to 4.2 V full, linear
    /// (a LiPo's curve is flat in the middle; linear is close enough here).
    pub fn open_circuit_v(&self) -> f64 {
        self.cells * (3.5 + 0.7 * self.charge.clamp(0.0, 1.0))
    }

    /// Draws `motor_w` plus the avionics for `dt_s`.
    pub fn step(&mut self, motor_w: f64, dt_s: f64) {
        let p = motor_w + AVIONICS_W;
        let voc = self.open_circuit_v();
        // Solve P = (Voc - R I) I for the smaller root: the stable operating point.
        let disc = voc * voc - 4.0 * self.resistance_ohm * p;
        self.current_a = if self.resistance_ohm > 0.0 && disc > 0.0 {
            (voc - disc.sqrt()) / (2.0 * self.resistance_ohm)
        } else {
            p / voc.max(1e-3)
        };
        self.voltage_v = (voc - self.resistance_ohm * self.current_a).max(0.0);
        let ah = self.current_a * dt_s / 3600.0;
        self.charge = (self.charge - ah / self.capacity_ah).max(0.0);
        self.consumed_mah += ah * 1000.0;
        self.consumed_j += p * dt_s;
    }

    /// Remaining charge, percent.
    pub fn remaining_pct(&self) -> f64 {
        100.0 * self.charge
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn battery_sags_under_load() {
        let mut b = Battery::new(&VehicleConfig::default());
        let v0 = b.voltage_v;
        b.step(300.0, 1.0);
        assert!(b.voltage_v < v0);
        assert!((b.voltage_v * b.current_a - 304.0).abs() < 1e-6);
    }
}
