//! From a log's time line to turns, steps and records: the segmentation
//! of logs the daemon did not write through its core (heading plateaus
//! stepping round a circle, or the daemon's markers), their windows into
//! steps by the core's own step sums (`steps`), and each turn evaluated by
//! `point::evaluate` as the daemon evaluates its points; and the steady
//! legs of a self-calibration pattern. No MAVLink here: every log reader
//! fills a [`Log`] first.
//!
//! This file holds the thresholds and the whole log's evaluation;
//! `plateaus` finds the runs at one heading, `turns` the turns they (or the
//! markers) make, `evaluate` collects and evaluates a turn's steps, and
//! `legs` finds a pattern's steady legs.

use crate::airframe::Airframe;
use crate::estimator::Options;
use crate::marker::Marker;
use crate::point::Record;
use crate::samples::StepSample;
use crate::timeline::{Log, Pos};

mod evaluate;
mod legs;
mod plateaus;
mod turns;

use evaluate::evaluate_turn;
pub use legs::pattern_legs;
use plateaus::plateaus;
use turns::{marked_turns, unmarked_turns};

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
/// Longest time from one plateau's end to the next one's start in a turn, s.
pub const MAX_TRANSITION_S: f64 = 30.0;
/// Largest horizontal distance from where the turn started, m.
pub const MAX_DRIFT_M: f64 = 10.0;
/// Fewest and most steps in a turn.
pub const STEPS_RANGE: std::ops::RangeInclusive<usize> = 4..=36;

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
