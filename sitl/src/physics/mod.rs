//! Vehicle physics from first principles: a 6-DOF rigid body pushed by its
//! rotors, gravity and the air.
//!
//! Frames: world NED with its origin at the start point on the ground; body
//! FRD (x forward, y right, z down). `att` rotates body vectors into NED.
//! This module owns the true state; it never sees MAVLink or sensors.

pub mod airframe;
pub mod control;
pub mod power;
pub mod rotor;

/// The physics loop rate, Hz (2.5 ms steps).
pub const PHYSICS_HZ: f64 = 400.0;

use nalgebra::{UnitQuaternion, Vector3};

use crate::atmosphere::G;
use airframe::Airframe;
use rotor::RotorFlow;

/// Rotational aerodynamic damping (rotor in-plane drag opposing body
/// rotation), N m per rad/s; small, so the controller does the work.
const ROT_DAMPING: [f64; 3] = [0.01, 0.01, 0.02];

/// Dynamic viscosity of air near 15 C, Pa s (its weak temperature
/// dependence is ignored).
const AIR_VISCOSITY: f64 = 1.81e-5;

/// Drag coefficient of a circular cylinder in cross-flow relative to its
/// value at Re = 10^4: White's correlation `C_D = 1 + 10 Re^(-2/3)`
/// (F. M. White, *Viscous Fluid Flow*, 1991, eq. 3-225; 1 < Re < 2e5),
/// clamped below Re = 100 where the arms and legs carry no load anyway.
fn cylinder_cd_factor(speed: f64, width_m: f64, rho: f64) -> f64 {
    let re = (speed * width_m * rho / AIR_VISCOSITY).max(100.0);
    (1.0 + 10.0 * re.powf(-2.0 / 3.0)) / (1.0 + 10.0 * 1e4_f64.powf(-2.0 / 3.0))
}

/// The true state of the vehicle.
#[derive(Debug, Clone)]
pub struct Body {
    /// Position, NED from the start point on the ground, m.
    pub pos: Vector3<f64>,
    /// Velocity, NED, m/s.
    pub vel: Vector3<f64>,
    /// Attitude, body to NED.
    pub att: UnitQuaternion<f64>,
    /// Body angular rates (p, q, r), rad/s.
    pub rates: Vector3<f64>,
    /// Rotor speeds (after the motor lag), rad/s.
    pub omega: Vec<f64>,
    /// Actual thrust of each rotor, N.
    pub thrust_n: Vec<f64>,
    /// Shaft power of each rotor, W.
    pub shaft_w: Vec<f64>,
    /// Each rotor's own induced velocity, m/s.
    pub induced_mps: Vec<f64>,
    /// Each rotor's inflow ratio (the solver's warm start).
    lambda: Vec<f64>,
    /// Total rotor force of the last step, body frame, N.
    pub rotor_force_b: Vector3<f64>,
    /// True while resting on the ground.
    pub on_ground: bool,
    /// Last specific force acting on the airframe (accelerometer truth), NED, m/s^2.
    pub accel: Vector3<f64>,
}

/// Forces and moments of one evaluation, kept for inspection by tests.
#[derive(Debug, Clone, Copy, Default)]
pub struct Loads {
    /// Drag of the body's parts (box, arms, legs, legacy C_D A), body frame, N.
    pub body_drag_b: Vector3<f64>,
    /// In-plane rotor forces (H-force and flapping lean; legacy linear drag), body frame, N.
    pub rotor_drag_b: Vector3<f64>,
    /// Moment of the body parts' drag about the CG, body frame, N m.
    pub aero_moment_b: Vector3<f64>,
}

impl Body {
    /// A body at rest at `pos` with heading `yaw_rad`, each rotor at `thrust_each_n`.
    pub fn new(pos: Vector3<f64>, yaw_rad: f64, af: &Airframe, thrust_each_n: f64) -> Self {
        let motors = af.motors.len();
        Self {
            pos,
            vel: Vector3::zeros(),
            att: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            rates: Vector3::zeros(),
            omega: vec![af.rotor.omega_for(thrust_each_n); motors],
            thrust_n: vec![thrust_each_n; motors],
            shaft_w: vec![0.0; motors],
            induced_mps: vec![0.0; motors],
            lambda: vec![f64::NAN; motors],
            rotor_force_b: Vector3::zeros(),
            on_ground: pos.z >= 0.0,
            accel: Vector3::zeros(),
        }
    }

    /// Drag of the body's parts for air density `rho` and wind `wind_ned`.
    fn part_loads(&self, af: &Airframe, rho: f64, wind_ned: &Vector3<f64>) -> Loads {
        let v_rel_ned = self.vel - wind_ned;
        let v_rel_b = self.att.inverse_transform_vector(&v_rel_ned);
        let speed = v_rel_b.norm();
        let vh = v_rel_b.x.hypot(v_rel_b.y);
        let mut body_drag_b = Vector3::zeros();
        let mut moment_b = Vector3::zeros();
        let mut yaw_moment = 0.0;
        // u: direction of the body's motion through the air, in the rotor
        // plane; for a vehicle holding position it points to where the wind
        // comes from.
        let u = if vh > 1e-9 {
            Vector3::new(v_rel_b.x / vh, v_rel_b.y / vh, 0.0)
        } else {
            Vector3::zeros()
        };
        let r_cop = Vector3::new(-af.cop_behind_cg_m, 0.0, -af.cop_above_cg_m);

        // The box. Each body axis sees the flow along it (independence
        // principle; Hoerner, Fluid-Dynamic Drag, 1965, ch. 3 and 8), so
        // the force of a body longer than it is wide leans off the flow.
        // With `tilt_area` the axes are the body's own: tilting into the
        // wind turns the top area into the flow. Without it the box is
        // taken level at the body's heading.
        let [ax, ay, az] = af.body_area_m2;
        if ax + ay + az > 0.0 {
            let box_force = |v: &Vector3<f64>| {
                -Vector3::new(ax * v.x.abs() * v.x, ay * v.y.abs() * v.y, az * v.z.abs() * v.z)
                    * (0.5 * rho * af.body_cd)
            };
            let f = if af.effects.tilt_area {
                box_force(&v_rel_b)
            } else {
                let (_, _, yaw) = self.att.euler_angles();
                let heading = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
                let f_h = box_force(&heading.inverse_transform_vector(&v_rel_ned));
                self.att.inverse_transform_vector(&heading.transform_vector(&f_h))
            };
            body_drag_b += f;
            moment_b += r_cop.cross(&f);
            // The side part of the box's force acts `side_force_upstream_m`
            // towards where the air comes from, a point that turns with the
            // flow (Munk's moment): a yaw moment with a 180 deg period.
            let f_h = Vector3::new(f.x, f.y, 0.0);
            let side = f_h - u * f_h.dot(&u);
            yaw_moment += af.side_force_upstream_m * u.cross(&side).z;
        }

        // Legacy single-formula body: C_D A(psi) harmonics along the flow.
        if af.cd_area_m2 > 0.0 && vh > 1e-9 {
            let psi = v_rel_b.y.atan2(v_rel_b.x);
            let (cda, dcda) = af.cd_area(psi);
            let perp = Vector3::new(-u.y, u.x, 0.0);
            // A body whose drag area depends on the flow angle also feels a
            // side force, -1/2 dCdA/dpsi (for the 2nd harmonic exactly a
            // body with different drag areas along x and y).
            let q = 0.5 * rho * speed * vh;
            let f = -(u * cda + perp * (0.5 * dcda)) * q;
            body_drag_b += f;
            moment_b += r_cop.cross(&f);
            yaw_moment -= af.side_force_upstream_m * 0.5 * dcda * q;
        }
        if af.cd_area_vertical_m2 > 0.0 {
            let f = Vector3::new(0.0, 0.0, -0.5 * rho * speed * af.cd_area_vertical_m2 * v_rel_b.z);
            body_drag_b += f;
            moment_b += r_cop.cross(&f);
        }
        if af.rotor_wake_yaw_nm_per_mps != 0.0 && vh > 1e-9 {
            // Legacy lumped wake-interaction yaw moment (the `inflow` and
            // `wake_interference` effects produce it from the rotors now).
            let psi = v_rel_b.y.atan2(v_rel_b.x);
            let n = af.motors.len() as f64;
            let wake: f64 = af
                .motors
                .iter()
                .map(|m| m.yaw_sign * (2.0 * (psi - m.azimuth_deg.to_radians())).cos())
                .sum();
            yaw_moment += af.rotor_wake_yaw_nm_per_mps * vh * wake / n;
        }

        // Arms and legs, slender cylinders: by the cross-flow principle
        // (Hoerner 1965, ch. 3, inclined cylinders) each feels only the flow
        // across it, F = -1/2 rho C_D A |v_n| v_n. Summed over a quad's arms
        // the force's size and its lean off the flow change with a 90 deg
        // period (a hexa: 60 deg); no finite set of drag-area harmonics
        // along the flow is this. With `reynolds` their C_D follows White's
        // cylinder correlation.
        let cd_factor = |vn: f64| {
            if af.effects.reynolds {
                cylinder_cd_factor(vn, af.part_width_m, rho)
            } else {
                1.0
            }
        };
        if af.arm_cd_area_m2 > 0.0 {
            for m in &af.motors {
                let (s, c) = m.azimuth_deg.to_radians().sin_cos();
                let a = Vector3::new(c, s, 0.0);
                let v_n = v_rel_b - a * v_rel_b.dot(&a);
                let vn = v_n.norm();
                let f = -v_n * (0.5 * rho * af.arm_cd_area_m2 * cd_factor(vn) * vn);
                body_drag_b += f;
                let mid = a * (0.5 * af.arm_m) + Vector3::new(0.0, 0.0, -af.rotor_above_cg_m);
                moment_b += mid.cross(&f);
            }
        }
        if af.leg_cd_area_m2 > 0.0 {
            let v_n = Vector3::new(v_rel_b.x, v_rel_b.y, 0.0);
            let f = -v_n * (0.5 * rho * af.leg_cd_area_m2 * cd_factor(vh) * vh);
            body_drag_b += f;
            moment_b += Vector3::new(0.0, 0.0, af.legs_below_cg_m).cross(&f);
        }
        let mut rotor_drag_b = Vector3::zeros();
        if af.linear_drag > 0.0 {
            rotor_drag_b = Vector3::new(-af.linear_drag * v_rel_b.x, -af.linear_drag * v_rel_b.y, 0.0);
            moment_b += Vector3::new(0.0, 0.0, -af.rotor_above_cg_m).cross(&rotor_drag_b);
        }
        moment_b.z += yaw_moment;
        Loads {
            body_drag_b,
            rotor_drag_b,
            aero_moment_b: moment_b,
        }
    }

    /// Extra inflow at each rotor from the wash of the rotors upstream of it.
    ///
    /// A rotor's wake is carried downstream by the edgewise flow while it
    /// descends at the rotor's induced velocity plus the axial flow, so it
    /// reaches a rotor `d` downstream `d (v_i + V_c) / V` below the disc
    /// plane (the wake skew angle, Coleman, Feingold & Stempin 1945, NACA
    /// WR L-126). The downstream rotor takes in a share of the upstream
    /// rotor's induced velocity that falls off with that depth and with the
    /// lateral offset, both in rotor radii: the interference that makes a
    /// tandem helicopter's rear rotor need more power (Stepniewski & Keys,
    /// Rotary-Wing Aerodynamics, 1984, section 4.9; Johnson, Helicopter
    /// Theory, 1980, 4.5). In hover the wake falls straight down and no
    /// rotor sees another's.
    fn wake_inflow(&self, af: &Airframe, v_rel_b: &Vector3<f64>, out: &mut [f64]) {
        out.iter_mut().for_each(|x| *x = 0.0);
        if !(af.effects.inflow && af.effects.wake_interference) {
            return;
        }
        let vh = v_rel_b.x.hypot(v_rel_b.y);
        if vh < 0.1 {
            return;
        }
        // Direction the air moves relative to the vehicle.
        let e = Vector3::new(-v_rel_b.x / vh, -v_rel_b.y / vh, 0.0);
        let r = af.rotor.radius_m;
        let v_axial = -v_rel_b.z;
        for (i, mi) in af.motors.iter().enumerate() {
            let mut extra = 0.0;
            for (j, mj) in af.motors.iter().enumerate() {
                let dp = mi.pos_b - mj.pos_b;
                let d = dp.x * e.x + dp.y * e.y;
                if i == j || d <= 0.0 {
                    continue;
                }
                let lateral = (dp.x * e.y - dp.y * e.x).abs();
                let depth = d * (self.induced_mps[j] + v_axial).max(0.0) / vh;
                extra += self.induced_mps[j] * (-(lateral / r).powi(2) - depth / r).exp();
            }
            out[i] = extra;
        }
    }

    /// Aerodynamic loads for air density `rho` and wind `wind_ned`: the body
    /// parts' drag and the rotors' in-plane forces at their present speed.
    pub fn aero_loads(&self, af: &Airframe, rho: f64, wind_ned: &Vector3<f64>) -> Loads {
        let mut loads = self.part_loads(af, rho, wind_ned);
        let mut scratch = self.clone();
        let (f, _) = scratch.rotor_forces(af, rho, wind_ned);
        loads.rotor_drag_b += Vector3::new(f.x, f.y, 0.0);
        loads
    }

    /// Evaluates every rotor at its present speed; returns the total rotor
    /// force and moment about the CG (body frame) and updates thrust, power
    /// and inflow state.
    fn rotor_forces(
        &mut self,
        af: &Airframe,
        rho: f64,
        wind_ned: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let v_rel_b = self.att.inverse_transform_vector(&(self.vel - wind_ned));
        let mut extra = [0.0; 12];
        let n = af.motors.len().min(12);
        self.wake_inflow(af, &v_rel_b, &mut extra[..n]);
        let mut force = Vector3::zeros();
        let mut moment = Vector3::zeros();
        for (i, m) in af.motors.iter().enumerate().take(n) {
            let flow = RotorFlow {
                omega: self.omega[i],
                rho,
                v_hub_b: v_rel_b + self.rates.cross(&m.pos_b),
                extra_inflow_mps: extra[i],
            };
            let out = af.rotor.evaluate(&flow, &mut self.lambda[i]);
            self.thrust_n[i] = out.thrust_n;
            self.shaft_w[i] = out.shaft_w;
            self.induced_mps[i] = out.induced_mps;
            force += out.force_b;
            moment += m.pos_b.cross(&out.force_b);
            // The reaction torque of a CCW rotor yaws the body clockwise
            // (+z in FRD): the shaft torque itself with blade-element
            // power, else the fixed torque-per-thrust of the static model.
            let torque = if af.effects.inflow {
                out.torque_nm
            } else {
                af.torque_per_thrust_m * out.thrust_n
            };
            moment.z += m.yaw_sign * torque;
        }
        (force, moment)
    }

    /// Advances the body by `dt` with rotor thrust commands `cmd_n`.
    pub fn step(
        &mut self,
        af: &Airframe,
        dt: f64,
        cmd_n: &[f64],
        rho: f64,
        wind_ned: &Vector3<f64>,
    ) -> Loads {
        // The ESC turns a thrust demand into a rotor speed by the static
        // thrust curve; the motor reaches it with a first-order lag,
        // discretised exactly. What thrust that speed gives depends on the air.
        let k = if af.motor_tau_s > 0.0 {
            1.0 - (-dt / af.motor_tau_s).exp()
        } else {
            1.0
        };
        for (w, c) in self.omega.iter_mut().zip(cmd_n) {
            let target = af.rotor.omega_for(c.clamp(0.0, af.max_thrust_n));
            *w += (target - *w) * k;
        }
        let loads = self.part_loads(af, rho, wind_ned);
        let (rotor_f, rotor_m) = self.rotor_forces(af, rho, wind_ned);
        self.rotor_force_b = rotor_f;

        let mut moment_b = loads.aero_moment_b + rotor_m;
        for i in 0..3 {
            moment_b[i] -= ROT_DAMPING[i] * self.rates[i];
        }
        let force_b = rotor_f + loads.body_drag_b + loads.rotor_drag_b;
        let force_ned = self.att.transform_vector(&force_b);
        self.accel = force_ned / af.mass_kg;
        let accel = self.accel + Vector3::new(0.0, 0.0, G);

        if self.on_ground && accel.z >= 0.0 {
            // Resting on the ground: the ground carries the rest of the weight.
            self.vel = Vector3::zeros();
            self.rates = Vector3::zeros();
            return loads;
        }
        self.on_ground = false;

        // Semi-implicit Euler: velocity first, then position with the new velocity.
        self.vel += accel * dt;
        self.pos += self.vel * dt;
        let iw = af.inertia.component_mul(&self.rates);
        let gyro = self.rates.cross(&iw);
        let rate_dot = (moment_b - gyro).component_div(&af.inertia);
        self.rates += rate_dot * dt;
        self.att *= UnitQuaternion::from_scaled_axis(self.rates * dt);

        if self.pos.z >= 0.0 {
            // Touch-down: the legs stop the vehicle and level it, heading kept.
            self.pos.z = 0.0;
            self.vel = Vector3::zeros();
            self.rates = Vector3::zeros();
            let (_, _, yaw) = self.att.euler_angles();
            self.att = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            self.on_ground = true;
        }
        loads
    }

    /// Roll, pitch, yaw in radians (ZYX Euler angles).
    pub fn euler(&self) -> (f64, f64, f64) {
        self.att.euler_angles()
    }

    /// Angle between the rotors' total force and the vertical, rad.
    pub fn rotor_force_tilt_rad(&self) -> f64 {
        let f = self.att.transform_vector(&self.rotor_force_b);
        if f.norm() < 1e-9 {
            return self.tilt_rad();
        }
        (-f.z / f.norm()).clamp(-1.0, 1.0).acos()
    }

    /// Angle between the thrust axis and the vertical, rad.
    pub fn tilt_rad(&self) -> f64 {
        let z_b = self.att.transform_vector(&Vector3::z());
        z_b.z.clamp(-1.0, 1.0).acos()
    }
}
