//! The airframe: motor geometry as each autopilot numbers it, mass
//! properties, drag coefficients and the thrust allocation.

use nalgebra::{Vector3, Vector4};

use crate::atmosphere::G;
use crate::layout::allocation_gram;
use crate::physics::rotor::{RotorAero, RotorEffects};
use crate::scenario::{EffectsConfig, Harmonic, VehicleConfig};

pub use crate::layout::Layout;

/// One rotor in the body frame.
#[derive(Debug, Clone)]
pub struct Rotor {
    /// Hub position, body FRD, m.
    pub pos_b: Vector3<f64>,
    /// +1 if its reaction torque yaws the body clockwise (a CCW rotor), else -1.
    pub yaw_sign: f64,
    /// Azimuth from the nose, deg.
    pub azimuth_deg: f64,
}

/// Everything fixed about the vehicle.
#[derive(Debug, Clone)]
pub struct Airframe {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Principal moments of inertia, kg m^2.
    pub inertia: Vector3<f64>,
    /// Rotors, M1 first.
    pub motors: Vec<Rotor>,
    /// Maximum thrust of one rotor, N.
    pub max_thrust_n: f64,
    /// Motor lag time constant, s.
    pub motor_tau_s: f64,
    /// Reaction torque per thrust, m.
    pub torque_per_thrust_m: f64,
    /// Reference drag area, m^2.
    pub cd_area_m2: f64,
    /// Harmonics of the drag area.
    pub harmonics: Vec<Harmonic>,
    /// Vertical drag area, m^2.
    pub cd_area_vertical_m2: f64,
    /// Linear rotor drag, N/(m/s).
    pub linear_drag: f64,
    /// Centre of pressure height above the CG, m.
    pub cop_above_cg_m: f64,
    /// Centre of pressure behind the CG, m.
    pub cop_behind_cg_m: f64,
    /// Windage side force's point of action upstream of the yaw axis, m.
    pub side_force_upstream_m: f64,
    /// Cross-flow drag area of each arm, m^2.
    pub arm_cd_area_m2: f64,
    /// Arm length (centre to motor), m.
    pub arm_m: f64,
    /// Rotor wake-interaction yaw moment, N m per m/s.
    pub rotor_wake_yaw_nm_per_mps: f64,
    /// Rotor plane height above the CG, m.
    pub rotor_above_cg_m: f64,
    /// The rotors' aerodynamics (all rotors alike).
    pub rotor: RotorAero,
    /// Box body areas [front, side, top], m^2.
    pub body_area_m2: [f64; 3],
    /// Box drag coefficient.
    pub body_cd: f64,
    /// Legs' C_D A across the flow at Re 10^4, m^2.
    pub leg_cd_area_m2: f64,
    /// Legs' point of action below the CG, m.
    pub legs_below_cg_m: f64,
    /// Arm and leg width, m.
    pub part_width_m: f64,
    /// Which effects are modelled.
    pub effects: EffectsConfig,
    /// Allocation: per motor, thrust per unit of (collective, roll, pitch, yaw moment).
    allocation: Vec<Vector4<f64>>,
}

impl Airframe {
    /// Builds the airframe from `[vehicle]` (already validated).
    pub fn new(cfg: &VehicleConfig) -> Result<Self, String> {
        let layout = Layout::from_spec(&cfg.motors)?;
        let pos = layout.positions(cfg.arm_m);
        let yaw = layout.yaw_signs();
        let n = pos.len() as f64;
        let inertia = match cfg.inertia_kg_m2 {
            Some(i) => Vector3::new(i[0], i[1], i[2]),
            None => {
                // About 60 % of the mass sits in motors and arms, spread
                // evenly round the circle of radius arm_m; the rest is a
                // compact core.
                let ring = 0.6 * cfg.mass_kg * cfg.arm_m * cfg.arm_m;
                let core = 0.002 * cfg.mass_kg;
                Vector3::new(0.5 * ring + core, 0.5 * ring + core, ring + 2.0 * core)
            }
        };
        let kq = cfg.torque_per_thrust_m;
        let gram = allocation_gram(&pos, &yaw, kq.max(1e-4));
        let inv = gram
            .try_inverse()
            .ok_or_else(|| "vehicle.motors: layout cannot be controlled".to_owned())?;
        let allocation = pos
            .iter()
            .zip(&yaw)
            .map(|(p, s)| inv * Vector4::new(1.0, -p.y, p.x, kq.max(1e-4) * s))
            .collect();
        let motors = pos
            .iter()
            .zip(&yaw)
            .zip(&layout.motors)
            .map(|((p, s), spec)| Rotor {
                pos_b: Vector3::new(p.x, p.y, -cfg.rotor_above_cg_m),
                yaw_sign: *s,
                azimuth_deg: spec.azimuth_deg.rem_euclid(360.0),
            })
            .collect();
        let max_thrust_n = cfg.thrust_to_weight * cfg.mass_kg * G / n;
        let e = cfg.effects;
        let rotor = RotorAero::new(
            cfg.prop_diameter_m,
            max_thrust_n,
            cfg.max_rpm,
            cfg.prop_solidity,
            cfg.figure_of_merit,
            cfg.mass_kg * G / n,
            cfg.induced_power_factor,
            cfg.flapping_factor,
            RotorEffects {
                inflow: e.inflow,
                h_force: e.h_force,
                flapping: e.flapping,
            },
        );
        Ok(Self {
            rotor,
            body_area_m2: cfg.body_area_m2,
            body_cd: cfg.body_cd,
            leg_cd_area_m2: cfg.leg_cd_area_m2,
            legs_below_cg_m: cfg.legs_below_cg_m,
            part_width_m: cfg.part_width_m,
            effects: e,
            mass_kg: cfg.mass_kg,
            inertia,
            motors,
            max_thrust_n,
            motor_tau_s: cfg.motor_time_constant_s,
            torque_per_thrust_m: kq,
            cd_area_m2: cfg.cd_area_m2,
            harmonics: cfg.cd_area_harmonics.clone(),
            cd_area_vertical_m2: cfg.cd_area_vertical_m2,
            linear_drag: cfg.linear_drag,
            cop_above_cg_m: cfg.cop_above_cg_m,
            cop_behind_cg_m: cfg.cop_behind_cg_m,
            side_force_upstream_m: cfg.side_force_upstream_m,
            arm_cd_area_m2: cfg.arm_cd_area_m2,
            arm_m: cfg.arm_m,
            rotor_wake_yaw_nm_per_mps: cfg.rotor_wake_yaw_nm_per_mps,
            rotor_above_cg_m: cfg.rotor_above_cg_m,
            allocation,
        })
    }

    /// Drag area at body-relative flow angle `psi` (rad from the nose) and its derivative.
    pub fn cd_area(&self, psi: f64) -> (f64, f64) {
        let mut rel = 1.0;
        let mut d_rel = 0.0;
        for h in &self.harmonics {
            let k = f64::from(h.order);
            let (s, c) = (k * psi).sin_cos();
            rel += h.cos * c + h.sin * s;
            d_rel += k * (-h.cos * s + h.sin * c);
        }
        (self.cd_area_m2 * rel, self.cd_area_m2 * d_rel)
    }

    /// Hover thrust per rotor, N.
    pub fn hover_thrust_each_n(&self) -> f64 {
        self.mass_kg * G / self.motors.len() as f64
    }

    /// Per-rotor thrusts for a collective thrust (N) and body moments (N m),
    /// within [min_n, max_thrust_n]. When saturated, yaw gives way first
    /// (as ArduPilot and PX4 mixers do), then everything is clipped.
    pub fn mix(&self, collective_n: f64, moment_b: &Vector3<f64>, min_n: f64, out: &mut [f64]) {
        let rp = Vector4::new(collective_n, moment_b.x, moment_b.y, 0.0);
        let yaw = Vector4::new(0.0, 0.0, 0.0, moment_b.z);
        let mut scale: f64 = 1.0;
        for a in &self.allocation {
            let base = a.dot(&rp);
            let dy = a.dot(&yaw);
            if dy.abs() < 1e-12 {
                continue;
            }
            let limit = if dy > 0.0 {
                self.max_thrust_n - base
            } else {
                min_n - base
            };
            scale = scale.min((limit / dy).max(0.0));
        }
        for (o, a) in out.iter_mut().zip(&self.allocation) {
            *o = (a.dot(&rp) + scale * a.dot(&yaw)).clamp(min_n, self.max_thrust_n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::{MotorSpec, MotorsSpec, Spin};

    fn m(azimuth_deg: f64, spin: Spin) -> MotorSpec {
        MotorSpec { azimuth_deg, spin }
    }

    #[test]
    fn mixing_reproduces_the_demand() {
        let af = Airframe::new(&VehicleConfig::default()).unwrap();
        let mut t = vec![0.0; 4];
        let want = Vector3::new(0.1, -0.2, 0.05);
        af.mix(20.0, &want, 0.0, &mut t);
        let mut got = Vector3::zeros();
        let mut total = 0.0;
        for (m, t) in af.motors.iter().zip(&t) {
            total += t;
            got.x -= m.pos_b.y * t;
            got.y += m.pos_b.x * t;
            got.z += m.yaw_sign * af.torque_per_thrust_m * t;
        }
        assert!((total - 20.0).abs() < 1e-9);
        assert!((got - want).norm() < 1e-9, "{got:?}");
    }

    #[test]
    fn presets_have_the_documented_numbering() {
        let quad = Layout::from_spec(&MotorsSpec::Preset("quad-x-ardupilot".into())).unwrap();
        let az: Vec<f64> = quad.motors.iter().map(|m| m.azimuth_deg).collect();
        assert_eq!(az, vec![45.0, 225.0, 315.0, 135.0]);
        assert_eq!(quad.motors[0].spin, Spin::Ccw);
        assert_eq!(quad.motors[2].spin, Spin::Cw);
        for name in ["hexa-x", "octo-x"] {
            let l = Layout::from_spec(&MotorsSpec::Preset(name.into())).unwrap();
            let cw = l.motors.iter().filter(|m| m.spin == Spin::Cw).count();
            assert_eq!(2 * cw, l.motors.len(), "{name} must balance yaw");
        }
        // Four motors in a line cannot roll.
        let line = MotorsSpec::List(vec![
            m(0.0, Spin::Cw),
            m(0.0, Spin::Ccw),
            m(180.0, Spin::Cw),
            m(180.0, Spin::Ccw),
        ]);
        assert!(Layout::from_spec(&line).is_err());
    }

    #[test]
    fn yaw_yields_under_saturation() {
        let af = Airframe::new(&VehicleConfig::default()).unwrap();
        let mut t = vec![0.0; 4];
        af.mix(
            4.0 * af.max_thrust_n * 0.95,
            &Vector3::new(0.0, 0.0, 5.0),
            0.0,
            &mut t,
        );
        assert!(t.iter().all(|x| *x <= af.max_thrust_n + 1e-12));
    }
}
