//! windhover: turns a multicopter into a wind sensor.
//!
//! Data flows one way: MAVLink in -> typed telemetry samples -> manoeuvre
//! state machine -> estimator -> MAVLink and the results log out. The
//! estimator (`estimator`) and the airframe model (`airframe`) are pure: no
//! I/O, no clock.

pub mod airframe;
pub mod estimator;
pub mod samples;
pub mod toml_error;
