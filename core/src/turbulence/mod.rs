//! The wind's time series during a point and its turbulence statistics:
//! the air's force on the vehicle at every accelerometer report (or,
//! without them, every attitude report's force balance with the
//! acceleration differentiated from the velocity), inverted through the
//! calibrated drag with its heading harmonics and side force, the force
//! fixed in the body frame taken out; then the along- and
//! cross-wind variances, turbulence intensity, TKE and the eddy dissipation
//! rate from the second-order structure function under Taylor's
//! hypothesis, each with its standard error and the band it covers.
//!
//! Why the accelerometers and no Kalman filter: their body-frame specific
//! force is the air's force at that instant (the thrust acts along the
//! body's z axis alone), so neither the attitude and position loops' lag
//! nor the vehicle's acceleration needs a model. Their bias is taken out
//! against the tilt over the turn, their white noise measured from
//! successive samples. The differentiated velocity, the fallback, leaves a
//! residual correlated over seconds, several times a light turbulence's
//! variance (the turbulence bench, docs/src/validation.md).
//!
//! What limits it (the same bench): in light air, the accelerometers'
//! noise and what the calibration still misses of the windage, a wind
//! error that goes with the heading, which one turn's statistics cannot
//! tell from the air's own variance at the turn's period (its floor
//! table: a few hundredths of (m/s)^2).
//!
//! This file holds the telemetry's and the series' types; `series` builds
//! the wind series, `stats` its statistics.

/// One attitude report during a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeAt {
    /// Vehicle time, s.
    pub t_s: f64,
    /// Roll, degrees.
    pub roll_deg: f64,
    /// Pitch, degrees.
    pub pitch_deg: f64,
    /// Heading, degrees clockwise from north (as the autopilot reports it).
    pub heading_deg: f64,
}

/// One ground-velocity report during a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityAt {
    /// Vehicle time, s.
    pub t_s: f64,
    /// North, m/s.
    pub vn_mps: f64,
    /// East, m/s.
    pub ve_mps: f64,
}

/// One accelerometer report during a point (SCALED_IMU): the specific
/// force's body-frame horizontal components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecificForceAt {
    /// Vehicle time, s.
    pub t_s: f64,
    /// Along the body's x axis (forward), m/s^2.
    pub forward_mps2: f64,
    /// Along the body's y axis (right), m/s^2.
    pub right_mps2: f64,
}

/// The raw telemetry of a point, in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Attitude reports.
    pub attitude: Vec<AttitudeAt>,
    /// Ground-velocity reports.
    pub velocity: Vec<VelocityAt>,
    /// Accelerometer reports, where the autopilot sends them.
    pub specific_force: Vec<SpecificForceAt>,
}

pub use crate::samples::WindAt;

/// Where a wind series' drag comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DragFrom {
    /// The accelerometers' body-frame specific force: the air's force on
    /// the vehicle itself, the thrust (along the body's z axis) aside.
    Accelerometers,
    /// The tilt's horizontal thrust less the mass times the acceleration
    /// differentiated from the reported ground velocity.
    Velocity,
}

/// A point's wind series and what it is good for.
#[derive(Debug, Clone, PartialEq)]
pub struct WindSeries {
    /// The wind at each sample.
    pub wind: Vec<WindAt>,
    /// What the drag was read from.
    pub drag_from: DragFrom,
    /// The highest frequency the series is trusted to, Hz.
    pub top_hz: f64,
    /// What went round with the heading and was taken out of the series:
    /// the force fixed in the body frame, and whatever its caller takes
    /// out after ([`remove_heading_harmonics`]), added here.
    pub heading_part: HeadingPart,
}

/// What went round with the heading and was taken out of a wind series,
/// and where in the spectrum it took from. The air's own eddies fill any
/// pattern a little, and what came out with the pattern is put back into
/// the variances as its expectation (`turbulence`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HeadingPart {
    /// The horizontal TKE of what came out, (m/s)^2.
    pub removed: f64,
    /// The patterns taken out: each took about `bins` frequency bins'
    /// worth (1 / the series' span) of the series' spectrum at `hz`.
    pub patterns: Vec<Pattern>,
    /// The part of `removed` that the prior of what turns with the body
    /// cannot explain, (m/s)^2: the turbulence's, or a body-fixed force
    /// larger than the prior's; one point cannot tell which, so it widens
    /// the variances' standard errors and stays out of their values.
    pub unexplained: f64,
}

/// One pattern taken out of a series, where it sits in the spectrum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pattern {
    /// Its frequency in time, Hz.
    pub hz: f64,
    /// The share of one frequency bin of both components it takes: a sine
    /// and cosine pair fitted to each component takes one; a vector
    /// turning one way, half.
    pub bins: f64,
}

impl HeadingPart {
    /// Both parts together.
    pub fn and(mut self, other: HeadingPart) -> Self {
        self.removed += other.removed;
        self.unexplained += other.unexplained;
        self.patterns.extend(other.patterns);
        self
    }
}

/// Half the window of the central difference that gives the acceleration,
/// s. Its response sin(2 pi f h) / (2 pi f h) is 0.9 at f = 0.125 / h.
pub const ACCEL_HALF_WINDOW_S: f64 = 0.1;

/// The rate the series is resampled to for its statistics, Hz.
pub const GRID_HZ: f64 = 10.0;

mod series;
mod stats;
#[cfg(test)]
mod tests;

pub use series::*;
pub use stats::*;
