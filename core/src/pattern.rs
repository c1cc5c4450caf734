//! The self-calibration pattern (issue 11): what to fly and how to average
//! it. Pure: no I/O, no clock. The manoeuvre flies it; `selfcal` fits it.
//!
//! Why this pattern: in a steady wind w, a leg flown at ground velocity v_g
//! is in air v_a = v_g - w. Legs out and back along three axes 120 deg
//! apart at two ground speeds give air speeds spread on both sides of the
//! wind whatever its direction, so the force balance pins down w and the
//! drag parameters together (a hover alone cannot separate C_D A from the
//! wind speed). The nose on each leg is set so that the frame's windage
//! harmonics average out of every speed's legs ([`leg_heading`]).

use crate::input::{Attitude, Position};
use crate::samples::StepSample;

/// How to fly the pattern, and the limits it must keep.
#[derive(Debug, Clone, PartialEq)]
pub struct PatternConfig {
    /// Ground speeds of the legs, m/s.
    pub speeds_mps: Vec<f64>,
    /// Axes (each flown out and back at each speed), spread over 360 deg.
    pub axes: usize,
    /// Length of each leg (and of the hovers at the ends), s.
    pub leg_s: f64,
    /// A leg is averaged after this long into it (the vehicle is still
    /// accelerating before), s.
    pub leg_settle_s: f64,
    /// Never further than this from where the pattern started, m.
    pub max_radius_m: f64,
    /// Never faster than this over the ground, m/s (a leg's speed may not
    /// exceed it; flying 2 m/s above it aborts).
    pub max_ground_speed_mps: f64,
    /// Height held within this of the start, m.
    pub max_height_error_m: f64,
    /// Setpoints are refreshed this often, s. ArduPilot drops a velocity
    /// target after 3 s without one; PX4 leaves OFFBOARD below 2 Hz.
    pub setpoint_period_s: f64,
    /// Give up returning to the start after this, s.
    pub return_timeout_s: f64,
}

impl Default for PatternConfig {
    fn default() -> Self {
        PatternConfig {
            speeds_mps: vec![2.5, 5.0],
            axes: 3,
            leg_s: 12.0,
            leg_settle_s: 5.0,
            // The default legs reach 75 m (plus braking); the vehicle drifts
            // from leg to leg as well (on PX4 SIH 2-10 m by the start of the
            // 5 m/s legs, over 30 runs), so 80 m left too little: one run
            // stopped at the limit.
            max_radius_m: 100.0,
            max_ground_speed_mps: 6.0,
            max_height_error_m: 3.0,
            setpoint_period_s: 0.2,
            return_timeout_s: 60.0,
        }
    }
}

/// Braking deceleration assumed when predicting where the vehicle stops,
/// m/s^2: below both autopilots' defaults (ArduCopter PSC_ACC_XY 2.5 m/s^2 in
/// recent versions, PX4 MPC_ACC_HOR 3 m/s^2), so the prediction errs wide.
pub const BRAKE_MPS2: f64 = 1.0;

/// The pattern's velocity setpoints change at most this fast, m/s^2:
/// ArduCopter's own default for guided flight (WPNAV_ACCEL 250 cm/s^2),
/// about 14 deg of extra tilt.
pub const RAMP_MPS2: f64 = 2.5;

/// Reaction time allowed before braking starts, s.
pub const REACTION_S: f64 = 0.5;

/// One leg: ground velocity north and east (m/s), heading (deg), length (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Ground velocity north, m/s.
    pub vn_mps: f64,
    /// Ground velocity east, m/s.
    pub ve_mps: f64,
    /// Heading, degrees.
    pub heading_deg: f64,
    /// Length, s.
    pub secs: f64,
}

/// The legs: a hover, then each axis out and back at each speed, the nose
/// set by [`leg_heading`], and a hover at the end. The default is
/// 14 legs of 12 s: 168 s.
pub fn plan(cfg: &PatternConfig) -> Vec<Leg> {
    let leg = |vn, ve, heading_deg| Leg {
        vn_mps: vn,
        ve_mps: ve,
        heading_deg,
        secs: cfg.leg_s,
    };
    let mut legs = vec![leg(0.0, 0.0, 0.0)];
    // With an even number of axes every line is flown twice and twice its
    // direction takes only half as many values, so the doubled heading
    // would see two headings a speed (one on 2 axes): those keep turning
    // the nose 135 deg from leg to leg instead.
    for (i, &speed) in cfg.speeds_mps.iter().enumerate() {
        for a in 0..cfg.axes {
            let axis = a as f64 * 360.0 / cfg.axes as f64;
            let (s, c) = axis.to_radians().sin_cos();
            for (dir, sign) in [(axis, 1.0), (axis + 180.0, -1.0)] {
                let heading = if cfg.axes % 2 == 1 {
                    leg_heading(dir, i)
                } else {
                    // The k-th leg after the first hover: 135 k deg.
                    (135.0 * legs.len() as f64).rem_euclid(360.0)
                };
                legs.push(leg(sign * speed * c, sign * speed * s, heading));
            }
        }
    }
    legs.push(leg(0.0, 0.0, 90.0));
    legs
}

/// The nose on a leg that goes toward `dir_deg`, at the `speed_index`-th
/// speed: twice the leg's direction plus an offset per speed (270 deg, and
/// 135 deg on for each next speed), so a leg out and its leg back share a
/// heading (for an odd number of axes; [`plan`] says why). Why: the
/// harmonics of the frame's drag with heading (the quad's body and arms:
/// orders 2 and 4) must average out of each speed's legs, or they pass for
/// a drag that changes with speed and bend the fit. With 3 axes, each
/// speed's headings are 3 values 120 deg apart (what a strong wind sees:
/// the air comes from one side), and the headings
/// relative to the legs are 6 values 60 deg apart (what calm air sees: it
/// comes from ahead), so orders 1, 2, 4 and 5 cancel in both. Chosen on a
/// linearised model of the fit (`tools/pattern_design.py`): the variance
/// of the drag at 10 m/s that the legs leave (wind, tilt offset, compass
/// bias and harmonics 1, 2, 4 fitted with it), averaged over calm and 3, 6
/// and 9 m/s from eight directions, is 0.29 of what the 135 deg turn from
/// leg to leg flown before left (that left the 2nd harmonic at 0.47 of its
/// amplitude in each speed's mean, with opposite signs at the two speeds;
/// with the harmonics left out of the fit, 12.5 % of drag bent in calm).
pub fn leg_heading(dir_deg: f64, speed_index: usize) -> f64 {
    (270.0 + 135.0 * speed_index as f64 + 2.0 * dir_deg).rem_euclid(360.0)
}

/// How far from the start the plan takes the vehicle if it flies its
/// legs exactly and brakes at [`BRAKE_MPS2`], m. Legs go out and back, so
/// the farthest point is the end of an outbound leg.
pub fn excursion_m(cfg: &PatternConfig) -> f64 {
    cfg.speeds_mps
        .iter()
        .map(|v| v * cfg.leg_s + v * REACTION_S + v * v / (2.0 * BRAKE_MPS2))
        .fold(0.0, f64::max)
}

/// Flight time of the legs, s.
pub fn duration_s(cfg: &PatternConfig) -> f64 {
    plan(cfg).iter().map(|l| l.secs).sum()
}

/// Whether this pattern can be flown within its own limits; the reason if not.
pub fn check(cfg: &PatternConfig) -> Result<(), String> {
    if cfg.speeds_mps.is_empty() || cfg.axes < 2 {
        return Err("the pattern needs at least one speed and two axes".into());
    }
    if let Some(v) = cfg
        .speeds_mps
        .iter()
        .find(|v| !(v.is_finite() && **v > 0.0 && **v <= cfg.max_ground_speed_mps))
    {
        return Err(format!(
            "pattern speed {v} m/s is not within 0..max_ground_speed_mps {}",
            cfg.max_ground_speed_mps
        ));
    }
    if cfg.leg_settle_s + 2.0 > cfg.leg_s {
        return Err(format!(
            "leg_s {} leaves under 2 s to average after leg_settle_s {}",
            cfg.leg_s, cfg.leg_settle_s
        ));
    }
    let reach = excursion_m(cfg);
    if reach > cfg.max_radius_m {
        return Err(format!(
            "the pattern reaches {reach:.0} m from its start, beyond max_radius_m {:.0}: \
             shorten leg_s or lower the speeds",
            cfg.max_radius_m
        ));
    }
    Ok(())
}

/// Where the vehicle would stop if it braked now: its distance from the
/// centre plus the way it covers while reacting and braking, m. `offset_ne`
/// is the vehicle's position from the centre, `vel_ne` its ground velocity.
pub fn stopping_distance_m(offset_ne: (f64, f64), vel_ne: (f64, f64)) -> f64 {
    let v = vel_ne.0.hypot(vel_ne.1);
    if v < 1e-6 {
        return offset_ne.0.hypot(offset_ne.1);
    }
    let reach = v * REACTION_S + v * v / (2.0 * BRAKE_MPS2);
    let (un, ue) = (vel_ne.0 / v, vel_ne.1 / v);
    (offset_ne.0 + un * reach).hypot(offset_ne.1 + ue * reach)
}

/// North and east offset of `p` from `centre` (lat, lon in degrees), m.
/// Equirectangular: exact enough over the pattern's hundred metres.
pub fn offset_ne_m(centre: (f64, f64), p: (f64, f64)) -> (f64, f64) {
    let r = 6_371_000.0;
    let n = (p.0 - centre.0).to_radians() * r;
    let e = (p.1 - centre.1).to_radians() * ((p.0 + centre.0) * 0.5).to_radians().cos() * r;
    (n, e)
}

/// A velocity that brings the vehicle back to the centre: proportional to
/// the distance, at most 2 m/s (north, east).
pub fn return_velocity(offset_ne: (f64, f64)) -> (f64, f64) {
    let d = offset_ne.0.hypot(offset_ne.1);
    if d < 1e-6 {
        return (0.0, 0.0);
    }
    let v = (0.5 * d).min(2.0);
    (-offset_ne.0 / d * v, -offset_ne.1 / d * v)
}

/// The vertical velocity (down positive) that holds the start height.
pub fn height_hold_vd(alt_rel_m: f64, target_rel_m: f64) -> f64 {
    (0.5 * (alt_rel_m - target_rel_m)).clamp(-0.5, 0.5)
}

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
    accel: crate::steps::WindowAcceleration,
    drift: crate::yaw_track::DriftSum,
}

impl LegAccumulator {
    /// Add an ATTITUDE.
    pub fn attitude(&mut self, a: &Attitude) {
        self.n_att += 1;
        self.roll += a.roll_deg;
        self.pitch += a.pitch_deg;
        self.yaw.add(a.yaw_deg);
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

    /// The leg as one segment for the fit (power columns NaN: the fit uses
    /// the tilt), with the leg's mean acceleration taken out of its tilt.
    /// None when too little was heard to average.
    pub fn segment(&self, t_ms: u64, motor_count: usize) -> Option<StepSample> {
        if self.n_att < 5 || self.n_pos < 2 {
            return None;
        }
        let k = f64::from(self.n_att);
        let heading = self.yaw.mean_deg();
        let (mut roll, mut pitch) = (self.roll / k, self.pitch / k);
        if let Some(a) = self.accel.acceleration_ne() {
            (roll, pitch) = crate::selfcal::without_acceleration(roll, pitch, heading, a);
        }
        let kp = f64::from(self.n_pos);
        Some(StepSample {
            t_s: t_ms as f64 / 1000.0,
            heading_deg: heading,
            roll_deg: roll,
            pitch_deg: pitch,
            power: vec![f64::NAN; motor_count],
            pressure_pa: None,
            temperature_c: None,
            vn_mps: Some(self.vn / kp),
            ve_mps: Some(self.ve / kp),
            alt_m_msl: Some(self.alt_msl / kp),
        })
    }
}

/// How a pattern ended, with what it recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct PatternData {
    /// Complete, or aborted with the reason.
    pub status: crate::steps::PointStatus,
    /// One segment per leg flown to its end, its heading referred to the
    /// pattern's end through the gyros (where tracked).
    pub segments: Vec<StepSample>,
    /// The heading tracker at the pattern's end: the moment a compass
    /// correction fitted to the segments holds.
    pub heading_anchor: Option<crate::yaw_track::YawDrift>,
    /// Legs planned.
    pub legs_planned: usize,
    /// Vehicle time at the start and end, ms.
    pub started_ms: u64,
    /// Vehicle time at the end, ms.
    pub ended_ms: u64,
    /// Where it started (latitude, longitude, degrees).
    pub centre: (f64, f64),
    /// Height above take-off it held, m.
    pub alt_rel_m: f64,
    /// Farthest distance from the centre reached, m.
    pub max_radius_m: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_plan_fits_its_limits_and_time() {
        let c = PatternConfig::default();
        assert!(check(&c).is_ok(), "{:?}", check(&c));
        assert_eq!(plan(&c).len(), 14);
        assert!(duration_s(&c) <= 180.0);
        // Out and back: the plan's legs sum to no displacement.
        let (n, e) = plan(&c).iter().fold((0.0, 0.0), |(n, e), l| {
            (n + l.vn_mps * l.secs, e + l.ve_mps * l.secs)
        });
        assert!(n.abs() < 1e-9 && e.abs() < 1e-9);
    }

    #[test]
    fn every_speed_averages_the_windage_harmonics_out() {
        let c = PatternConfig::default();
        let legs = plan(&c);
        for &speed in &c.speeds_mps {
            let at: Vec<&Leg> = legs
                .iter()
                .filter(|l| (l.vn_mps.hypot(l.ve_mps) - speed).abs() < 1e-9)
                .collect();
            assert_eq!(at.len(), 2 * c.axes);
            // The heading itself (strong wind: the air from one side) and
            // the heading less the leg's direction (calm: the air from ahead).
            let mean = |n: f64, f: &dyn Fn(&Leg) -> f64| {
                let (s, k) = at.iter().fold((0.0, 0.0), |(s, k), l| {
                    let a = (n * f(l)).to_radians();
                    (s + a.sin(), k + a.cos())
                });
                s.hypot(k) / at.len() as f64
            };
            let heading = |l: &Leg| l.heading_deg;
            let relative = |l: &Leg| l.heading_deg - l.ve_mps.atan2(l.vn_mps).to_degrees();
            for n in [1.0, 2.0, 4.0, 5.0] {
                assert!(mean(n, &heading) < 1e-9, "order {n}, {speed} m/s: headings");
                assert!(mean(n, &relative) < 1e-9, "order {n}, {speed} m/s: relative");
            }
        }
        // The two speeds see different headings, so the fit can tell the
        // orders apart: twelve relative headings in all.
        let mut rel: Vec<i64> = legs
            .iter()
            .filter(|l| l.vn_mps.hypot(l.ve_mps) > 0.0)
            .map(|l| {
                (l.heading_deg - l.ve_mps.atan2(l.vn_mps).to_degrees())
                    .rem_euclid(360.0)
                    .round() as i64
                    % 360
            })
            .collect();
        rel.sort_unstable();
        rel.dedup();
        assert_eq!(rel.len(), 12, "{rel:?}");
        // An even number of axes keeps the 135 deg turn: never one heading.
        let four = PatternConfig {
            axes: 4,
            ..PatternConfig::default()
        };
        let mut h: Vec<i64> = plan(&four)
            .iter()
            .skip(1)
            .take(8)
            .map(|l| l.heading_deg.round() as i64)
            .collect();
        h.sort_unstable();
        h.dedup();
        assert_eq!(h.len(), 8, "{h:?}");
    }

    #[test]
    fn limits_refuse_a_pattern_that_cannot_keep_them() {
        let small = PatternConfig {
            max_radius_m: 40.0,
            ..PatternConfig::default()
        };
        assert!(check(&small).unwrap_err().contains("max_radius_m"));
        let slow = PatternConfig {
            max_ground_speed_mps: 4.0,
            ..PatternConfig::default()
        };
        assert!(check(&slow).unwrap_err().contains("max_ground_speed_mps"));
    }

    #[test]
    fn stopping_distance_looks_ahead_along_the_velocity() {
        let d = stopping_distance_m((60.0, 0.0), (5.0, 0.0));
        assert!((d - (60.0 + 2.5 + 12.5)).abs() < 1e-9);
        // Flying back towards the centre brings the stop closer.
        assert!(stopping_distance_m((60.0, 0.0), (-5.0, 0.0)) < 60.0);
    }
}
