//! A step's samples into one [`CollectedStep`]: the one place windhover
//! averages a step (or a continuous turn's heading bin). The manoeuvre
//! feeds it live, during each dwell; `replay` feeds it the samples of each
//! window it found in a log. Same sums, same means, same freshness rule.

use crate::estimator::circular::{wrap_180, AngleSum};
use crate::input::{Attitude, EscReading, GnssHeading, Position};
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
    /// The mean acceleration over the step, m/s^2 (north, east), already
    /// taken out of the sample's roll and pitch (None: too few positions,
    /// or a heading bin, and the tilt is as measured).
    pub accel_ne_mps2: Option<(f64, f64)>,
    /// The GNSS heading over the step (None: no receiver gave one).
    pub gnss_heading: Option<GnssStepHeading>,
}

/// A step's GNSS heading: the circular mean of the receiver's headings,
/// the mean of its accuracy estimates, and how many there were.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssStepHeading {
    /// Degrees from true north.
    pub heading_deg: f64,
    /// The receiver's mean accuracy estimate, degrees (None where it sends
    /// none).
    pub accuracy_deg: Option<f64>,
    /// Samples averaged.
    pub samples: u32,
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
    accel: WindowAcceleration,
    alt_msl: f64,
    alt_rel: f64,
    max_drift: f64,
    /// Vehicle time of the last attitude taken.
    last_att_ms: Option<u64>,
    drift: DriftSum,
    gnss: AngleSum,
    gnss_n: u32,
    gnss_acc: f64,
    gnss_acc_n: u32,
    /// One stepped turn's dwell: take the step's acceleration out of its
    /// tilt. Not for a continuous turn's heading bin: its half-second
    /// windows give too noisy an acceleration (on the bench it worsened the
    /// continuous turn's speed RMSE by a third), its windows from several
    /// turns have none between them, and turning steadily does not
    /// disturb the position loop the way a yaw step does.
    dwell: bool,
}

impl StepAccumulator {
    /// The sums of one stepped turn's dwell (see `dwell`).
    pub fn dwell() -> Self {
        StepAccumulator {
            dwell: true,
            ..Default::default()
        }
    }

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

    /// A GNSS heading (a dual-antenna receiver's).
    pub fn gnss_heading(&mut self, h: &GnssHeading) {
        if !h.heading_deg.is_finite() {
            return;
        }
        self.gnss.add(h.heading_deg);
        self.gnss_n += 1;
        if let Some(a) = h.accuracy_deg.filter(|a| a.is_finite() && *a >= 0.0) {
            self.gnss_acc += a;
            self.gnss_acc_n += 1;
        }
    }

    /// A position at vehicle time `now_ms`, `drift_m` from where the point is.
    pub fn position(&mut self, now_ms: u64, p: &Position, drift_m: f64) {
        self.v_n += 1;
        self.v[0] += p.vel_ned_mps[0];
        self.v[1] += p.vel_ned_mps[1];
        self.accel.add(now_ms, p.vel_ned_mps);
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

    /// The mean acceleration over the step, m/s^2 (north, east); see
    /// [`WindowAcceleration`].
    pub fn acceleration_ne(&self) -> Option<(f64, f64)> {
        self.accel.acceleration_ne()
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
        let (mut roll, mut pitch) = (mean(self.roll, self.n_att), mean(self.pitch, self.n_att));
        // Beyond MAX_DWELL_ACCEL_MPS2 the velocities are not a hover's
        // (a glitch in the first or last one): the tilt is left as measured.
        let accel = self
            .acceleration_ne()
            .filter(|a| self.dwell && heading.is_finite() && a.0.hypot(a.1) <= MAX_DWELL_ACCEL_MPS2);
        if let Some(a) = accel {
            // The vehicle is not in equilibrium during a dwell: the position
            // loop still corrects what the yaw step disturbed (against PX4
            // SIH the dwells of a point accelerated by 0.04-0.09 m/s^2 on
            // average, mostly downwind, and the tilt alone read up to
            // 0.25 m/s low; on the simulator's bench taking it out cut the
            // 16-step error by about half). m a = T_h + F: the drag's share of
            // the tilt is the tilt less a / g.
            (roll, pitch) = crate::selfcal::without_acceleration(roll, pitch, heading, a);
        }
        CollectedStep {
            sample: StepSample {
                t_s: now_ms as f64 / 1000.0,
                heading_deg: heading,
                roll_deg: roll,
                pitch_deg: pitch,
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
            accel_ne_mps2: accel,
            gnss_heading: self
                .gnss
                .mean_if_defined()
                .filter(|_| self.gnss_n > 0)
                .map(|h| GnssStepHeading {
                    heading_deg: h,
                    accuracy_deg: some(self.gnss_acc, self.gnss_acc_n),
                    samples: self.gnss_n,
                }),
        }
    }
}

/// The shortest span of positions a window's acceleration is taken over, s.
pub const MIN_ACCEL_SPAN_S: f64 = 0.5;

/// The largest mean acceleration a dwell's tilt is corrected for, m/s^2:
/// ArduCopter's own default for guided flight (WPNAV_ACCEL 250 cm/s^2); a
/// hovering vehicle that seems to accelerate more has a bad velocity.
pub const MAX_DWELL_ACCEL_MPS2: f64 = 2.5;

/// The mean acceleration over a window (a dwell, a pattern's leg): the
/// change of ground velocity from its first sample to its last over the
/// time between. That is exactly the mean of the acceleration over the
/// window, which is what the window's mean tilt carries. A least-squares
/// slope weights the window's middle instead and did worse on the bench
/// (16-step speed RMSE 0.089-0.092 m/s against 0.078-0.087, direction
/// 1.4-2.0 deg against 1.0-2.3, the 5-step turn at a 3 s dwell 2.6-3.5 deg
/// against 1.5-1.8).
#[derive(Debug, Clone, Default)]
pub struct WindowAcceleration {
    /// (vehicle time ms, velocity north and east) of the first and last sample.
    first: Option<(u64, [f64; 2])>,
    last: Option<(u64, [f64; 2])>,
}

impl WindowAcceleration {
    /// A ground velocity (north, east, down, m/s) at vehicle time `now_ms`.
    pub fn add(&mut self, now_ms: u64, vel_ned_mps: [f64; 3]) {
        if !(vel_ned_mps[0].is_finite() && vel_ned_mps[1].is_finite()) {
            return;
        }
        let v = [vel_ned_mps[0], vel_ned_mps[1]];
        self.first.get_or_insert((now_ms, v));
        self.last = Some((now_ms, v));
    }

    /// The mean acceleration, m/s^2 (north, east): None under
    /// [`MIN_ACCEL_SPAN_S`] between the first sample and the last.
    pub fn acceleration_ne(&self) -> Option<(f64, f64)> {
        let ((t0, v0), (t1, v1)) = (self.first?, self.last?);
        let dt = t1.saturating_sub(t0) as f64 / 1000.0;
        (dt >= MIN_ACCEL_SPAN_S).then(|| ((v1[0] - v0[0]) / dt, (v1[1] - v0[1]) / dt))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dwell in which the vehicle speeds up north at 0.2 m/s^2 while it
    /// holds 2 deg of nose-down pitch facing north: the drag's share of
    /// the tilt is 2 deg less atan(0.2 / g), about 1.17 deg.
    fn fill(acc: &mut StepAccumulator) {
        for i in 0..=30u64 {
            let t = 1000 + i * 50;
            let a = Attitude {
                roll_deg: 0.0,
                pitch_deg: -2.0,
                yaw_deg: 0.0,
                rates_dps: [0.0; 3],
            };
            acc.attitude(t, &a);
            let p = Position {
                lat_deg: 0.0,
                lon_deg: 0.0,
                alt_msl_m: 100.0,
                alt_rel_m: 20.0,
                vel_ned_mps: [0.1 + 0.2 * (i as f64 * 0.05), 0.0, 0.0],
            };
            acc.position(t, &p, 0.0);
        }
    }

    #[test]
    fn a_dwell_takes_its_acceleration_out_of_the_tilt() {
        let mut acc = StepAccumulator::dwell();
        fill(&mut acc);
        let a = acc.acceleration_ne().unwrap();
        assert!((a.0 - 0.2).abs() < 1e-9 && a.1.abs() < 1e-9, "{a:?}");
        let s = acc.finish(2500, 4, 1000, 0.0);
        let want = -((2.0f64.to_radians().tan() - 0.2 / crate::estimator::speed::G)
            .atan()
            .to_degrees());
        assert!(
            (s.sample.pitch_deg - want).abs() < 1e-6,
            "{} vs {want}",
            s.sample.pitch_deg
        );
        assert!(s.sample.roll_deg.abs() < 1e-9);
        assert_eq!(s.accel_ne_mps2, Some(a));
    }

    #[test]
    fn a_heading_bin_keeps_its_tilt_and_a_short_window_has_no_acceleration() {
        let mut bin = StepAccumulator::default();
        fill(&mut bin);
        let s = bin.finish(2500, 4, 1000, 0.0);
        assert!((s.sample.pitch_deg + 2.0).abs() < 1e-9);
        assert_eq!(s.accel_ne_mps2, None);
        let mut short = StepAccumulator::dwell();
        for i in 0..5u64 {
            let p = Position {
                lat_deg: 0.0,
                lon_deg: 0.0,
                alt_msl_m: 100.0,
                alt_rel_m: 20.0,
                vel_ned_mps: [i as f64, 0.0, 0.0],
            };
            short.position(1000 + i * 50, &p, 0.0);
        }
        assert_eq!(short.acceleration_ne(), None, "0.2 s is under MIN_ACCEL_SPAN_S");
        // A glitch in the last velocity: 30 m/s^2 is no hover's.
        let mut glitch = StepAccumulator::dwell();
        fill(&mut glitch);
        let p = Position {
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_msl_m: 100.0,
            alt_rel_m: 20.0,
            vel_ned_mps: [50.0, 0.0, 0.0],
        };
        glitch.position(2600, &p, 0.0);
        let s = glitch.finish(2600, 4, 1000, 0.0);
        assert_eq!(s.accel_ne_mps2, None);
        assert!((s.sample.pitch_deg + 2.0).abs() < 1e-9);
    }
}
