//! What the manoeuvre tells its driver and what starts it: the events it
//! queues (status texts, finished points and patterns), the triggers, the
//! reasons a trigger is refused, and the finished point handed to the
//! estimator.

use crate::heading_sd::HeadingSd;
use crate::pattern::PatternData;
use crate::status::Status;
use crate::steps::CollectedStep;
use crate::turbulence::Series;
use crate::yaw_track::YawDrift;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Progress.
    Info,
    /// Something went wrong but the vehicle is safe.
    Warning,
}

/// A finished (or aborted) point, ready for the estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct PointData {
    /// How it ended.
    pub status: Status,
    /// Steps collected, in order.
    pub steps: Vec<CollectedStep>,
    /// Steps planned.
    pub steps_planned: usize,
    /// Vehicle time at start and end, ms.
    pub started_ms: u64,
    /// Vehicle time at the end, ms.
    pub ended_ms: u64,
    /// Where: the anchor latitude, degrees.
    pub lat_deg: f64,
    /// Anchor longitude, degrees.
    pub lon_deg: f64,
    /// Mean altitude above mean sea level during the point, m.
    pub alt_msl_m: f64,
    /// Mean height above take-off, m.
    pub alt_rel_m: f64,
    /// Index in a profile (0 for a single point).
    pub index: usize,
    /// Messages rejected (non-finite or out of range) during the point.
    pub rejected_messages: u32,
    /// The heading's 1-sigma used for the point, degrees: the EKF's own
    /// (mean over the turn) where the autopilot reports it, else
    /// `heading_prior_sd_deg`.
    pub heading_sd_deg: f64,
    /// Where `heading_sd_deg` came from: "ekf" or "prior".
    pub heading_sd_source: HeadingSd,
    /// The worst heading test ratio the autopilot reported during the turn.
    pub heading_test_ratio: Option<f64>,
    /// Flown as a continuous turn (its steps are heading bins).
    pub continuous: bool,
    /// The heading tracker's state when the airframe's compass correction
    /// was fitted, if that was in this run ([`super::Manoeuvre::set_heading_anchor`]):
    /// the point's evaluation takes out how far the autopilot's heading has
    /// moved against its gyros since (`yaw_track`).
    pub heading_anchor: Option<YawDrift>,
    /// The turn's raw attitude and velocity reports, from its first
    /// command to its end: the wind's time series and its turbulence.
    pub series: Series,
}

/// Events for the driver.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A STATUSTEXT to send (and log).
    Status(Severity, String),
    /// A point ended.
    Point(Box<PointData>),
    /// A self-calibration pattern ended.
    Pattern(Box<PatternData>),
    /// The job (one point or a whole profile) is over; the daemon is idle.
    Finished,
}

/// What started a job.
#[derive(Debug, Clone, PartialEq)]
pub enum Trigger {
    /// One point here.
    Measure,
    /// Climb to each height above take-off in turn and measure there.
    Profile(Vec<f64>),
    /// Fly the self-calibration pattern around the current position.
    SelfCalibrate,
}

/// Why a trigger was not taken; maps to COMMAND_ACK.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// Busy or not ready yet: try later (MAV_RESULT_TEMPORARILY_REJECTED).
    #[error("{0}")]
    Temporarily(String),
    /// Not allowed in this state (MAV_RESULT_DENIED).
    #[error("{0}")]
    Denied(String),
}

/// The speed's standard error (m/s) the bins of a continuous turn would
/// give as they stand, or None when they give no estimate. The daemon
/// supplies it (the estimator on its airframe), so the core needs neither.
pub struct PrecisionCheck(pub Box<PrecisionFn>);

/// What a [`PrecisionCheck`] holds.
pub type PrecisionFn = dyn Fn(&[CollectedStep]) -> Option<f64> + Send;

impl std::fmt::Debug for PrecisionCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PrecisionCheck")
    }
}
