//! Electrical side of propulsion: rotor power by momentum theory, rpm, and a
//! LiPo battery that sags under load.

use crate::scenario::VehicleConfig;

/// Power of one rotor.
#[derive(Debug, Clone, Copy)]
pub struct RotorPower {
    /// Electrical power drawn by motor + ESC, W.
    pub electrical_w: f64,
    /// Rotor speed, rpm.
    pub rpm: f64,
}

/// Converts thrust to power.
#[derive(Debug, Clone)]
pub struct PowerModel {
    disk_area_m2: f64,
    figure_of_merit: f64,
    efficiency: f64,
    max_thrust_n: f64,
    max_rpm: f64,
}

impl PowerModel {
    /// From `[vehicle]` and the per-rotor maximum thrust.
    pub fn new(cfg: &VehicleConfig, max_thrust_n: f64) -> Self {
        let r = 0.5 * cfg.prop_diameter_m;
        Self {
            disk_area_m2: std::f64::consts::PI * r * r,
            figure_of_merit: cfg.figure_of_merit,
            efficiency: cfg.motor_efficiency,
            max_thrust_n,
            max_rpm: cfg.max_rpm,
        }
    }

    /// Power for thrust `t_n` in air of density `rho` with edgewise
    /// (in-plane) airspeed `v_edge_mps`.
    ///
    /// Momentum theory: the hover induced velocity is v_h = sqrt(T/(2 rho A));
    /// with edgewise flow V, Glauert's v_i = v_h^2 / sqrt(V^2 + v_i^2) has the
    /// closed form v_i^2 = (sqrt(V^4 + 4 v_h^4) - V^2) / 2. Induced power
    /// T v_i over the figure of merit is the shaft power (in hover this is
    /// T^1.5 / sqrt(2 rho A) / FM), over the motor efficiency the electrical power.
    pub fn rotor(&self, t_n: f64, rho: f64, v_edge_mps: f64) -> RotorPower {
        let t = t_n.max(0.0);
        let vh2 = t / (2.0 * rho * self.disk_area_m2);
        let v2 = v_edge_mps * v_edge_mps;
        let vi2 = 0.5 * ((v2 * v2 + 4.0 * vh2 * vh2).sqrt() - v2);
        let induced_w = t * vi2.max(0.0).sqrt();
        RotorPower {
            electrical_w: induced_w / self.figure_of_merit / self.efficiency,
            // Static thrust grows with the square of rotor speed.
            rpm: self.max_rpm * (t / self.max_thrust_n).min(1.0).sqrt(),
        }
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
    fn hover_power_is_momentum_theory() {
        let cfg = VehicleConfig::default();
        let pm = PowerModel::new(&cfg, 10.0);
        let t: f64 = 4.9;
        let rho = 1.225;
        let a = std::f64::consts::PI * 0.127 * 0.127;
        let expect = t.powf(1.5) / (2.0 * rho * a).sqrt() / 0.65 / 0.8;
        let got = pm.rotor(t, rho, 0.0).electrical_w;
        assert!((got - expect).abs() < 1e-9, "{got} vs {expect}");
        // Edgewise flow relieves induced power (translational lift).
        assert!(pm.rotor(t, rho, 6.0).electrical_w < got);
    }

    #[test]
    fn battery_sags_under_load() {
        let mut b = Battery::new(&VehicleConfig::default());
        let v0 = b.voltage_v;
        b.step(300.0, 1.0);
        assert!(b.voltage_v < v0);
        assert!((b.voltage_v * b.current_a - 304.0).abs() < 1e-6);
    }
}
