//! windhover's measurement core: typed telemetry samples in (`input`), the
//! manoeuvre's commands and a point's wind estimate out. It does no I/O on
//! the link and reads no clock: time is the vehicle's, passed in by the
//! caller (`handle_*(now, ..)` in, `poll_*()` out). It knows neither MAVLink
//! nor tokio; the daemon's adapters (`windhover::telemetry`,
//! `windhover::outbound`) translate at the edge, and so do the log readers.
//!
//! - `input`: the typed samples (attitude, position, ESC, modes, acks, ...);
//! - `manoeuvre`: the state machine that flies a point or a pattern;
//! - `point`: a point's evaluation (power signal, estimator, uncertainty);
//! - `estimator`: the speed and direction models and their statistics;
//! - `status`: how a point ended, and why one stopped early;
//! - `marker`: the STATUSTEXT markers' grammar, written and read;
//! - `airframe`, `samples`, `pattern`, `selfcal`, `calibrate`: the
//!   airframe model, step samples, the self-calibration pattern and fits;
//! - `yaw_track`: the autopilot's heading held against its own gyros.

/// Serialises a type as its `Display` text and reads it back with its
/// `FromStr`: the results file's spelling is the type's own.
macro_rules! serde_as_text {
    ($t:ty) => {
        impl serde::Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_str(self)
            }
        }
        impl<'de> serde::Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<$t, D::Error> {
                let s = <String as serde::Deserialize>::deserialize(d)?;
                s.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}
pub(crate) use serde_as_text;

pub mod airframe;
pub mod calibrate;
pub mod estimator;
pub mod geo;
pub mod heading_sd;
pub mod input;
pub mod manoeuvre;
pub mod marker;
pub mod pattern;
pub mod point;
pub mod samples;
pub mod segment;
pub mod selfcal;
pub mod status;
pub mod steps;
pub mod timeline;
pub mod toml_error;
pub mod turbulence;
pub mod utc;
pub mod yaw_track;
