//! The core's input: typed, checked telemetry samples, as the daemon's
//! MAVLink adapter (`windhover::telemetry`) and every log reader produce
//! them. Nothing here knows MAVLink.

/// Which autopilot firmware is on the other end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// ArduPilot (ArduCopter).
    ArduPilot,
    /// PX4.
    Px4,
}

/// A flight mode as the autopilot's HEARTBEAT.custom_mode encodes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct FlightMode(pub u32);

impl FlightMode {
    /// The mode the daemon flies in: ArduCopter GUIDED (4); PX4 HOLD
    /// (AUTO main mode 4, LOITER sub mode 3).
    pub fn measuring(f: Flavour) -> FlightMode {
        match f {
            Flavour::ArduPilot => FlightMode(4),
            Flavour::Px4 => FlightMode(px4_custom_mode(4, 3)),
        }
    }

    /// The mode the self-calibration pattern flies in: GUIDED on
    /// ArduCopter (velocity targets), OFFBOARD on PX4 (main mode 6).
    pub fn pattern(f: Flavour) -> FlightMode {
        match f {
            Flavour::ArduPilot => FlightMode(4),
            Flavour::Px4 => FlightMode(px4_custom_mode(6, 0)),
        }
    }

    /// The mode that flies the autopilot's own mission: ArduCopter AUTO
    /// (3), PX4 AUTO.MISSION (main 4, sub 4).
    pub fn mission(f: Flavour) -> FlightMode {
        match f {
            Flavour::ArduPilot => FlightMode(3),
            Flavour::Px4 => FlightMode(px4_custom_mode(4, 4)),
        }
    }

    /// A readable name, for STATUSTEXT and results.
    pub fn name(self, f: Flavour) -> String {
        match f {
            Flavour::ArduPilot => match self.0 {
                0 => "STABILIZE".into(),
                2 => "ALT_HOLD".into(),
                3 => "AUTO".into(),
                4 => "GUIDED".into(),
                5 => "LOITER".into(),
                6 => "RTL".into(),
                9 => "LAND".into(),
                16 => "POSHOLD".into(),
                17 => "BRAKE".into(),
                n => format!("MODE{n}"),
            },
            Flavour::Px4 => {
                let (main, sub) = px4_main_sub(self.0);
                match (main, sub) {
                    (1, _) => "MANUAL".into(),
                    (2, _) => "ALTCTL".into(),
                    (3, _) => "POSCTL".into(),
                    (4, 2) => "TAKEOFF".into(),
                    (4, 3) => "HOLD".into(),
                    (4, 4) => "MISSION".into(),
                    (4, 5) => "RTL".into(),
                    (4, 6) => "LAND".into(),
                    (6, _) => "OFFBOARD".into(),
                    (m, s) => format!("PX4_{m}_{s}"),
                }
            }
        }
    }
}

/// PX4's custom_mode: main mode in bits 16-23, sub mode in bits 24-31.
pub fn px4_custom_mode(main: u8, sub: u8) -> u32 {
    (u32::from(main) << 16) | (u32::from(sub) << 24)
}

/// Split PX4's custom_mode into (main, sub).
pub fn px4_main_sub(custom_mode: u32) -> (u8, u8) {
    (
        ((custom_mode >> 16) & 0xff) as u8,
        ((custom_mode >> 24) & 0xff) as u8,
    )
}

/// An autopilot HEARTBEAT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heartbeat {
    /// The firmware.
    pub flavour: Flavour,
    /// Current mode.
    pub mode: FlightMode,
    /// Motors armed.
    pub armed: bool,
}

/// ATTITUDE, in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    /// Right wing down positive.
    pub roll_deg: f64,
    /// Nose up positive.
    pub pitch_deg: f64,
    /// Heading, [0, 360).
    pub yaw_deg: f64,
    /// Body rates, deg/s.
    pub rates_dps: [f64; 3],
}

/// GLOBAL_POSITION_INT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_msl_m: f64,
    /// Altitude above home (take-off), m.
    pub alt_rel_m: f64,
    /// Ground velocity north, east, down, m/s.
    pub vel_ned_mps: [f64; 3],
}

/// One ESC's report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EscReading {
    /// 0-based motor index.
    pub index: usize,
    /// Supply voltage, V.
    pub voltage_v: f64,
    /// Current, A.
    pub current_a: f64,
    /// Rotor speed, rpm.
    pub rpm: f64,
}

/// A GNSS heading: the vehicle's heading from a dual-antenna (or
/// moving-baseline) receiver, as the autopilot publishes it (GPS_RAW_INT
/// and GPS2_RAW `yaw`): in the vehicle's frame, the antennas' mounting
/// offset (GPS_YAW_OFFSET, GPS_MB1_OFS_*) already applied, independent of
/// the compass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssHeading {
    /// Degrees clockwise from true north, 0..360.
    pub heading_deg: f64,
    /// The receiver's own accuracy estimate, degrees (`hdg_acc`), where
    /// the autopilot sends one.
    pub accuracy_deg: Option<f64>,
}

/// The accelerometers' specific force (SCALED_IMU): the non-gravitational
/// force per unit mass, in the body frame (x forward, y right, z down),
/// m/s^2. Hovering level it reads (0, 0, -g).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecificForce {
    /// Forward, right, down, m/s^2.
    pub body_mps2: [f64; 3],
}

/// What the daemon learns from one message.
#[derive(Debug, Clone, PartialEq)]
pub enum Telemetry {
    /// Autopilot heartbeat.
    Heartbeat(Heartbeat),
    /// Attitude at vehicle time.
    Attitude(Attitude),
    /// Position and velocity.
    Position(Position),
    /// The accelerometers, at vehicle time.
    Imu(SpecificForce),
    /// Static pressure (Pa) and the barometer's temperature (degC).
    Pressure {
        /// Pa.
        pressure_pa: f64,
        /// degC.
        temperature_c: f64,
    },
    /// ESC telemetry for up to four motors.
    Esc(Vec<EscReading>),
    /// Motor outputs, PWM microseconds, from output 1.
    Servo(Vec<f64>),
    /// Battery remaining, percent.
    Battery {
        /// 0-100.
        remaining_pct: f64,
    },
    /// A GNSS receiver's report (GPS_RAW_INT is receiver 0, GPS2_RAW 1):
    /// its fix type (0-8, 3 = 3D, 6 = RTK fixed) and, from a dual-antenna
    /// or moving-baseline receiver, the heading.
    Gps {
        /// 0 for the first receiver, 1 for the second.
        receiver: u8,
        /// GPS_FIX_TYPE.
        fix_type: u8,
        /// The GNSS heading, where the receiver gives one.
        heading: Option<GnssHeading>,
    },
    /// An answer to a command.
    Ack {
        /// The command it answers.
        command: AckedCommand,
        /// The result.
        result: AckResult,
    },
    /// What the autopilot says of its own heading estimate.
    Heading(HeadingHealth),
    /// A message whose values failed the checks.
    Rejected(&'static str),
    /// RC_CHANNELS: the receiver's channels in microseconds (1-based
    /// channel i at index i - 1), or None when the receiver has no signal
    /// (no channels, zero signal strength, or values outside 800..2200).
    Rc(Option<Vec<u16>>),
    /// MISSION_ITEM_REACHED: the mission finished item `seq` (after its
    /// hold time) and moves on to the next.
    MissionReached(u16),
    /// MISSION_COUNT: how many items the mission has (ArduPilot counts its
    /// home item 0), sent to whoever asked.
    MissionCount {
        /// Items, 0..count-1.
        count: u16,
        /// Who it answers.
        target_system: u8,
        /// Who it answers.
        target_component: u8,
    },
    /// MISSION_ITEM_INT (or MISSION_ITEM): one item, sent to whoever asked.
    MissionItem {
        /// Its number.
        seq: u16,
        /// Its MAV_CMD id.
        command: u32,
        /// Who it answers.
        target_system: u8,
        /// Who it answers.
        target_component: u8,
    },
}

/// The autopilot's view of its heading estimate. Wind direction is the
/// autopilot's heading plus the lean we measure, so a heading error goes
/// one for one into the direction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeadingHealth {
    /// 1-sigma of the EKF's yaw, degrees (PX4 ODOMETRY pose covariance).
    pub yaw_sd_deg: Option<f64>,
    /// Heading innovation test ratio (PX4 ESTIMATOR_STATUS.mag_ratio,
    /// ArduPilot EKF_STATUS_REPORT.compass_variance): |innovation| over the
    /// 3-sigma gate; below 0.5 is good, 0.8 and above is bad.
    pub test_ratio: Option<f64>,
}

/// Which of the manoeuvre's commands a COMMAND_ACK answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AckedCommand {
    /// A flight mode change (MAV_CMD_DO_SET_MODE).
    SetMode,
    /// A yaw to a heading (ArduPilot's MAV_CMD_CONDITION_YAW).
    ConditionYaw,
    /// A reposition (MAV_CMD_DO_REPOSITION: PX4's yaw and go-to).
    Reposition,
    /// Any command the manoeuvre does not send.
    Other,
}

/// COMMAND_ACK result, as the manoeuvre cares about it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AckResult {
    /// Accepted (or in progress).
    Accepted,
    /// Try again later.
    TemporarilyRejected,
    /// Denied, unsupported, failed or cancelled.
    Refused(&'static str),
}
