//! How a point or a pattern ended: `Status`, written `"ok"` or
//! `"aborted: <reason>"` in the results, and why it stopped early, one `AbortReason`
//! variant per rule the manoeuvre enforces, so code and tests match the
//! cause; its `Display` is the text the status texts and results carry. A
//! reason read back from a log or a results file is kept as its text
//! (`Logged`); two reasons are equal when they say the same thing.

use std::fmt;

/// How a point or a pattern ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Flown to the end (and, for a record, estimated).
    Ok,
    /// Stopped early, or not estimated: why.
    Aborted(AbortReason),
}

impl Status {
    /// Flown to the end.
    pub fn is_ok(&self) -> bool {
        matches!(self, Status::Ok)
    }

    /// Why it was aborted.
    pub fn reason(&self) -> Option<&AbortReason> {
        match self {
            Status::Ok => None,
            Status::Aborted(r) => Some(r),
        }
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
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
            .map(|r| Status::Aborted(AbortReason::Logged(r.to_string())))
            .ok_or_else(|| format!("status {s:?} is neither \"ok\" nor \"aborted: ...\""))
    }
}

crate::serde_as_text!(Status);

/// Why a job was aborted.
#[derive(Debug, Clone)]
pub enum AbortReason {
    /// The daemon is shutting down.
    Shutdown,
    /// The operator called the job off (the RC switch moved back).
    Cancelled(String),
    /// No message from the autopilot for the link timeout.
    LinkLost,
    /// The named telemetry stopped while the link was up.
    Stale(String),
    /// The vehicle disarmed.
    Disarmed,
    /// Roll or pitch beyond `max_tilt_deg`, degrees.
    Tilt(f64),
    /// Height above take-off outside `min_alt_m..max_alt_m`, m.
    HeightOutside(f64),
    /// Beyond `abort_drift_m` of the point, m.
    Drifted(f64),
    /// Beyond `max_drift_m` for a step's timeout.
    DriftedTooLong {
        /// How far, m.
        drift_m: f64,
        /// For how long, s.
        secs: f64,
    },
    /// Battery below `min_battery_pct`, percent.
    Battery(f64),
    /// A mode the daemon did not ask for: the pilot (or a failsafe, or a
    /// ground station) has control. The mode's name.
    PilotTookOver(String),
    /// The mode asked for never showed in HEARTBEAT.
    ModeNotSeen,
    /// A profile height not reached in `climb_timeout_s`, m.
    HeightNotReached(f64),
    /// A continuous turn never reached a steady rate.
    SpinNeverSteady {
        /// The rate asked, deg/s.
        rate_dps: f64,
        /// Heading swept at a steady rate, degrees.
        swept_deg: f64,
    },
    /// A step's heading stayed beyond `heading_bound_deg`.
    HeadingNotReached {
        /// The step's heading, degrees.
        target_deg: f64,
        /// How far off it was, degrees.
        off_deg: f64,
    },
    /// A step's heading never stood still within `heading_tolerance_deg`.
    HeadingNeverSteady {
        /// The step's heading, degrees.
        target_deg: f64,
        /// The tolerance, degrees.
        tolerance_deg: f64,
        /// How far off it was, degrees.
        off_deg: f64,
    },
    /// A command went unanswered.
    NoAnswer {
        /// The command, as the status texts name it.
        command: String,
        /// Sends made.
        attempts: u32,
    },
    /// A command was refused every time.
    Refused {
        /// The command, as the status texts name it.
        command: String,
        /// The autopilot's answer ("denied", "failed", ...).
        why: String,
        /// Sends made.
        attempts: u32,
    },
    /// No position to centre the self-calibration pattern on.
    NoPatternCentre,
    /// A pattern leg had too little attitude or position to average (the
    /// leg's number, from 1).
    LegTooThin(usize),
    /// Farther from the pattern's start than `max_radius_m`, m.
    BeyondRadius(f64),
    /// Would stop farther out than `max_radius_m`, m.
    WouldStopBeyondRadius(f64),
    /// Ground speed beyond `max_ground_speed_mps`, m/s.
    GroundSpeed(f64),
    /// Height off the pattern's by more than `max_height_error_m`, m.
    HeightError(f64),
    /// The estimator could not give a wind from the steps collected.
    NotEstimated(String),
    /// A replayed log does not hold the whole point: what is missing.
    Incomplete(String),
    /// A reason read back as text, from a log or a results file.
    Logged(String),
}

impl fmt::Display for AbortReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use AbortReason::*;
        match self {
            Shutdown => f.write_str("daemon shutting down"),
            Cancelled(why) => f.write_str(why),
            LinkLost => f.write_str("link to the autopilot lost"),
            Stale(what) => write!(f, "{what} stale"),
            Disarmed => f.write_str("vehicle disarmed"),
            Tilt(deg) => write!(f, "tilt {deg:.0} deg > max_tilt_deg"),
            HeightOutside(m) => write!(f, "height {m:.1} m outside limits"),
            Drifted(m) => write!(f, "drifted {m:.1} m > abort_drift_m"),
            DriftedTooLong { drift_m, secs } => {
                write!(f, "drifted {drift_m:.1} m > max_drift_m for {secs:.0} s")
            }
            Battery(pct) => write!(f, "battery {pct:.0}% < min_battery_pct"),
            PilotTookOver(mode) => write!(f, "mode changed to {mode}: pilot has control"),
            ModeNotSeen => f.write_str("mode change not seen in HEARTBEAT"),
            HeightNotReached(m) => write!(f, "height {m:.0} m not reached"),
            SpinNeverSteady { rate_dps, swept_deg } => {
                write!(f, "turn never steady at {rate_dps:.0} deg/s ({swept_deg:.0} deg swept)")
            }
            HeadingNotReached { target_deg, off_deg } => write!(
                f,
                "heading {target_deg:.1} not reached (off by {off_deg:+.1} deg > heading_bound_deg)"
            ),
            HeadingNeverSteady {
                target_deg,
                tolerance_deg,
                off_deg,
            } => write!(
                f,
                "heading {target_deg:.1} never steady within {tolerance_deg:.1} deg (off by {off_deg:+.1} deg)"
            ),
            NoAnswer { command, attempts } => write!(f, "no answer to {command} after {attempts} attempts"),
            Refused {
                command,
                why,
                attempts,
            } => write!(f, "{command} {why} after {attempts} attempts"),
            NoPatternCentre => f.write_str("no position to centre the pattern on"),
            LegTooThin(leg) => write!(f, "pattern leg {leg}: too little attitude or position to average"),
            BeyondRadius(m) => write!(f, "{m:.0} m from the start > max_radius_m"),
            WouldStopBeyondRadius(m) => write!(f, "would stop {m:.0} m out > max_radius_m"),
            GroundSpeed(v) => write!(f, "ground speed {v:.1} m/s > max_ground_speed_mps"),
            HeightError(m) => write!(f, "height off by {m:+.1} m > max_height_error_m"),
            NotEstimated(why) => write!(f, "cannot estimate: {why}"),
            Incomplete(what) | Logged(what) => f.write_str(what),
        }
    }
}

/// Equal when they say the same: a reason the daemon found and the same
/// reason read back from its log are one reason.
impl PartialEq for AbortReason {
    fn eq(&self, other: &AbortReason) -> bool {
        self.to_string() == other.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::AbortReason;

    #[test]
    fn a_reason_reads_as_the_status_texts_write_it_and_equals_its_logged_text() {
        let r = AbortReason::HeadingNotReached {
            target_deg: 90.0,
            off_deg: 20.0,
        };
        assert_eq!(
            r.to_string(),
            "heading 90.0 not reached (off by +20.0 deg > heading_bound_deg)"
        );
        assert_eq!(r, AbortReason::Logged(r.to_string()));
        assert_ne!(r, AbortReason::Tilt(31.0));
        assert_eq!(AbortReason::Tilt(31.4).to_string(), "tilt 31 deg > max_tilt_deg");
    }
}
