//! From a finished point's telemetry to the results record.
//!
//! Chooses the power signal that actually carries information, runs the
//! estimator, and shapes the line the results file, `windhover measure`
//! and `windhover replay` print. Pure.

use serde::{Deserialize, Serialize};

use crate::airframe::{Airframe, DirectionMethod, HeadingSource, PowerSource, SpeedModel};
use crate::estimator::circular::{wrap_180, wrap_360};
use crate::estimator::{self, Estimate, Options, StepResult};
use crate::manoeuvre::{CollectedStep, PointData, PointStatus, TurnMode};
use crate::samples::StepSample;

/// How a point ended, written "ok" or "aborted: <reason>" in the results.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Status {
    /// Flown to the end and estimated.
    Ok,
    /// Not: why.
    Aborted(String),
}

impl Status {
    /// Flown and estimated.
    pub fn is_ok(&self) -> bool {
        matches!(self, Status::Ok)
    }

    /// Why it was aborted.
    pub fn reason(&self) -> Option<&str> {
        match self {
            Status::Ok => None,
            Status::Aborted(r) => Some(r),
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Status::Ok => f.write_str("ok"),
            Status::Aborted(r) => write!(f, "aborted: {r}"),
        }
    }
}

impl std::str::FromStr for Status {
    type Err = String;
    fn from_str(s: &str) -> Result<Status, String> {
        if s == "ok" {
            return Ok(Status::Ok);
        }
        s.strip_prefix("aborted: ")
            .map(|r| Status::Aborted(r.to_string()))
            .ok_or_else(|| format!("status {s:?} is neither \"ok\" nor \"aborted: ...\""))
    }
}

impl Serialize for Status {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Status {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Status, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// The power signal a point used: one of the airframe's sources, or none
/// (tilt only). Written "esc_power", "esc_rpm", "servo_pwm" or "none".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PowerSignal {
    /// ESC voltage times current.
    EscPower,
    /// ESC rotor speed.
    EscRpm,
    /// Motor PWM.
    ServoPwm,
    /// No signal carried information.
    None,
}

impl PowerSignal {
    /// The name in the results.
    pub fn as_str(self) -> &'static str {
        match self {
            PowerSignal::EscPower => "esc_power",
            PowerSignal::EscRpm => "esc_rpm",
            PowerSignal::ServoPwm => "servo_pwm",
            PowerSignal::None => "none",
        }
    }
}

impl From<Option<PowerSource>> for PowerSignal {
    fn from(s: Option<PowerSource>) -> PowerSignal {
        match s {
            Some(PowerSource::EscPower) => PowerSignal::EscPower,
            Some(PowerSource::EscRpm) => PowerSignal::EscRpm,
            Some(PowerSource::ServoPwm) => PowerSignal::ServoPwm,
            None => PowerSignal::None,
        }
    }
}

/// The results' names compare with text (`record.status == "ok"`).
impl PartialEq<&str> for Status {
    fn eq(&self, other: &&str) -> bool {
        match self {
            Status::Ok => *other == "ok",
            Status::Aborted(r) => other.strip_prefix("aborted: ") == Some(r.as_str()),
        }
    }
}

/// The enums written by name in the results: shown and compared by it.
macro_rules! by_name {
    ($($t:ty),*) => {$(
        impl PartialEq<&str> for $t {
            fn eq(&self, other: &&str) -> bool {
                self.as_str() == *other
            }
        }
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    )*};
}
by_name!(PowerSignal, SpeedModel, DirectionMethod, TurnMode);

/// The paper's numbers in a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperSummary {
    /// Eq. 12, m/s.
    pub speed_mps: Option<f64>,
    /// Eq. 14 as written, degrees.
    pub from_deg: Option<f64>,
    /// Circular mean of the same theta_i.
    pub from_deg_circular: Option<f64>,
}

/// One line of the results file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// When the point ended, UTC, RFC 3339.
    pub time_utc: String,
    /// Latitude of the point, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_m_msl: f64,
    /// Static pressure over the point's steps, Pa (the barometer's mean;
    /// absent where no step had a plausible pressure).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pressure_pa: Option<f64>,
    /// Height above take-off, m.
    pub alt_m_rel: f64,
    /// Wind speed, m/s (None when the point could not be estimated).
    pub speed_mps: Option<f64>,
    /// Where the wind comes from, degrees clockwise from north.
    pub from_deg: Option<f64>,
    /// Air motion north, m/s.
    pub wind_n_mps: Option<f64>,
    /// Air motion east, m/s.
    pub wind_e_mps: Option<f64>,
    /// Spread of per-step speeds, m/s.
    pub speed_sd_mps: Option<f64>,
    /// Circular spread of per-step directions, degrees.
    pub from_sd_deg: Option<f64>,
    /// Standard error of the speed, m/s.
    pub speed_se_mps: Option<f64>,
    /// Standard error of the direction, degrees.
    pub from_se_deg: Option<f64>,
    /// Speed model used.
    pub speed_model: SpeedModel,
    /// Direction method used (after any fallback).
    pub direction_method: DirectionMethod,
    /// Why the configured direction method was not used.
    #[serde(default)]
    pub direction_fallback: Option<String>,
    /// The power signal used ("esc_power", "esc_rpm", "servo_pwm" or "none").
    pub power_signal: PowerSignal,
    /// Why the configured power signal was not used.
    #[serde(default)]
    pub power_fallback: Option<String>,
    /// Per-step results.
    pub steps: Vec<StepResult>,
    /// Per collected step, the measured mean heading minus the commanded
    /// one, degrees (the autopilot's steady offset; null without attitude;
    /// left out where the target is not known, as in a replayed log).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub heading_offsets_deg: Vec<Option<f64>>,
    /// Steps planned for the turn.
    pub steps_planned: usize,
    /// Vehicle-clock duration of the point, s.
    pub duration_s: f64,
    /// Vehicle clock (time since its boot) at the end of the point, s.
    #[serde(default)]
    pub vehicle_time_s: f64,
    /// The paper's formulas on the same samples.
    pub paper: PaperSummary,
    /// Other direction methods on the same samples, degrees.
    #[serde(default)]
    pub by_method: Option<serde_json::Value>,
    /// Telemetry messages rejected during the point.
    pub rejected_messages: u32,
    /// "ok" or "aborted: reason".
    pub status: Status,
    /// Index of the point in a profile.
    pub point_index: usize,
    /// The per-step samples file beside the results (estimate format).
    #[serde(default)]
    pub samples_file: Option<String>,
    /// Horizontal variance of the wind vector, m^2/s^2 (for WIND_COV).
    pub var_horiz: Option<f64>,
    /// The heading's 1-sigma folded into from_sd_deg, from_se_deg and
    /// var_horiz, degrees (a heading error is common to every step, so it
    /// does not average out over the turn).
    #[serde(default)]
    pub heading_sd_deg: Option<f64>,
    /// Where it came from: "ekf" (the autopilot's yaw variance) or "prior"
    /// (`heading_prior_sd_deg`), with "+correction" when the airframe's
    /// heading correction's own sd is folded in (and "+gyro" for the
    /// gyros' account since); "gnss" for a GNSS heading's accuracy.
    #[serde(default)]
    pub heading_sd_source: Option<String>,
    /// Where the headings came from: "autopilot" (its heading, with the
    /// airframe's compass correction) or "gnss" (a dual-antenna receiver's).
    #[serde(default = "autopilot_heading")]
    pub heading_source: HeadingSource,
    /// Why the configured heading source was not used (e.g. "GNSS heading
    /// on 5 of 16 steps").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_fallback: Option<String>,
    /// Per step, the autopilot's heading minus the GNSS heading, degrees
    /// (null where the step had no GNSS heading); left out without any.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gnss_heading_offsets_deg: Vec<Option<f64>>,
    /// Their mean: the autopilot's compass error over the turn, degrees,
    /// with its standard error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compass_error_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compass_error_se_deg: Option<f64>,
    /// The compass error exceeds twice the two headings' combined
    /// uncertainty: the autopilot's compass is off (the daemon says so in
    /// a STATUSTEXT, since the pilot navigates by it too).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub compass_off: bool,
    /// The airframe's compass correction added to every heading (true
    /// minus reported, deg), when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_correction_deg: Option<f64>,
    /// How far the autopilot's heading had moved against its gyros since
    /// the correction was fitted (in this run), deg, mean over the steps:
    /// taken out of every heading before the correction was added.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_drift_deg: Option<f64>,
    /// Worst heading test ratio the autopilot reported during the turn
    /// (< 0.5 good, >= 0.8 bad).
    #[serde(default)]
    pub heading_test_ratio: Option<f64>,
    /// The harmonic order of the frame's windage that this turn's step
    /// count lands in its mean (e.g. 4 for a 4-step turn on a quad), if any.
    #[serde(default)]
    pub aliased_order: Option<usize>,
    /// The autopilot's own wind estimate averaged over the same turn, m/s
    /// (replayed logs that carry one: ArduPilot's XKF2 VWN/VWE or WIND,
    /// PX4's wind topic or WIND_COV), to set beside windhover's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub autopilot_wind_speed_mps: Option<f64>,
    /// Where that wind comes from, degrees clockwise from north.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub autopilot_wind_from_deg: Option<f64>,
    /// How the turn was flown: "steps" (stop at each heading) or
    /// "continuous" (heading bins of a constant-rate turn).
    #[serde(default = "steps_mode")]
    pub turn_mode: TurnMode,
    /// What the link to the autopilot carried during the point (the
    /// daemon's; none in a replayed log).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkSummary>,
}

/// What the link carried over a stretch (a point).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, Default)]
pub struct LinkSummary {
    /// Frames from the autopilot lost, percent of those it sent (from the
    /// gaps in its sequence numbers).
    pub loss_pct: f64,
    /// Frames received from the autopilot.
    pub received: u64,
    /// Frames it sent that did not arrive.
    pub lost: u64,
    /// Each requested stream's received rate, Hz, by message name.
    pub streams_hz: std::collections::BTreeMap<String, f64>,
    /// Commands taken as accepted because the vehicle did what they asked
    /// while their COMMAND_ACK was not heard.
    #[serde(default)]
    pub inferred_acks: u64,
    /// Each requested stream's rate as asked at the end of the stretch, Hz
    /// (lower than the daemon's default where the link's budget or its
    /// loss lowered it).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub asked_hz: std::collections::BTreeMap<String, f64>,
    /// Steps whose attitude samples came at under half the rate asked:
    /// each dwelt longer to collect them; their fewer samples widen the
    /// step's own scatter, which the point's standard errors carry.
    #[serde(default)]
    pub thinned_steps: u64,
    /// What a telemetry radio on the link said (RADIO_STATUS), where one
    /// reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radio: Option<RadioSummary>,
    /// The autopilot's own count of what it lost from its links, percent
    /// (SYS_STATUS drop_rate_comm), where it fills it in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub autopilot_drop_pct: Option<f64>,
}

/// A telemetry radio's view of the link over a stretch (RADIO_STATUS).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, Default)]
pub struct RadioSummary {
    /// Packets the radio received with errors (its uplink losses).
    pub rx_errors: u64,
    /// Packets its error correction repaired.
    pub fixed: u64,
    /// The lowest free share of its transmit buffer, percent: a full
    /// buffer means the streams exceed what the radio can send.
    pub txbuf_min_pct: u8,
    /// Its signal strength, local and remote (the radio's units).
    pub rssi: u8,
    pub remote_rssi: u8,
}

fn autopilot_heading() -> HeadingSource {
    HeadingSource::Autopilot
}

fn steps_mode() -> TurnMode {
    TurnMode::Steps
}

const FALLBACK_ORDER: [PowerSource; 3] = [PowerSource::EscPower, PowerSource::EscRpm, PowerSource::ServoPwm];

fn values(step: &CollectedStep, s: PowerSource) -> &[f64] {
    match s {
        PowerSource::EscPower => &step.esc_power_w,
        PowerSource::EscRpm => &step.esc_rpm,
        PowerSource::ServoPwm => &step.servo_pwm,
    }
}

/// Does a signal carry information? It must be present on at least half
/// the steps, differ between motors, and change from step to step: ESC
/// current that is constant or identical across motors (ArduPilot's own
/// simulator fakes it so) does not.
pub fn informative(steps: &[CollectedStep], motors: usize, s: PowerSource) -> Result<(), String> {
    let rows: Vec<&[f64]> = steps
        .iter()
        .map(|st| values(st, s))
        .filter(|v| v.len() == motors && v.iter().all(|x| x.is_finite()))
        .collect();
    if rows.len() * 2 < steps.len() || rows.is_empty() {
        return Err(format!(
            "{} missing on {} of {} steps",
            s.as_str(),
            steps.len() - rows.len(),
            steps.len()
        ));
    }
    let differs = rows
        .iter()
        .filter(|r| {
            let max = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let min = r.iter().copied().fold(f64::INFINITY, f64::min);
            let mean = r.iter().sum::<f64>() / r.len() as f64;
            max - min > 1e-4 * mean.abs().max(1e-9)
        })
        .count();
    if differs * 2 < rows.len() {
        return Err(format!("{} identical across motors", s.as_str()));
    }
    let first = rows[0];
    if rows.iter().all(|r| r == &first) {
        return Err(format!("{} constant over the turn", s.as_str()));
    }
    Ok(())
}

/// Pick the power signal: the airframe's, else the next informative one in
/// the order esc_power, esc_rpm, servo_pwm; None means tilt only.
pub fn choose_power(airframe: &Airframe, steps: &[CollectedStep]) -> (Option<PowerSource>, Option<String>) {
    let start = FALLBACK_ORDER
        .iter()
        .position(|s| *s == airframe.power_source)
        .unwrap_or(0);
    let mut reasons = Vec::new();
    for s in &FALLBACK_ORDER[start..] {
        match informative(steps, airframe.motors.len(), *s) {
            Ok(()) => {
                let why = (!reasons.is_empty()).then(|| reasons.join("; "));
                return (Some(*s), why);
            }
            Err(e) => reasons.push(e),
        }
    }
    (None, Some(reasons.join("; ")))
}

/// The step samples with the chosen power signal filled in.
pub fn samples_with_power(
    steps: &[CollectedStep],
    source: Option<PowerSource>,
    motors: usize,
) -> Vec<StepSample> {
    steps
        .iter()
        .map(|st| {
            let mut s = st.sample.clone();
            s.power = match source {
                Some(src) => values(st, src).to_vec(),
                None => vec![f64::NAN; motors],
            };
            s
        })
        .collect()
}

/// A compass correction fitted earlier in this run (the point's
/// `heading_anchor`) holds for the autopilot's heading as it was then; refer
/// every step's heading back to that moment through the gyros, taking out
/// how far the autopilot's heading has moved against them since. Returns
/// the mean shift taken out and the root-mean-square of the gyros' own
/// error over the steps, deg; None (headings untouched) without an anchor,
/// or when any step with a heading was not tracked in the anchor's epoch.
fn refer_headings(point: &PointData, samples: &mut [StepSample]) -> Option<(f64, f64)> {
    let anchor = point.heading_anchor?;
    let mut shifts = Vec::with_capacity(point.steps.len());
    for st in &point.steps {
        shifts.push(if st.sample.heading_deg.is_finite() {
            Some(st.yaw_drift?.since(&anchor)?)
        } else {
            None
        });
    }
    let mut sum = (0.0, 0.0, 0u32);
    for (s, shift) in samples.iter_mut().zip(shifts) {
        if let Some((moved, sd)) = shift {
            s.heading_deg = wrap_360(s.heading_deg - moved);
            sum = (sum.0 + moved, sum.1 + sd * sd, sum.2 + 1);
        }
    }
    (sum.2 > 0).then(|| {
        let k = f64::from(sum.2);
        (sum.0 / k, (sum.1 / k).sqrt())
    })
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

/// A point takes its headings from the GNSS receiver when at least this
/// share of its steps with attitude have a healthy GNSS heading.
pub const GNSS_MIN_SHARE: f64 = 0.5;

/// A GNSS heading's 1-sigma where the receiver sends no accuracy (ArduPilot
/// leaves `hdg_acc` at 0), deg: a moving-baseline pair on a baseline of
/// half a metre to a metre (u-blox F9P: about 0.4 deg at 1 m), with room
/// for the antennas' mounting.
pub const GNSS_DEFAULT_SD_DEG: f64 = 1.0;

/// A receiver reporting a heading accuracy worse than this, deg, is not
/// healthy: the point does not take that step's GNSS heading.
pub const GNSS_MAX_ACC_DEG: f64 = 5.0;

/// Where a point's headings came from, and what the GNSS heading said of
/// the autopilot's.
#[derive(Debug, Clone, PartialEq)]
struct HeadingChoice {
    /// What the headings are.
    used: HeadingSource,
    /// Why the configured source was not used.
    fallback: Option<String>,
    /// Per step, the autopilot's heading minus the GNSS heading, deg
    /// (None: no healthy GNSS heading in that step); empty without any.
    offsets: Vec<Option<f64>>,
    /// Their mean and its standard error, deg: the autopilot's compass
    /// error over the turn.
    compass_error: Option<(f64, f64)>,
    /// The GNSS heading's 1-sigma, deg (with the compass error's standard
    /// error where steps without a GNSS heading were filled from the
    /// autopilot's).
    sd_deg: f64,
    /// The two headings disagree by more than twice their combined
    /// uncertainty.
    compass_off: bool,
}

/// A step's GNSS heading, if it is healthy: present, and with an accuracy
/// (where the receiver gives one) within [`GNSS_MAX_ACC_DEG`].
fn healthy_gnss(step: &CollectedStep) -> Option<(f64, Option<f64>)> {
    let g = step.gnss_heading?;
    let ok = g.heading_deg.is_finite() && g.accuracy_deg.is_none_or(|a| a <= GNSS_MAX_ACC_DEG);
    ok.then_some((g.heading_deg, g.accuracy_deg))
}

/// Compare the steps' headings with their GNSS headings, and choose the
/// point's heading source. With the GNSS heading chosen, every step's
/// heading is its GNSS heading; a step without one takes the autopilot's
/// less the compass error the other steps measured.
fn choose_heading(
    airframe: &Airframe,
    steps: &[CollectedStep],
    autopilot_sd_deg: f64,
    samples: &mut [StepSample],
) -> HeadingChoice {
    let with_attitude = steps.iter().filter(|s| s.sample.heading_deg.is_finite()).count();
    let gnss: Vec<Option<(f64, Option<f64>)>> = steps.iter().map(healthy_gnss).collect();
    let offsets: Vec<Option<f64>> = steps
        .iter()
        .zip(&gnss)
        .map(|(st, g)| {
            let (h, _) = (*g)?;
            st.sample
                .heading_deg
                .is_finite()
                .then(|| wrap_180(st.sample.heading_deg - h))
        })
        .collect();
    let diffs: Vec<f64> = offsets.iter().flatten().copied().collect();
    let compass_error = (!diffs.is_empty()).then(|| {
        let n = diffs.len() as f64;
        let mean = diffs.iter().sum::<f64>() / n;
        let sd = if diffs.len() > 1 {
            (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        (mean, sd / n.sqrt())
    });
    let have = gnss.iter().flatten().count();
    let enough = with_attitude > 0 && have as f64 >= GNSS_MIN_SHARE * with_attitude as f64;
    let why_not = || {
        if have == 0 {
            "no GNSS heading".to_string()
        } else {
            format!("GNSS heading on {have} of {with_attitude} steps")
        }
    };
    let (used, fallback) = match airframe.heading_source {
        HeadingSource::Autopilot => (HeadingSource::Autopilot, None),
        HeadingSource::Gnss if enough => (HeadingSource::Gnss, None),
        HeadingSource::Gnss => (HeadingSource::Autopilot, Some(why_not())),
        HeadingSource::Auto if enough => (HeadingSource::Gnss, None),
        // Some GNSS headings, too few: say why they were not used.
        HeadingSource::Auto if have > 0 => (HeadingSource::Autopilot, Some(why_not())),
        HeadingSource::Auto => (HeadingSource::Autopilot, None),
    };
    let acc: Vec<f64> = gnss
        .iter()
        .flatten()
        .map(|(_, a)| a.unwrap_or(GNSS_DEFAULT_SD_DEG))
        .collect();
    // The receiver's error is taken as common to the turn (a mounting or
    // multipath bias does not average out over the steps).
    let gnss_sd = (acc.iter().map(|a| a * a).sum::<f64>() / acc.len().max(1) as f64).sqrt();
    // The autopilot's heading sd (its EKF's, or the prior) against the
    // receiver's: beyond twice both, and beyond the scatter of the
    // difference, the compass is off.
    let compass_off = compass_error.is_some_and(|(mean, se)| {
        let combined = autopilot_sd_deg.max(0.0).hypot(gnss_sd).hypot(se);
        mean.abs() > 2.0 * combined
    });
    let mut sd_deg = 0.0;
    if used == HeadingSource::Gnss {
        sd_deg = gnss_sd;
        let (err, err_se) = compass_error.unwrap_or((0.0, 0.0));
        let mut filled = false;
        for ((s, st), g) in samples.iter_mut().zip(steps).zip(&gnss) {
            match g {
                Some((h, _)) => s.heading_deg = *h,
                None if st.sample.heading_deg.is_finite() => {
                    s.heading_deg = wrap_360(st.sample.heading_deg - err);
                    filled = true;
                }
                None => {}
            }
        }
        if filled {
            sd_deg = sd_deg.hypot(err_se);
        }
    }
    HeadingChoice {
        used,
        fallback,
        offsets: if diffs.is_empty() { Vec::new() } else { offsets },
        compass_error,
        sd_deg,
        compass_off,
    }
}

/// Evaluate a point. `time_utc` is supplied by the caller (this module reads no clock).
pub fn evaluate(
    airframe: &Airframe,
    point: &PointData,
    opts: Options,
    time_utc: String,
) -> (Record, Vec<StepSample>) {
    let (source, power_fallback) = choose_power(airframe, &point.steps);
    let mut samples = samples_with_power(&point.steps, source, airframe.motors.len());
    let autopilot_sd = if point.heading_sd_deg.is_finite() {
        point.heading_sd_deg.max(0.0)
    } else {
        0.0
    };
    let heading = choose_heading(airframe, &point.steps, autopilot_sd, &mut samples);
    let gnss = heading.used == HeadingSource::Gnss;
    // A GNSS heading needs no compass correction, nor the gyros' account
    // of how the compass moved since it was fitted.
    let referred = if gnss {
        None
    } else {
        refer_headings(point, &mut samples)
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
    let mut status = match &point.status {
        PointStatus::Complete => Status::Ok,
        PointStatus::Aborted(r) => Status::Aborted(r.clone()),
    };
    if let (Err(e), PointStatus::Complete) = (&est, &point.status) {
        status = Status::Aborted(format!("cannot estimate: {e}"));
    }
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
        var_horiz: e.map(|e| {
            Estimate {
                from_se_deg: e.from_se_deg.hypot(h_sd),
                ..e.clone()
            }
            .horizontal_variance()
        }),
        heading_sd_deg: Some(h_sd),
        heading_sd_source: Some(match (gnss, corrected, referred.is_some()) {
            (true, _, _) => "gnss".to_string(),
            (false, true, true) => format!("{}+correction+gyro", point.heading_sd_source),
            (false, true, false) => format!("{}+correction", point.heading_sd_source),
            _ => point.heading_sd_source.to_string(),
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
    };
    (record, samples)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_enums_are_written_as_the_results_always_were() {
        let cases: [(String, &str); 9] = [
            (serde_json::to_string(&Status::Ok).unwrap(), "\"ok\""),
            (
                serde_json::to_string(&Status::Aborted("tilt 31 deg > max_tilt_deg".into())).unwrap(),
                "\"aborted: tilt 31 deg > max_tilt_deg\"",
            ),
            (
                serde_json::to_string(&PowerSignal::EscPower).unwrap(),
                "\"esc_power\"",
            ),
            (serde_json::to_string(&PowerSignal::None).unwrap(), "\"none\""),
            (serde_json::to_string(&SpeedModel::Drag).unwrap(), "\"drag\""),
            (
                serde_json::to_string(&DirectionMethod::PowerVector).unwrap(),
                "\"power_vector\"",
            ),
            (
                serde_json::to_string(&TurnMode::Continuous).unwrap(),
                "\"continuous\"",
            ),
            (Status::Aborted("x: y".into()).to_string(), "aborted: x: y"),
            (
                PowerSignal::from(Some(PowerSource::ServoPwm)).to_string(),
                "servo_pwm",
            ),
        ];
        for (got, want) in cases {
            assert_eq!(got, want);
        }
        for text in [
            "ok",
            "aborted: mode changed to LOITER: pilot has control",
            "aborted: ",
        ] {
            let s: Status = serde_json::from_str(&format!("\"{text}\"")).unwrap();
            assert_eq!(s.to_string(), text);
            assert!(s == text);
        }
        assert!(serde_json::from_str::<Status>("\"fine\"").is_err());
        assert!(serde_json::from_str::<PowerSignal>("\"esc_amps\"").is_err());
        assert_eq!(Status::Aborted("why".into()).reason(), Some("why"));
        assert!(Status::Ok.is_ok() && Status::Ok != "aborted: ok");
    }
}
