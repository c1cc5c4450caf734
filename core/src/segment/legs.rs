//! A self-calibration pattern's steady legs in a log. A leg is a ground
//! velocity and a heading held long enough, or a nose turned through a
//! whole turn; each is averaged into one segment with its acceleration
//! taken out.

use super::within;
use crate::estimator::circular::{wrap_180, AngleSum};
use crate::samples::StepSample;
use crate::timeline::{Att, Log, Pos, Press};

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
