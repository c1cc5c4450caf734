//! Ground truth for tests and the `--truth` file: what really happened, as
//! opposed to what the autopilot reported.
//!
//! The truth file is JSON lines. Each line is an object with `"kind"`:
//! `"state"` (a [`TruthState`], every 0.1 s of simulated time) or
//! `"command"` (a [`TruthEvent`], for every command or setpoint received).

use serde::Serialize;

/// The true state of vehicle and air at one instant.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TruthState {
    /// Simulated seconds since start.
    pub t_s: f64,
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_m_msl: f64,
    /// Height above the start point, m.
    pub alt_m_rel: f64,
    /// Position north of the start point, m.
    pub north_m: f64,
    /// Position east of the start point, m.
    pub east_m: f64,
    /// Ground velocity north, m/s.
    pub vn_mps: f64,
    /// Ground velocity east, m/s.
    pub ve_mps: f64,
    /// Ground velocity down, m/s.
    pub vd_mps: f64,
    /// True wind at the vehicle (mean + turbulence + gusts), north component (where the air goes), m/s.
    pub wind_n_mps: f64,
    /// True wind at the vehicle, east component, m/s.
    pub wind_e_mps: f64,
    /// True wind at the vehicle, down component, m/s.
    pub wind_d_mps: f64,
    /// Horizontal speed of the true wind at the vehicle, m/s.
    pub wind_speed_mps: f64,
    /// Where the true wind at the vehicle blows from, deg clockwise from north, [0, 360).
    pub wind_from_deg: f64,
    /// Mean wind (no turbulence, no gusts) at the vehicle's height, speed, m/s.
    pub mean_wind_speed_mps: f64,
    /// Mean wind at the vehicle's height, from-direction, deg, [0, 360).
    pub mean_wind_from_deg: f64,
    /// True roll, deg.
    pub roll_deg: f64,
    /// True pitch, deg.
    pub pitch_deg: f64,
    /// True heading, deg clockwise from north, [0, 360).
    pub yaw_deg: f64,
    /// Angle of the body's thrust axis (body -z) from the vertical, deg.
    pub tilt_deg: f64,
    /// Angle of the rotors' total force from the vertical, deg: differs from
    /// `tilt_deg` by the flapping lean and the H-force.
    pub thrust_tilt_deg: f64,
    /// Electrical power of each motor, W (M1 first).
    pub motor_power_w: Vec<f64>,
    /// Thrust of each rotor, N.
    pub motor_thrust_n: Vec<f64>,
    /// Rotor speed of each motor, rpm.
    pub motor_rpm: Vec<f64>,
    /// Flight mode by name ("GUIDED", "LOITER", "HOLD", ...).
    pub mode: String,
    /// Motors armed.
    pub armed: bool,
    /// Resting on the ground.
    pub on_ground: bool,
    /// Air density at the vehicle, kg/m^3.
    pub air_density_kg_m3: f64,
    /// Battery terminal voltage, V.
    pub battery_v: f64,
    /// Battery current, A.
    pub battery_a: f64,
}

/// A command or setpoint received from the companion, and what was done with it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TruthEvent {
    /// Simulated seconds since start.
    pub t_s: f64,
    /// Sender's system id.
    pub from_system: u32,
    /// Sender's component id.
    pub from_component: u8,
    /// Command or message name ("MAV_CMD_CONDITION_YAW", "SET_POSITION_TARGET_LOCAL_NED", ...).
    pub command: String,
    /// Its parameters (param1..param7 for commands; the message's fields by
    /// name for setpoints), NaN written as null.
    pub params: serde_json::Value,
    /// The MAV_RESULT sent back ("MAV_RESULT_ACCEPTED", ...), or "APPLIED" /
    /// "IGNORED" for setpoints, which MAVLink does not acknowledge.
    pub result: String,
}

/// One line of the truth file.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TruthLine<'a> {
    /// A state sample.
    State(&'a TruthState),
    /// A received command.
    Command(&'a TruthEvent),
}
