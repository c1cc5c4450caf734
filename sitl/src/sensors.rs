//! What the autopilot believes: attitude, position and velocity estimates
//! with noise and bias, plus the noise of reported values (baro, ESCs).
//!
//! Slow errors are first-order Gauss-Markov processes (correlated noise, as
//! an EKF's output wanders), seeded so that a run repeats exactly.

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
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

/// Epochs per second of the dual-antenna heading: ArduPilot runs its GNSS
/// receivers at GPS_RATE_MS = 200 (5 Hz) by default, its moving-baseline
/// pair included. Messages between two epochs repeat the latest one.
pub const GNSS_HEADING_HZ: f64 = 5.0;

/// The heading's 1 sigma at a 1 m antenna baseline, deg (u-blox ZED-F9P
/// moving base: about 0.4 deg at 1 m); it scales with 1 / baseline.
const GNSS_HEADING_SD_AT_1M_DEG: f64 = 0.4;

/// A dual-antenna (moving-baseline) GNSS heading: the true heading plus
/// white noise of its own, from one receiver epoch to the next. It is a
/// separate sensor from the compass and the EKF, so none of their errors
/// (`heading_error_deg`, deviation, walk) reaches it. It exists only while
/// the receiver's RTK solution is fixed: not before
/// `gnss_rtk_fixed_after_s`, and not in a second a dropout takes.
///
/// Noise and dropouts draw from two streams of their own, on the
/// receiver's clock whatever messages are asked for: switching the heading
/// or its dropouts on changes no other random number of the run, and the
/// dropout draws are the same at every `gnss_heading_dropout_pct`, so the
/// seconds lost at 10 % are among those lost at 30 %.
#[derive(Debug, Clone)]
pub struct GnssHeading {
    enabled: bool,
    sd_deg: f64,
    mount_deg: f64,
    fixed_after_s: f64,
    dropout_p: f64,
    noise_rng: StdRng,
    dropout_rng: StdRng,
    next_epoch_s: f64,
    /// The whole second of the last dropout draw, and whether it is lost.
    second: Option<u64>,
    lost: bool,
    /// The latest epoch's vehicle heading, deg in [0, 360).
    heading_deg: Option<f64>,
}

impl GnssHeading {
    /// The receiver of `cfg` (inert without `gnss_heading`), with the seeds
    /// of its noise and of its dropouts.
    pub fn new(cfg: &SensorConfig, noise_seed: u64, dropout_seed: u64) -> Self {
        Self {
            enabled: cfg.gnss_heading,
            sd_deg: GNSS_HEADING_SD_AT_1M_DEG / cfg.gnss_baseline_m,
            mount_deg: cfg.gnss_heading_mount_deg,
            fixed_after_s: cfg.gnss_rtk_fixed_after_s,
            dropout_p: cfg.gnss_heading_dropout_pct / 100.0,
            noise_rng: StdRng::seed_from_u64(noise_seed),
            dropout_rng: StdRng::seed_from_u64(dropout_seed),
            next_epoch_s: 0.0,
            second: None,
            lost: false,
            heading_deg: None,
        }
    }

    /// Is there a dual-antenna receiver at all?
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The heading's 1 sigma, deg.
    pub fn sd_deg(&self) -> f64 {
        self.sd_deg
    }

    /// Runs the receiver up to `t_s`, the vehicle's true heading being
    /// `true_yaw_rad`; call it every physics step.
    pub fn step(&mut self, t_s: f64, true_yaw_rad: f64) {
        if !self.enabled {
            return;
        }
        // A microsecond of slack: the step clock lands on a whole second
        // a hair early or late, and that instant belongs to the new second.
        let second = (t_s.max(0.0) + 1e-6).floor() as u64;
        if self.second != Some(second) {
            self.second = Some(second);
            // Drawn even at 0 %: the same draws at every percentage.
            self.lost = self.dropout_rng.gen::<f64>() < self.dropout_p;
        }
        if t_s + 1e-9 < self.next_epoch_s {
            return;
        }
        let period = 1.0 / GNSS_HEADING_HZ;
        let next = self.next_epoch_s + period;
        self.next_epoch_s = if next <= t_s { t_s + period } else { next };
        // Drawn at every epoch, with or without a fix, so that the RTK
        // state and dropouts never shift the noise.
        let n: f64 = StandardNormal.sample(&mut self.noise_rng);
        // The receiver measures the direction of its antenna baseline: the
        // vehicle's heading plus the angle the antennas are mounted at...
        let baseline_deg = (true_yaw_rad.to_degrees() + self.mount_deg + self.sd_deg * n).rem_euclid(360.0);
        // ...and the autopilot takes its configured offset (the same angle,
        // GPS_MB1_OFS_* / GPS_YAW_OFFSET) off before publishing: what
        // GPS_RAW_INT and GPS2_RAW carry is the vehicle's heading.
        self.heading_deg = Some((baseline_deg - self.mount_deg).rem_euclid(360.0));
    }

    /// The vehicle heading the receiver gives at `t_s`, deg in [0, 360);
    /// None without an RTK fixed solution (not yet fixed, a dropout, or
    /// `fault_lost`: a `gnss_heading_lost` fault).
    pub fn heading_deg(&self, t_s: f64, fault_lost: bool) -> Option<f64> {
        if !self.enabled || fault_lost || self.lost || t_s < self.fixed_after_s {
            return None;
        }
        self.heading_deg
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

/// The accelerometers' errors as a SCALED_IMU reports them: a bias per
/// axis drawn once, and white noise on every report (what vibration leaves
/// after the autopilot's accelerometer filter). On a stream of its own, so
/// asking for SCALED_IMU changes no other draw of the run.
#[derive(Debug, Clone)]
pub struct AccelNoise {
    rng: StdRng,
    bias: Vector3<f64>,
    sd: f64,
}

impl AccelNoise {
    /// Seeded accelerometer errors of `cfg`.
    pub fn new(cfg: &SensorConfig, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let b = cfg.accel_bias_mps2;
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let bias = Vector3::new(b * n(), b * n(), b * n());
        Self {
            rng,
            bias,
            sd: cfg.accel_noise_mps2,
        }
    }

    /// The error of one report, body frame, m/s^2.
    pub fn sample(&mut self) -> Vector3<f64> {
        let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
        self.bias + Vector3::new(n(), n(), n()) * self.sd
    }
}
