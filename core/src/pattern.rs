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
//!
//! This file holds the configuration, its checks and what a flown pattern
//! recorded; `legs` plans the legs, `guidance` holds the rules they are
//! flown by, and `averaging` turns a leg's telemetry into a segment.

use crate::samples::StepSample;

mod averaging;
mod guidance;
mod legs;

pub use averaging::{LegAccumulator, TurnBins, MIN_SPUN_BINS};
pub use guidance::{
    height_hold_vd, offset_ne_m, ramp_full_rate, return_velocity, stopping_distance_m, BRAKE_MPS2, RAMP_MPS2,
    RAMP_NEAR_LIMIT_MPS2, RAMP_TILT_MARGIN_DEG, REACTION_S,
};
pub use legs::{
    adapted_speeds, duration_s, excursion_m, leg_heading, plan, speeds_text, Leg, ADAPT_OVERHEAD_S,
    ADAPT_RADIUS_MARGIN_M, RAMP_SETTLE_S,
};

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

/// The fastest spin asked for, deg/s: ArduCopter slews a guided heading
/// target at ATC_SLEW_YAW, 60 deg/s by default.
pub const MAX_SPIN_DPS: f64 = 60.0;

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

/// How a pattern ended, with what it recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct PatternData {
    /// Complete, or aborted with the reason.
    pub status: crate::status::Status,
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
mod tests;
