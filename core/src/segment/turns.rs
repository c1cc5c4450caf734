//! Turns in a log, and how each ended. Unmarked, they are heading plateaus
//! stepping round a full circle in equal steps, or stopping at each of
//! its headings in the daemon's order in passes, with the vehicle held in
//! place; marked, the daemon's markers delimit them, stepped or
//! continuous.

use super::plateaus::{plateaus, Plateau};
use super::{anchor, within, MAX_DRIFT_M, MAX_TRANSITION_S, MIN_PLATEAU_S, SETTLE_S, STEPS_RANGE};
use crate::estimator::circular::wrap_180;
use crate::geo::distance_m;
use crate::manoeuvre::{passes_fit, ManoeuvreConfig};
use crate::marker::Marker;
use crate::status::{AbortReason, Status};
use crate::timeline::Log;

/// Inside a turn the daemon's markers delimit, a stop this long counts, s.
const MARKED_MIN_PLATEAU_S: f64 = 0.6;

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

/// Do these plateaus stop once at each of `n` equally spaced headings, in
/// whatever order? The daemon's turn in passes (`passes` in
/// `[manoeuvre]`) visits them interleaved; its markers delimit the turn,
/// so the order need not find it.
fn each_heading_once(ps: &[Plateau], n: usize) -> Result<(), String> {
    if ps.len() != n {
        return Err(format!("{} heading plateaus, not {n}", ps.len()));
    }
    let step = 360.0 / n as f64;
    let mut seen = vec![false; n];
    for p in ps {
        let from_first = (p.heading - ps[0].heading).rem_euclid(360.0);
        let k = (from_first / step).round() as usize % n;
        let off = wrap_180(from_first - k as f64 * step);
        if off.abs() > step_tol(step) {
            return Err(format!(
                "a stop at {:.1} deg is {off:.1} deg off the turn's {n} headings",
                p.heading
            ));
        }
        if std::mem::replace(&mut seen[k], true) {
            return Err(format!("two stops at {:.1} deg", p.heading));
        }
    }
    Ok(())
}

/// A turn: its plateaus and their averaging windows (ms).
#[derive(Debug, Clone)]
pub(super) struct Turn {
    /// A continuous turn: per heading bin, the stretches of steady turning
    /// spent in it (the plateaus are then empty).
    pub(super) bins: Option<Vec<Vec<(f64, f64)>>>,
    pub(super) plateaus: Vec<Plateau>,
    /// Per plateau, the averaging window [from, to].
    pub(super) windows: Vec<(f64, f64)>,
    pub(super) started: f64,
    pub(super) ended: f64,
    pub(super) planned: usize,
    pub(super) status: Status,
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

/// An unmarked turn of these plateaus, its windows cut as
/// `unmarked_windows` cuts them, if the vehicle held its place over it.
fn held_turn(log: &Log, slice: &[Plateau]) -> Option<Turn> {
    let windows = unmarked_windows(slice);
    let (first, last) = (windows.first()?, windows.last()?);
    let (started, ended) = (slice[0].t0.max(first.0 - SETTLE_S * 1000.0), last.1);
    held_position(log, started, ended).then(|| Turn {
        bins: None,
        plateaus: slice.to_vec(),
        windows,
        started,
        ended,
        planned: slice.len(),
        status: Status::Ok,
    })
}

/// Turns found by headings alone: turns in passes first (each of their
/// passes would otherwise read as a turn in order of its own), then turns
/// in order among the plateaus they left.
pub(super) fn unmarked_turns(log: &Log, ps: &[Plateau]) -> Vec<Turn> {
    let mut turns = turns_in_passes(log, ps);
    let taken = |p: &Plateau| turns.iter().any(|t| p.t1 >= t.started && p.t0 <= t.ended);
    let free: Vec<&[Plateau]> = ps.split(taken).filter(|run| !run.is_empty()).collect();
    let in_order: Vec<Turn> = free
        .into_iter()
        .flat_map(|run| turns_in_order(log, run))
        .collect();
    turns.extend(in_order);
    turns.sort_by(|a, b| a.started.total_cmp(&b.started));
    turns
}

/// Turns whose plateaus step round a full circle in order.
fn turns_in_order(log: &Log, ps: &[Plateau]) -> Vec<Turn> {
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
            let Some(turn) = held_turn(log, slice) else {
                continue;
            };
            found = true;
            turns.push(turn);
        }
        i = if found { i + offset + whole * n } else { i + 1 };
    }
    turns
}

/// Turns in passes found by headings alone: `n` successive plateaus whose
/// headings from the first are the daemon's order in P passes
/// (`ManoeuvreConfig::step_heading_deg`, P > 1), each within a step's
/// tolerance, the vehicle held in place. Only that order is looked for:
/// any order of N headings would let a pilot's few yaws in a hover pass
/// for a turn. The most steps that fit are taken.
fn turns_in_passes(log: &Log, ps: &[Plateau]) -> Vec<Turn> {
    let gap_ok = |w: &[Plateau]| w[1].t0 - w[0].t1 <= MAX_TRANSITION_S * 1000.0;
    let mut turns = Vec::new();
    let mut i = 0;
    'start: while i < ps.len() {
        for n in STEPS_RANGE.rev() {
            let Some(slice) = ps.get(i..i + n) else {
                continue;
            };
            if !slice.windows(2).all(gap_ok) {
                continue;
            }
            let tol = step_tol(360.0 / n as f64);
            for passes in (2..=n / 2).filter(|&p| passes_fit(p, n)) {
                let order = ManoeuvreConfig {
                    steps: n,
                    passes,
                    first_heading_deg: 0.0,
                    ..ManoeuvreConfig::default()
                };
                let flown_so = slice.iter().enumerate().all(|(k, p)| {
                    wrap_180(p.heading - slice[0].heading - order.step_heading_deg(k)).abs() <= tol
                });
                if !flown_so {
                    continue;
                }
                let Some(turn) = held_turn(log, slice) else {
                    continue;
                };
                turns.push(turn);
                i += n;
                continue 'start;
            }
        }
        i += 1;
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
pub(super) fn marked_turns(log: &Log, ps: &[Plateau]) -> Vec<Turn> {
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
        // In order, as the paper turns; else each heading once, as a turn
        // in passes does (the in-order check's finding is the one told).
        let check = full_circle(&inside, n).or_else(|why| each_heading_once(&inside, n).map_err(|_| why));
        let status = match (outcome, check) {
            // No WIND text also when the estimate failed; evaluate says so then.
            (End::Wind | End::Missing(_), Ok(())) => Status::Ok,
            (End::Wind, Err(why)) => Status::Aborted(AbortReason::Incomplete(format!(
                "replay: markers say {n} steps, but {why}"
            ))),
            (End::Missing(why), Err(_)) => Status::Aborted(AbortReason::Incomplete(why.to_string())),
            (End::Aborted(reason), _) => Status::Aborted(AbortReason::Logged(reason)),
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
        End::Aborted(reason) => Status::Aborted(AbortReason::Logged(reason)),
        _ if empty > 0 => Status::Aborted(AbortReason::Incomplete(format!(
            "replay: continuous turn of {n} bins, {empty} never turned through"
        ))),
        End::Wind => Status::Ok,
        End::Missing(why) => Status::Aborted(AbortReason::Incomplete(why.to_string())),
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
