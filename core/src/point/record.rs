//! The results record: one line per point. It carries how the point ended,
//! the power signal it used and what the link carried, its enums written by
//! the names the results file has always used.

use serde::{Deserialize, Serialize};

use crate::airframe::{DirectionMethod, HeadingSource, PowerSource, SpeedModel};
use crate::estimator::StepResult;
use crate::manoeuvre::TurnMode;

pub use crate::heading_sd::{HeadingSd, HeadingSdSource};
pub use crate::status::Status;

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

/// The enums written by name in the results: shown by it.
macro_rules! by_name {
    ($($t:ty),*) => {$(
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
    /// The wind's time series over the turn, relative to the results file
    /// (`t_s,wind_north_mps,wind_east_mps`), where one was written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_file: Option<String>,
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
    pub heading_sd_source: Option<HeadingSdSource>,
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
    /// The turbulence of the wind's time series over the turn
    /// (`turbulence`), where the point gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turbulence: Option<crate::turbulence::Turbulence>,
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
