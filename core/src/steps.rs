//! A step's samples into one [`CollectedStep`]: the one place windhover
//! averages a step (or a continuous turn's heading bin). The manoeuvre
//! feeds it live, during each dwell; `replay` feeds it the samples of each
//! window it found in a log. Same sums, same means, same freshness rule.

use crate::estimator::circular::{wrap_180, AngleSum};
use crate::input::{Attitude, EscReading, Position};
use crate::samples::StepSample;
use crate::yaw_track::{DriftSum, YawDrift};

/// The averaged telemetry of one step, with every power signal kept so
/// the point's evaluation can pick the one that carries information.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectedStep {
    /// The sample, `power` left empty (filled when the signal is chosen).
    pub sample: StepSample,
    /// Mean V*I per motor, W (NaN where no data).
    pub esc_power_w: Vec<f64>,
    /// Mean rpm per motor.
    pub esc_rpm: Vec<f64>,
    /// Mean output PWM per motor, us.
    pub servo_pwm: Vec<f64>,
    /// Largest distance from the point during the dwell, m.
    pub max_drift_m: f64,
    /// Measured mean heading minus the commanded one, degrees (NaN
    /// without attitude data).
    pub heading_offset_deg: f64,
    /// ATTITUDE messages averaged.
    pub attitude_count: u32,
    /// ESC data was missing or stale at the end of the dwell.
    pub esc_stale: bool,
    /// The heading's mean drift against the gyros over the step (None
    /// where not tracked: logs, or a gap in the attitude stream).
    pub yaw_drift: Option<YawDrift>,
}

/// How a point ended.
#[derive(Debug, Clone, PartialEq)]
pub enum PointStatus {
    /// All steps collected.
    Complete,
    /// Stopped early; the reason in words.
    Aborted(String),
}

/// The running sums of one step.
#[derive(Debug, Clone, Default)]
pub struct StepAccumulator {
    n_att: u32,
    roll: f64,
    pitch: f64,
    yaw: AngleSum,
    esc_n: Vec<u32>,
    esc_p: Vec<f64>,
    esc_rpm: Vec<f64>,
    esc_last_ms: Option<u64>,
    servo_n: u32,
    servo: Vec<f64>,
    p_n: u32,
    p: f64,
    t: f64,
    v_n: u32,
    v: [f64; 2],
    alt_msl: f64,
    alt_rel: f64,
    max_drift: f64,
    /// Vehicle time of the last attitude taken.
    last_att_ms: Option<u64>,
    drift: DriftSum,
}

impl StepAccumulator {
    /// The heading tracker's state at the attitude sample just added.
    pub fn yaw_drift(&mut self, d: Option<YawDrift>) {
        self.drift.add(d);
    }

    /// An attitude sample at vehicle time `now_ms`.
    pub fn attitude(&mut self, now_ms: u64, a: &Attitude) {
        self.last_att_ms = Some(now_ms);
        self.n_att += 1;
        self.roll += a.roll_deg;
        self.pitch += a.pitch_deg;
        self.yaw.add(a.yaw_deg);
    }

    /// A position, `drift_m` from where the point is.
    pub fn position(&mut self, p: &Position, drift_m: f64) {
        self.v_n += 1;
        self.v[0] += p.vel_ned_mps[0];
        self.v[1] += p.vel_ned_mps[1];
        self.alt_msl += p.alt_msl_m;
        self.alt_rel += p.alt_rel_m;
        self.max_drift = self.max_drift.max(drift_m);
    }

    /// A barometer reading: static pressure (Pa) and its temperature (degC).
    pub fn pressure(&mut self, pressure_pa: f64, temperature_c: f64) {
        self.p_n += 1;
        self.p += pressure_pa;
        self.t += temperature_c;
    }

    /// ESC readings at vehicle time `now_ms`, of a `motors`-motor frame.
    pub fn esc(&mut self, now_ms: u64, readings: &[EscReading], motors: usize) {
        self.esc_n.resize(motors, 0);
        self.esc_p.resize(motors, 0.0);
        self.esc_rpm.resize(motors, 0.0);
        for r in readings.iter().filter(|r| r.index < motors) {
            self.esc_n[r.index] += 1;
            self.esc_p[r.index] += r.voltage_v * r.current_a;
            self.esc_rpm[r.index] += r.rpm;
        }
        if readings.iter().any(|r| r.index < motors) {
            self.esc_last_ms = Some(now_ms);
        }
    }

    /// Motor outputs (PWM, us); a reading with fewer than `motors` is left out.
    pub fn servo(&mut self, pwm: &[f64], motors: usize) {
        if pwm.len() >= motors {
            self.servo.resize(motors, 0.0);
            for (s, v) in self.servo.iter_mut().zip(pwm) {
                *s += v;
            }
            self.servo_n += 1;
        }
    }

    /// Attitude samples taken.
    pub fn attitude_count(&self) -> u32 {
        self.n_att
    }

    /// Vehicle time of the last attitude taken.
    pub fn last_attitude_ms(&self) -> Option<u64> {
        self.last_att_ms
    }

    /// Mean height above home, m, if any position was taken.
    pub fn mean_alt_rel(&self) -> Option<f64> {
        (self.v_n > 0).then(|| self.alt_rel / f64::from(self.v_n))
    }

    /// The step's means, judged at vehicle time `now_ms`: ESC data older
    /// than `esc_stale_ms` then counts as missing; `target_deg` is the
    /// heading asked for (NaN where not known).
    pub fn finish(&self, now_ms: u64, motors: usize, esc_stale_ms: u64, target_deg: f64) -> CollectedStep {
        let mean = |sum: f64, k: u32| if k > 0 { sum / f64::from(k) } else { f64::NAN };
        let esc_fresh = self
            .esc_last_ms
            .is_some_and(|t| now_ms.saturating_sub(t) <= esc_stale_ms);
        let per_motor = |sums: &Vec<f64>| -> Vec<f64> {
            (0..motors)
                .map(|i| {
                    let k = self.esc_n.get(i).copied().unwrap_or(0);
                    if esc_fresh {
                        mean(sums.get(i).copied().unwrap_or(0.0), k)
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        };
        let servo: Vec<f64> = (0..motors)
            .map(|i| mean(self.servo.get(i).copied().unwrap_or(0.0), self.servo_n))
            .collect();
        let heading = if self.n_att > 0 {
            self.yaw.mean_deg()
        } else {
            f64::NAN
        };
        let some = |sum: f64, k: u32| (k > 0).then(|| sum / f64::from(k));
        CollectedStep {
            sample: StepSample {
                t_s: now_ms as f64 / 1000.0,
                heading_deg: heading,
                roll_deg: mean(self.roll, self.n_att),
                pitch_deg: mean(self.pitch, self.n_att),
                power: Vec::new(),
                pressure_pa: some(self.p, self.p_n),
                temperature_c: some(self.t, self.p_n),
                vn_mps: some(self.v[0], self.v_n),
                ve_mps: some(self.v[1], self.v_n),
                alt_m_msl: some(self.alt_msl, self.v_n),
            },
            esc_power_w: per_motor(&self.esc_p),
            esc_rpm: per_motor(&self.esc_rpm),
            servo_pwm: servo,
            max_drift_m: self.max_drift,
            heading_offset_deg: wrap_180(heading - target_deg),
            attitude_count: self.n_att,
            esc_stale: !esc_fresh,
            yaw_drift: self.drift.mean(),
        }
    }
}
