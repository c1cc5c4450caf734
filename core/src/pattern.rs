//! The self-calibration pattern: what to fly and how to average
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
    /// The time adapted legs keep to, from taking control to the last
    /// leg's end, s: their plan is held to this less [`ADAPT_OVERHEAD_S`]
    /// (legs as configured are flown as they are, however long; the
    /// return to the start after them is not counted).
    pub max_duration_s: f64,
    /// Setpoints are refreshed this often, s. ArduPilot drops a velocity
    /// target after 3 s without one; PX4 leaves OFFBOARD below 2 Hz.
    pub setpoint_period_s: f64,
    /// Give up returning to the start after this, s.
    pub return_timeout_s: f64,
    /// Turn the nose continuously through the whole pattern, one full turn
    /// in each leg's averaged part ([`PatternConfig::spin_dps`]), instead of
    /// holding each leg at its own heading ([`leg_heading`]).
    pub spin: bool,
    /// Fly faster legs in light wind ([`adapted_speeds`]): the fastest air
    /// speed the legs aim for, m/s (None: the speeds as given).
    pub top_air_speed_mps: Option<f64>,
    /// The airframe's drag as known before the pattern (the tape-measure
    /// guess, or an earlier calibration), to read the first hover's wind
    /// from its tilt. None: the speeds are not adapted.
    pub hover_drag: Option<HoverDrag>,
}

/// What reads a wind speed from a hover's tilt before the pattern has
/// calibrated anything (`windhover`'s airframe, set by the daemon).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverDrag {
    /// Weight, N.
    pub weight_n: f64,
    /// C_D A, m^2.
    pub cd_area_m2: f64,
    /// Linear drag, N/(m/s).
    pub linear_coeff: f64,
}

impl HoverDrag {
    /// Air density assumed for the hover's reading, kg/m^3 (the reading is
    /// only a choice of leg speeds: 10 % in density is 5 % in speed).
    const RHO: f64 = 1.2;

    /// The airframe's drag as known now (`selfcal::drag_guess`: its drag
    /// model, or a guess from its mass), what the daemon gives the pattern
    /// at start and again when a self-calibration's airframe is adopted.
    pub fn of(af: &crate::airframe::Airframe) -> Self {
        let (cd_area_m2, linear_coeff) = crate::selfcal::drag_guess(af);
        Self {
            weight_n: af.mass_kg * crate::estimator::speed::G,
            cd_area_m2,
            linear_coeff,
        }
    }

    /// The air speed whose drag leans the vehicle by `tan_tilt`, m/s.
    pub fn air_speed(&self, tan_tilt: f64) -> f64 {
        crate::estimator::speed::invert_drag(
            self.weight_n * tan_tilt,
            Self::RHO,
            self.cd_area_m2,
            self.linear_coeff,
        )
    }

    /// The tilt (tan) the drag at `air_mps` leans the vehicle by.
    pub fn tan_tilt(&self, air_mps: f64) -> f64 {
        crate::estimator::speed::drag_force(air_mps, Self::RHO, self.cd_area_m2, self.linear_coeff)
            / self.weight_n
    }
}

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

/// The fastest spin asked for, deg/s: ArduCopter slews a guided heading
/// target at ATC_SLEW_YAW, 60 deg/s by default.
pub const MAX_SPIN_DPS: f64 = 60.0;

/// A leg averaged over a turn needs this many of the 16 heading bins.
pub const MIN_SPUN_BINS: usize = 12;

impl PatternConfig {
    /// The spin's rate: one full turn in a leg's averaged part, deg/s
    /// (0 when the pattern does not spin).
    ///
    /// Why spin: a leg held at one heading sees the frame's drag at that
    /// one flow angle, and the drag model's harmonics describe how it
    /// changes with the angle only as far as orders 2 and 4 and a side
    /// force go. Over the zoo (no turbulence, the true wind given to the
    /// fit) what the harmonics leave was the larger part of the
    /// self-calibration's error. A leg turned through a whole turn sees the
    /// flow-angle average, as a 16-step measurement does, so the model's
    /// angle terms and the tilt offset drop out of the fit altogether.
    pub fn spin_dps(&self) -> f64 {
        if self.spin {
            360.0 / (self.leg_s - self.leg_settle_s)
        } else {
            0.0
        }
    }
}

impl Default for PatternConfig {
    fn default() -> Self {
        PatternConfig {
            // 3 and 6 m/s read better on the accuracy bench (spinning legs,
            // set 0: mean speed RMSE 0.164 -> 0.147 m/s), and the ramp keeps
            // their tilt in 9 m/s of wind under max_tilt_deg
            // (`ramp_full_rate`). On PX4 SIH their compass correction missed
            // PX4's heading error by 3.4 deg RMS over five runs, the
            // default's by 2.5 over three, both mostly the gyros'
            // integration error (`yaw_track::REFERRAL_SD_DEG`): the firmware
            // does not yet tell them apart, so an option, not the default.
            speeds_mps: vec![2.5, 5.0],
            axes: 3,
            leg_s: 12.0,
            leg_settle_s: 5.0,
            // Room for legs adapted in calm air (`top_air_speed_mps`
            // below), 4.2 and 8.3 m/s within `max_duration_s`: they went
            // 106 m out on the accuracy bench (`adapted_speeds` keeps 20 m
            // for drift: on PX4 SIH the vehicle drifts 2-10 m from leg to
            // leg). Legs not adapted, at 2.5 and 5 m/s, reach 75 m. A
            // smaller field: a smaller max_radius_m, and the adapted legs
            // slow to fit it.
            max_radius_m: 200.0,
            // ArduCopter's WPNAV_SPEED and PX4's MPC_XY_VEL_MAX allow more.
            max_ground_speed_mps: 10.0,
            max_height_error_m: 3.0,
            // Three minutes of flight for the pattern at most.
            max_duration_s: 180.0,
            setpoint_period_s: 0.2,
            return_timeout_s: 60.0,
            spin: true,
            // On: with no C_D A prior the fit rests on the air speeds the
            // legs reach, and in calm air 2.5 and 5 m/s leave the drag at
            // 12 m/s to extrapolation. On the accuracy bench's 144 patterns
            // the adapted legs read 0.13 m/s mean against 0.19, none
            // refused against 4 (docs/src/validation.md, "The legs'
            // speeds").
            top_air_speed_mps: Some(TOP_AIR_SPEED_MPS),
            hover_drag: None,
        }
    }
}

/// The fastest air speed adapted legs aim for unless told otherwise, m/s
/// ([`adapted_speeds`]): 13, a little over the 12 m/s top of the range
/// the airframes are measured in.
pub const TOP_AIR_SPEED_MPS: f64 = 13.0;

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
    if cfg.spin_dps() > MAX_SPIN_DPS {
        return Err(format!(
            "spin: one turn in the {:.1} s that leg_s {} leaves after leg_settle_s {} is {:.0} deg/s, \
             above the {MAX_SPIN_DPS:.0} deg/s an autopilot slews a heading target at: lengthen leg_s or set spin = false",
            cfg.leg_s - cfg.leg_settle_s,
            cfg.leg_s,
            cfg.leg_settle_s,
            cfg.spin_dps()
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
    /// The legs' ground speeds as flown (adapted to the first hover's wind
    /// where the configuration asks, [`adapted_speeds`]), m/s.
    pub speeds_mps: Vec<f64>,
    /// Vehicle time at the start and end, ms.
    pub started_ms: u64,
    /// Vehicle time at the end (handed back), ms.
    pub ended_ms: u64,
    /// Vehicle time the last leg ended and the return to the start began,
    /// ms (`ended_ms` for a pattern that never got there): the legs'
    /// flight is `legs_ended_ms - started_ms`, the return the rest.
    pub legs_ended_ms: u64,
    /// Where it started (latitude, longitude, degrees).
    pub centre: (f64, f64),
    /// Height above take-off it held, m.
    pub alt_rel_m: f64,
    /// Farthest distance from the centre reached, m.
    pub max_radius_m: f64,
    /// Largest tilt reached (the larger of |roll| and |pitch|, as the
    /// `max_tilt_deg` abort reads it), deg: how much room the pattern left.
    pub max_tilt_deg: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ramp_slows_only_for_steps_that_lean_further_near_the_limit() {
        let lean = |deg: f64, toward_deg: f64| {
            let (s, c) = toward_deg.to_radians().sin_cos();
            let t = deg.to_radians().tan();
            [t * c, t * s]
        };
        // Far from the limit every step goes.
        assert!(ramp_full_rate(lean(15.0, 0.0), (1.0, 0.0), 30.0));
        // Within the margin, a step the way the thrust leans slows ...
        assert!(!ramp_full_rate(lean(23.0, 0.0), (1.0, 0.0), 30.0));
        assert!(!ramp_full_rate(lean(23.0, 0.0), (0.5, 0.8), 30.0));
        // ... one across it or back from it does not.
        assert!(ramp_full_rate(lean(23.0, 0.0), (0.0, 1.0), 30.0));
        assert!(ramp_full_rate(lean(23.0, 0.0), (-1.0, 0.3), 30.0));
        // The limit moves the threshold: 23 deg is far below 40.
        assert!(ramp_full_rate(lean(23.0, 0.0), (1.0, 0.0), 40.0));
        // No attitude (NaN): the ramp is not slowed by it.
        assert!(ramp_full_rate([f64::NAN, 0.0], (1.0, 0.0), 30.0));
    }

    #[test]
    fn a_leg_carries_the_baro_it_heard() {
        use crate::input::{Attitude, Position};
        let fill = |baro: &[(f64, f64)]| {
            let mut acc = LegAccumulator::default();
            for i in 0..10 {
                acc.attitude(&Attitude {
                    roll_deg: 1.0,
                    pitch_deg: -2.0,
                    yaw_deg: 90.0,
                    rates_dps: [0.0; 3],
                });
                acc.position(
                    1000 + 100 * i,
                    &Position {
                        lat_deg: 0.0,
                        lon_deg: 0.0,
                        alt_msl_m: 120.0,
                        alt_rel_m: 20.0,
                        vel_ned_mps: [2.0, 0.0, 0.0],
                    },
                );
            }
            for &(p, t) in baro {
                acc.pressure(p, t);
            }
            acc.segment(2000, 4, false).expect("a segment")
        };
        // Means of what was heard; a NaN reading is not one.
        let s = fill(&[(100_000.0, 24.0), (100_010.0, 26.0), (f64::NAN, 25.0)]);
        assert_eq!(s.pressure_pa, Some(100_005.0));
        assert_eq!(s.temperature_c, Some(25.0));
        // No baro: no air data, and the fit falls back to the ISA.
        let s = fill(&[]);
        assert_eq!((s.pressure_pa, s.temperature_c), (None, None));
    }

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
    fn fast_legs_settle_for_as_long_as_their_ramp_takes() {
        // The default legs all ramp within leg_settle_s: nothing longer.
        let c = PatternConfig::default();
        assert!(plan(&c)
            .iter()
            .all(|l| l.secs == c.leg_s && l.settle_s == c.leg_settle_s));
        // 5 and 10 m/s: the 20 m/s reversals settle 9 s, those legs 16 s.
        let fast = PatternConfig {
            speeds_mps: vec![5.0, 10.0],
            ..c.clone()
        };
        let legs = plan(&fast);
        let mut before = (0.0, 0.0);
        for l in &legs {
            let dv = (l.vn_mps - before.0).hypot(l.ve_mps - before.1);
            assert!(l.settle_s >= dv / RAMP_MPS2 + RAMP_SETTLE_S - 1e-9, "{l:?}");
            assert!(
                (l.secs - l.settle_s - (c.leg_s - c.leg_settle_s)).abs() < 1e-9,
                "{l:?}"
            );
            before = (l.vn_mps, l.ve_mps);
        }
        assert_eq!(legs.iter().filter(|l| l.secs > c.leg_s + 1e-6).count(), 3);
        assert!((duration_s(&fast) - 180.0).abs() < 1e-9, "{}", duration_s(&fast));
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
    fn a_turn_averages_the_tilt_vector_and_what_turns_with_the_body() {
        use crate::estimator::direction::tilt_vector_ne;
        // A body leaning 0.06 north, 0.03 east into the air, plus a 1 deg
        // roll offset of its own (turning with it) and a two-fold term
        // (windage along the body axes), sampled unevenly over a turn.
        let (n0, e0) = (0.06, 0.03);
        let mut turn = TurnBins::default();
        let mut yaw: f64 = 0.0;
        while yaw < 360.0 {
            let (s, c) = yaw.to_radians().sin_cos();
            // Body axes: forward (c, s), right (-s, c).
            let two_fold = 0.01 * (2.0 * yaw.to_radians()).cos();
            let fwd = (n0 + two_fold) * c + e0 * s;
            let right = -(n0 + two_fold) * s + e0 * c;
            let pitch = (-fwd).atan();
            let roll = (right * pitch.cos()).atan().to_degrees() + 1.0;
            turn.add(roll, pitch.to_degrees(), yaw);
            // Faster through the first half of the turn than the second.
            yaw += if yaw < 180.0 { 3.0 } else { 1.0 };
        }
        let [n, e] = turn.mean().unwrap();
        assert!((n - n0).abs() < 1e-3 && (e - e0).abs() < 1e-3, "{n} {e}");
        // Written as a body at heading 0, it reads back the same.
        let (roll, pitch) = turn.turned_attitude((0.0, 0.0)).unwrap();
        let back = tilt_vector_ne(roll, pitch, 0.0);
        assert!((back[0] - n).abs() < 1e-12 && (back[1] - e).abs() < 1e-12);
        // An acceleration north leans it north by a / g more: taken out.
        let a = 0.5;
        let (roll, pitch) = turn.turned_attitude((a, 0.0)).unwrap();
        let less = tilt_vector_ne(roll, pitch, 0.0);
        assert!((n - less[0] - a / crate::estimator::speed::G).abs() < 1e-12);
        // A quarter turn is no turn.
        let mut part = TurnBins::default();
        for k in 0..90 {
            part.add(1.0, -3.0, f64::from(k));
        }
        assert!(part.mean().is_none());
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
        // One turn in a 3 s averaged part would be 120 deg/s.
        let quick = PatternConfig {
            leg_s: 8.0,
            ..PatternConfig::default()
        };
        assert!(check(&quick).unwrap_err().contains("spin"));
        assert!(check(&PatternConfig { spin: false, ..quick }).is_ok());
    }

    /// An X500's drag, about as calibrated: 2 kg, 0.046 m^2, 0.18 N/(m/s).
    fn x500() -> HoverDrag {
        HoverDrag {
            weight_n: 2.0 * crate::estimator::speed::G,
            cd_area_m2: 0.046,
            linear_coeff: 0.18,
        }
    }

    #[test]
    fn the_hover_reads_back_the_air_speed_its_drag_leans_it_by() {
        let d = x500();
        for v in [0.0, 3.0, 9.0] {
            assert!((d.air_speed(d.tan_tilt(v)) - v).abs() < 1e-9, "{v}");
        }
    }

    #[test]
    fn legs_speed_up_in_light_wind_within_every_limit() {
        let roomy = PatternConfig {
            max_radius_m: 200.0,
            max_ground_speed_mps: 10.0,
            top_air_speed_mps: Some(TOP_AIR_SPEED_MPS),
            hover_drag: Some(x500()),
            ..PatternConfig::default()
        };
        // Calm: as fast as the limits allow, the ratio of the speeds kept;
        // here the plan's time is the limit (5 and 10 m/s would plan 180 s).
        let calm = adapted_speeds(&roomy, 0.0, 30.0);
        assert!(calm[1] > 8.0 && calm[1] < 10.0, "{calm:?}");
        assert!((calm[0] / calm[1] - 0.5).abs() < 1e-9);
        let calm_plan = duration_s(&PatternConfig {
            speeds_mps: calm.clone(),
            ..roomy.clone()
        });
        assert!(
            (calm_plan - (roomy.max_duration_s - ADAPT_OVERHEAD_S)).abs() < 1e-3,
            "{calm_plan}"
        );
        // Given more time, the ground speed limit caps them.
        let short = PatternConfig {
            max_duration_s: 300.0,
            ..roomy.clone()
        };
        let quick = adapted_speeds(&short, 0.0, 30.0);
        assert!((quick[1] - 10.0).abs() < 1e-9, "{quick:?}");
        assert!(check(&PatternConfig {
            speeds_mps: calm.clone(),
            ..roomy.clone()
        })
        .is_ok());
        // 6 m/s: the fastest leg's air speed brought to the top, 13 m/s.
        let six = adapted_speeds(&roomy, 6.0, 30.0);
        assert!((six[1] - (TOP_AIR_SPEED_MPS - 6.0)).abs() < 1e-9, "{six:?}");
        // 9 m/s: never below the configured speeds.
        assert_eq!(adapted_speeds(&roomy, 9.0, 30.0), roomy.speeds_mps);
        // The radius, less its margin, caps them ...
        let tight = PatternConfig {
            max_radius_m: 100.0,
            ..roomy.clone()
        };
        let v = adapted_speeds(&tight, 0.0, 30.0)[1];
        let reach = excursion_m(&PatternConfig {
            speeds_mps: vec![v],
            ..tight.clone()
        });
        assert!(
            v > 5.0 && (reach - (100.0 - ADAPT_RADIUS_MARGIN_M)).abs() < 1e-6,
            "{v} {reach}"
        );
        // ... and so does the lean the guessed drag gives at that air speed.
        let leaning = adapted_speeds(&short, 3.0, 25.0)[1];
        let tilt = x500().tan_tilt(3.0 + leaning).atan().to_degrees();
        assert!(
            leaning > 5.0 && (tilt - (25.0 - RAMP_TILT_MARGIN_DEG)).abs() < 1e-6,
            "{leaning} {tilt}"
        );
        // Nothing to adapt with: no drag, switched off, a wind not read.
        let none = PatternConfig {
            hover_drag: None,
            ..roomy.clone()
        };
        assert_eq!(adapted_speeds(&none, 0.0, 30.0), roomy.speeds_mps);
        let off = PatternConfig {
            top_air_speed_mps: None,
            ..roomy.clone()
        };
        assert_eq!(adapted_speeds(&off, 0.0, 30.0), roomy.speeds_mps);
        assert_eq!(adapted_speeds(&roomy, f64::NAN, 30.0), roomy.speeds_mps);
    }

    #[test]
    fn stopping_distance_looks_ahead_along_the_velocity() {
        let d = stopping_distance_m((60.0, 0.0), (5.0, 0.0));
        assert!((d - (60.0 + 2.5 + 12.5)).abs() < 1e-9);
        // Flying back towards the centre brings the stop closer.
        assert!(stopping_distance_m((60.0, 0.0), (-5.0, 0.0)) < 60.0);
    }
}
