//! `[calibration]`: the self-calibration pattern, its limits, and what the
//! daemon does with the airframe it fits. The pattern's defaults are the
//! core's (`PatternConfig::default()`), read once into the table's
//! `Default` here beside the daemon's own (`apply`, `follow_gyro`).

use std::path::PathBuf;

use serde::Deserialize;

use super::Check;
use crate::airframe::Airframe;
use crate::pattern::{HoverDrag, PatternConfig, TOP_AIR_SPEED_MPS};

/// `[calibration]` as written. `top_air_speed_mps` stays unset when left
/// out: with `adapt_speeds = false` it is an error, else it defaults to
/// `TOP_AIR_SPEED_MPS`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct CalibrationToml {
    speeds_mps: Vec<f64>,
    axes: usize,
    leg_s: f64,
    leg_settle_s: f64,
    max_radius_m: f64,
    max_ground_speed_mps: f64,
    max_height_error_m: f64,
    max_duration_s: f64,
    spin: bool,
    adapt_speeds: bool,
    top_air_speed_mps: Option<f64>,
    /// Where the self-calibrated airframe is written (None: beside the results).
    pub(super) output: Option<PathBuf>,
    /// Later points use the self-calibrated airframe.
    pub(super) apply: bool,
    /// With `apply`, later points follow the heading through the gyros.
    pub(super) follow_gyro: bool,
}

impl Default for CalibrationToml {
    fn default() -> Self {
        let d = PatternConfig::default();
        CalibrationToml {
            adapt_speeds: d.top_air_speed_mps.is_some(),
            speeds_mps: d.speeds_mps,
            axes: d.axes,
            leg_s: d.leg_s,
            leg_settle_s: d.leg_settle_s,
            max_radius_m: d.max_radius_m,
            max_ground_speed_mps: d.max_ground_speed_mps,
            max_height_error_m: d.max_height_error_m,
            max_duration_s: d.max_duration_s,
            spin: d.spin,
            top_air_speed_mps: None,
            output: None,
            apply: true,
            follow_gyro: true,
        }
    }
}

/// The self-calibration pattern, checked to fit its own limits. That check
/// runs only when each of its keys is in range: with a stand-in it would
/// judge a pattern nobody wrote. `airframe` (when it was read) gives the
/// drag the first hover's wind is read with.
pub(super) fn pattern(
    c: &mut Check<'_>,
    cal: &CalibrationToml,
    airframe: Option<&Airframe>,
) -> PatternConfig {
    const T: &str = "calibration";
    let d = PatternConfig::default();
    let before = c.count();
    if let Some(v) = cal
        .speeds_mps
        .iter()
        .find(|v| !(v.is_finite() && **v >= 0.5 && **v <= 15.0))
    {
        c.at(T, &["speeds_mps"], format!("speeds_mps = {v} is outside 0.5..15"));
    }
    let axes = match cal.axes {
        a @ 2..=8 => a,
        a => {
            c.at(T, &["axes"], format!("axes = {a}: need 2 to 8"));
            d.axes
        }
    };
    let top_air_speed_mps = match (cal.adapt_speeds, cal.top_air_speed_mps) {
        (true, v) => Some(c.range(
            T,
            "top_air_speed_mps",
            v.unwrap_or(TOP_AIR_SPEED_MPS),
            TOP_AIR_SPEED_MPS,
            3.0..=25.0,
        )),
        (false, None) => None,
        (false, Some(_)) => {
            c.at(
                T,
                &["top_air_speed_mps"],
                "top_air_speed_mps with adapt_speeds = false: it would do nothing",
            );
            None
        }
    };
    let p = PatternConfig {
        speeds_mps: cal.speeds_mps.clone(),
        axes,
        leg_s: c.range(T, "leg_s", cal.leg_s, d.leg_s, 4.0..=60.0),
        leg_settle_s: c.range(T, "leg_settle_s", cal.leg_settle_s, d.leg_settle_s, 0.0..=30.0),
        max_radius_m: c.range(T, "max_radius_m", cal.max_radius_m, d.max_radius_m, 5.0..=1000.0),
        max_ground_speed_mps: c.range(
            T,
            "max_ground_speed_mps",
            cal.max_ground_speed_mps,
            d.max_ground_speed_mps,
            0.5..=15.0,
        ),
        max_height_error_m: c.range(
            T,
            "max_height_error_m",
            cal.max_height_error_m,
            d.max_height_error_m,
            0.5..=20.0,
        ),
        max_duration_s: c.range(
            T,
            "max_duration_s",
            cal.max_duration_s,
            d.max_duration_s,
            30.0..=1800.0,
        ),
        spin: cal.spin,
        top_air_speed_mps,
        // The first hover's wind is read with the drag known before the
        // pattern: the tape-measure guess, or an earlier calibration.
        hover_drag: airframe.map(HoverDrag::of),
        ..d
    };
    if c.count() == before {
        if let Err(why) = crate::pattern::check(&p) {
            c.at(T, &[], format!("[calibration]: {why}"));
        }
    }
    p
}
