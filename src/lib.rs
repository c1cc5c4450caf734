//! windhover: turns a multicopter into a wind sensor.
//!
//! Data flows one way: MAVLink in (`telemetry`, the adapter) -> typed
//! telemetry samples -> the core (`windhover-core`: manoeuvre state machine,
//! point evaluation, estimator) -> MAVLink (`outbound`) and the results log
//! out. The core is its own crate so that it cannot depend on mavlink or
//! tokio; it does no I/O and reads no clock.

// The measurement core, re-exported so `windhover::manoeuvre` and the rest
// keep their paths.
pub use windhover_core::{
    airframe, calibrate, estimator, geo, heading_sd, input, manoeuvre, marker, pattern, point, samples,
    segment, selfcal, status, steps, timeline, toml_error, turbulence, utc, yaw_track,
};

pub mod config;
pub mod daemon;
pub mod dataflash;
pub mod export;
pub mod link;
pub mod link_quality;
pub mod logging;
pub mod notify;
pub mod outbound;
pub mod replay;
pub mod report;
pub mod rerun;
pub mod results;
pub mod signing;
pub mod stream_budget;
pub mod telemetry;
pub mod tlog;
pub mod ulog;
