//! One rotor in edgewise and axial flow: blade-element momentum theory with
//! uniform inflow, the rotor H-force, longitudinal blade flapping and the
//! power and torque that go with them.
//!
//! Sources (the equations are the textbook ones; numbers cite Leishman,
//! *Principles of Helicopter Aerodynamics*, 2nd ed., 2006, "L"):
//! - thrust of an untwisted blade with uniform inflow in forward flight,
//!   `C_T = (sigma a / 2) (theta0 (1/3 + mu^2/2) - lambda/2)` (L eq. 3.66
//!   reduced to zero twist; Prouty, *Helicopter Performance, Stability and
//!   Control*, 1986, ch. 3);
//! - Glauert's inflow, `lambda = lambda_c + C_T / (2 sqrt(mu^2 + lambda^2))`
//!   (L eq. 2.126), solved by Newton-Raphson as L section 2.14.2 does;
//! - power, `C_P = kappa C_T lambda_i + C_T lambda_c + sigma C_d0 / 8 (1 + 4.65 mu^2)`
//!   (L eq. 5.43: induced with the induced-power factor kappa, climb,
//!   profile with its forward-flight growth);
//! - the in-plane H-force from blade profile drag, `C_H = sigma C_d0 mu / 4`
//!   (L eq. 5.46, the profile term; Hoffmann, Huang, Waslander & Tomlin 2007,
//!   "Quadrotor helicopter flight dynamics and control", AIAA GNC, eq. 10,
//!   apply the same to quadrotors);
//! - longitudinal flapping, the disc tilting back from the flow by
//!   `a1 = 2 mu (4 theta0 / 3 - lambda) / (1 - mu^2 / 2)` (Prouty eq. 3.x;
//!   Hoffmann et al. 2007 eq. 8; Pounds, Mahony & Corke 2006 for small
//!   rotors), scaled by a stiffness factor because a fixed-pitch propeller
//!   has no flapping hinge and flaps less (Bristeau, Martin, Salaün & Petit
//!   2009, "The role of propeller aerodynamics in the model of a quadrotor
//!   UAV", ECC). The thrust then leans back by a1, so the body's tilt and
//!   the direction of the force on it differ.
//!
//! Together the H-force and the flapping lean are the "rotor drag" that
//! Martin & Salaün (2010, ICRA) and Bangura & Mahony measured to be linear
//! in airspeed: here its coefficient comes out proportional to rotor speed,
//! so it changes with mass, air density and with which rotors work harder.

use nalgebra::Vector3;

/// Lift-curve slope of the blade sections, per rad (2 pi less 10 % for
/// three-dimensional and low-Reynolds losses).
const LIFT_SLOPE: f64 = 5.7;
/// Sea-level density at which the static thrust curve is specified, kg/m^3.
pub const RHO0: f64 = 1.225;

/// Which rotor effects are modelled.
#[derive(Debug, Clone, Copy)]
pub struct RotorEffects {
    /// Blade-element thrust and power with Glauert inflow (else static
    /// `T = k w^2` and momentum-theory power from the figure of merit).
    pub inflow: bool,
    /// Profile-drag H-force.
    pub h_force: bool,
    /// Longitudinal flapping (thrust leans back from the flow).
    pub flapping: bool,
}

/// Fixed properties of one rotor type.
#[derive(Debug, Clone)]
pub struct RotorAero {
    /// Tip radius, m.
    pub radius_m: f64,
    /// Disc area, m^2.
    pub area_m2: f64,
    /// Static thrust coefficient at RHO0, N per (rad/s)^2.
    pub k_thrust: f64,
    /// Solidity (blade area / disc area).
    pub solidity: f64,
    /// Blade pitch at three-quarter radius equivalent to the static thrust curve, rad.
    pub theta0: f64,
    /// Mean blade profile drag coefficient, from the figure of merit.
    pub cd0: f64,
    /// Induced power factor.
    pub kappa: f64,
    /// Figure of merit in hover (for the static power model).
    pub figure_of_merit: f64,
    /// Flapping stiffness factor (1 = articulated rotor).
    pub flap_factor: f64,
    /// What is modelled.
    pub effects: RotorEffects,
}

/// Inputs that change every step.
#[derive(Debug, Clone, Copy)]
pub struct RotorFlow {
    /// Rotor speed, rad/s.
    pub omega: f64,
    /// Air density, kg/m^3.
    pub rho: f64,
    /// Hub velocity relative to the air, body frame (FRD), m/s.
    pub v_hub_b: Vector3<f64>,
    /// Extra downward inflow through the disc from other rotors' wakes, m/s.
    pub extra_inflow_mps: f64,
}

/// What the rotor does to the body.
#[derive(Debug, Clone, Copy, Default)]
pub struct RotorOut {
    /// Thrust along the disc axis, N.
    pub thrust_n: f64,
    /// Total rotor force (thrust leaned by flapping, plus the H-force), body frame, N.
    pub force_b: Vector3<f64>,
    /// Shaft power, W.
    pub shaft_w: f64,
    /// Shaft torque, N m.
    pub torque_nm: f64,
    /// Own induced velocity through the disc, m/s.
    pub induced_mps: f64,
    /// Longitudinal flapping angle, rad.
    pub flap_rad: f64,
}

impl RotorAero {
    /// From the propeller's size, its static curve (`max_thrust_n` at
    /// `max_rpm`), its solidity, the figure of merit it has in hover at
    /// `hover_thrust_n`, the induced power factor and the flapping factor.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        diameter_m: f64,
        max_thrust_n: f64,
        max_rpm: f64,
        solidity: f64,
        figure_of_merit: f64,
        hover_thrust_n: f64,
        kappa: f64,
        flap_factor: f64,
        effects: RotorEffects,
    ) -> Self {
        let r = 0.5 * diameter_m;
        let area = std::f64::consts::PI * r * r;
        let w_max = max_rpm * std::f64::consts::TAU / 60.0;
        let k_thrust = max_thrust_n / (w_max * w_max);
        // Static thrust coefficient and the pitch that gives it (L eq. 3.60
        // with lambda = sqrt(C_T / 2) from momentum theory).
        let ct0 = k_thrust / (RHO0 * area * r * r);
        let lambda0 = (0.5 * ct0).sqrt();
        let theta0 = 3.0 * (2.0 * ct0 / (solidity * LIFT_SLOPE) + 0.5 * lambda0);
        // Profile drag from the figure of merit at hover: FM = ideal /
        // actual power, actual = kappa P_ideal + P_profile.
        let w_h = (hover_thrust_n / k_thrust).sqrt();
        let v_h = (hover_thrust_n / (2.0 * RHO0 * area)).sqrt();
        let p_profile = (hover_thrust_n * v_h * (1.0 / figure_of_merit - kappa)).max(0.0);
        let tip = w_h * r;
        let cd0 = (8.0 * p_profile / (RHO0 * area * tip.powi(3) * solidity)).max(0.004);
        Self {
            radius_m: r,
            area_m2: area,
            k_thrust,
            solidity,
            theta0,
            cd0,
            kappa,
            figure_of_merit,
            flap_factor,
            effects,
        }
    }

    /// Rotor speed (rad/s) that gives `thrust_n` statically at sea level:
    /// the thrust linearisation an ESC and mixer apply.
    pub fn omega_for(&self, thrust_n: f64) -> f64 {
        (thrust_n.max(0.0) / self.k_thrust).sqrt()
    }

    /// Thrust coefficient for inflow ratio `lambda` at advance ratio `mu`.
    fn ct(&self, lambda: f64, mu: f64) -> f64 {
        0.5 * self.solidity * LIFT_SLOPE * (self.theta0 * (1.0 / 3.0 + 0.5 * mu * mu) - 0.5 * lambda)
    }

    /// Evaluates the rotor. `lambda_guess` carries the inflow ratio from the
    /// last call (warm start) and is updated.
    pub fn evaluate(&self, flow: &RotorFlow, lambda_guess: &mut f64) -> RotorOut {
        let omega = flow.omega;
        if omega < 1.0 {
            return RotorOut::default();
        }
        let tip = omega * self.radius_m;
        let v = flow.v_hub_b;
        // Air coming down through the disc: the hub moving up relative to
        // the air (-z in FRD), plus other rotors' wash.
        let v_axial = -v.z + flow.extra_inflow_mps;
        let v_edge = v.x.hypot(v.y);
        let mu = v_edge / tip;
        let lambda_c = v_axial / tip;
        let q_tip = flow.rho * self.area_m2 * tip * tip;

        let (thrust, induced, lambda) = if self.effects.inflow {
            // Newton-Raphson on f(l) = l - lambda_c - C_T(l) / (2 sqrt(mu^2 + l^2)).
            let mut l = if lambda_guess.is_finite() && *lambda_guess > 0.0 {
                *lambda_guess
            } else {
                (0.5 * self.ct(0.0, mu).max(1e-6)).sqrt() + lambda_c.max(0.0)
            };
            let dct = -0.25 * self.solidity * LIFT_SLOPE;
            for _ in 0..8 {
                let ct = self.ct(l, mu).max(0.0);
                let s = (mu * mu + l * l).sqrt().max(1e-6);
                let f = l - lambda_c - ct / (2.0 * s);
                let dg = if ct > 0.0 { dct / (2.0 * s) } else { 0.0 } - ct * l / (2.0 * s * s * s);
                let step = f / (1.0 - dg);
                l -= step;
                if step.abs() < 1e-9 {
                    break;
                }
            }
            if !l.is_finite() {
                l = (0.5 * self.ct(0.0, mu).max(1e-6)).sqrt();
            }
            *lambda_guess = l;
            let ct = self.ct(l, mu).max(0.0);
            (ct * q_tip, (l - lambda_c) * tip, l)
        } else {
            // Static curve; induced velocity from Glauert's closed form.
            let t = self.k_thrust * omega * omega;
            let vh2 = t / (2.0 * RHO0 * self.area_m2);
            let v2 = v_edge * v_edge;
            let vi = (0.5 * ((v2 * v2 + 4.0 * vh2 * vh2).sqrt() - v2)).max(0.0).sqrt();
            (t, vi, (vi + v_axial) / tip)
        };

        let shaft = if self.effects.inflow {
            let profile = q_tip * tip * self.solidity * self.cd0 / 8.0 * (1.0 + 4.65 * mu * mu);
            (thrust * (self.kappa * induced + v_axial) + profile).max(0.0)
        } else {
            thrust * induced / self.figure_of_merit
        };

        // In-plane unit vector along the hub's motion through the air.
        let u = if v_edge > 1e-9 {
            Vector3::new(v.x / v_edge, v.y / v_edge, 0.0)
        } else {
            Vector3::zeros()
        };
        let a1 = if self.effects.flapping {
            self.flap_factor * 2.0 * mu * (4.0 / 3.0 * self.theta0 - lambda) / (1.0 - 0.5 * mu * mu)
        } else {
            0.0
        };
        let h = if self.effects.h_force {
            0.25 * self.solidity * self.cd0 * mu * q_tip
        } else {
            0.0
        };
        let (sa, ca) = a1.sin_cos();
        let force_b = Vector3::new(0.0, 0.0, -thrust * ca) - u * (thrust * sa + h);
        RotorOut {
            thrust_n: thrust,
            force_b,
            shaft_w: shaft,
            torque_nm: shaft / omega,
            induced_mps: induced,
            flap_rad: a1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: RotorEffects = RotorEffects {
        inflow: true,
        h_force: true,
        flapping: true,
    };

    /// A 10-inch propeller of a 2 kg quad: 14.7 N at 9000 rpm.
    fn prop(effects: RotorEffects) -> RotorAero {
        RotorAero::new(0.254, 14.7, 9000.0, 0.1, 0.65, 4.9, 1.15, 0.6, effects)
    }

    fn flow(omega: f64, v: Vector3<f64>) -> RotorFlow {
        RotorFlow {
            omega,
            rho: RHO0,
            v_hub_b: v,
            extra_inflow_mps: 0.0,
        }
    }

    #[test]
    fn static_thrust_and_figure_of_merit_are_reproduced() {
        let p = prop(ALL);
        let w = p.omega_for(4.9);
        let mut l = f64::NAN;
        let out = p.evaluate(&flow(w, Vector3::zeros()), &mut l);
        assert!((out.thrust_n - 4.9).abs() < 0.02, "{}", out.thrust_n);
        let ideal = out.thrust_n * (out.thrust_n / (2.0 * RHO0 * p.area_m2)).sqrt();
        let fm = ideal / out.shaft_w;
        assert!((fm - 0.65).abs() < 0.01, "figure of merit {fm}");
        assert!(out.force_b.x.abs() < 1e-12 && out.force_b.y.abs() < 1e-12);
    }

    #[test]
    fn translational_lift_raises_thrust_and_lowers_power_at_moderate_speed() {
        let p = prop(ALL);
        let w = p.omega_for(4.9);
        let (mut l0, mut l1) = (f64::NAN, f64::NAN);
        let hover = p.evaluate(&flow(w, Vector3::zeros()), &mut l0);
        let edge = p.evaluate(&flow(w, Vector3::new(6.0, 0.0, 0.0)), &mut l1);
        assert!(
            edge.thrust_n > 1.05 * hover.thrust_n,
            "{} vs {}",
            edge.thrust_n,
            hover.thrust_n
        );
        // Same thrust in edgewise flow needs less power.
        let mut w2 = w;
        let mut l2 = f64::NAN;
        for _ in 0..40 {
            let o = p.evaluate(&flow(w2, Vector3::new(6.0, 0.0, 0.0)), &mut l2);
            w2 *= (hover.thrust_n / o.thrust_n).sqrt();
        }
        let same_t = p.evaluate(&flow(w2, Vector3::new(6.0, 0.0, 0.0)), &mut l2);
        assert!((same_t.thrust_n - hover.thrust_n).abs() < 1e-3);
        assert!(
            same_t.shaft_w < 0.9 * hover.shaft_w,
            "{} vs {}",
            same_t.shaft_w,
            hover.shaft_w
        );
    }

    #[test]
    fn extra_inflow_costs_thrust_per_rpm() {
        let p = prop(ALL);
        let w = p.omega_for(4.9);
        let (mut a, mut b) = (f64::NAN, f64::NAN);
        let clean = p.evaluate(&flow(w, Vector3::new(5.0, 0.0, 0.0)), &mut a);
        let mut washed = flow(w, Vector3::new(5.0, 0.0, 0.0));
        washed.extra_inflow_mps = 1.5;
        let washed = p.evaluate(&washed, &mut b);
        assert!(washed.thrust_n < 0.95 * clean.thrust_n);
    }

    #[test]
    fn rotor_drag_is_linear_in_airspeed_and_grows_with_rotor_speed() {
        let p = prop(ALL);
        let w = p.omega_for(4.9);
        let drag = |w: f64, v: f64| {
            let mut l = f64::NAN;
            -p.evaluate(&flow(w, Vector3::new(v, 0.0, 0.0)), &mut l).force_b.x
        };
        let (d1, d2) = (drag(w, 1.0), drag(w, 2.0));
        assert!(d1 > 0.0 && (d2 / d1 - 2.0).abs() < 0.1, "{d1} {d2}");
        assert!(drag(1.2 * w, 1.0) > 1.1 * d1);
        // The flapping lean: a fraction of a degree per m/s.
        let mut l = f64::NAN;
        let a1 = p
            .evaluate(&flow(w, Vector3::new(1.0, 0.0, 0.0)), &mut l)
            .flap_rad
            .to_degrees();
        assert!((0.05..1.0).contains(&a1), "{a1} deg per m/s");
        // Each effect can be switched off.
        let none = prop(RotorEffects {
            inflow: true,
            h_force: false,
            flapping: false,
        });
        let mut l = f64::NAN;
        assert_eq!(
            none.evaluate(&flow(w, Vector3::new(5.0, 0.0, 0.0)), &mut l)
                .force_b
                .x,
            0.0
        );
    }
}
