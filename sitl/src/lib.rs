//! windhover-sitl: a scripted fake autopilot, vehicle and atmosphere that
//! speaks MAVLink like ArduCopter and PX4, for testing the windhover daemon
//! without hardware.
//!
//! It shares no code with windhover (only the `mavlink` crate): its physics
//! is written from first principles so that passing against it means
//! something. Layers, from the inside out:
//!
//! - [`scenario`]: the TOML scenario, validated with file/line errors
//!   ([`layout`]: its motor layouts; [`modes`]: the autopilots' modes);
//! - [`atmosphere`]: ISA air, wind profile, Dryden or von Kármán turbulence, gusts;
//! - [`physics`]: rigid body, rotors, drag, power, battery, the cascade controller;
//! - [`sensors`]: what the autopilot believes (noise, bias, glitches);
//! - [`Sim`] (`sim/`: its state and step, `commands`, `telemetry`,
//!   `mission`, `link`): modes, commands and streams on a simulated clock,
//!   MAVLink messages in and out through the scenario's `[link]` (loss,
//!   latency, a byte budget; [`LinkImpairmentStats`] counts them), no I/O;
//!   `telemetry` and `mission` below it hold the stream table and the
//!   mission types;
//! - [`mission`]: mission upload and flying a mission in AUTO / AUTO.MISSION;
//! - [`server`]: the sockets (udpin, tcpin, udpout), signing, faults on the wire;
//! - [`truth`]: ground truth for tests and the `--truth` file, and what the
//!   vehicle met over a window ([`truth::realised_turbulence`]).

pub mod atmosphere;
pub mod layout;
pub mod mission;
pub mod modes;
pub mod physics;
pub mod scenario;
pub mod sensors;
pub mod server;
mod sim;
pub mod telemetry;
pub mod truth;

pub use scenario::{Scenario, ScenarioError};
pub use server::{bind, RunSummary, Server, SitlError, StopReason};
pub use sim::{LinkImpairmentStats, Sim, PHYSICS_HZ};
pub use truth::{realised_turbulence, RealisedTurbulence, TruthEvent, TruthState, TurbulenceTruth};
