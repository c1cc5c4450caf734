//! A turn's steps and its record. The steps are collected from the log by
//! the core's own step sums, as the daemon averages them, and the turn
//! evaluated as the daemon evaluates its points, with the autopilot's own
//! wind beside.

use super::turns::Turn;
use super::{anchor, within};
use crate::airframe::Airframe;
use crate::estimator::Options;
use crate::geo::distance_m;
use crate::input::{Attitude, EscReading, Position};
use crate::manoeuvre::PointData;
use crate::point::{self, Record};
use crate::samples::StepSample;
use crate::steps::{CollectedStep, StepAccumulator};
use crate::timeline::Log;
use crate::utc::rfc3339;

/// ESC data older than this at a window's end counts as stale (as the daemon), s.
const ESC_STALE_S: f64 = 1.0;

/// The averages over some windows of the log (one for a stepped turn's
/// step, several for a continuous turn's heading bin); (step, mean height
/// above take-off). `dwell`: a stepped turn's step, whose acceleration is
/// taken out of its tilt as the daemon does.
fn collect_step(
    log: &Log,
    windows: &[(f64, f64)],
    motors: usize,
    anchor: Option<(f64, f64)>,
    dwell: bool,
) -> (CollectedStep, Option<f64>) {
    // The samples inside the windows, into the core's own step sums: the
    // daemon's averaging, on a log.
    let mut acc = if dwell {
        StepAccumulator::dwell()
    } else {
        StepAccumulator::default()
    };
    let ms = |t: f64| t.max(0.0).round() as u64;
    for (a, b) in windows {
        for x in within(&log.att, |x| x.t, *a, *b) {
            let att = Attitude {
                roll_deg: x.roll,
                pitch_deg: x.pitch,
                yaw_deg: x.yaw,
                rates_dps: [0.0, 0.0, x.yaw_rate],
            };
            acc.attitude(ms(x.t), &att);
        }
        for x in within(&log.pos, |x| x.t, *a, *b) {
            let p = Position {
                lat_deg: x.lat,
                lon_deg: x.lon,
                alt_msl_m: x.alt_msl,
                alt_rel_m: x.alt_rel,
                vel_ned_mps: [x.vn, x.ve, 0.0],
            };
            acc.position(
                ms(x.t),
                &p,
                anchor.map_or(0.0, |an| distance_m(an, (x.lat, x.lon))),
            );
        }
        for x in within(&log.press, |x| x.t, *a, *b) {
            acc.pressure(x.p, x.temp);
        }
        for x in within(&log.esc, |x| x.t, *a, *b) {
            let r = EscReading {
                index: x.index,
                voltage_v: x.volt,
                current_a: x.curr,
                rpm: x.rpm,
            };
            acc.esc(ms(x.t), std::slice::from_ref(&r), motors);
        }
        for x in within(&log.servo, |x| x.t, *a, *b) {
            acc.servo(&x.pwm, motors);
        }
        for x in within(&log.gnss, |x| x.t, *a, *b) {
            acc.gnss_heading(&crate::input::GnssHeading {
                heading_deg: x.heading,
                accuracy_deg: x.acc,
            });
        }
    }
    let end = windows.iter().map(|w| w.1).fold(f64::NEG_INFINITY, f64::max);
    // A log does not say what heading was asked for.
    let mut step = acc.finish(ms(end), motors, ms(ESC_STALE_S * 1000.0), f64::NAN);
    if anchor.is_none() {
        step.max_drift_m = f64::NAN;
    }
    (step, acc.mean_alt_rel())
}

/// The tlog time (us) of the last attitude sample at or before `t`.
fn tlog_us_at(log: &Log, t: f64) -> u64 {
    let i = log.att.partition_point(|a| a.t <= t);
    i.checked_sub(1)
        .and_then(|j| log.att.get(j))
        .or(log.att.first())
        .map_or(0, |a| a.us)
}

pub(super) fn evaluate_turn(
    log: &Log,
    turn: &Turn,
    index: usize,
    airframe: &Airframe,
    opts: Options,
) -> (Record, Vec<StepSample>) {
    let motors = airframe.motors.len();
    let an = anchor(log, turn.started).map(|p| (p.lat, p.lon));
    let mut steps = Vec::with_capacity(turn.plateaus.len());
    let mut rel = Vec::new();
    for w in &turn.windows {
        let (step, alt_rel) = collect_step(log, std::slice::from_ref(w), motors, an, true);
        steps.push(step);
        rel.extend(alt_rel);
    }
    for bin in turn.bins.iter().flatten() {
        let (step, alt_rel) = collect_step(log, bin, motors, an, false);
        steps.push(step);
        rel.extend(alt_rel);
    }
    let msl: Vec<f64> = steps.iter().filter_map(|s| s.sample.alt_m_msl).collect();
    let mean_or = |v: &[f64], fallback: f64| {
        if v.is_empty() {
            fallback
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let near = anchor(log, turn.started);
    let rejected = within(&log.rejected, |t| *t, turn.started, turn.ended).len();
    let point = PointData {
        status: turn.status.clone(),
        steps,
        steps_planned: turn.planned,
        started_ms: turn.started.max(0.0).round() as u64,
        ended_ms: turn.ended.max(0.0).round() as u64,
        lat_deg: an.map_or(f64::NAN, |a| a.0),
        lon_deg: an.map_or(f64::NAN, |a| a.1),
        alt_msl_m: mean_or(&msl, near.map_or(f64::NAN, |p| p.alt_msl)),
        alt_rel_m: mean_or(&rel, near.map_or(f64::NAN, |p| p.alt_rel)),
        index,
        rejected_messages: u32::try_from(rejected).unwrap_or(u32::MAX),
        // The log's own heading health is not read yet: the daemon's default.
        heading_sd_deg: crate::manoeuvre::ManoeuvreConfig::default().heading_prior_sd_deg,
        heading_sd_source: crate::heading_sd::HeadingSd::Prior,
        heading_test_ratio: None,
        // A replayed turn is recorded as stepped, a continuous one too.
        continuous: false,
        heading_anchor: None,
        series: crate::turbulence::Series {
            attitude: within(&log.att, |a| a.t, turn.started, turn.ended)
                .iter()
                .map(|a| crate::turbulence::AttitudeAt {
                    t_s: a.t / 1000.0,
                    roll_deg: a.roll,
                    pitch_deg: a.pitch,
                    heading_deg: a.yaw,
                })
                .collect(),
            velocity: within(&log.pos, |p| p.t, turn.started, turn.ended)
                .iter()
                .map(|p| crate::turbulence::VelocityAt {
                    t_s: p.t / 1000.0,
                    vn_mps: p.vn,
                    ve_mps: p.ve,
                })
                .collect(),
            specific_force: within(&log.imu, |f| f.t, turn.started, turn.ended)
                .iter()
                .map(|f| crate::turbulence::SpecificForceAt {
                    t_s: f.t / 1000.0,
                    forward_mps2: f.forward,
                    right_mps2: f.right,
                })
                .collect(),
        },
    };
    let us = tlog_us_at(log, turn.ended);
    let secs = i64::try_from(us / 1_000_000).unwrap_or(i64::MAX);
    // Always < 1000.
    let millis = ((us % 1_000_000) / 1000) as u32;
    let (mut record, samples) = point::evaluate(airframe, &point, opts, rfc3339(secs, millis));
    let w = within(&log.wind, |w| w.t, turn.started, turn.ended);
    // An EKF that is not estimating wind (ArduPilot without
    // EK3_DRAG_BCOEF) logs exact zeros: no estimate, not a calm.
    if w.iter().any(|w| w.n != 0.0 || w.e != 0.0) {
        let k = w.len() as f64;
        let (n, e) = (
            w.iter().map(|w| w.n).sum::<f64>() / k,
            w.iter().map(|w| w.e).sum::<f64>() / k,
        );
        record.autopilot_wind_speed_mps = Some(n.hypot(e));
        record.autopilot_wind_from_deg = Some(crate::estimator::from_of_vector(n, e));
    }
    (record, samples.steps)
}
