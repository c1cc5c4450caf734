//! The autopilot's inner loops: position -> velocity -> tilt -> body rates ->
//! motor mixing, written from the textbook cascade (as ArduCopter's and
//! PX4's multicopter controllers are structured), not copied from either.
//!
//! The controller sees only the navigation estimate, never the truth, so
//! sensor errors become real position drift and heading error.

use nalgebra::{UnitQuaternion, Vector3};

use super::airframe::Airframe;
use crate::atmosphere::G;

/// The navigation estimate the controller flies on.
#[derive(Debug, Clone)]
pub struct Estimate {
    /// Position, NED from home, m.
    pub pos: Vector3<f64>,
    /// Velocity, NED, m/s.
    pub vel: Vector3<f64>,
    /// Attitude, body to NED.
    pub att: UnitQuaternion<f64>,
    /// Body rates, rad/s.
    pub rates: Vector3<f64>,
}

/// Horizontal demand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Horizontal {
    /// Hold or fly to a point (north, east), m.
    Position(f64, f64),
    /// Fly at a velocity (north, east), m/s.
    Velocity(f64, f64),
    /// Follow a moving point: where it is (north, east, m) and its velocity
    /// (north, east, m/s) fed forward, as a hold entered at speed brakes
    /// along its trajectory.
    Track(f64, f64, f64, f64),
    /// Keep the attitude level and let the wind do what it will.
    Level,
}

/// Vertical demand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Vertical {
    /// Hold a down position, m (negative = above home).
    Position(f64),
    /// Climb (negative) or descend (positive) at this down velocity, m/s.
    Velocity(f64),
}

/// What the flight mode asks of the cascade for one step.
#[derive(Debug, Clone, Copy)]
pub struct Setpoint {
    /// Horizontal demand.
    pub horizontal: Horizontal,
    /// Vertical demand.
    pub vertical: Vertical,
    /// Heading setpoint, rad.
    pub yaw_rad: f64,
    /// Feed-forward yaw rate of the heading slew, rad/s.
    pub yaw_rate_ff: f64,
    /// Feed-forward yaw acceleration of the heading slew, rad/s^2.
    pub yaw_accel_ff: f64,
    /// Horizontal speed limit, m/s.
    pub max_speed_xy: f64,
}

// Gains, in the spirit of ArduCopter's defaults (PSC_POSXY_P 1, PSC_VELXY_P 2,
// I 1; ATC_ANG_*_P 4.5; rate loops tuned for a 2 kg quad with 50 ms motors).
const POS_XY_P: f64 = 1.0;
const VEL_XY_P: f64 = 2.0;
const VEL_XY_I: f64 = 1.0;
const VEL_XY_I_MAX: f64 = 6.0;
const POS_Z_P: f64 = 1.0;
const VEL_Z_P: f64 = 4.0;
const VEL_Z_I: f64 = 2.0;
const VEL_Z_I_MAX: f64 = 4.0;
const CLIMB_MAX: f64 = 2.5;
const DESCENT_MAX: f64 = 1.5;
const TILT_MAX_RAD: f64 = 35.0 * std::f64::consts::PI / 180.0;
const ANG_RP_P: f64 = 6.0;
const RATE_RP_P: f64 = 20.0;
const RATE_RP_I: f64 = 10.0;
const RATE_I_MAX: f64 = 8.0;
const RATE_RP_MAX: f64 = 3.0;
const RATE_Y_MAX: f64 = 2.0;
/// Lowest thrust of a spinning rotor while flying, as a fraction of its maximum.
pub const MIN_THRUST_FRACTION: f64 = 0.02;

/// The heading loop: angle P -> yaw rate PI with a leaking, clamped
/// integrator.
///
/// Yaw authority on a multicopter is small (only the difference of the
/// rotors' reaction torques), and both autopilots tune the yaw rate loop
/// soft, with an integrator that is slow and bounded, so it never winds up
/// against the much larger roll/pitch demands. We model that as an
/// integrator that leaks at `i_leak_per_s`: against a steady yaw moment M
/// it settles at `rate_i / i_leak_per_s` times the rate error, so the
/// proportional path must carry part of M, and that takes a heading error
/// `M / (Izz ang_p (rate_p + rate_i / i_leak_per_s))`. With the windage yaw
/// moments of `physics::Body::aero_loads` this reproduces the offsets seen
/// against the real ArduCopter SITL (0.4 deg at 3 m/s, 2.4 deg at 9 m/s,
/// 4 deg at 12 m/s, changing sign every 90 deg of heading relative to the
/// wind). A slewed heading change is flown by the feed-forward terms, so
/// the soft loop does not slow the steps themselves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawTuning {
    /// Heading error -> yaw rate, 1/s.
    pub ang_p: f64,
    /// Yaw rate error -> yaw acceleration, 1/s.
    pub rate_p: f64,
    /// Integral gain of the rate loop, 1/s^2.
    pub rate_i: f64,
    /// The integrator's leak, 1/s.
    pub i_leak_per_s: f64,
    /// Largest integrator contribution, rad/s^2.
    pub i_max: f64,
}

impl YawTuning {
    /// ArduCopter-like: the integrator a tenth of the proportional gain
    /// (its ATC_RAT_YAW_I / ATC_RAT_YAW_P), stiffness Izz * 3.0 N m/rad.
    pub const ARDUPILOT: YawTuning = YawTuning {
        ang_p: 0.8,
        rate_p: 3.0,
        rate_i: 0.3,
        i_leak_per_s: 0.4,
        i_max: 1.0,
    };
    /// PX4-like: a relatively stronger integrator (MC_YAWRATE_I /
    /// MC_YAWRATE_P is 0.5), a third stiffer, so about three quarters of
    /// ArduCopter's offsets.
    pub const PX4: YawTuning = YawTuning {
        ang_p: 0.9,
        rate_p: 3.5,
        rate_i: 0.8,
        i_leak_per_s: 0.85,
        i_max: 1.0,
    };

    /// Steady heading error per unit yaw moment, rad per N m, for yaw inertia `izz`.
    pub fn compliance(&self, izz: f64) -> f64 {
        1.0 / (izz * self.ang_p * (self.rate_p + self.rate_i / self.i_leak_per_s))
    }
}

impl Default for YawTuning {
    fn default() -> Self {
        YawTuning::ARDUPILOT
    }
}

/// The cascade's memory (integrators).
#[derive(Debug, Clone, Default)]
pub struct Controller {
    /// The heading loop's tuning (kept across resets).
    pub yaw: YawTuning,
    vel_i: Vector3<f64>,
    rate_i: Vector3<f64>,
    /// Last collective thrust command, N.
    pub collective_n: f64,
    /// Last body moment command, N m.
    pub moment_b: Vector3<f64>,
}

impl Controller {
    /// Forgets the integrators (on the ground, disarmed).
    pub fn reset(&mut self) {
        *self = Self::new(self.yaw);
    }

    /// A controller with this heading loop.
    pub fn new(yaw: YawTuning) -> Self {
        Self {
            yaw,
            ..Self::default()
        }
    }

    /// Runs the cascade once and writes per-rotor thrust commands to `out`.
    pub fn update(&mut self, dt: f64, est: &Estimate, sp: &Setpoint, af: &Airframe, out: &mut [f64]) {
        // Position -> velocity.
        let v_xy_sp = match sp.horizontal {
            Horizontal::Position(n, e) => {
                let v = Vector3::new(POS_XY_P * (n - est.pos.x), POS_XY_P * (e - est.pos.y), 0.0);
                let s = v.norm();
                if s > sp.max_speed_xy {
                    v * (sp.max_speed_xy / s)
                } else {
                    v
                }
            }
            Horizontal::Velocity(n, e) => Vector3::new(n, e, 0.0),
            Horizontal::Track(n, e, vn, ve) => Vector3::new(
                vn + POS_XY_P * (n - est.pos.x),
                ve + POS_XY_P * (e - est.pos.y),
                0.0,
            ),
            Horizontal::Level => Vector3::zeros(),
        };
        let vz_sp = match sp.vertical {
            Vertical::Position(d) => POS_Z_P * (d - est.pos.z),
            Vertical::Velocity(vd) => vd,
        }
        .clamp(-CLIMB_MAX, DESCENT_MAX);

        // Velocity -> acceleration (PI; the integrator carries the wind's force).
        let mut accel = Vector3::zeros();
        if sp.horizontal != Horizontal::Level {
            for i in 0..2 {
                let err = v_xy_sp[i] - est.vel[i];
                self.vel_i[i] = (self.vel_i[i] + VEL_XY_I * err * dt).clamp(-VEL_XY_I_MAX, VEL_XY_I_MAX);
                accel[i] = VEL_XY_P * err + self.vel_i[i];
            }
        } else {
            self.vel_i.x = 0.0;
            self.vel_i.y = 0.0;
        }
        let err_z = vz_sp - est.vel.z;
        self.vel_i.z = (self.vel_i.z + VEL_Z_I * err_z * dt).clamp(-VEL_Z_I_MAX, VEL_Z_I_MAX);
        accel.z = (VEL_Z_P * err_z + self.vel_i.z).clamp(-0.8 * G, 0.8 * G);
        let a_xy_max = G * TILT_MAX_RAD.tan();
        let a_xy = accel.x.hypot(accel.y);
        if a_xy > a_xy_max {
            accel.x *= a_xy_max / a_xy;
            accel.y *= a_xy_max / a_xy;
        }

        // Acceleration -> thrust vector -> attitude.
        let mut force = (accel - Vector3::new(0.0, 0.0, G)) * af.mass_kg;
        force.z = force.z.min(-0.1 * af.mass_kg * G);
        let z_d = -force.normalize();
        // Desired roll and pitch for the thrust direction at the commanded
        // heading, as ZYX Euler angles so the heading is exactly the Euler yaw
        // the autopilot reports: R = Rz(yaw) Ry(pitch) Rx(roll) maps e_z to
        // (cos(roll) sin(pitch), -sin(roll), cos(roll) cos(pitch)) in the heading frame.
        let (sy, cy) = sp.yaw_rad.sin_cos();
        let v = Vector3::new(cy * z_d.x + sy * z_d.y, -sy * z_d.x + cy * z_d.y, z_d.z);
        let roll_d = (-v.y).clamp(-1.0, 1.0).asin();
        let pitch_d = v.x.atan2(v.z);
        let q_d = UnitQuaternion::from_euler_angles(roll_d, pitch_d, sp.yaw_rad);
        let z_b = est.att.transform_vector(&Vector3::z());
        self.collective_n = (-force.dot(&z_b)).max(0.0);

        // Attitude -> rates (small-angle error vector of the error quaternion).
        let mut q_err = est.att.inverse() * q_d;
        if q_err.w < 0.0 {
            q_err = UnitQuaternion::new_unchecked(-q_err.into_inner());
        }
        let e = q_err.imag() * 2.0;
        let rate_sp = Vector3::new(
            (ANG_RP_P * e.x).clamp(-RATE_RP_MAX, RATE_RP_MAX),
            (ANG_RP_P * e.y).clamp(-RATE_RP_MAX, RATE_RP_MAX),
            (self.yaw.ang_p * e.z + sp.yaw_rate_ff).clamp(-RATE_Y_MAX, RATE_Y_MAX),
        );

        // Rates -> moments (PI plus the gyroscopic term; yaw's integrator leaks).
        let err = rate_sp - est.rates;
        let y = self.yaw;
        let kp = Vector3::new(RATE_RP_P, RATE_RP_P, y.rate_p);
        let ki = Vector3::new(RATE_RP_I, RATE_RP_I, y.rate_i);
        let leak = [0.0, 0.0, y.i_leak_per_s];
        let i_max = [RATE_I_MAX, RATE_I_MAX, y.i_max];
        for i in 0..3 {
            let i_dot = ki[i] * err[i] - leak[i] * self.rate_i[i];
            self.rate_i[i] = (self.rate_i[i] + i_dot * dt).clamp(-i_max[i], i_max[i]);
        }
        let alpha = kp.component_mul(&err) + self.rate_i + Vector3::new(0.0, 0.0, sp.yaw_accel_ff);
        let iw = af.inertia.component_mul(&est.rates);
        self.moment_b = af.inertia.component_mul(&alpha) + est.rates.cross(&iw);
        af.mix(
            self.collective_n,
            &self.moment_b,
            MIN_THRUST_FRACTION * af.max_thrust_n,
            out,
        );
    }
}
