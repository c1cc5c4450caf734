//! Scenario files: the vehicle, the air, the autopilot and the script of faults.
//!
//! A scenario is TOML; every table and key is optional and falls back to
//! [`Scenario::default`] (a 2 kg ArduPilot quad-X hovering at 20 m in GUIDED,
//! in a 6 m/s wind from 240 deg with light turbulence). Unknown keys are
//! errors, and every error names the file, the line and the reason, so a typo
//! never silently becomes a default.
//!
//! Conventions (the project's METHOD.md section 4): directions in degrees
//! clockwise from true north, wind given by where it blows FROM; motor
//! azimuths in degrees clockwise from the nose; NED frame.

use std::path::Path;

use serde::Deserialize;
use thiserror::Error;

/// Why a scenario could not be loaded.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{origin}: cannot read scenario: {source}")]
    Io {
        /// Path of the file.
        origin: String,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The text is not valid TOML or does not fit the scenario schema.
    #[error("{origin}:{line}:{column}: {reason}")]
    Parse {
        /// File name (or other origin label) of the text.
        origin: String,
        /// 1-based line of the offending text (0 when unknown).
        line: usize,
        /// 1-based column (0 when unknown).
        column: usize,
        /// What is wrong.
        reason: String,
    },
    /// The scenario parsed but a value is out of range or inconsistent.
    #[error("{origin}: {reason}")]
    Invalid {
        /// File name (or other origin label).
        origin: String,
        /// What is wrong, naming the table and key.
        reason: String,
    },
}

/// A complete simulation scenario; `Default` is the documented default scenario.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Airframe, propulsion and battery.
    pub vehicle: VehicleConfig,
    /// Mean wind, its profile, turbulence and gusts.
    pub wind: WindConfig,
    /// Air temperature and pressure.
    pub atmosphere: AtmosphereConfig,
    /// Sensor noise and errors.
    pub sensors: SensorConfig,
    /// Where and how the vehicle starts.
    pub start: StartConfig,
    /// Autopilot flavour and MAVLink identity.
    pub autopilot: AutopilotConfig,
    /// Scripted faults, `[[fault]]` tables.
    #[serde(rename = "fault")]
    pub faults: Vec<Fault>,
    /// A mission already on the autopilot, `[[mission]]` tables in order.
    #[serde(rename = "mission")]
    pub mission: Vec<MissionItemConfig>,
    /// Loss, latency and bandwidth of the link to the companion (default: perfect).
    pub link: LinkConfig,
    /// Seed, speed-up and duration.
    pub run: RunConfig,
}

/// `[vehicle]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Take-off mass, kg.
    pub mass_kg: f64,
    /// Distance from the centre to each motor, m.
    pub arm_m: f64,
    /// Motor layout: a preset name or an explicit list.
    pub motors: MotorsSpec,
    /// Reference drag area C_D*A of the body for horizontal flow, m^2.
    pub cd_area_m2: f64,
    /// Relative harmonics of C_D*A against the body-relative airflow angle.
    pub cd_area_harmonics: Vec<Harmonic>,
    /// Drag area for vertical flow, m^2.
    pub cd_area_vertical_m2: f64,
    /// Linear rotor (momentum) drag, N per m/s of in-plane airspeed.
    pub linear_drag: f64,
    /// Height of the body's centre of pressure above the centre of mass, m.
    pub cop_above_cg_m: f64,
    /// Distance of the centre of pressure behind the CG along the body x
    /// axis, m: the body weathervanes into the wind and the yaw loop must
    /// hold it with differential CW/CCW thrust (0 = a symmetric frame, as the
    /// paper's power table assumes).
    pub cop_behind_cg_m: f64,
    /// Drag area of one arm across its length (C_D of a cylinder, about 1.1,
    /// times its width and length), m^2. Arms feel only the flow across
    /// them (the cross-flow principle), so a quad's four arms give its
    /// windage a 90 deg period and a hexa's six a 60 deg one.
    pub arm_cd_area_m2: f64,
    /// How far upstream of the yaw axis the windage side force acts, m.
    /// The side force of a body whose drag area changes with the flow
    /// angle (the `-1/2 dCdA/dpsi` term) acts nearer the end the air
    /// arrives at, as on any bluff or slender body; because that point
    /// moves with the flow, the yaw moment it gives repeats every 180 deg
    /// of heading (Munk's moment of a body longer than it is wide). 0 = none.
    pub side_force_upstream_m: f64,
    /// Yaw moment of the rotors' wake interaction, N m per m/s of airspeed.
    /// In edgewise flow the downwind rotor of a diagonal works in the
    /// upwind rotor's wake and needs more torque for its thrust; along the
    /// diagonal of the counter-clockwise pair that loads the CCW rotors,
    /// along the other the CW ones: a yaw moment with a 180 deg period in
    /// heading. 0 = none.
    pub rotor_wake_yaw_nm_per_mps: f64,
    /// Height of the rotor plane (where rotor drag acts) above the CG, m.
    pub rotor_above_cg_m: f64,
    /// The central body as a box: areas seen from the front, the side and
    /// above [A_x, A_y, A_z], m^2. Its drag is taken along each body axis
    /// (Hoerner's independence principle for a bluff box), so a body longer
    /// than it is wide leans the force off the flow and, as the vehicle
    /// tilts into the wind, the top area turns into the flow: the drag is
    /// not a constant C_D A times v^2.
    pub body_area_m2: [f64; 3],
    /// Drag coefficient of the box (sharp-edged: independent of Reynolds number).
    pub body_cd: f64,
    /// Landing gear: C_D A across the flow of the legs (vertical cylinders
    /// in the body frame, cross-flow principle), m^2 at Re = 10^4.
    pub leg_cd_area_m2: f64,
    /// Where the legs' drag acts below the CG, m.
    pub legs_below_cg_m: f64,
    /// Width of arms and legs, m: their Reynolds number, hence their C_D.
    pub part_width_m: f64,
    /// Propeller solidity (blade area / disc area).
    pub prop_solidity: f64,
    /// Flapping of a fixed-pitch propeller relative to an articulated rotor's.
    pub flapping_factor: f64,
    /// Induced power factor kappa of the rotors.
    pub induced_power_factor: f64,
    /// Which aerodynamic effects are on (all by default).
    pub effects: EffectsConfig,
    /// Principal moments of inertia [Ixx, Iyy, Izz], kg m^2 (default: from mass and arm).
    pub inertia_kg_m2: Option<[f64; 3]>,
    /// Propeller diameter, m.
    pub prop_diameter_m: f64,
    /// Rotor figure of merit (ideal induced power / shaft power in hover).
    pub figure_of_merit: f64,
    /// Motor and ESC efficiency (shaft power / electrical power).
    pub motor_efficiency: f64,
    /// Total maximum thrust / weight.
    pub thrust_to_weight: f64,
    /// First-order time constant of a motor's thrust, s.
    pub motor_time_constant_s: f64,
    /// Reaction torque per unit thrust, N m per N.
    pub torque_per_thrust_m: f64,
    /// Rotor speed at full thrust, rpm.
    pub max_rpm: f64,
    /// Battery cells in series (LiPo).
    pub battery_cells: u32,
    /// Battery capacity, mAh.
    pub battery_capacity_mah: f64,
    /// Battery internal resistance, ohm (sag = R * I).
    pub battery_internal_resistance_ohm: f64,
    /// State of charge at start, 0..1.
    pub battery_initial_charge: f64,
}

/// `[vehicle.effects]`: each aerodynamic effect can be switched off to test
/// the others alone.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EffectsConfig {
    /// Blade-element rotor thrust and power with Glauert inflow: thrust per
    /// rpm and power change with the air through the disc (translational lift).
    pub inflow: bool,
    /// Downwind rotors take in the upwind rotors' wash (with `inflow`).
    pub wake_interference: bool,
    /// The rotors' profile-drag H-force.
    pub h_force: bool,
    /// Blade flapping leans each rotor's thrust back from the flow.
    pub flapping: bool,
    /// The body's drag follows its attitude (tilting turns the top area into the flow).
    pub tilt_area: bool,
    /// Arms' and legs' C_D follows their Reynolds number.
    pub reynolds: bool,
}

impl Default for EffectsConfig {
    fn default() -> Self {
        Self {
            inflow: true,
            wake_interference: true,
            h_force: true,
            flapping: true,
            tilt_area: true,
            reynolds: true,
        }
    }
}

impl EffectsConfig {
    /// Every effect off: the simple body the scenario's legacy keys describe.
    pub fn none() -> Self {
        Self {
            inflow: false,
            wake_interference: false,
            h_force: false,
            flapping: false,
            tilt_area: false,
            reynolds: false,
        }
    }
}

pub use crate::layout::{MotorSpec, MotorsSpec, Spin};

/// One harmonic of C_D*A(psi) = cd_area_m2 * (1 + sum(cos*cos(k psi) + sin*sin(k psi))).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    /// k, the order (2 = a body longer than it is wide).
    pub order: u32,
    /// Relative cosine amplitude.
    #[serde(default)]
    pub cos: f64,
    /// Relative sine amplitude.
    #[serde(default)]
    pub sin: f64,
}

/// `[wind]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// Mean wind speed, m/s (at `power_law.ref_alt_m` when a power law is given).
    pub speed_mps: f64,
    /// Direction the wind blows from, deg.
    pub from_deg: f64,
    /// A profile by altitude above the start point; linearly interpolated, held beyond the ends.
    #[serde(rename = "layer")]
    pub layers: Vec<WindLayer>,
    /// A power-law profile, speed = speed_mps * (alt / ref_alt_m)^exponent.
    pub power_law: Option<PowerLaw>,
    /// Which turbulence model: Dryden (first-order shaping filters, no
    /// inertial subrange) or von Kármán (a frozen field whose spectra fall
    /// as k^-5/3).
    pub turbulence_model: TurbulenceModel,
    /// Standard deviation of horizontal turbulence, m/s (0 = none); with
    /// von Kármán the sigma of all three components (isotropic).
    pub turbulence_sd_mps: f64,
    /// Standard deviation of vertical turbulence, m/s. Default: Dryden,
    /// half the horizontal; von Kármán, the horizontal's (isotropic).
    pub turbulence_vertical_sd_mps: Option<f64>,
    /// Length scale of horizontal turbulence, m: Dryden's horizontal L, or
    /// von Kármán's integral length scale L of all three components.
    pub turbulence_length_m: f64,
    /// Dryden length scale of vertical turbulence, m (Dryden only).
    pub turbulence_vertical_length_m: f64,
    /// Discrete (1 - cosine) gusts.
    pub gusts: Vec<Gust>,
}

/// `wind.turbulence_model`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum TurbulenceModel {
    /// Dryden (MIL-F-8785C): first-order Gauss-Markov shaping filters, spectra
    /// falling as f^-2, a structure function growing like r.
    #[default]
    Dryden,
    /// Von Kármán (MIL-HDBK-1797, ESDU 74031): a frozen isotropic field with an
    /// inertial subrange, spectra falling as k^-5/3 and a structure function
    /// growing like r^(2/3).
    VonKarman,
}

/// One `[[wind.layer]]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WindLayer {
    /// Altitude above the start point, m.
    pub alt_m: f64,
    /// Mean speed, m/s.
    pub speed_mps: f64,
    /// Direction the wind blows from, deg.
    pub from_deg: f64,
}

/// `[wind.power_law]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PowerLaw {
    /// Altitude at which `wind.speed_mps` holds, m.
    pub ref_alt_m: f64,
    /// Hellmann exponent (about 0.14 over open land).
    pub exponent: f64,
}

/// One `[[wind.gusts]]`: a 1 - cos gust added to the mean wind.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Gust {
    /// Start, simulated seconds.
    pub at_s: f64,
    /// Length, s.
    pub duration_s: f64,
    /// Peak extra speed, m/s.
    pub speed_mps: f64,
    /// Direction the gust blows from (default: the mean wind's).
    pub from_deg: Option<f64>,
}

/// `[atmosphere]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AtmosphereConfig {
    /// Air temperature minus the ISA temperature at the same altitude, K.
    pub temperature_offset_c: f64,
    /// Sea-level pressure, Pa.
    pub sea_level_pressure_pa: f64,
}

/// `[sensors]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Attitude estimate noise (roll, pitch, yaw), deg, 1 sigma.
    pub attitude_noise_deg: f64,
    /// Attitude estimate bias (roll, pitch), deg, 1 sigma of the seeded draw.
    pub attitude_bias_deg: f64,
    /// Compass heading error, deg (added to the estimated heading).
    pub heading_error_deg: f64,
    /// Compass deviation that varies with heading, deg: the one-cycle term
    /// a hard-iron offset leaves after an imperfect calibration,
    /// `amplitude * sin(heading + 30 deg)` (Bowditch, The American Practical
    /// Navigator, ch. 7: deviation's semicircular coefficients B and C).
    pub heading_deviation_deg: f64,
    /// A heading error that wanders with time, deg, 1 sigma: the EKF
    /// changing its mind about the heading while the gyros see no turn
    /// (PX4 SIH's EKF2 wandered between -3 and +9 deg over five minutes of
    /// one flight). Starts at 0; 0 = none.
    pub heading_walk_deg: f64,
    /// Its correlation time, s.
    pub heading_walk_tau_s: f64,
    /// The yaw 1-sigma the autopilot's EKF claims, deg (PX4 ODOMETRY pose
    /// covariance). Separate from the errors above on purpose: a real EKF's
    /// claim and its actual error need not agree.
    pub heading_sd_reported_deg: f64,
    /// GNSS horizontal position noise, m, 1 sigma (vertical is twice this).
    pub gnss_position_noise_m: f64,
    /// A dual-antenna (moving-baseline) GNSS receiver gives the heading:
    /// GPS_RAW_INT and GPS2_RAW carry `yaw` and `hdg_acc`, the fix is RTK.
    /// Independent of the compass: none of the `heading_*` errors above
    /// touches it.
    pub gnss_heading: bool,
    /// Separation of the two antennas, m: the heading's 1 sigma is
    /// 0.4 deg * (1 m / baseline) (u-blox ZED-F9P moving base: about 0.4 deg
    /// at 1 m), white from one receiver epoch to the next.
    pub gnss_baseline_m: f64,
    /// Angle of the antenna baseline from the body x axis, deg, clockwise
    /// seen from above. The receiver measures the baseline's heading; the
    /// autopilot takes its configured offset (ArduPilot GPS_MB1_OFS_*,
    /// PX4 GPS_YAW_OFFSET) off before publishing, so the messages still
    /// carry the vehicle's heading.
    pub gnss_heading_mount_deg: f64,
    /// Seconds of simulated time until the receiver's RTK solution is fixed:
    /// before that the fix is RTK float and there is no heading.
    pub gnss_rtk_fixed_after_s: f64,
    /// Chance that the heading is lost for a whole second, each second,
    /// percent (0..=100): the fix falls back to RTK float meanwhile, as a
    /// receiver's does when the rover loses the base's carrier phase.
    pub gnss_heading_dropout_pct: f64,
    /// GNSS velocity noise, m/s, 1 sigma.
    pub gnss_velocity_noise_mps: f64,
    /// Accelerometer noise on each SCALED_IMU, m/s^2, 1 sigma, white: what
    /// the motors' vibration leaves after the autopilot's accelerometer
    /// filter.
    pub accel_noise_mps2: f64,
    /// Accelerometer bias per axis, m/s^2, 1 sigma of the seeded draw.
    pub accel_bias_mps2: f64,
    /// Barometer noise, Pa, 1 sigma.
    pub baro_noise_pa: f64,
    /// How much warmer the autopilot board (and its baro) is than the air, K.
    pub board_temperature_offset_c: f64,
    /// ESC current noise, A, 1 sigma (plus 1 % of reading).
    pub esc_current_noise_a: f64,
    /// ESC voltage noise, V, 1 sigma.
    pub esc_voltage_noise_v: f64,
    /// ESC rpm noise, rpm, 1 sigma.
    pub esc_rpm_noise: f64,
}

/// `[start]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct StartConfig {
    /// Latitude of the start (home) point, deg.
    pub lat_deg: f64,
    /// Longitude of the start (home) point, deg.
    pub lon_deg: f64,
    /// Ground altitude of the start point above mean sea level, m.
    pub alt_m_msl: f64,
    /// Start armed and hovering at this height above the start point; omitted
    /// in a `[start]` table = on the ground, disarmed.
    #[serde(default)]
    pub airborne_alt_m: Option<f64>,
    /// Initial heading, deg.
    pub heading_deg: f64,
    /// Flight mode at start by name (default GUIDED for ArduPilot, HOLD for PX4
    /// when airborne; STABILIZE / POSCTL... on the ground it is LOITER / HOLD).
    pub mode: Option<String>,
}

/// `[autopilot]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// Which autopilot to imitate.
    pub flavour: Flavour,
    /// "real" ESC current, or "constant" as ArduPilot's own SITL fakes it.
    pub esc_current: EscCurrent,
    /// MAVLink 2 signing key, 64 hex digits (32 bytes); omitted = unsigned.
    pub signing_key_hex: Option<String>,
    /// Our MAVLink system id.
    pub system_id: u8,
    /// Our MAVLink component id.
    pub component_id: u8,
    /// Seconds after boot until the position estimate is ready (arming allowed).
    pub position_ready_s: f64,
}

/// Autopilot flavour (defined with the modes it names).
pub use crate::modes::Flavour;

/// How ESCs report current.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum EscCurrent {
    /// Each ESC reports its motor's real current.
    #[default]
    Real,
    /// Constant voltage and current on every ESC (only rpm moves), like ArduPilot's SITL.
    Constant,
}

/// One `[[fault]]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// When it starts, simulated seconds.
    pub at_s: f64,
    /// What happens.
    pub kind: FaultKind,
    /// How long it lasts, s (link_drop: required; others: default forever,
    /// gps_glitch: default 5 s).
    pub duration_s: Option<f64>,
    /// mode_change: the mode to switch to, by name ("LOITER", "HOLD", ...).
    pub mode: Option<String>,
    /// deny_command: the command, by name ("MAV_CMD_CONDITION_YAW" or
    /// "CONDITION_YAW") or number ("115").
    pub command: Option<String>,
    /// corrupt_bytes: probability that each outgoing byte is damaged.
    pub rate: Option<f64>,
    /// gps_glitch: northward jump of the reported position, m (default 15).
    pub north_m: Option<f64>,
    /// gps_glitch: eastward jump of the reported position, m (default 0).
    pub east_m: Option<f64>,
    /// rc_switch: the RC channel (1-based) the pilot moves.
    pub channel: Option<u8>,
    /// rc_switch: where it is moved to, microseconds (e.g. 1900 up, 1100 down).
    pub value_us: Option<u16>,
}

/// Kinds of scripted fault.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// No MAVLink in either direction for `duration_s`.
    LinkDrop,
    /// The mode switches as if a pilot moved the mode switch.
    ModeChange,
    /// The named command is answered with MAV_RESULT_DENIED.
    DenyCommand,
    /// ESC telemetry stops.
    EscTelemetryOff,
    /// Outgoing bytes are damaged at `rate`.
    CorruptBytes,
    /// The GNSS position jumps.
    GpsGlitch,
    /// The pilot moves an RC switch: `channel` to `value_us` (and back to
    /// where it was after `duration_s`, if given).
    RcSwitch,
    /// The RC receiver loses the transmitter: RC_CHANNELS says no signal.
    RcLost,
    /// The dual-antenna GNSS loses its heading (with `sensors.gnss_heading`):
    /// no `yaw` and an RTK float fix while it lasts.
    GnssHeadingLost,
}

/// `[link]`: a radio link that is not perfect, between the autopilot and
/// whoever talks to it. Every key defaults to a perfect link (nothing lost,
/// nothing delayed, no byte budget); a perfect link draws no random numbers
/// and delivers at once, so a scenario without `[link]` runs exactly as it
/// would without this table. The link's random numbers come from streams of
/// their own, derived from `run.seed`, so a `[link]` block never changes
/// the physics'. A `link_drop` fault still cuts the link entirely; this
/// table shapes the traffic while it is up.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Share of the messages from the companion to the autopilot that are
    /// lost, percent (0..=100).
    pub loss_up_pct: f64,
    /// Share of the messages the autopilot sends that are lost, percent
    /// (0..=100). The MAVLink sequence number still advances for a lost
    /// frame, so the receiver sees the gap.
    pub loss_down_pct: f64,
    /// Mean length of a burst of losses, s (0 = each message lost on its
    /// own, independently). Above 0 each direction is a two-state
    /// Gilbert-Elliott channel: in its bad state every message is lost, in
    /// its good state none; bad spells last `burst_s` on average and good
    /// ones `burst_s (100 - loss_pct) / loss_pct`, so that the long-run
    /// share lost is the direction's `loss_*_pct`.
    pub burst_s: f64,
    /// Delay of every delivered message, both directions, ms.
    pub latency_ms: f64,
    /// Extra delay drawn uniformly from 0..jitter_ms for each delivered
    /// message, ms. Order is kept: a message never arrives before one sent
    /// earlier in the same direction.
    pub jitter_ms: f64,
    /// Byte budget of the downlink (autopilot to companion), bytes per
    /// second (0 = unlimited): a token bucket refilled at this rate that
    /// holds one second's worth; a message the bucket cannot pay for is
    /// dropped, as a serial link that cannot keep up drops what does not
    /// fit. A message costs its MAVLink 2 payload (trailing zeros cut, as
    /// the encoder cuts them) plus 12 bytes of framing, plus 13 when signed.
    pub bytes_per_s: f64,
    /// A telemetry radio on the link reports RADIO_STATUS once a second,
    /// from system 51 component 68 as a SiK radio does: `rxerrors` counts
    /// the companion's messages the link lost, `txbuf` is the free share of
    /// the downlink's byte budget (100 without one).
    pub radio_status: bool,
}

/// `[run]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Seed of every random process; same seed + inputs = same run.
    pub seed: u64,
    /// Simulated seconds per wall-clock second (server only).
    pub speedup: f64,
    /// Stop after this many simulated seconds (server only; omitted = run until stopped).
    pub duration_s: Option<f64>,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            mass_kg: 2.0,
            arm_m: 0.25,
            motors: MotorsSpec::Preset("quad-x-ardupilot".to_owned()),
            // The default is an X500-class 2 kg quad built from parts (box
            // body, arms, legs, rotors); the legacy single-formula drag
            // (C_D A harmonics, vertical area, linear drag) is off.
            cd_area_m2: 0.0,
            cd_area_harmonics: Vec::new(),
            cd_area_vertical_m2: 0.0,
            linear_drag: 0.0,
            cop_above_cg_m: 0.05,
            cop_behind_cg_m: 0.0,
            // With the yaw loops in physics/control.rs these two leave the
            // heading offsets measured against ArduCopter's own SITL: about
            // 0.4 deg at 3 m/s, 2.4 deg at 9 m/s, 4 deg at 12 m/s.
            // A 2 kg quad's arm: a 20 mm tube with its wiring over 0.25 m,
            // C_D 1.1 of a cylinder, and a little for the motor pod. (Twice
            // this, closer to ArduCopter SITL's 4th harmonic, cannot hold
            // position at 15 m/s.)
            arm_cd_area_m2: 0.006,
            side_force_upstream_m: 0.033,
            // The rotor model's own torque differences leave less heading
            // offset than ArduCopter's SITL shows at low speed; this lumped
            // term makes up the rest (sign: it loads the CW pair along the
            // CCW diagonal).
            rotor_wake_yaw_nm_per_mps: -3.3e-4,
            rotor_above_cg_m: 0.04,
            // A 180 x 140 x 120 mm body with its battery and GNSS mast.
            body_area_m2: [0.026, 0.034, 0.05],
            body_cd: 1.05,
            // Two 20 mm legs, 0.2 m tall, and their skid.
            leg_cd_area_m2: 0.009,
            legs_below_cg_m: 0.12,
            part_width_m: 0.02,
            prop_solidity: 0.1,
            flapping_factor: 1.0,
            induced_power_factor: 1.15,
            effects: EffectsConfig::default(),
            inertia_kg_m2: None,
            prop_diameter_m: 0.254,
            figure_of_merit: 0.65,
            motor_efficiency: 0.8,
            thrust_to_weight: 2.0,
            motor_time_constant_s: 0.05,
            torque_per_thrust_m: 0.016,
            max_rpm: 9000.0,
            battery_cells: 4,
            battery_capacity_mah: 5000.0,
            battery_internal_resistance_ohm: 0.02,
            battery_initial_charge: 0.95,
        }
    }
}

impl Default for WindConfig {
    fn default() -> Self {
        Self {
            speed_mps: 6.0,
            from_deg: 240.0,
            layers: Vec::new(),
            power_law: None,
            turbulence_model: TurbulenceModel::Dryden,
            turbulence_sd_mps: 0.3,
            turbulence_vertical_sd_mps: None,
            turbulence_length_m: 50.0,
            turbulence_vertical_length_m: 20.0,
            gusts: Vec::new(),
        }
    }
}

impl Default for AtmosphereConfig {
    fn default() -> Self {
        Self {
            temperature_offset_c: 0.0,
            sea_level_pressure_pa: 101_325.0,
        }
    }
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            attitude_noise_deg: 0.05,
            attitude_bias_deg: 0.1,
            heading_error_deg: 0.5,
            heading_deviation_deg: 0.0,
            heading_walk_deg: 0.0,
            heading_walk_tau_s: 60.0,
            heading_sd_reported_deg: 1.5,
            gnss_position_noise_m: 0.3,
            gnss_heading: false,
            gnss_baseline_m: 0.5,
            gnss_heading_mount_deg: 0.0,
            gnss_rtk_fixed_after_s: 0.0,
            gnss_heading_dropout_pct: 0.0,
            gnss_velocity_noise_mps: 0.05,
            accel_noise_mps2: 0.15,
            accel_bias_mps2: 0.05,
            baro_noise_pa: 3.0,
            board_temperature_offset_c: 10.0,
            esc_current_noise_a: 0.05,
            esc_voltage_noise_v: 0.02,
            esc_rpm_noise: 10.0,
        }
    }
}

impl Default for StartConfig {
    fn default() -> Self {
        Self {
            // Tomsk, where the source paper was written.
            lat_deg: 56.4699,
            lon_deg: 84.9483,
            alt_m_msl: 120.0,
            airborne_alt_m: Some(20.0),
            heading_deg: 0.0,
            mode: None,
        }
    }
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            flavour: Flavour::Ardupilot,
            esc_current: EscCurrent::Real,
            signing_key_hex: None,
            system_id: 1,
            component_id: 1,
            position_ready_s: 8.0,
        }
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            speedup: 1.0,
            duration_s: None,
        }
    }
}

impl Scenario {
    /// The same vehicle in steady wind of `speed_mps` from `from_deg`, no
    /// turbulence, no gusts and no sensor errors, so steady states are
    /// exact (the physics tests, the `drag_curve` example).
    pub fn steady(mut self, speed_mps: f64, from_deg: f64) -> Scenario {
        self.wind.speed_mps = speed_mps;
        self.wind.from_deg = from_deg;
        self.wind.turbulence_sd_mps = 0.0;
        self.wind.gusts.clear();
        let z = &mut self.sensors;
        z.attitude_noise_deg = 0.0;
        z.attitude_bias_deg = 0.0;
        z.heading_error_deg = 0.0;
        z.gnss_position_noise_m = 0.0;
        z.gnss_velocity_noise_mps = 0.0;
        z.accel_noise_mps2 = 0.0;
        z.accel_bias_mps2 = 0.0;
        self
    }

    /// Parses a scenario from TOML text; `origin` names it in errors (usually the path).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map(|span| line_col(text, span.start)).unwrap_or((0, 0));
            ScenarioError::Parse {
                origin: origin.to_owned(),
                line,
                column,
                reason: e.message().trim().to_owned(),
            }
        })?;
        scenario.validate().map_err(|reason| ScenarioError::Invalid {
            origin: origin.to_owned(),
            reason,
        })?;
        Ok(scenario)
    }

    /// Reads and parses a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            origin: origin.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// Checks ranges and cross-field rules; the message names the table and key.
    pub fn validate(&self) -> Result<(), String> {
        let v = &self.vehicle;
        positive("vehicle.mass_kg", v.mass_kg)?;
        positive("vehicle.arm_m", v.arm_m)?;
        non_negative("vehicle.cd_area_m2", v.cd_area_m2)?;
        non_negative("vehicle.cd_area_vertical_m2", v.cd_area_vertical_m2)?;
        non_negative("vehicle.linear_drag", v.linear_drag)?;
        finite("vehicle.cop_above_cg_m", v.cop_above_cg_m)?;
        finite("vehicle.cop_behind_cg_m", v.cop_behind_cg_m)?;
        finite("vehicle.side_force_upstream_m", v.side_force_upstream_m)?;
        in_range("vehicle.arm_cd_area_m2", v.arm_cd_area_m2, 0.0, 1.0)?;
        finite("vehicle.rotor_wake_yaw_nm_per_mps", v.rotor_wake_yaw_nm_per_mps)?;
        finite("vehicle.rotor_above_cg_m", v.rotor_above_cg_m)?;
        positive("vehicle.prop_diameter_m", v.prop_diameter_m)?;
        for (k, a) in v.body_area_m2.iter().enumerate() {
            in_range(&format!("vehicle.body_area_m2[{k}]"), *a, 0.0, 10.0)?;
        }
        in_range("vehicle.body_cd", v.body_cd, 0.0, 3.0)?;
        in_range("vehicle.leg_cd_area_m2", v.leg_cd_area_m2, 0.0, 1.0)?;
        finite("vehicle.legs_below_cg_m", v.legs_below_cg_m)?;
        in_range("vehicle.part_width_m", v.part_width_m, 0.001, 0.5)?;
        in_range("vehicle.prop_solidity", v.prop_solidity, 0.02, 0.5)?;
        in_range("vehicle.flapping_factor", v.flapping_factor, 0.0, 1.5)?;
        in_range("vehicle.induced_power_factor", v.induced_power_factor, 1.0, 1.6)?;
        if v.figure_of_merit * v.induced_power_factor >= 1.0 {
            return Err(format!(
                "vehicle.figure_of_merit {} with induced_power_factor {} leaves no profile power (their product must be below 1)",
                v.figure_of_merit, v.induced_power_factor
            ));
        }
        in_range("vehicle.figure_of_merit", v.figure_of_merit, 0.05, 1.0)?;
        in_range("vehicle.motor_efficiency", v.motor_efficiency, 0.05, 1.0)?;
        in_range("vehicle.thrust_to_weight", v.thrust_to_weight, 1.05, 20.0)?;
        in_range("vehicle.motor_time_constant_s", v.motor_time_constant_s, 0.0, 1.0)?;
        non_negative("vehicle.torque_per_thrust_m", v.torque_per_thrust_m)?;
        positive("vehicle.max_rpm", v.max_rpm)?;
        if v.battery_cells == 0 || v.battery_cells > 24 {
            return Err(format!(
                "vehicle.battery_cells must be 1..24, got {}",
                v.battery_cells
            ));
        }
        positive("vehicle.battery_capacity_mah", v.battery_capacity_mah)?;
        non_negative(
            "vehicle.battery_internal_resistance_ohm",
            v.battery_internal_resistance_ohm,
        )?;
        in_range(
            "vehicle.battery_initial_charge",
            v.battery_initial_charge,
            0.0,
            1.0,
        )?;
        if let Some(i) = v.inertia_kg_m2 {
            for (k, x) in i.iter().enumerate() {
                positive(&format!("vehicle.inertia_kg_m2[{k}]"), *x)?;
            }
        }
        let mut relative_sum = 0.0;
        for (k, h) in v.cd_area_harmonics.iter().enumerate() {
            if h.order == 0 || h.order > 16 {
                return Err(format!(
                    "vehicle.cd_area_harmonics[{k}].order must be 1..16, got {}",
                    h.order
                ));
            }
            finite(&format!("vehicle.cd_area_harmonics[{k}].cos"), h.cos)?;
            finite(&format!("vehicle.cd_area_harmonics[{k}].sin"), h.sin)?;
            relative_sum += h.cos.hypot(h.sin);
        }
        if relative_sum >= 0.9 {
            return Err(format!(
                "vehicle.cd_area_harmonics: amplitudes sum to {relative_sum:.2}; they must stay below 0.9 so the drag area stays positive"
            ));
        }
        crate::layout::Layout::from_spec(&v.motors)?;

        let w = &self.wind;
        non_negative("wind.speed_mps", w.speed_mps)?;
        finite("wind.from_deg", w.from_deg)?;
        non_negative("wind.turbulence_sd_mps", w.turbulence_sd_mps)?;
        if let Some(sd) = w.turbulence_vertical_sd_mps {
            non_negative("wind.turbulence_vertical_sd_mps", sd)?;
        }
        positive("wind.turbulence_length_m", w.turbulence_length_m)?;
        positive(
            "wind.turbulence_vertical_length_m",
            w.turbulence_vertical_length_m,
        )?;
        if w.turbulence_model == TurbulenceModel::VonKarman {
            in_range("wind.turbulence_length_m", w.turbulence_length_m, 10.0, 1000.0)?;
            // A plain number with a default: only a value other than the
            // default shows that it was given.
            let default_vertical_length = WindConfig::default().turbulence_vertical_length_m;
            if w.turbulence_vertical_length_m != default_vertical_length {
                return Err(format!(
                    "wind.turbulence_vertical_length_m = {} applies to turbulence_model = \"dryden\" only: von Kármán turbulence has one length scale, turbulence_length_m",
                    w.turbulence_vertical_length_m
                ));
            }
        }
        for (k, l) in w.layers.iter().enumerate() {
            finite(&format!("wind.layer[{k}].alt_m"), l.alt_m)?;
            non_negative(&format!("wind.layer[{k}].speed_mps"), l.speed_mps)?;
            finite(&format!("wind.layer[{k}].from_deg"), l.from_deg)?;
            if k > 0 && l.alt_m <= w.layers[k - 1].alt_m {
                return Err(format!(
                    "wind.layer[{k}].alt_m ({}) must be above the previous layer's ({})",
                    l.alt_m,
                    w.layers[k - 1].alt_m
                ));
            }
        }
        if let Some(p) = &w.power_law {
            if !w.layers.is_empty() {
                return Err("wind: give either [[wind.layer]] or [wind.power_law], not both".into());
            }
            positive("wind.power_law.ref_alt_m", p.ref_alt_m)?;
            in_range("wind.power_law.exponent", p.exponent, 0.0, 1.0)?;
        }
        for (k, g) in w.gusts.iter().enumerate() {
            non_negative(&format!("wind.gusts[{k}].at_s"), g.at_s)?;
            positive(&format!("wind.gusts[{k}].duration_s"), g.duration_s)?;
            finite(&format!("wind.gusts[{k}].speed_mps"), g.speed_mps)?;
        }

        finite(
            "atmosphere.temperature_offset_c",
            self.atmosphere.temperature_offset_c,
        )?;
        in_range(
            "atmosphere.sea_level_pressure_pa",
            self.atmosphere.sea_level_pressure_pa,
            50_000.0,
            120_000.0,
        )?;

        let s = &self.sensors;
        for (name, x) in [
            ("sensors.attitude_noise_deg", s.attitude_noise_deg),
            ("sensors.attitude_bias_deg", s.attitude_bias_deg),
            ("sensors.gnss_position_noise_m", s.gnss_position_noise_m),
            ("sensors.gnss_velocity_noise_mps", s.gnss_velocity_noise_mps),
            ("sensors.accel_noise_mps2", s.accel_noise_mps2),
            ("sensors.accel_bias_mps2", s.accel_bias_mps2),
            ("sensors.baro_noise_pa", s.baro_noise_pa),
            ("sensors.esc_current_noise_a", s.esc_current_noise_a),
            ("sensors.esc_voltage_noise_v", s.esc_voltage_noise_v),
            ("sensors.esc_rpm_noise", s.esc_rpm_noise),
            ("sensors.heading_walk_deg", s.heading_walk_deg),
        ] {
            non_negative(name, x)?;
        }
        finite("sensors.heading_error_deg", s.heading_error_deg)?;
        finite("sensors.heading_deviation_deg", s.heading_deviation_deg)?;
        if !(s.heading_walk_tau_s.is_finite() && s.heading_walk_tau_s > 0.0) {
            return Err(format!(
                "sensors.heading_walk_tau_s must be > 0, got {}",
                s.heading_walk_tau_s
            ));
        }
        in_range(
            "sensors.heading_sd_reported_deg",
            s.heading_sd_reported_deg,
            0.0,
            90.0,
        )?;
        finite("sensors.board_temperature_offset_c", s.board_temperature_offset_c)?;
        if !(s.gnss_baseline_m.is_finite() && s.gnss_baseline_m > 0.0 && s.gnss_baseline_m <= 10.0) {
            return Err(format!(
                "sensors.gnss_baseline_m must be > 0 and <= 10, got {}",
                s.gnss_baseline_m
            ));
        }
        in_range(
            "sensors.gnss_heading_mount_deg",
            s.gnss_heading_mount_deg,
            -180.0,
            180.0,
        )?;
        non_negative("sensors.gnss_rtk_fixed_after_s", s.gnss_rtk_fixed_after_s)?;
        in_range(
            "sensors.gnss_heading_dropout_pct",
            s.gnss_heading_dropout_pct,
            0.0,
            100.0,
        )?;

        let st = &self.start;
        in_range("start.lat_deg", st.lat_deg, -89.0, 89.0)?;
        in_range("start.lon_deg", st.lon_deg, -180.0, 180.0)?;
        in_range("start.alt_m_msl", st.alt_m_msl, -400.0, 8000.0)?;
        finite("start.heading_deg", st.heading_deg)?;
        if let Some(a) = st.airborne_alt_m {
            in_range("start.airborne_alt_m", a, 0.5, 3000.0)?;
        }
        if let Some(m) = &st.mode {
            crate::modes::Mode::from_name(self.autopilot.flavour, m)
                .ok_or_else(|| format!("start.mode: unknown {:?} mode {m:?}", self.autopilot.flavour))?;
        }

        if let Some(key) = &self.autopilot.signing_key_hex {
            parse_key_hex(key).map_err(|e| format!("autopilot.signing_key_hex: {e}"))?;
        }
        non_negative("autopilot.position_ready_s", self.autopilot.position_ready_s)?;
        if self.autopilot.system_id == 0 {
            return Err("autopilot.system_id must be 1..255".into());
        }

        for (k, m) in self.mission.iter().enumerate() {
            if !matches!(
                m.command.as_str(),
                "waypoint" | "takeoff" | "rtl" | "land" | "do_change_speed"
            ) {
                return Err(format!(
                    "mission[{k}].command = {:?}: need waypoint, takeoff, rtl, land or do_change_speed",
                    m.command
                ));
            }
            finite(&format!("mission[{k}].north_m"), m.north_m)?;
            finite(&format!("mission[{k}].east_m"), m.east_m)?;
            in_range(&format!("mission[{k}].alt_m"), m.alt_m, 0.0, 3000.0)?;
            in_range(&format!("mission[{k}].hold_s"), m.hold_s, 0.0, 3600.0)?;
        }
        for (k, f) in self.faults.iter().enumerate() {
            let at = format!("[[fault]] #{} (at_s = {}, kind = {:?})", k + 1, f.at_s, f.kind);
            non_negative(&format!("{at}: at_s"), f.at_s)?;
            if let Some(d) = f.duration_s {
                positive(&format!("{at}: duration_s"), d)?;
            }
            let unexpected = |key: &str, present: bool| {
                if present {
                    Err(format!("{at}: key `{key}` does not apply to this kind"))
                } else {
                    Ok(())
                }
            };
            match f.kind {
                FaultKind::LinkDrop => {
                    if f.duration_s.is_none() {
                        return Err(format!("{at}: link_drop needs duration_s"));
                    }
                }
                FaultKind::ModeChange => {
                    let m = f
                        .mode
                        .as_deref()
                        .ok_or_else(|| format!("{at}: mode_change needs mode"))?;
                    crate::modes::Mode::from_name(self.autopilot.flavour, m)
                        .ok_or_else(|| format!("{at}: unknown {:?} mode {m:?}", self.autopilot.flavour))?;
                }
                FaultKind::DenyCommand => {
                    let c = f
                        .command
                        .as_deref()
                        .ok_or_else(|| format!("{at}: deny_command needs command"))?;
                    if c.trim().is_empty() {
                        return Err(format!("{at}: command is empty"));
                    }
                }
                FaultKind::CorruptBytes => {
                    let r = f.rate.ok_or_else(|| format!("{at}: corrupt_bytes needs rate"))?;
                    in_range(&format!("{at}: rate"), r, 0.0, 1.0)?;
                }
                FaultKind::EscTelemetryOff | FaultKind::RcLost | FaultKind::GnssHeadingLost => {}
                FaultKind::RcSwitch => {
                    let c = f
                        .channel
                        .ok_or_else(|| format!("{at}: rc_switch needs channel"))?;
                    if !(1..=18).contains(&c) {
                        return Err(format!("{at}: channel {c} is not 1..18"));
                    }
                    let v = f
                        .value_us
                        .ok_or_else(|| format!("{at}: rc_switch needs value_us"))?;
                    if !(800..=2200).contains(&v) {
                        return Err(format!("{at}: value_us {v} is not 800..2200"));
                    }
                }
                FaultKind::GpsGlitch => {
                    finite(&format!("{at}: north_m"), f.north_m.unwrap_or(0.0))?;
                    finite(&format!("{at}: east_m"), f.east_m.unwrap_or(0.0))?;
                }
            }
            unexpected("mode", f.mode.is_some() && f.kind != FaultKind::ModeChange)?;
            unexpected("command", f.command.is_some() && f.kind != FaultKind::DenyCommand)?;
            unexpected("rate", f.rate.is_some() && f.kind != FaultKind::CorruptBytes)?;
            unexpected(
                "channel/value_us",
                (f.channel.is_some() || f.value_us.is_some()) && f.kind != FaultKind::RcSwitch,
            )?;
            unexpected(
                "north_m/east_m",
                (f.north_m.is_some() || f.east_m.is_some()) && f.kind != FaultKind::GpsGlitch,
            )?;
        }

        let l = &self.link;
        in_range("link.loss_up_pct", l.loss_up_pct, 0.0, 100.0)?;
        in_range("link.loss_down_pct", l.loss_down_pct, 0.0, 100.0)?;
        non_negative("link.burst_s", l.burst_s)?;
        non_negative("link.latency_ms", l.latency_ms)?;
        non_negative("link.jitter_ms", l.jitter_ms)?;
        non_negative("link.bytes_per_s", l.bytes_per_s)?;

        positive("run.speedup", self.run.speedup)?;
        if let Some(d) = self.run.duration_s {
            positive("run.duration_s", d)?;
        }
        Ok(())
    }
}

/// Parses a 32-byte MAVLink signing key from 64 hex digits.
pub fn parse_key_hex(text: &str) -> Result<[u8; 32], String> {
    let text = text.trim();
    if text.len() != 64 {
        return Err(format!("expected 64 hex digits, got {}", text.len()));
    }
    let mut key = [0u8; 32];
    for (i, byte) in key.iter_mut().enumerate() {
        let pair = text
            .get(2 * i..2 * i + 2)
            .ok_or_else(|| "not ASCII hex".to_owned())?;
        *byte = u8::from_str_radix(pair, 16).map_err(|_| format!("bad hex digits {pair:?}"))?;
    }
    Ok(key)
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset.min(text.len())).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn finite(name: &str, x: f64) -> Result<(), String> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(format!("{name} must be a finite number, got {x}"))
    }
}

fn positive(name: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(format!("{name} must be > 0, got {x}"))
    }
}

fn non_negative(name: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(format!("{name} must be >= 0, got {x}"))
    }
}

fn in_range(name: &str, x: f64, lo: f64, hi: f64) -> Result<(), String> {
    if x.is_finite() && (lo..=hi).contains(&x) {
        Ok(())
    } else {
        Err(format!("{name} must be in {lo}..={hi}, got {x}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_text_is_the_default() {
        let s = Scenario::from_toml_str("", "empty.toml").unwrap();
        assert_eq!(s, Scenario::default());
        assert_eq!(s.start.airborne_alt_m, Some(20.0));
    }

    #[test]
    fn start_table_without_airborne_alt_means_on_the_ground() {
        let s = Scenario::from_toml_str("[start]\nlat_deg = 50.0\n", "g.toml").unwrap();
        assert_eq!(s.start.airborne_alt_m, None);
        assert_eq!(s.start.lat_deg, 50.0);
    }

    #[test]
    fn unknown_key_names_file_line_and_key() {
        let text = "[vehicle]\nmass_kg = 2.0\nmas_kg = 3.0\n";
        let err = Scenario::from_toml_str(text, "bad.toml").unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("bad.toml:3:"), "{msg}");
        assert!(msg.contains("mas_kg"), "{msg}");
    }

    #[test]
    fn wrong_type_names_the_line() {
        let text = "[wind]\nspeed_mps = \"fast\"\n";
        let err = Scenario::from_toml_str(text, "w.toml").unwrap_err();
        assert!(err.to_string().starts_with("w.toml:2:"), "{err}");
    }

    #[test]
    fn faults_parse_and_validate() {
        let text = r#"
[[fault]]
at_s = 10
kind = "link_drop"
duration_s = 2

[[fault]]
at_s = 20
kind = "mode_change"
mode = "LOITER"

[[fault]]
at_s = 30
kind = "deny_command"
command = "CONDITION_YAW"
"#;
        let s = Scenario::from_toml_str(text, "f.toml").unwrap();
        assert_eq!(s.faults.len(), 3);
        assert_eq!(s.faults[1].kind, FaultKind::ModeChange);

        let bad = "[[fault]]\nat_s = 1\nkind = \"mode_change\"\nmode = \"LOITR\"\n";
        let err = Scenario::from_toml_str(bad, "f.toml").unwrap_err();
        assert!(err.to_string().contains("LOITR"), "{err}");

        let bad_kind = "[[fault]]\nat_s = 1\nkind = \"explode\"\n";
        let err = Scenario::from_toml_str(bad_kind, "f.toml").unwrap_err();
        assert!(err.to_string().starts_with("f.toml:3:"), "{err}");
    }

    #[test]
    fn explicit_motor_list_and_layers() {
        let text = r#"
[vehicle]
motors = [ { azimuth_deg = 0, spin = "cw" }, { azimuth_deg = 60, spin = "ccw" }, { azimuth_deg = 120, spin = "cw" }, { azimuth_deg = 180, spin = "ccw" }, { azimuth_deg = 240, spin = "cw" }, { azimuth_deg = 300, spin = "ccw" } ]

[[wind.layer]]
alt_m = 0
speed_mps = 2
from_deg = 200
[[wind.layer]]
alt_m = 50
speed_mps = 8
from_deg = 250
"#;
        let s = Scenario::from_toml_str(text, "m.toml").unwrap();
        assert!(matches!(s.vehicle.motors, MotorsSpec::List(ref l) if l.len() == 6));
        assert_eq!(s.wind.layers.len(), 2);
    }

    #[test]
    fn out_of_range_values_are_rejected() {
        let err = Scenario::from_toml_str("[vehicle]\nmass_kg = -1\n", "r.toml").unwrap_err();
        assert!(err.to_string().contains("vehicle.mass_kg"), "{err}");
        let err = Scenario::from_toml_str("[vehicle]\nmotors = \"tri-y\"\n", "r.toml").unwrap_err();
        assert!(err.to_string().contains("tri-y"), "{err}");
        let err = Scenario::from_toml_str("[autopilot]\nsigning_key_hex = \"abc\"\n", "r.toml").unwrap_err();
        assert!(err.to_string().contains("signing_key_hex"), "{err}");
    }

    #[test]
    fn link_block_parses_and_checks_its_ranges() {
        assert_eq!(Scenario::default().link, LinkConfig::default());
        let text = "[link]\nloss_up_pct = 5\nloss_down_pct = 30\nburst_s = 2\nlatency_ms = 150\njitter_ms = 20.5\nbytes_per_s = 1200\n";
        let s = Scenario::from_toml_str(text, "l.toml").unwrap();
        assert_eq!(
            s.link,
            LinkConfig {
                loss_up_pct: 5.0,
                loss_down_pct: 30.0,
                burst_s: 2.0,
                latency_ms: 150.0,
                jitter_ms: 20.5,
                bytes_per_s: 1200.0,
                radio_status: false,
            }
        );
        // Every key is optional.
        let s = Scenario::from_toml_str("[link]\nlatency_ms = 80\n", "l.toml").unwrap();
        assert_eq!(s.link.loss_down_pct, 0.0);
        assert_eq!(s.link.latency_ms, 80.0);

        for (line, key) in [
            ("loss_up_pct = 100.5", "link.loss_up_pct"),
            ("loss_down_pct = -1", "link.loss_down_pct"),
            ("loss_down_pct = 250", "link.loss_down_pct"),
            ("burst_s = -0.5", "link.burst_s"),
            ("latency_ms = -20", "link.latency_ms"),
            ("jitter_ms = nan", "link.jitter_ms"),
            ("bytes_per_s = inf", "link.bytes_per_s"),
        ] {
            let err = Scenario::from_toml_str(&format!("[link]\n{line}\n"), "l.toml").unwrap_err();
            assert!(matches!(err, ScenarioError::Invalid { .. }), "{line}: {err}");
            let msg = err.to_string();
            assert!(msg.starts_with("l.toml: "), "{msg}");
            assert!(msg.contains(key), "{line}: {msg}");
        }
        // A misspelt key is an error at its line, not a default.
        let err = Scenario::from_toml_str("[link]\nloss_pct = 5\n", "l.toml").unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("l.toml:2:"), "{msg}");
        assert!(msg.contains("loss_pct"), "{msg}");
    }

    #[test]
    fn gnss_heading_keys_parse_and_check_their_ranges() {
        let d = SensorConfig::default();
        assert!(!d.gnss_heading);
        assert_eq!(d.gnss_baseline_m, 0.5);
        assert_eq!(d.gnss_heading_mount_deg, 0.0);
        assert_eq!(d.gnss_rtk_fixed_after_s, 0.0);
        assert_eq!(d.gnss_heading_dropout_pct, 0.0);
        let text = "[sensors]\ngnss_heading = true\ngnss_baseline_m = 1.2\ngnss_heading_mount_deg = -90\ngnss_rtk_fixed_after_s = 30\ngnss_heading_dropout_pct = 12.5\n";
        let s = Scenario::from_toml_str(text, "g.toml").unwrap();
        assert!(s.sensors.gnss_heading);
        assert_eq!(s.sensors.gnss_baseline_m, 1.2);
        assert_eq!(s.sensors.gnss_heading_mount_deg, -90.0);
        assert_eq!(s.sensors.gnss_rtk_fixed_after_s, 30.0);
        assert_eq!(s.sensors.gnss_heading_dropout_pct, 12.5);

        for (line, key) in [
            ("gnss_baseline_m = 0", "sensors.gnss_baseline_m"),
            ("gnss_baseline_m = -1", "sensors.gnss_baseline_m"),
            ("gnss_baseline_m = 10.5", "sensors.gnss_baseline_m"),
            ("gnss_heading_mount_deg = 181", "sensors.gnss_heading_mount_deg"),
            ("gnss_heading_mount_deg = nan", "sensors.gnss_heading_mount_deg"),
            ("gnss_rtk_fixed_after_s = -1", "sensors.gnss_rtk_fixed_after_s"),
            (
                "gnss_heading_dropout_pct = 101",
                "sensors.gnss_heading_dropout_pct",
            ),
            (
                "gnss_heading_dropout_pct = -0.5",
                "sensors.gnss_heading_dropout_pct",
            ),
        ] {
            let err = Scenario::from_toml_str(&format!("[sensors]\n{line}\n"), "g.toml").unwrap_err();
            assert!(matches!(err, ScenarioError::Invalid { .. }), "{line}: {err}");
            assert!(err.to_string().contains(key), "{line}: {err}");
        }
        // A vertical sigma of its own (the surface layer's is about half).
        let text = "[wind]\nturbulence_model = \"von_karman\"\nturbulence_vertical_sd_mps = 0.2\n";
        let s = Scenario::from_toml_str(text, "t.toml").unwrap();
        assert_eq!(s.wind.turbulence_vertical_sd_mps, Some(0.2));
        // The edges are allowed.
        let edges = "[sensors]\ngnss_baseline_m = 10\ngnss_heading_mount_deg = 180\n";
        Scenario::from_toml_str(edges, "g.toml").unwrap();

        let fault = "[[fault]]\nat_s = 5\nkind = \"gnss_heading_lost\"\nduration_s = 3\n";
        let s = Scenario::from_toml_str(fault, "g.toml").unwrap();
        assert_eq!(s.faults[0].kind, FaultKind::GnssHeadingLost);
        let bad = "[[fault]]\nat_s = 5\nkind = \"gnss_heading_lost\"\nrate = 0.5\n";
        let err = Scenario::from_toml_str(bad, "g.toml").unwrap_err();
        assert!(err.to_string().contains("rate"), "{err}");
    }

    #[test]
    fn turbulence_model_keys_parse_and_check_their_ranges() {
        assert_eq!(WindConfig::default().turbulence_model, TurbulenceModel::Dryden);
        let explicit = Scenario::from_toml_str("[wind]\nturbulence_model = \"dryden\"\n", "t.toml").unwrap();
        assert_eq!(explicit, Scenario::default());
        let text =
            "[wind]\nturbulence_model = \"von_karman\"\nturbulence_sd_mps = 1.2\nturbulence_length_m = 150\n";
        let s = Scenario::from_toml_str(text, "t.toml").unwrap();
        assert_eq!(s.wind.turbulence_model, TurbulenceModel::VonKarman);
        assert_eq!(s.wind.turbulence_length_m, 150.0);
        // The edges are allowed.
        for l in ["10", "1000"] {
            let text = format!("[wind]\nturbulence_model = \"von_karman\"\nturbulence_length_m = {l}\n");
            Scenario::from_toml_str(&text, "t.toml").unwrap();
        }
        for (line, key) in [
            ("turbulence_length_m = 9.5", "wind.turbulence_length_m"),
            ("turbulence_length_m = 1001", "wind.turbulence_length_m"),
            ("turbulence_length_m = nan", "wind.turbulence_length_m"),
            ("turbulence_sd_mps = -0.1", "wind.turbulence_sd_mps"),
            (
                "turbulence_vertical_sd_mps = -0.2",
                "wind.turbulence_vertical_sd_mps",
            ),
            (
                "turbulence_vertical_length_m = 30",
                "wind.turbulence_vertical_length_m",
            ),
        ] {
            let text = format!("[wind]\nturbulence_model = \"von_karman\"\n{line}\n");
            let err = Scenario::from_toml_str(&text, "t.toml").unwrap_err();
            assert!(matches!(err, ScenarioError::Invalid { .. }), "{line}: {err}");
            assert!(err.to_string().starts_with("t.toml: "), "{line}: {err}");
            assert!(err.to_string().contains(key), "{line}: {err}");
        }
        // Dryden keeps its own, wider, ranges and its vertical keys.
        let dryden = "[wind]\nturbulence_length_m = 5\nturbulence_vertical_sd_mps = 0.2\nturbulence_vertical_length_m = 30\n";
        Scenario::from_toml_str(dryden, "t.toml").unwrap();
        let err = Scenario::from_toml_str("[wind]\nturbulence_model = \"karman\"\n", "t.toml").unwrap_err();
        assert!(err.to_string().starts_with("t.toml:2:"), "{err}");
    }

    #[test]
    fn key_hex_round_trip() {
        let key = parse_key_hex(&"0f".repeat(32)).unwrap();
        assert!(key.iter().all(|b| *b == 0x0f));
        assert!(parse_key_hex(&"zz".repeat(32)).is_err());
    }
}

/// A `[[mission]]` item of a scenario: a mission already on the autopilot
/// when the simulation starts, as one left from an earlier upload.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MissionItemConfig {
    /// "waypoint", "takeoff", "rtl", "land", or "do_change_speed" (a DO
    /// item: run at once, no position).
    pub command: String,
    /// North of home, m.
    #[serde(default)]
    pub north_m: f64,
    /// East of home, m.
    #[serde(default)]
    pub east_m: f64,
    /// Height above home, m.
    #[serde(default)]
    pub alt_m: f64,
    /// Waypoint hold time (param1), s.
    #[serde(default)]
    pub hold_s: f64,
}
