//! The legs the pattern flies. Each axis is flown out and back at each
//! speed with the nose set so that the frame's windage averages out; here
//! too are how long the legs take, how far they reach, and their speeds
//! raised in light wind.

use super::guidance::{BRAKE_MPS2, RAMP_MPS2, RAMP_TILT_MARGIN_DEG, REACTION_S};
use super::PatternConfig;

/// Room kept inside `max_radius_m` when legs are sped up, m: on PX4 SIH
/// the vehicle drifted 2-10 m from leg to leg (30 runs), and the planned
/// excursion does not count that.
pub const ADAPT_RADIUS_MARGIN_M: f64 = 20.0;

/// The legs' speeds for a wind of `wind_mps` (read from the first hover).
///
/// Why try: in calm air the pattern's air speeds are its ground speeds,
/// 2.5 and 5 m/s by default, and the drag at the top of the 2-12 m/s range
/// is extrapolated from them. So every speed is scaled by one factor
/// (their ratio, and so the fit's spread, kept) to bring the fastest leg's
/// air speed, `wind_mps` plus its ground speed, up to
/// `top_air_speed_mps`, never below the configured speeds and never past
/// what the limits allow: `max_ground_speed_mps`, `max_radius_m` less
/// [`ADAPT_RADIUS_MARGIN_M`] (the excursion of [`excursion_m`]), and a
/// drag lean, by `hover_drag`, of `max_tilt_deg` less
/// [`RAMP_TILT_MARGIN_DEG`] at that air speed. Returns the configured
/// speeds when there is nothing to adapt. The fast legs' reversals settle
/// longer ([`plan`]), so the scale is also held to a plan of
/// `max_duration_s` less [`ADAPT_OVERHEAD_S`]. Measured on the accuracy
/// bench's 144 patterns (docs/src/validation.md, "The legs' speeds"):
/// 0.13 m/s mean against 0.19 for the configured legs, so it is on by
/// default.
pub fn adapted_speeds(cfg: &PatternConfig, wind_mps: f64, max_tilt_deg: f64) -> Vec<f64> {
    let given = cfg.speeds_mps.clone();
    let fastest = given.iter().copied().fold(0.0, f64::max);
    let (Some(top), Some(drag)) = (cfg.top_air_speed_mps, cfg.hover_drag) else {
        return given;
    };
    if !(wind_mps.is_finite() && wind_mps >= 0.0 && fastest > 0.0) {
        return given;
    }
    // Excursion v (leg_s + REACTION_S) + v^2 / (2 BRAKE) within the room.
    let room = cfg.max_radius_m - ADAPT_RADIUS_MARGIN_M;
    let b = cfg.leg_s + REACTION_S;
    let by_radius = BRAKE_MPS2 * (-b + (b * b + 2.0 * room.max(0.0) / BRAKE_MPS2).sqrt());
    // The air speed whose drag alone leans the vehicle to the ramp's margin.
    let lean = (max_tilt_deg - RAMP_TILT_MARGIN_DEG).max(1.0).to_radians().tan();
    let by_tilt = drag.air_speed(lean) - wind_mps;
    let want = (top - wind_mps)
        .min(cfg.max_ground_speed_mps)
        .min(by_radius)
        .min(by_tilt);
    if !(want.is_finite() && want > fastest) {
        return given;
    }
    let scaled = |k: f64| PatternConfig {
        speeds_mps: given.iter().map(|v| v * k).collect(),
        ..cfg.clone()
    };
    let mut scale = want / fastest;
    let budget = cfg.max_duration_s - ADAPT_OVERHEAD_S;
    if duration_s(&scaled(scale)) > budget {
        // The plan's length grows with the scale: the largest that fits.
        let (mut lo, mut hi) = (1.0, scale);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if duration_s(&scaled(mid)) > budget {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        scale = lo;
    }
    scaled(scale).speeds_mps
}

/// Kept free of `max_duration_s` when legs are adapted, s: for taking
/// control before the first leg and the vehicle's lag behind the plan
/// (on PX4 SIH legs planned 175.4 s were flown in 175 s from taking
/// control). The return to the start after the last leg is timed apart
/// (`PatternData::legs_ended_ms`) and not counted: 5 s on the simulated
/// ArduPilot, 14 s on PX4 SIH. Within the default 180 s the default legs
/// adapted in calm air fly 4.2 and 8.3 m/s, where 5 and 10 m/s plan 180 s.
pub const ADAPT_OVERHEAD_S: f64 = 4.0;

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
    /// The leg is averaged after this long into it, s: `leg_settle_s`, or
    /// longer where the setpoint ramp from the leg before takes longer
    /// ([`plan`]).
    pub settle_s: f64,
}

/// Time the velocity takes to settle once the setpoint ramp has reached
/// it, s: what the default legs leave (a 10 m/s reversal ramps in 4 s of
/// their 5 s `leg_settle_s`).
pub const RAMP_SETTLE_S: f64 = 1.0;

/// The legs: a hover, then each axis out and back at each speed, the nose
/// set by [`leg_heading`], and a hover at the end. The default is
/// 14 legs of 12 s: 168 s. A leg whose velocity differs from the one
/// before by more than [`RAMP_MPS2`] can ramp in `leg_settle_s` less
/// [`RAMP_SETTLE_S`] (a reversal at over 6.25 m/s) settles for longer and
/// is as much longer, so its averaged part is still steady and as long
/// (at 5 and 10 m/s: the three 10 m/s legs back, 4 s each, 180 s).
pub fn plan(cfg: &PatternConfig) -> Vec<Leg> {
    let leg = |vn, ve, heading_deg| Leg {
        vn_mps: vn,
        ve_mps: ve,
        heading_deg,
        secs: cfg.leg_s,
        settle_s: cfg.leg_settle_s,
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
    for i in 1..legs.len() {
        let dv = (legs[i].vn_mps - legs[i - 1].vn_mps).hypot(legs[i].ve_mps - legs[i - 1].ve_mps);
        let settle = cfg.leg_settle_s.max(dv / RAMP_MPS2 + RAMP_SETTLE_S);
        legs[i].secs += settle - legs[i].settle_s;
        legs[i].settle_s = settle;
    }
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

/// Leg speeds as a ground station shows them: "2.5, 5.0".
pub fn speeds_text(speeds_mps: &[f64]) -> String {
    let list: Vec<String> = speeds_mps.iter().map(|v| format!("{v:.1}")).collect();
    list.join(", ")
}

/// Flight time of the legs, s.
pub fn duration_s(cfg: &PatternConfig) -> f64 {
    plan(cfg).iter().map(|l| l.secs).sum()
}
