//! From a log's time line to turns, steps and records: the segmentation
//! of logs the daemon did not write through its core (heading plateaus
//! stepping round a circle, or the daemon's markers), their windows into
//! steps by the core's own step sums (`steps`), and each turn evaluated by
//! `point::evaluate` as the daemon evaluates its points; and the steady
//! legs of a self-calibration pattern. No MAVLink here: every log reader
//! fills a [`Log`] first.

use crate::airframe::Airframe;
use crate::estimator::circular::{wrap_180, AngleSum};
use crate::estimator::Options;
use crate::geo::distance_m;
use crate::input::{Attitude, EscReading, Position};
use crate::manoeuvre::PointData;
use crate::marker::Marker;
use crate::point::{self, Record};
use crate::samples::StepSample;
use crate::steps::{CollectedStep, PointStatus, StepAccumulator};
use crate::timeline::{Att, Log, Pos, Press};
use crate::utc::rfc3339;

/// A heading sample belongs to a plateau within this of its mean, degrees
/// (3: in rough air, 1.2 m/s turbulence at 9 m/s, the windage yaw moment
/// wobbles the heading by more than 2 deg within a step).
pub const HEADING_TOL_DEG: f64 = 3.0;
/// A plateau's yaw rate stays below this, deg/s.
pub const MAX_YAW_RATE_DPS: f64 = 5.0;
/// Shortest plateau: [`SETTLE_S`] dropped plus at least 0.5 s averaged, s.
pub const MIN_PLATEAU_S: f64 = 1.5;
/// Dropped from the start of each plateau (the vehicle settling), s.
pub const SETTLE_S: f64 = 1.0;
/// Inside a turn the daemon's markers delimit, a stop this long counts, s.
const MARKED_MIN_PLATEAU_S: f64 = 0.6;
/// Longest time from one plateau's end to the next one's start in a turn, s.
pub const MAX_TRANSITION_S: f64 = 30.0;
/// Largest horizontal distance from where the turn started, m.
pub const MAX_DRIFT_M: f64 = 10.0;
/// Fewest and most steps in a turn.
pub const STEPS_RANGE: std::ops::RangeInclusive<usize> = 4..=36;
/// ESC data older than this at a window's end counts as stale (as the daemon), s.
const ESC_STALE_S: f64 = 1.0;
/// Samples off the plateau's heading (noise) for up to this long do not end it, s.
const OUTLIER_S: f64 = 0.5;
/// A gap in ATTITUDE longer than this ends a plateau, s.
const MAX_ATTITUDE_GAP_S: f64 = 1.0;
/// Plateaus this close in time and heading are one (a wobble split them).
const MERGE_GAP_S: f64 = 1.5;

/// A run of ATTITUDE samples at one steady heading.
#[derive(Debug, Clone, Copy)]
struct Plateau {
    /// First and last attitude index (inclusive).
    i0: usize,
    i1: usize,
    /// Times of those samples, ms.
    t0: f64,
    t1: f64,
    /// Circular mean heading, degrees [0, 360).
    heading: f64,
}

impl Plateau {
    fn duration_ms(&self) -> f64 {
        self.t1 - self.t0
    }
}

fn plateaus(att: &[Att], min_s: f64) -> Vec<Plateau> {
    struct Run {
        i0: usize,
        /// The last sample that fitted.
        last_in: usize,
        yaw: AngleSum,
    }
    let close = |run: &Run, out: &mut Vec<Plateau>| {
        let p = Plateau {
            i0: run.i0,
            i1: run.last_in,
            t0: att[run.i0].t,
            t1: att[run.last_in].t,
            heading: run.yaw.mean_deg(),
        };
        if p.duration_ms() >= min_s * 1000.0 {
            out.push(p);
        }
    };
    let mut raw = Vec::new();
    let mut run: Option<Run> = None;
    for (i, a) in att.iter().enumerate() {
        let steady = a.yaw_rate.abs() <= MAX_YAW_RATE_DPS;
        if let Some(r) = &mut run {
            let gap = i.checked_sub(1).map_or(0.0, |p| a.t - att[p].t);
            let fits = steady && wrap_180(a.yaw - r.yaw.mean_deg()).abs() <= HEADING_TOL_DEG;
            if gap <= MAX_ATTITUDE_GAP_S * 1000.0 {
                if fits {
                    r.yaw.add(a.yaw);
                    r.last_in = i;
                    continue;
                }
                if a.t - att[r.last_in].t <= OUTLIER_S * 1000.0 {
                    // A noisy sample (or a short run of them) does not end it.
                    continue;
                }
            }
            close(r, &mut raw);
            run = None;
        }
        if steady {
            run = Some(Run {
                i0: i,
                last_in: i,
                yaw: std::iter::once(a.yaw).collect(),
            });
        }
    }
    if let Some(r) = &run {
        close(r, &mut raw);
    }
    // Merge neighbours a wobble split.
    let mut out: Vec<Plateau> = Vec::with_capacity(raw.len());
    for p in raw {
        if let Some(last) = out.last_mut() {
            if p.t0 - last.t1 <= MERGE_GAP_S * 1000.0
                && wrap_180(p.heading - last.heading).abs() <= 2.0 * HEADING_TOL_DEG
            {
                last.i1 = p.i1;
                last.t1 = p.t1;
                last.heading = att[last.i0..=p.i1]
                    .iter()
                    .map(|a| a.yaw)
                    .collect::<AngleSum>()
                    .mean_deg();
                continue;
            }
        }
        out.push(p);
    }
    out
}

/// Tolerance on one step of a turn of `step_deg`.
fn step_tol(step_deg: f64) -> f64 {
    (0.35 * step_deg.abs()).max(3.0)
}

fn increment(a: &Plateau, b: &Plateau) -> f64 {
    wrap_180(b.heading - a.heading)
}

/// Do these plateaus step round a full circle in `n` equal steps?
fn full_circle(ps: &[Plateau], n: usize) -> Result<(), String> {
    if ps.len() != n {
        return Err(format!("{} heading plateaus, not {n}", ps.len()));
    }
    let step = 360.0 / n as f64;
    let incs: Vec<f64> = ps.windows(2).map(|w| increment(&w[0], &w[1])).collect();
    let sign = incs.first().map_or(1.0, |d| d.signum());
    for (k, d) in incs.iter().enumerate() {
        if (d * sign - step).abs() > step_tol(step) {
            return Err(format!(
                "step {} turns {d:.1} deg, not {}{step:.1}",
                k + 2,
                if sign < 0.0 { "-" } else { "" }
            ));
        }
    }
    Ok(())
}

/// A turn: its plateaus and their averaging windows (ms).
#[derive(Debug, Clone)]
struct Turn {
    /// A continuous turn: per heading bin, the stretches of steady turning
    /// spent in it (the plateaus are then empty).
    bins: Option<Vec<Vec<(f64, f64)>>>,
    plateaus: Vec<Plateau>,
    /// Per plateau, the averaging window [from, to].
    windows: Vec<(f64, f64)>,
    started: f64,
    ended: f64,
    planned: usize,
    status: PointStatus,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

/// Windows for an unmarked turn: the outer plateaus cut to the median
/// length of the others, then the settling dropped.
fn unmarked_windows(ps: &[Plateau]) -> Vec<(f64, f64)> {
    let inner: Vec<f64> = ps
        .iter()
        .skip(1)
        .take(ps.len().saturating_sub(2))
        .map(Plateau::duration_ms)
        .collect();
    let typical = median(inner).unwrap_or(f64::INFINITY);
    let last = ps.len().saturating_sub(1);
    ps.iter()
        .enumerate()
        .map(|(k, p)| {
            let (mut a, mut b) = (p.t0, p.t1);
            if k == 0 {
                a = a.max(b - typical);
            }
            if k == last {
                b = b.min(a + typical);
            }
            (a + SETTLE_S * 1000.0, b)
        })
        .collect()
}

/// Samples of a time-sorted slice inside [a, b].
fn within<T>(v: &[T], t: impl Fn(&T) -> f64, a: f64, b: f64) -> &[T] {
    let lo = v.partition_point(|x| t(x) < a);
    let hi = v.partition_point(|x| t(x) <= b);
    &v[lo..hi.max(lo)]
}

/// The position where a turn starts (the first at or after `t`, else the last before).
fn anchor(log: &Log, t: f64) -> Option<&Pos> {
    let i = log.pos.partition_point(|p| p.t < t);
    log.pos
        .get(i)
        .or_else(|| i.checked_sub(1).and_then(|j| log.pos.get(j)))
}

/// Does the vehicle stay near where the turn started?
fn held_position(log: &Log, started: f64, ended: f64) -> bool {
    let Some(a) = anchor(log, started) else {
        // No positions at all: nothing to check against.
        return true;
    };
    within(&log.pos, |p| p.t, started, ended)
        .iter()
        .all(|p| distance_m((a.lat, a.lon), (p.lat, p.lon)) <= MAX_DRIFT_M)
}

/// Turns found by headings alone.
fn unmarked_turns(log: &Log, ps: &[Plateau]) -> Vec<Turn> {
    let mut turns = Vec::new();
    let min_step = 360.0 / *STEPS_RANGE.end() as f64;
    let max_step = 360.0 / *STEPS_RANGE.start() as f64;
    let mut i = 0;
    while i + 1 < ps.len() {
        let d1 = increment(&ps[i], &ps[i + 1]);
        let gap_ok = |a: &Plateau, b: &Plateau| b.t0 - a.t1 <= MAX_TRANSITION_S * 1000.0;
        if d1.abs() < min_step - 3.0
            || d1.abs() > max_step + step_tol(max_step)
            || !gap_ok(&ps[i], &ps[i + 1])
        {
            i += 1;
            continue;
        }
        // Extend the run while each step is near the mean step so far (not
        // the first one: in strong wind a step's heading offset differs
        // from the next by several degrees).
        let mut j = i + 1;
        let mut sum = d1;
        while j + 1 < ps.len() {
            let d = increment(&ps[j], &ps[j + 1]);
            let mean = sum / (j - i) as f64;
            if d.signum() != d1.signum() || (d - mean).abs() > step_tol(mean) || !gap_ok(&ps[j], &ps[j + 1]) {
                break;
            }
            sum += d;
            j += 1;
        }
        let run = &ps[i..=j];
        let incs: Vec<f64> = run.windows(2).map(|w| increment(&w[0], &w[1]).abs()).collect();
        let mean_inc = incs.iter().sum::<f64>() / incs.len() as f64;
        let n = (360.0 / mean_inc).round() as usize;
        if !STEPS_RANGE.contains(&n) || run.len() < n {
            i += 1;
            continue;
        }
        // Whole turns in the run; the offset whose turns start nearest north.
        let whole = run.len() / n;
        let spare = run.len() - whole * n;
        let offset = (0..=spare)
            .min_by(|&a, &b| {
                let north = |o: usize| -> f64 {
                    (0..whole)
                        .map(|k| wrap_180(run[o + k * n].heading).abs())
                        .sum::<f64>()
                };
                north(a).total_cmp(&north(b))
            })
            .unwrap_or(0);
        let mut found = false;
        for k in 0..whole {
            let slice = &run[offset + k * n..offset + (k + 1) * n];
            if full_circle(slice, n).is_err() {
                continue;
            }
            let windows = unmarked_windows(slice);
            let (started, ended) = (
                slice[0].t0.max(windows[0].0 - SETTLE_S * 1000.0),
                windows[n - 1].1,
            );
            if !held_position(log, started, ended) {
                continue;
            }
            found = true;
            turns.push(Turn {
                bins: None,
                plateaus: slice.to_vec(),
                windows,
                started,
                ended,
                planned: n,
                status: PointStatus::Complete,
            });
        }
        i = if found { i + offset + whole * n } else { i + 1 };
    }
    turns
}

/// How a marked turn ended.
enum End {
    /// "WIND ...".
    Wind,
    /// "windhover: aborted: reason".
    Aborted(String),
    /// No end marker; why.
    Missing(&'static str),
}

/// Turns the daemon's markers delimit.
fn marked_turns(log: &Log, ps: &[Plateau]) -> Vec<Turn> {
    let mut turns = Vec::new();
    let log_end = log.att.last().map_or(0.0, |a| a.t);
    for (k, m) in log.markers.iter().enumerate() {
        let (n, continuous) = match m.kind {
            Marker::Turn { steps } => (steps, false),
            Marker::ContinuousTurn { bins, .. } => (bins, true),
            _ => continue,
        };
        let start = m.t;
        // The next marker ends the turn; a turn's start there means no end marker came.
        let (end, outcome) = match log.markers.get(k + 1).map(|m| (m.t, &m.kind)) {
            Some((t, Marker::Wind { .. })) => (t, End::Wind),
            Some((t, Marker::Aborted { reason })) => (t, End::Aborted(reason.clone())),
            Some((t, _)) => (t, End::Missing("no end marker before the next turn")),
            None => (log_end, End::Missing("the log ends before the turn's end marker")),
        };
        if continuous {
            turns.push(continuous_turn(log, start, end, n, outcome));
            continue;
        }
        let clip = |ps: &[Plateau], min_s: f64| -> Vec<Plateau> {
            ps.iter()
                .filter_map(|p| {
                    let (a, b) = (p.t0.max(start), p.t1.min(end));
                    (b - a >= min_s * 1000.0).then_some(Plateau { t0: a, t1: b, ..*p })
                })
                .collect()
        };
        let mut inside = clip(ps, MIN_PLATEAU_S);
        if inside.len() != n {
            // The daemon says how many steps it stopped at: a short or
            // ringing stop (a 10 Hz log, PX4's yaw overshoot) may hold
            // still for less than MIN_PLATEAU_S.
            let short = clip(&plateaus(&log.att, MARKED_MIN_PLATEAU_S), MARKED_MIN_PLATEAU_S);
            if short.len() == n {
                inside = short;
            }
        }
        // Settle as the daemon does, but keep at least half of a short stop.
        let windows: Vec<(f64, f64)> = inside
            .iter()
            .map(|p| (p.t0 + (SETTLE_S * 1000.0).min(0.5 * (p.t1 - p.t0)), p.t1))
            .collect();
        let check = full_circle(&inside, n);
        let status = match (outcome, check) {
            // No WIND text also when the estimate failed; evaluate says so then.
            (End::Wind | End::Missing(_), Ok(())) => PointStatus::Complete,
            (End::Wind, Err(why)) => {
                PointStatus::Aborted(format!("replay: markers say {n} steps, but {why}"))
            }
            (End::Missing(why), Err(_)) => PointStatus::Aborted(why.to_string()),
            (End::Aborted(reason), _) => PointStatus::Aborted(reason),
        };
        turns.push(Turn {
            bins: None,
            ended: windows.last().map_or(end, |w| w.1.max(w.0)),
            plateaus: inside,
            windows,
            started: start,
            planned: n,
            status,
        });
    }
    turns
}

/// Yaw rate above which a continuous turn counts as turning steadily,
/// deg/s (the daemon asks 20 to 60; a stepped turn's stops are below 5).
const MIN_SPIN_DPS: f64 = 10.0;

/// A continuous turn between `start` and `end`: every attitude sample
/// turning steadily goes into the heading bin of its moment (bin i centred
/// on i * 360 / n, as the daemon bins), as runs of time per bin.
fn continuous_turn(log: &Log, start: f64, end: f64, n: usize, outcome: End) -> Turn {
    // A log does not say the turn's first heading: the daemon's default, 0.
    let bin_of = |yaw: f64| crate::manoeuvre::heading_bin(yaw, 0.0, n);
    let mut bins: Vec<Vec<(f64, f64)>> = vec![Vec::new(); n];
    let mut run: Option<(usize, f64, f64)> = None;
    for a in within(&log.att, |x| x.t, start, end) {
        let steady = a.yaw_rate.abs() >= MIN_SPIN_DPS;
        let b = bin_of(a.yaw);
        match run {
            Some((rb, t0, _)) if steady && rb == b => run = Some((rb, t0, a.t)),
            _ => {
                if let Some((rb, t0, t1)) = run.take() {
                    bins[rb].push((t0, t1));
                }
                if steady {
                    run = Some((b, a.t, a.t));
                }
            }
        }
    }
    if let Some((rb, t0, t1)) = run {
        bins[rb].push((t0, t1));
    }
    let empty = bins.iter().filter(|b| b.is_empty()).count();
    let status = match outcome {
        End::Aborted(reason) => PointStatus::Aborted(reason),
        _ if empty > 0 => PointStatus::Aborted(format!(
            "replay: continuous turn of {n} bins, {empty} never turned through"
        )),
        End::Wind => PointStatus::Complete,
        End::Missing(why) => PointStatus::Aborted(why.to_string()),
    };
    // The bins a turn never reached are left out, as the daemon does on an abort.
    bins.retain(|b| !b.is_empty());
    let ended = bins.iter().flatten().map(|w| w.1).fold(start, f64::max);
    Turn {
        bins: Some(bins),
        plateaus: Vec::new(),
        windows: Vec::new(),
        started: start,
        ended,
        planned: n,
        status,
    }
}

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

fn evaluate_turn(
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
        heading_sd_source: "prior",
        heading_test_ratio: None,
        // A replayed turn is recorded as stepped, a continuous one too.
        continuous: false,
        heading_anchor: None,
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
    (record, samples)
}

/// Steady legs for self-calibration: a ground velocity that stays within
/// this of its mean, m/s...
const LEG_VELOCITY_TOL_MPS: f64 = 0.4;
/// ...and a heading within this, deg, for at least...
const LEG_HEADING_TOL_DEG: f64 = 5.0;
/// ...this long, s, of which the first [`LEG_SETTLE_S`] are dropped.
const LEG_MIN_S: f64 = 6.0;
/// A leg below this height above home is the vehicle on the ground, m.
const LEG_MIN_HEIGHT_M: f64 = 2.0;
/// Dropped from the start of each steady leg, s.
const LEG_SETTLE_S: f64 = 2.0;
/// Dropped from the start of a steady leg whose nose turns, s.
const TURNED_SETTLE_S: f64 = 0.5;

/// The steady legs in a log, one [`StepSample`] each (mean attitude,
/// heading, ground velocity and air data, its acceleration taken out of
/// the tilt): the input of `windhover calibrate --self`, from a pattern
/// flown by hand (legs at steady speeds in several directions, in Position
/// mode or Loiter) or by a ground station.
pub fn pattern_legs(log: &Log) -> Vec<StepSample> {
    let pos = &log.pos;
    let mut out = Vec::new();
    let mut i = 0;
    while i < pos.len() {
        // Grow [i, j] while the velocity stays near the window's mean.
        let (mut sn, mut se) = (0.0, 0.0);
        let mut j = i;
        while j < pos.len() {
            let k = (j - i + 1) as f64;
            let (mn, me) = ((sn + pos[j].vn) / k, (se + pos[j].ve) / k);
            let ok = pos[i..=j].iter().all(|p| {
                (p.vn - mn).abs() <= LEG_VELOCITY_TOL_MPS && (p.ve - me).abs() <= LEG_VELOCITY_TOL_MPS
            });
            if !ok || (j > i && pos[j].t - pos[j - 1].t > 2000.0) {
                break;
            }
            sn += pos[j].vn;
            se += pos[j].ve;
            j += 1;
        }
        let last = j.saturating_sub(1).max(i);
        let (t0, t1) = (pos[i].t, pos[last].t);
        // A steady velocity whose heading still moves (the nose turning at
        // the start of a leg) is no leg yet: look again from the next sample.
        match (t1 - pos[i].t >= LEG_MIN_S * 1000.0)
            .then(|| leg_sample(log, t0, t1))
            .flatten()
        {
            Some(s) => {
                out.push(s);
                i = last + 1;
            }
            None => i += 1,
        }
    }
    out
}

/// A steady leg whose nose turned through most of a turn (the daemon's
/// spinning pattern: one turn in each leg's averaged part; a log's steady
/// window may start later): its mean tilt over the heading bins, over the
/// whole turns from t0 where it turned further (a turned segment,
/// [`StepSample::is_turned`]). None when the nose did not turn so far.
fn turned_leg(log: &Log, t0: f64, t1: f64) -> Option<StepSample> {
    let att = within(&log.att, |a| a.t, t0, t1);
    // The sweep, unwrapped, and where the last whole turn ended.
    let (mut swept, mut turns, mut end) = (0.0_f64, 0.0, t1);
    for w in att.windows(2) {
        swept += wrap_180(w[1].yaw - w[0].yaw);
        let k = (swept.abs() / 360.0).floor();
        if k > turns {
            (turns, end) = (k, w[1].t);
        }
    }
    if swept.abs() < 22.5 * crate::pattern::MIN_SPUN_BINS as f64 {
        return None;
    }
    let t1 = end;
    let mut turn = crate::pattern::TurnBins::default();
    for a in att.iter().filter(|a| a.t <= t1) {
        turn.add(a.roll, a.pitch, a.yaw);
    }
    let pos: Vec<&Pos> = log.pos.iter().filter(|p| p.t >= t0 && p.t <= t1).collect();
    let (roll, pitch) = turn.turned_attitude(window_acceleration(&pos))?;
    leg_means(log, t0, t1, &pos, f64::NAN, roll, pitch)
}

/// The mean acceleration (north, east, m/s^2) from a window's first and
/// last velocity; none over a second or less.
fn window_acceleration(pos: &[&Pos]) -> (f64, f64) {
    match (pos.first(), pos.last()) {
        (Some(first), Some(last)) if (last.t - first.t) / 1000.0 > 1.0 => {
            let dt = (last.t - first.t) / 1000.0;
            ((last.vn - first.vn) / dt, (last.ve - first.ve) / dt)
        }
        _ => (0.0, 0.0),
    }
}

/// One steady leg's means over [start + settle, t1] (ms), or None if the
/// heading moved (and did not turn through a turn).
fn leg_sample(log: &Log, start: f64, t1: f64) -> Option<StepSample> {
    // A turned leg needs most of a turn, and a 5 m/s reversal leaves about
    // 7 s of steady velocity in a 12 s leg: it drops less of its start
    // (the acceleration is taken out of the tilt in any case).
    if let Some(s) = turned_leg(log, start + TURNED_SETTLE_S * 1000.0, t1) {
        return Some(s);
    }
    let t0 = start + LEG_SETTLE_S * 1000.0;
    // The nose may turn for the next leg a moment before the velocity
    // changes (ArduCopter's GUIDED does): the leg ends where the heading
    // leaves the one it held over its first half.
    let first_half = within(&log.att, |a| a.t, t0, 0.5 * (t0 + t1));
    let held = first_half.iter().map(|a| a.yaw).collect::<AngleSum>().mean_deg();
    let t1 = within(&log.att, |a| a.t, t0, t1)
        .iter()
        .take_while(|a| wrap_180(a.yaw - held).abs() <= LEG_HEADING_TOL_DEG)
        .last()
        .map_or(t0, |a| a.t);
    if t1 - t0 < (LEG_MIN_S - LEG_SETTLE_S) * 1000.0 {
        return None;
    }
    let att: Vec<&Att> = log.att.iter().filter(|a| a.t >= t0 && a.t <= t1).collect();
    let pos: Vec<&Pos> = log.pos.iter().filter(|p| p.t >= t0 && p.t <= t1).collect();
    if att.len() < 5 || pos.len() < 2 {
        return None;
    }
    let heading = att.iter().map(|a| a.yaw).collect::<AngleSum>().mean_deg();
    if att
        .iter()
        .any(|a| wrap_180(a.yaw - heading).abs() > LEG_HEADING_TOL_DEG)
    {
        return None;
    }
    let n = att.len() as f64;
    let roll = att.iter().map(|a| a.roll).sum::<f64>() / n;
    let pitch = att.iter().map(|a| a.pitch).sum::<f64>() / n;
    let (roll, pitch) = crate::selfcal::without_acceleration(roll, pitch, heading, window_acceleration(&pos));
    leg_means(log, t0, t1, &pos, heading, roll, pitch)
}

/// A leg's segment: its attitude as given (the acceleration already out),
/// and the means of its velocity and air data over [t0, t1] (ms); None on
/// the ground or with too few samples.
fn leg_means(
    log: &Log,
    t0: f64,
    t1: f64,
    pos: &[&Pos],
    heading: f64,
    roll: f64,
    pitch: f64,
) -> Option<StepSample> {
    if pos.len() < 2 {
        return None;
    }
    let k = pos.len() as f64;
    let vn = pos.iter().map(|p| p.vn).sum::<f64>() / k;
    let ve = pos.iter().map(|p| p.ve).sum::<f64>() / k;
    let alt = pos.iter().map(|p| p.alt_msl).sum::<f64>() / k;
    // On the ground (before take-off, after landing) the tilt says nothing
    // of the air.
    if pos.iter().map(|p| p.alt_rel).sum::<f64>() / k < LEG_MIN_HEIGHT_M {
        return None;
    }
    let press: Vec<&Press> = log.press.iter().filter(|p| p.t >= t0 && p.t <= t1).collect();
    let mean = |f: fn(&Press) -> f64| {
        (!press.is_empty()).then(|| press.iter().map(|p| f(p)).sum::<f64>() / press.len() as f64)
    };
    Some(StepSample {
        t_s: t1 / 1000.0,
        heading_deg: heading,
        roll_deg: roll,
        pitch_deg: pitch,
        power: Vec::new(),
        pressure_pa: mean(|p| p.p),
        temperature_c: mean(|p| p.temp),
        vn_mps: Some(vn),
        ve_mps: Some(ve),
        alt_m_msl: alt.is_finite().then_some(alt),
    })
}

/// Every turn in a log, evaluated: the daemon's markers delimit turns where
/// the log has them, heading plateaus otherwise. Err(plateaus found) when
/// there is no turn.
pub fn evaluate_log(
    log: &Log,
    airframe: &Airframe,
    opts: Options,
) -> Result<Vec<(Record, Vec<StepSample>)>, usize> {
    let ps = plateaus(&log.att, MIN_PLATEAU_S);
    let marked = log
        .markers
        .iter()
        .any(|m| matches!(m.kind, Marker::Turn { .. } | Marker::ContinuousTurn { .. }));
    let turns = if marked {
        marked_turns(log, &ps)
    } else {
        unmarked_turns(log, &ps)
    };
    if turns.is_empty() {
        return Err(ps.len());
    }
    Ok(turns
        .iter()
        .enumerate()
        .map(|(index, turn)| evaluate_turn(log, turn, index, airframe, opts))
        .collect())
}
