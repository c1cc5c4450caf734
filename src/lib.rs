//! windhover: turns a multicopter into a wind sensor.
//!
//! Data flows one way: MAVLink in -> typed telemetry samples -> manoeuvre
//! state machine -> estimator -> MAVLink and the results log out. The
//! estimator (`estimator`) and the airframe model (`airframe`) are pure: no
//! I/O, no clock.

pub mod airframe;
pub mod calibrate;
pub mod config;
pub mod daemon;
pub mod estimator;
pub mod export;
pub mod link;
pub mod manoeuvre;
pub mod marker;
pub mod notify;
pub mod outbound;
pub mod pattern;
#[cfg(feature = "demo")]
pub mod pattern_sim;
pub mod point;
pub mod replay;
pub mod report;
pub mod results;
pub mod samples;
pub mod selfcal;
pub mod signing;
pub mod telemetry;
pub mod tlog;
pub mod toml_error;
