//! What the autopilot believes: attitude, position and velocity estimates
//! with noise and bias, plus the noise of reported values (baro, ESCs).
//!
//! Slow errors are first-order Gauss-Markov processes (correlated noise, as
//! an EKF's output wanders), seeded so that a run repeats exactly.

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::physics::control::Estimate;
use crate::physics::Body;
use crate::scenario::SensorConfig;

// An EKF's output errors wander slowly: the filter trusts the IMU over
// seconds and GNSS over tens of seconds.
const ATT_TAU_S: f64 = 0.5;
const POS_TAU_S: f64 = 20.0;
const VEL_TAU_S: f64 = 2.0;

#[derive(Debug, Clone, Copy, Default)]
struct GaussMarkov {
    x: f64,
}

impl GaussMarkov {
    fn step(&mut self, rng: &mut StdRng, dt: f64, tau: f64, sd: f64) -> f64 {
        let a = (-dt / tau).exp();
        let n: f64 = StandardNormal.sample(rng);
        self.x = a * self.x + sd * (1.0 - a * a).sqrt() * n;
        self.x
    }
}

/// The estimator stand-in.
#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: SensorConfig,
    rng: StdRng,
    att_bias: Vector3<f64>,
    att_noise: [GaussMarkov; 3],
    pos_err: [GaussMarkov; 3],
    vel_err: [GaussMarkov; 3],
    /// Extra position error from a GNSS glitch, NED, m.
    pub glitch: Vector3<f64>,
    /// The wandering heading error, on its own stream so that switching it
    /// on changes nothing else in the flight.
    walk: GaussMarkov,
    walk_rng: StdRng,
}

impl Sensors {
    /// Seeded sensors; the attitude bias is drawn once here.
    pub fn new(cfg: &SensorConfig, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let sd = cfg.attitude_bias_deg.to_radians();
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let att_bias = Vector3::new(sd * n(), sd * n(), cfg.heading_error_deg.to_radians());
        Self {
            cfg: cfg.clone(),
            rng,
            att_bias,
            att_noise: Default::default(),
            pos_err: Default::default(),
            vel_err: Default::default(),
            glitch: Vector3::zeros(),
            walk: GaussMarkov::default(),
            walk_rng: StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15),
        }
    }

    /// Advances the error processes by `dt` and returns the estimate of `body`.
    pub fn estimate(&mut self, dt: f64, body: &Body) -> Estimate {
        let att_sd = self.cfg.attitude_noise_deg.to_radians();
        let pos_sd = self.cfg.gnss_position_noise_m;
        let vel_sd = self.cfg.gnss_velocity_noise_mps;
        let mut att_n = Vector3::zeros();
        let mut pos_n = Vector3::zeros();
        let mut vel_n = Vector3::zeros();
        for i in 0..3 {
            att_n[i] = self.att_noise[i].step(&mut self.rng, dt, ATT_TAU_S, att_sd);
            // Height comes mostly from the baro, steadier than GNSS height.
            let k = if i == 2 { 0.5 } else { 1.0 };
            pos_n[i] = self.pos_err[i].step(&mut self.rng, dt, POS_TAU_S, k * pos_sd);
            vel_n[i] = self.vel_err[i].step(&mut self.rng, dt, VEL_TAU_S, k * vel_sd);
        }
        let (r, p, y) = body.att.euler_angles();
        let deviation = self.cfg.heading_deviation_deg.to_radians() * (y + 30f64.to_radians()).sin();
        let walk = if self.cfg.heading_walk_deg > 0.0 {
            let sd = self.cfg.heading_walk_deg.to_radians();
            self.walk
                .step(&mut self.walk_rng, dt, self.cfg.heading_walk_tau_s, sd)
        } else {
            0.0
        };
        // The rates stay the body's: an EKF's heading changes of mind are
        // not turns, and the gyros do not see them.
        let e = self.att_bias + att_n + Vector3::new(0.0, 0.0, deviation + walk);
        Estimate {
            pos: body.pos + pos_n + self.glitch,
            vel: body.vel + vel_n,
            att: UnitQuaternion::from_euler_angles(r + e.x, p + e.y, y + e.z),
            rates: body.rates,
        }
    }
}

/// Noise for reported values, on its own stream so that asking for more or
/// fewer messages never changes the flight.
#[derive(Debug, Clone)]
pub struct ReportNoise {
    rng: StdRng,
}

impl ReportNoise {
    /// Seeded report noise.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// A zero-mean normal sample with standard deviation `sd`.
    pub fn normal(&mut self, sd: f64) -> f64 {
        if sd == 0.0 {
            return 0.0;
        }
        let n: f64 = StandardNormal.sample(&mut self.rng);
        sd * n
    }
}
