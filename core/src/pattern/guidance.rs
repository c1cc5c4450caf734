//! The rules the pattern is flown by. The setpoint ramp eases off near the
//! tilt limit, and where the vehicle would stop if it braked now, with the
//! velocities that bring it back to the start and hold its height, keep it
//! within its limits.

/// Braking deceleration assumed when predicting where the vehicle stops,
/// m/s^2: below both autopilots' defaults (ArduCopter PSC_ACC_XY 2.5 m/s^2 in
/// recent versions, PX4 MPC_ACC_HOR 3 m/s^2), so the prediction errs wide.
pub const BRAKE_MPS2: f64 = 1.0;

/// The pattern's velocity setpoints change at most this fast, m/s^2:
/// ArduCopter's own default for guided flight (WPNAV_ACCEL 250 cm/s^2),
/// about 14 deg of extra tilt.
pub const RAMP_MPS2: f64 = 2.5;

/// Within this of `max_tilt_deg`, deg, the setpoint ramp speeds the
/// vehicle up at [`RAMP_NEAR_LIMIT_MPS2`] where that leans it further. Why:
/// on the accuracy bench every pattern's largest tilt came in a ramp (a leg
/// reversing into the wind: the air speed's drag and the ramp's
/// acceleration add), never in a leg's steady part; in 9 m/s of wind legs
/// at 2.5 and 5 m/s reached 28.7 deg (3 and 6: 29.5) against the default
/// limit of 30.
pub const RAMP_TILT_MARGIN_DEG: f64 = 8.0;

/// The ramp's rate near the tilt limit, m/s^2 (about 3 deg of lean). Not
/// zero: a vehicle whose drag alone leans it that far at a leg's speed
/// (ArduCopter SITL's at 11 m/s of air) must still reach the speed, or the
/// leg falls short and the pattern drifts downwind leg after leg; the lean
/// of the drag itself is `max_tilt_deg`'s to stop.
pub const RAMP_NEAR_LIMIT_MPS2: f64 = 0.5;

/// Whether the setpoint ramp may take a step at its full rate toward
/// `step_ne` (north, east; any length) while the vehicle's tilt vector is
/// `tilt_ne`
/// (`tilt_vector_ne`: horizontal thrust over its vertical part, pointing
/// where the thrust leans). Speeding up along a direction adds thrust
/// along it, so a step leans the vehicle further when it points the way
/// the thrust already leans. Near the limit only such steps slow down: one
/// that leans it back (a leg reversing out of a headwind) goes at the full
/// rate.
pub fn ramp_full_rate(tilt_ne: [f64; 2], step_ne: (f64, f64), max_tilt_deg: f64) -> bool {
    let lean = tilt_ne[0].hypot(tilt_ne[1]);
    if !lean.is_finite() {
        return true;
    }
    let near = lean >= (max_tilt_deg - RAMP_TILT_MARGIN_DEG).max(0.0).to_radians().tan();
    !(near && tilt_ne[0] * step_ne.0 + tilt_ne[1] * step_ne.1 > 0.0)
}

/// Reaction time allowed before braking starts, s.
pub const REACTION_S: f64 = 0.5;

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
