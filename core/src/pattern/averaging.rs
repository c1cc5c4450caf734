//! A leg's telemetry averaged into one segment for the fit. A leg held at
//! one heading gives its means, one whose nose turned through a whole turn
//! its tilt averaged per heading bin; either way its acceleration is taken
//! out.

use crate::input::{Attitude, Position};
use crate::samples::StepSample;

/// A leg averaged over a turn needs this many of the 16 heading bins.
pub const MIN_SPUN_BINS: usize = 12;

/// The reported telemetry of a leg's steady part.
#[derive(Debug, Clone, Default)]
pub struct LegAccumulator {
    n_att: u32,
    roll: f64,
    pitch: f64,
    yaw: crate::estimator::circular::AngleSum,
    n_pos: u32,
    vn: f64,
    ve: f64,
    alt_msl: f64,
    /// Barometer readings: how many, and the sums of pressure (Pa) and
    /// temperature (degC).
    n_press: u32,
    press: f64,
    temp: f64,
    accel: crate::steps::WindowAcceleration,
    drift: crate::yaw_track::DriftSum,
    turn: TurnBins,
}

/// A leg's tilt over a turn of the nose: per heading bin (16, 22.5 deg
/// wide) the sum of the tilt vectors (north, east) in the reported frame,
/// and how many. The daemon's legs and the log's (`segment::pattern_legs`)
/// average alike.
#[derive(Debug, Clone, Default)]
pub struct TurnBins {
    bins: [[f64; 3]; 16],
}

impl TurnBins {
    /// Add one attitude sample, deg.
    pub fn add(&mut self, roll_deg: f64, pitch_deg: f64, yaw_deg: f64) {
        let t = crate::estimator::direction::tilt_vector_ne(roll_deg, pitch_deg, yaw_deg);
        if t.iter().all(|v| v.is_finite()) {
            let b = &mut self.bins[crate::estimator::circular::heading_bin(yaw_deg, 0.0, 16)];
            b[0] += t[0];
            b[1] += t[1];
            b[2] += 1.0;
        }
    }

    /// The mean tilt vector over the bins heard (each bin weighing the
    /// same, so a turn flown unevenly still averages every flow angle
    /// alike), when at least [`MIN_SPUN_BINS`] were.
    pub fn mean(&self) -> Option<[f64; 2]> {
        let heard: Vec<&[f64; 3]> = self.bins.iter().filter(|b| b[2] > 0.0).collect();
        if heard.len() < MIN_SPUN_BINS {
            return None;
        }
        let k = heard.len() as f64;
        Some([
            heard.iter().map(|b| b[0] / b[2]).sum::<f64>() / k,
            heard.iter().map(|b| b[1] / b[2]).sum::<f64>() / k,
        ])
    }

    /// A turned segment's roll and pitch ([`StepSample::is_turned`]): the
    /// mean tilt less the acceleration's share (north, east, m/s^2), as a
    /// body at heading 0.
    pub fn turned_attitude(&self, accel_ne: (f64, f64)) -> Option<(f64, f64)> {
        let [n, e] = self.mean()?;
        let g = crate::estimator::speed::G;
        Some(crate::estimator::direction::attitude_of_tilt(
            n - accel_ne.0 / g,
            e - accel_ne.1 / g,
            0.0,
        ))
    }
}

impl LegAccumulator {
    /// Add an ATTITUDE.
    pub fn attitude(&mut self, a: &Attitude) {
        self.n_att += 1;
        self.roll += a.roll_deg;
        self.pitch += a.pitch_deg;
        self.yaw.add(a.yaw_deg);
        self.turn.add(a.roll_deg, a.pitch_deg, a.yaw_deg);
    }

    /// The heading tracker's state at the attitude sample just added.
    pub fn yaw_drift(&mut self, d: Option<crate::yaw_track::YawDrift>) {
        self.drift.add(d);
    }

    /// The leg's mean heading drift against the gyros.
    pub fn drift(&self) -> Option<crate::yaw_track::YawDrift> {
        self.drift.mean()
    }

    /// Add a position report at vehicle time `now_ms`.
    pub fn position(&mut self, now_ms: u64, p: &Position) {
        let v = (p.vel_ned_mps[0], p.vel_ned_mps[1]);
        self.n_pos += 1;
        self.vn += v.0;
        self.ve += v.1;
        self.alt_msl += p.alt_msl_m;
        self.accel.add(now_ms, p.vel_ned_mps);
    }

    /// Add a barometer reading: static pressure (Pa) and its temperature
    /// (degC). The segment carries their means, so the fit reads the air
    /// density by the same convention as a measured point (the airframe's
    /// `air_density`; by default the baro and its board's temperature):
    /// without them the fit took the ISA density at the leg's height, and
    /// a drag fitted on one density convention read 1-2 % fast measuring
    /// on the other (the accuracy bench, a board 10 K warm).
    pub fn pressure(&mut self, pressure_pa: f64, temperature_c: f64) {
        if pressure_pa.is_finite() && temperature_c.is_finite() {
            self.n_press += 1;
            self.press += pressure_pa;
            self.temp += temperature_c;
        }
    }

    /// The leg as one segment for the fit (power columns NaN: the fit uses
    /// the tilt), with the leg's mean acceleration taken out of its tilt.
    /// None when too little was heard to average.
    ///
    /// A leg flown spinning (`spun`) whose nose went through at least
    /// [`MIN_SPUN_BINS`] of the 16 heading bins comes out turned
    /// ([`StepSample::is_turned`]): its mean tilt vector over the turn,
    /// written as the attitude of a body at heading 0, and no heading. One
    /// that did not (an autopilot that would not turn) is averaged as a leg
    /// held at its mean heading.
    pub fn segment(&self, t_ms: u64, motor_count: usize, spun: bool) -> Option<StepSample> {
        if self.n_att < 5 || self.n_pos < 2 {
            return None;
        }
        let k = f64::from(self.n_att);
        let accel = self.accel.acceleration_ne().unwrap_or((0.0, 0.0));
        let turned = spun.then(|| self.turn.turned_attitude(accel)).flatten();
        let (heading, roll, pitch) = match turned {
            Some((roll, pitch)) => (f64::NAN, roll, pitch),
            None => {
                let heading = self.yaw.mean_deg();
                let (roll, pitch) =
                    crate::selfcal::without_acceleration(self.roll / k, self.pitch / k, heading, accel);
                (heading, roll, pitch)
            }
        };
        let kp = f64::from(self.n_pos);
        let baro = |sum: f64| (self.n_press > 0).then(|| sum / f64::from(self.n_press));
        Some(StepSample {
            t_s: t_ms as f64 / 1000.0,
            heading_deg: heading,
            roll_deg: roll,
            pitch_deg: pitch,
            power: vec![f64::NAN; motor_count],
            pressure_pa: baro(self.press),
            temperature_c: baro(self.temp),
            vn_mps: Some(self.vn / kp),
            ve_mps: Some(self.ve / kp),
            alt_m_msl: Some(self.alt_msl / kp),
        })
    }
}
