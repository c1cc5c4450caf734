//! From a finished point's telemetry to the results record.
//!
//! Chooses the power signal that actually carries information, runs the
//! estimator, and shapes the line the results file, `windhover measure`
//! and `windhover replay` print. Pure.
//!
//! This file evaluates a point; `record` holds the record's types, `power`
//! chooses the power signal and `heading` the heading source.

use crate::airframe::{Airframe, HeadingSource, PowerSource};
use crate::estimator::{self, Estimate, EstimateError, Options};
use crate::manoeuvre::{PointData, TurnMode};
use crate::samples::{PointSamples, StepSample};
use crate::status::AbortReason;
pub use crate::status::Status;
use crate::steps::CollectedStep;
use crate::yaw_track::YawDrift;

mod heading;
mod power;
mod record;

use heading::{choose_heading, refer_headings, HeadingChoice};
pub use heading::{GNSS_DEFAULT_SD_DEG, GNSS_MAX_ACC_DEG, GNSS_MIN_SHARE};
pub use power::{choose_power, informative, samples_with_power};
pub use record::{HeadingSd, HeadingSdSource, LinkSummary, PaperSummary, PowerSignal, RadioSummary, Record};

/// Evaluate a point. `time_utc` is supplied by the caller (this module reads no clock).
pub fn evaluate(
    airframe: &Airframe,
    point: &PointData,
    opts: Options,
    time_utc: String,
) -> (Record, PointSamples) {
    let Estimated {
        source,
        power_fallback,
        samples,
        autopilot_sd,
        heading,
        gnss,
        referred,
        est,
    } = estimate_steps(
        airframe,
        &point.steps,
        point.heading_sd_deg,
        point.heading_anchor,
        opts,
    );
    let status = match (&est, &point.status) {
        (Err(e), Status::Ok) => Status::Aborted(AbortReason::NotEstimated(e.to_string())),
        (_, s) => s.clone(),
    };
    let e = est.as_ref().ok();
    // A heading corrected by a fitted compass bias carries that fit's error
    // on every step as well as the autopilot's (kept: the correction takes
    // out the mean error, not what varies with heading or time).
    let corrected = !gnss && airframe.heading_correction_deg != 0.0;
    let mut h_sd = if gnss {
        heading.sd_deg
    } else if corrected {
        autopilot_sd.hypot(airframe.heading_correction_sd_deg)
    } else {
        autopilot_sd
    };
    if let Some((_, gyro_sd)) = referred {
        h_sd = h_sd.hypot(gyro_sd);
    }
    // The wind's time series over the turn, for its turbulence: the
    // point's mean density, the airframe as loaded (a heading's constant
    // offset only turns the whole series).
    let rho = {
        let r: Vec<f64> = samples
            .iter()
            .map(|s| crate::estimator::density::density(airframe.air_density, s))
            .filter(|r| r.is_finite() && *r > 0.0)
            .collect();
        r.iter().sum::<f64>() / r.len().max(1) as f64
    };
    let mut series = e
        .is_some()
        .then(|| crate::turbulence::wind_series(airframe, &point.series, rho))
        .flatten();
    // What goes round with the vehicle is taken out of the series: the
    // force fixed in the body frame (by `wind_series`) and, in a
    // continuous turn, whose windage error turns with it once a turn, the
    // heading's first four harmonics.
    if let Some(s) = series.as_mut() {
        if point.continuous {
            let part = crate::turbulence::remove_heading_harmonics(&mut s.wind, 4);
            s.heading_part = std::mem::take(&mut s.heading_part).and(part);
        }
    }
    let turbulence = series.as_ref().and_then(crate::turbulence::turbulence);
    let wind = series.map(|s| s.wind).unwrap_or_default();
    let record = Record {
        time_utc,
        lat_deg: point.lat_deg,
        lon_deg: point.lon_deg,
        alt_m_msl: point.alt_msl_m,
        pressure_pa: mean_pressure(&point.steps),
        alt_m_rel: point.alt_rel_m,
        speed_mps: e.map(|e| e.speed_mps),
        from_deg: e.map(|e| e.from_deg),
        wind_n_mps: e.map(|e| e.wind_n_mps),
        wind_e_mps: e.map(|e| e.wind_e_mps),
        speed_sd_mps: e.map(|e| e.speed_sd_mps),
        from_sd_deg: e.map(|e| e.from_sd_deg.hypot(h_sd)),
        speed_se_mps: e.map(|e| e.speed_se_mps),
        from_se_deg: e.map(|e| e.from_se_deg.hypot(h_sd)),
        speed_model: opts.speed_model,
        direction_method: e.map_or(opts.direction_method, |e| e.direction_method),
        direction_fallback: e.and_then(|e| e.direction_fallback.clone()),
        power_signal: source.into(),
        power_fallback,
        steps: e.map(|e| e.steps.clone()).unwrap_or_default(),
        heading_offsets_deg: if point.steps.iter().any(|s| s.heading_offset_deg.is_finite()) {
            point
                .steps
                .iter()
                .map(|s| s.heading_offset_deg.is_finite().then_some(s.heading_offset_deg))
                .collect()
        } else {
            Vec::new()
        },
        steps_planned: point.steps_planned,
        duration_s: point.ended_ms.saturating_sub(point.started_ms) as f64 / 1000.0,
        vehicle_time_s: point.ended_ms as f64 / 1000.0,
        paper: PaperSummary {
            speed_mps: e.map(|e| e.paper.speed_mps),
            from_deg: e.and_then(|e| e.paper.from_deg),
            from_deg_circular: e.and_then(|e| e.paper.from_deg_circular),
        },
        by_method: e.and_then(|e| serde_json::to_value(&e.by_method).ok()),
        rejected_messages: point.rejected_messages,
        status,
        point_index: point.index,
        samples_file: None,
        wind_file: None,
        var_horiz: e.map(|e| {
            Estimate {
                from_se_deg: e.from_se_deg.hypot(h_sd),
                ..e.clone()
            }
            .horizontal_variance()
        }),
        heading_sd_deg: Some(h_sd),
        heading_sd_source: Some(if gnss {
            HeadingSdSource::plain(HeadingSd::Gnss)
        } else {
            HeadingSdSource {
                source: point.heading_sd_source,
                correction: corrected,
                gyro: corrected && referred.is_some(),
            }
        }),
        heading_source: heading.used,
        heading_fallback: heading.fallback,
        gnss_heading_offsets_deg: heading.offsets,
        compass_error_deg: heading.compass_error.map(|c| c.0),
        compass_error_se_deg: heading.compass_error.map(|c| c.1),
        compass_off: heading.compass_off,
        heading_correction_deg: corrected.then_some(airframe.heading_correction_deg),
        heading_drift_deg: referred.map(|(moved, _)| moved),
        heading_test_ratio: point.heading_test_ratio,
        aliased_order: aliased_order(point.steps_planned, airframe.motors.len()),
        autopilot_wind_speed_mps: None,
        autopilot_wind_from_deg: None,
        turn_mode: if point.continuous {
            TurnMode::Continuous
        } else {
            TurnMode::Steps
        },
        link: None,
        turbulence,
    };
    (record, PointSamples { steps: samples, wind })
}

/// A point's steps as the estimator reads them, and its estimate.
struct Estimated {
    /// The power signal used (None: tilt only), and why not the airframe's.
    source: Option<PowerSource>,
    power_fallback: Option<String>,
    /// The step samples with that signal, their headings as estimated.
    samples: Vec<StepSample>,
    /// The autopilot's heading 1-sigma, deg (0 where not known).
    autopilot_sd: f64,
    /// Where the headings came from.
    heading: HeadingChoice,
    /// They are the GNSS receiver's.
    gnss: bool,
    /// The shift taken out through the gyros and their error, deg.
    referred: Option<(f64, f64)>,
    est: Result<Estimate, EstimateError>,
}

/// Choose the power signal and the heading source for `steps`, refer their
/// headings to `heading_anchor` through the gyros (for the autopilot's),
/// and run the estimator on the airframe as that leaves it.
/// `heading_sd_deg` is the autopilot's heading 1-sigma.
fn estimate_steps(
    airframe: &Airframe,
    steps: &[CollectedStep],
    heading_sd_deg: f64,
    heading_anchor: Option<YawDrift>,
    opts: Options,
) -> Estimated {
    let (source, power_fallback) = choose_power(airframe, steps);
    let mut samples = samples_with_power(steps, source, airframe.motors.len());
    let autopilot_sd = if heading_sd_deg.is_finite() {
        heading_sd_deg.max(0.0)
    } else {
        0.0
    };
    let heading = choose_heading(airframe, steps, autopilot_sd, &mut samples);
    let gnss = heading.used == HeadingSource::Gnss;
    // A GNSS heading needs no compass correction, nor the gyros' account
    // of how the compass moved since it was fitted.
    let referred = if gnss {
        None
    } else {
        refer_headings(heading_anchor, steps, &mut samples)
    };
    let mut af = airframe.clone();
    if let Some(s) = source {
        af.power_source = s;
    }
    if gnss {
        af.heading_correction_deg = 0.0;
        af.heading_correction_sd_deg = 0.0;
    }
    let est: Result<Estimate, _> = estimator::estimate(&af, &samples, opts);
    Estimated {
        source,
        power_fallback,
        samples,
        autopilot_sd,
        heading,
        gnss,
        referred,
        est,
    }
}

/// The standard error of the speed, m/s, that a point of these steps would
/// record: [`evaluate`]'s, on the airframe's own speed model and direction
/// method, the heading's 1-sigma `heading_sd_deg` (the prior), no heading
/// anchor. None where the steps cannot be estimated. What the manoeuvre's
/// precision check asks of a turn's steps so far.
pub fn speed_se_of_steps(airframe: &Airframe, steps: &[CollectedStep], heading_sd_deg: f64) -> Option<f64> {
    let e = estimate_steps(
        airframe,
        steps,
        heading_sd_deg,
        None,
        Options::from_airframe(airframe),
    );
    e.est.ok().map(|e| e.speed_se_mps)
}

/// With N equally spaced headings, every heading harmonic whose order is a
/// multiple of N lands in the turn's mean. A frame of M arms spaced evenly
/// has windage harmonics of order M, 2M, ...; so a turn whose step count
/// divides M samples the arms' windage at one phase (4 steps on a quad, 2,
/// 3 or 6 on a hexa). Returns that order.
pub fn aliased_order(steps: usize, motors: usize) -> Option<usize> {
    (motors >= 3 && steps >= 1 && motors % steps == 0).then_some(motors)
}

/// The mean of the steps' plausible static pressures, Pa.
fn mean_pressure(steps: &[CollectedStep]) -> Option<f64> {
    let p: Vec<f64> = steps
        .iter()
        .filter_map(|s| s.sample.pressure_pa)
        .filter(|&p| estimator::density::plausible_pressure(p))
        .collect();
    (!p.is_empty()).then(|| p.iter().sum::<f64>() / p.len() as f64)
}

#[cfg(test)]
mod tests;
