//! `[trigger]`: what starts a measurement (a ground station's command, an
//! RC switch, the mission, the daemon's own start) and the profile's
//! heights. This file owns the table's defaults, its checks (against
//! `[safety]` and `[control]` too) and the typed `TriggerConfig`.

use serde::Deserialize;

use super::Check;
use crate::manoeuvre::ManoeuvreConfig;

/// The ground station's usual system id, the one `allowed_systems` holds
/// unless told otherwise.
const GCS_SYSTEM_ID: u8 = 255;

/// `rc_high_us`, `rc_low_us` and `rc_debounce_s` when `rc_channel` is
/// given without them, us and s.
const RC_HIGH_US: u16 = 1700;
const RC_LOW_US: u16 = 1300;
const RC_DEBOUNCE_S: f64 = 0.3;

/// `[trigger]` as written. The RC thresholds stay unset when left out:
/// without `rc_channel` they are an error, with it they default to the
/// constants above.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct TriggerToml {
    on_start: bool,
    mavlink_command: bool,
    profile_alts_m: Vec<f64>,
    allowed_systems: Vec<u8>,
    rc_channel: Option<u8>,
    rc_high_us: Option<u16>,
    rc_low_us: Option<u16>,
    rc_debounce_s: Option<f64>,
    mission: Option<MissionToml>,
    start_timeout_s: f64,
}

impl Default for TriggerToml {
    fn default() -> Self {
        TriggerToml {
            on_start: false,
            mavlink_command: true,
            profile_alts_m: Vec::new(),
            allowed_systems: vec![GCS_SYSTEM_ID],
            rc_channel: None,
            rc_high_us: None,
            rc_low_us: None,
            rc_debounce_s: None,
            mission: None,
            start_timeout_s: 20.0,
        }
    }
}

/// `[trigger] mission = true` (every waypoint) or a list of item numbers.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum MissionToml {
    All(bool),
    Items(Vec<u16>),
}

/// Triggers.
#[derive(Debug, Clone, PartialEq)]
pub struct TriggerConfig {
    /// Measure once as soon as the preconditions hold.
    pub on_start: bool,
    /// Accept MAV_CMD_USER_1 from a GCS.
    pub mavlink_command: bool,
    /// Heights above take-off for a profile.
    pub profile_alts_m: Vec<f64>,
    /// Systems whose MAV_CMD_USER_1 we obey (besides the autopilot's own).
    pub allowed_systems: Vec<u8>,
    /// An RC switch that measures on its rising edge and calls the job
    /// off when moved back.
    pub rc: Option<RcTrigger>,
    /// Measure when the autopilot's mission reaches a waypoint.
    pub mission: Option<MissionTrigger>,
    /// `measure` and `self-calibrate` wait this long for their
    /// preconditions (the autopilot's streams, its position and attitude)
    /// before they give up and say what is missing, s.
    pub start_timeout_s: f64,
}

/// `[trigger] mission`.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionTrigger {
    /// Only these item numbers (as MISSION_ITEM_REACHED numbers them:
    /// ArduPilot's first item after home is 1, PX4's first is 0); None =
    /// every item reached.
    pub items: Option<Vec<u16>>,
}

/// `[trigger] rc_channel` and its thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RcTrigger {
    /// 1-based RC channel.
    pub channel: u8,
    /// At or above: the switch is up, us.
    pub high_us: u16,
    /// At or below: the switch is down, us.
    pub low_us: u16,
    /// A position must hold this long to count, s.
    pub debounce_s: f64,
}

const T: &str = "trigger";

/// `[trigger]` checked: the profile's heights within `[safety]`'s (when
/// those were read and in range), the RC switch, the wait for the
/// preconditions, and the mission, which needs `[control]` to take the
/// vehicle and give it back.
pub(super) fn check(
    c: &mut Check<'_>,
    t: TriggerToml,
    m: &ManoeuvreConfig,
    safety_ok: bool,
) -> TriggerConfig {
    if safety_ok && c.read(&[T]) {
        let s = &m.safety;
        let outside = |a: f64| !(a.is_finite() && a >= s.min_alt_m && a <= s.max_alt_m);
        if let Some(a) = t.profile_alts_m.iter().find(|a| outside(**a)) {
            c.at(
                T,
                &["profile_alts_m"],
                format!("profile height {a} m is outside min_alt_m..max_alt_m"),
            );
        }
    }
    let rc = rc(c, &t);
    let start_timeout_s = c.range(
        T,
        "start_timeout_s",
        t.start_timeout_s,
        TriggerToml::default().start_timeout_s,
        1.0..=600.0,
    );
    let mission = mission(c, t.mission);
    if mission.is_some() && c.read(&["control"]) && !(m.take_control && m.restore_mode) {
        c.at(
            T,
            &["mission"],
            "[trigger] mission needs [control] take_control = true (to leave AUTO / Mission for \
             the point) and restore_mode = true (to give the mission back)",
        );
    }
    TriggerConfig {
        on_start: t.on_start,
        mavlink_command: t.mavlink_command,
        profile_alts_m: t.profile_alts_m,
        allowed_systems: t.allowed_systems,
        rc,
        mission,
        start_timeout_s,
    }
}

/// The RC switch, when `rc_channel` names one; thresholds without it are
/// an error.
fn rc(c: &mut Check<'_>, t: &TriggerToml) -> Option<RcTrigger> {
    let Some(channel) = t.rc_channel else {
        if t.rc_high_us.is_some() || t.rc_low_us.is_some() || t.rc_debounce_s.is_some() {
            c.at(
                T,
                &["rc_high_us", "rc_low_us", "rc_debounce_s"],
                "RC thresholds without rc_channel",
            );
        }
        return None;
    };
    if !(1..=18).contains(&channel) {
        c.at(
            T,
            &["rc_channel"],
            format!("rc_channel = {channel}: need 1 to 18"),
        );
    }
    let (high, low) = (
        t.rc_high_us.unwrap_or(RC_HIGH_US),
        t.rc_low_us.unwrap_or(RC_LOW_US),
    );
    if !(800..=2200).contains(&high) || !(800..=2200).contains(&low) || low >= high {
        c.at(
            T,
            &["rc_high_us", "rc_low_us"],
            format!("rc_low_us = {low} and rc_high_us = {high}: need 800 <= low < high <= 2200"),
        );
    }
    let debounce = t.rc_debounce_s.unwrap_or(RC_DEBOUNCE_S);
    Some(RcTrigger {
        channel,
        high_us: high,
        low_us: low,
        debounce_s: c.range(T, "rc_debounce_s", debounce, RC_DEBOUNCE_S, 0.0..=5.0),
    })
}

/// `mission`: off, every item, or the items listed (not none).
fn mission(c: &mut Check<'_>, mission: Option<MissionToml>) -> Option<MissionTrigger> {
    match mission {
        None | Some(MissionToml::All(false)) => None,
        Some(MissionToml::All(true)) => Some(MissionTrigger { items: None }),
        Some(MissionToml::Items(v)) if v.is_empty() => {
            c.at(
                T,
                &["mission"],
                "mission = []: list item numbers, or say true for every waypoint",
            );
            None
        }
        Some(MissionToml::Items(v)) => Some(MissionTrigger { items: Some(v) }),
    }
}
