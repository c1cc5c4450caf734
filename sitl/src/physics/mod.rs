//! Vehicle physics from first principles: a 6-DOF rigid body pushed by its
//! rotors, gravity and the air.
//!
//! Frames: world NED with its origin at the start point on the ground; body
//! FRD (x forward, y right, z down). `att` rotates body vectors into NED.
//! This module owns the true state; it never sees MAVLink or sensors.

pub mod airframe;
pub mod control;
pub mod power;

use nalgebra::{UnitQuaternion, Vector3};

use crate::atmosphere::G;
use airframe::Airframe;

/// Rotational aerodynamic damping (rotor in-plane drag opposing body
/// rotation), N m per rad/s; small, so the controller does the work.
const ROT_DAMPING: [f64; 3] = [0.01, 0.01, 0.02];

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
    /// Actual thrust of each rotor (after the motor lag), N.
    pub thrust_n: Vec<f64>,
    /// True while resting on the ground.
    pub on_ground: bool,
    /// Last specific force acting on the airframe (accelerometer truth), NED, m/s^2.
    pub accel: Vector3<f64>,
}

/// Forces and moments of one evaluation, kept for inspection by tests.
#[derive(Debug, Clone, Copy, Default)]
pub struct Loads {
    /// Body drag (quadratic), body frame, N.
    pub body_drag_b: Vector3<f64>,
    /// Rotor (linear) drag, body frame, N.
    pub rotor_drag_b: Vector3<f64>,
    /// Aerodynamic moment about the CG, body frame, N m.
    pub aero_moment_b: Vector3<f64>,
}

impl Body {
    /// A body at rest at `pos` with heading `yaw_rad`, each rotor at `thrust_each_n`.
    pub fn new(pos: Vector3<f64>, yaw_rad: f64, motors: usize, thrust_each_n: f64) -> Self {
        Self {
            pos,
            vel: Vector3::zeros(),
            att: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            rates: Vector3::zeros(),
            thrust_n: vec![thrust_each_n; motors],
            on_ground: pos.z >= 0.0,
            accel: Vector3::zeros(),
        }
    }

    /// Aerodynamic loads for air density `rho` and wind `wind_ned`.
    pub fn aero_loads(&self, af: &Airframe, rho: f64, wind_ned: &Vector3<f64>) -> Loads {
        let v_rel_b = self.att.inverse_transform_vector(&(self.vel - wind_ned));
        let speed = v_rel_b.norm();
        let vh = v_rel_b.x.hypot(v_rel_b.y);
        let mut body_drag_b = Vector3::zeros();
        let mut yaw_moment = 0.0;
        if vh > 1e-9 {
            // psi: direction of the body's motion through the air, clockwise
            // from the nose; for a vehicle holding position that is where the
            // wind comes from, relative to the nose.
            let psi = v_rel_b.y.atan2(v_rel_b.x);
            let (cda, dcda) = af.cd_area(psi);
            let u = Vector3::new(v_rel_b.x / vh, v_rel_b.y / vh, 0.0);
            let perp = Vector3::new(-u.y, u.x, 0.0);
            // A body whose drag area depends on the flow angle also feels a
            // side force, -1/2 dCdA/dpsi; for the 2nd harmonic this is
            // exactly a body with different drag areas along x and y, so the
            // force leans off the flow direction as real frames do.
            let q = 0.5 * rho * speed * vh;
            body_drag_b = -(u * cda + perp * (0.5 * dcda)) * q;
            // The side force acts `side_force_upstream_m` along u (towards
            // where the air comes from), a point that turns with the flow:
            // u x (-perp 1/2 dCdA q) = -1/2 dCdA q about z, so reversing
            // the flow keeps the moment (180 deg period in heading).
            yaw_moment -= af.side_force_upstream_m * 0.5 * dcda * q;
            // Wake interaction of the rotors: each rotor's extra torque
            // goes with cos 2(psi - azimuth) (largest when the flow runs
            // along its diagonal), its sign with its spin; a CCW rotor's
            // reaction yaws the body clockwise (+z), as in `step`.
            let n = af.motors.len() as f64;
            let wake: f64 = af
                .motors
                .iter()
                .map(|m| m.yaw_sign * (2.0 * (psi - m.azimuth_deg.to_radians())).cos())
                .sum();
            yaw_moment += af.rotor_wake_yaw_nm_per_mps * vh * wake / n;
        }
        // The arms, as slender cylinders from the centre to each motor: by
        // the cross-flow (independence) principle (Hoerner, Fluid-Dynamic
        // Drag, 1965, ch. 3: drag of inclined cylinders) each feels only
        // the flow across it, F = -1/2 rho CdA |v_n| v_n with v_n = v -
        // (v.a) a, acting at mid-arm. Summed over a quad's arms the force's
        // size and its lean off the flow both change with a 90 deg period
        // (a hexa: 60 deg); no finite set of drag-area harmonics along the
        // flow is this.
        let mut arm_moment_z = 0.0;
        if af.arm_cd_area_m2 > 0.0 {
            let w = Vector3::new(v_rel_b.x, v_rel_b.y, 0.0);
            for m in &af.motors {
                let (s, c) = m.azimuth_deg.to_radians().sin_cos();
                let a = Vector3::new(c, s, 0.0);
                let v_n = w - a * w.dot(&a);
                let f = -v_n * (0.5 * rho * af.arm_cd_area_m2 * v_n.norm());
                body_drag_b += f;
                arm_moment_z += (a * (0.5 * af.arm_m)).cross(&f).z;
            }
        }
        body_drag_b.z = -0.5 * rho * speed * af.cd_area_vertical_m2 * v_rel_b.z;
        let rotor_drag_b = Vector3::new(-af.linear_drag * v_rel_b.x, -af.linear_drag * v_rel_b.y, 0.0);
        let r_cop = Vector3::new(-af.cop_behind_cg_m, 0.0, -af.cop_above_cg_m);
        let r_rotor = Vector3::new(0.0, 0.0, -af.rotor_above_cg_m);
        let mut aero_moment_b = r_cop.cross(&body_drag_b) + r_rotor.cross(&rotor_drag_b);
        aero_moment_b.z += yaw_moment + arm_moment_z;
        Loads {
            body_drag_b,
            rotor_drag_b,
            aero_moment_b,
        }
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
        // First-order motor lag, discretised exactly.
        let k = if af.motor_tau_s > 0.0 {
            1.0 - (-dt / af.motor_tau_s).exp()
        } else {
            1.0
        };
        for (t, c) in self.thrust_n.iter_mut().zip(cmd_n) {
            let c = c.clamp(0.0, af.max_thrust_n);
            *t += (c - *t) * k;
        }
        let loads = self.aero_loads(af, rho, wind_ned);

        let mut thrust_total = 0.0;
        let mut moment_b = loads.aero_moment_b;
        for (m, t) in af.motors.iter().zip(&self.thrust_n) {
            thrust_total += t;
            // r x (0, 0, -T) with r = (x, y, z): (-y T, x T, 0); the reaction
            // torque of a CCW rotor yaws the body clockwise (+z in FRD).
            moment_b.x -= m.pos_b.y * t;
            moment_b.y += m.pos_b.x * t;
            moment_b.z += m.yaw_sign * af.torque_per_thrust_m * t;
        }
        for i in 0..3 {
            moment_b[i] -= ROT_DAMPING[i] * self.rates[i];
        }
        let force_b = Vector3::new(0.0, 0.0, -thrust_total) + loads.body_drag_b + loads.rotor_drag_b;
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

    /// Angle between the thrust axis and the vertical, rad.
    pub fn tilt_rad(&self) -> f64 {
        let z_b = self.att.transform_vector(&Vector3::z());
        z_b.z.clamp(-1.0, 1.0).acos()
    }
}
