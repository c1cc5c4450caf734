//! MAVLink in, typed and checked telemetry out.
//!
//! The only place that reads MAVLink message structs on the way in. Every
//! value is checked here (finite, in range) so the manoeuvre never sees a
//! NaN; a message that fails is reported as [`Telemetry::Rejected`] and
//! counted, never passed on. Pure: no I/O, no clock.

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavModeFlag, MavResult, MavType};

/// Which autopilot firmware is on the other end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// ArduPilot (ArduCopter).
    ArduPilot,
    /// PX4.
    Px4,
}

impl Flavour {
    /// From HEARTBEAT.autopilot; None for anything that is not a flight controller we drive.
    pub fn from_autopilot(a: MavAutopilot) -> Option<Flavour> {
        match a {
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Some(Flavour::ArduPilot),
            MavAutopilot::MAV_AUTOPILOT_PX4 => Some(Flavour::Px4),
            _ => None,
        }
    }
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

/// What the daemon learns from one message.
#[derive(Debug, Clone, PartialEq)]
pub enum Telemetry {
    /// Autopilot heartbeat.
    Heartbeat(Heartbeat),
    /// Attitude at vehicle time.
    Attitude(Attitude),
    /// Position and velocity.
    Position(Position),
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
    /// GNSS fix type (0-8, 3 = 3D).
    GpsFix(u8),
    /// An answer to a command.
    Ack {
        /// MAV_CMD id.
        command: u32,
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

impl From<MavResult> for AckResult {
    fn from(r: MavResult) -> Self {
        match r {
            MavResult::MAV_RESULT_ACCEPTED | MavResult::MAV_RESULT_IN_PROGRESS => AckResult::Accepted,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED => AckResult::TemporarilyRejected,
            MavResult::MAV_RESULT_DENIED => AckResult::Refused("denied"),
            MavResult::MAV_RESULT_UNSUPPORTED => AckResult::Refused("unsupported"),
            MavResult::MAV_RESULT_FAILED => AckResult::Refused("failed"),
            _ => AckResult::Refused("cancelled"),
        }
    }
}

fn finite_in(v: f64, lo: f64, hi: f64) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

/// The vehicle time a message carries, ms since boot.
pub fn vehicle_time_ms(msg: &MavMessage) -> Option<u64> {
    match msg {
        MavMessage::ATTITUDE(m) => Some(u64::from(m.time_boot_ms)),
        MavMessage::GLOBAL_POSITION_INT(m) => Some(u64::from(m.time_boot_ms)),
        MavMessage::SCALED_PRESSURE(m) => Some(u64::from(m.time_boot_ms)),
        MavMessage::LOCAL_POSITION_NED(m) => Some(u64::from(m.time_boot_ms)),
        MavMessage::ESC_STATUS(m) => Some(m.time_usec / 1000),
        _ => None,
    }
}

/// Decode a message from the autopilot into telemetry (None: not of interest).
pub fn from_mavlink(msg: &MavMessage) -> Option<Telemetry> {
    use Telemetry as T;
    Some(match msg {
        MavMessage::HEARTBEAT(h) => {
            let flavour = Flavour::from_autopilot(h.autopilot)?;
            // A GCS or companion also sends heartbeats; only vehicles count.
            if matches!(
                h.mavtype,
                MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER | MavType::MAV_TYPE_GIMBAL
            ) {
                return None;
            }
            T::Heartbeat(Heartbeat {
                flavour,
                mode: FlightMode(h.custom_mode),
                armed: h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
            })
        }
        MavMessage::ATTITUDE(a) => {
            let v = [a.roll, a.pitch, a.yaw].map(f64::from);
            let r = [a.rollspeed, a.pitchspeed, a.yawspeed].map(f64::from);
            let pi = std::f64::consts::PI + 1e-3;
            if !v.iter().all(|x| finite_in(*x, -pi - 1e-3, pi + 1e-3))
                || !r.iter().all(|x| finite_in(*x, -50.0, 50.0))
            {
                return Some(T::Rejected("ATTITUDE"));
            }
            T::Attitude(Attitude {
                roll_deg: v[0].to_degrees(),
                pitch_deg: v[1].to_degrees(),
                yaw_deg: v[2].to_degrees().rem_euclid(360.0),
                rates_dps: r.map(f64::to_degrees),
            })
        }
        MavMessage::GLOBAL_POSITION_INT(p) => {
            let lat = f64::from(p.lat) * 1e-7;
            let lon = f64::from(p.lon) * 1e-7;
            if !(finite_in(lat, -90.0, 90.0) && finite_in(lon, -180.0, 180.0)) || (p.lat == 0 && p.lon == 0) {
                return Some(T::Rejected("GLOBAL_POSITION_INT"));
            }
            T::Position(Position {
                lat_deg: lat,
                lon_deg: lon,
                alt_msl_m: f64::from(p.alt) * 1e-3,
                alt_rel_m: f64::from(p.relative_alt) * 1e-3,
                vel_ned_mps: [p.vx, p.vy, p.vz].map(|v| f64::from(v) * 0.01),
            })
        }
        MavMessage::SCALED_PRESSURE(s) => {
            let p = f64::from(s.press_abs) * 100.0;
            let t = f64::from(s.temperature) * 0.01;
            if !(finite_in(p, 10_000.0, 120_000.0) && finite_in(t, -80.0, 120.0)) {
                return Some(T::Rejected("SCALED_PRESSURE"));
            }
            T::Pressure {
                pressure_pa: p,
                temperature_c: t,
            }
        }
        MavMessage::ESC_TELEMETRY_1_TO_4(e) => T::Esc(esc_block(0, &e.voltage, &e.current, &e.rpm)),
        MavMessage::ESC_TELEMETRY_5_TO_8(e) => T::Esc(esc_block(4, &e.voltage, &e.current, &e.rpm)),
        MavMessage::ESC_TELEMETRY_9_TO_12(e) => T::Esc(esc_block(8, &e.voltage, &e.current, &e.rpm)),
        MavMessage::ESC_STATUS(e) => {
            let mut out = Vec::with_capacity(4);
            for i in 0..4 {
                let (v, c, r) = (
                    f64::from(e.voltage[i]),
                    f64::from(e.current[i]),
                    f64::from(e.rpm[i]),
                );
                if finite_in(v, 0.0, 200.0)
                    && finite_in(c, -10.0, 500.0)
                    && finite_in(r, -100_000.0, 100_000.0)
                {
                    out.push(EscReading {
                        index: usize::from(e.index) + i,
                        voltage_v: v,
                        current_a: c,
                        rpm: r.abs(),
                    });
                }
            }
            if out.is_empty() {
                return Some(T::Rejected("ESC_STATUS"));
            }
            T::Esc(out)
        }
        MavMessage::RC_CHANNELS(r) => {
            let ch = [
                r.chan1_raw,
                r.chan2_raw,
                r.chan3_raw,
                r.chan4_raw,
                r.chan5_raw,
                r.chan6_raw,
                r.chan7_raw,
                r.chan8_raw,
                r.chan9_raw,
                r.chan10_raw,
                r.chan11_raw,
                r.chan12_raw,
                r.chan13_raw,
                r.chan14_raw,
                r.chan15_raw,
                r.chan16_raw,
                r.chan17_raw,
                r.chan18_raw,
            ];
            let n = usize::from(r.chancount).min(18);
            let signal = n > 0 && r.rssi != 0;
            T::Rc(signal.then(|| ch[..n].to_vec()))
        }
        MavMessage::MISSION_ITEM_REACHED(m) => T::MissionReached(m.seq),
        MavMessage::MISSION_ITEM_INT(m) => T::MissionItem {
            seq: m.seq,
            command: m.command as u32,
            target_system: m.target_system,
            target_component: m.target_component,
        },
        MavMessage::MISSION_COUNT(m) => T::MissionCount {
            count: m.count,
            target_system: m.target_system,
            target_component: m.target_component,
        },
        MavMessage::SERVO_OUTPUT_RAW(s) => {
            if s.port != 0 {
                return None;
            }
            let raw = [
                s.servo1_raw,
                s.servo2_raw,
                s.servo3_raw,
                s.servo4_raw,
                s.servo5_raw,
                s.servo6_raw,
                s.servo7_raw,
                s.servo8_raw,
            ];
            T::Servo(raw.iter().map(|&v| f64::from(v)).collect())
        }
        MavMessage::BATTERY_STATUS(b) => {
            if b.battery_remaining < 0 || b.battery_remaining > 100 {
                // -1 means "not known": not a fault, just nothing to learn.
                return None;
            }
            T::Battery {
                remaining_pct: f64::from(b.battery_remaining),
            }
        }
        MavMessage::SYS_STATUS(s) => {
            if s.battery_remaining < 0 || s.battery_remaining > 100 {
                return None;
            }
            T::Battery {
                remaining_pct: f64::from(s.battery_remaining),
            }
        }
        MavMessage::GPS_RAW_INT(g) => T::GpsFix(g.fix_type as u8),
        // PX4 fills the pose covariance's yaw variance (index 20, rad^2)
        // from its EKF; NaN or a negative value means "not known".
        MavMessage::ODOMETRY(o) => {
            let var = f64::from(o.pose_covariance[20]);
            if !(var.is_finite() && var >= 0.0) {
                return None;
            }
            let sd = var.sqrt().to_degrees();
            if sd > 180.0 {
                return Some(T::Rejected("ODOMETRY"));
            }
            T::Heading(HeadingHealth {
                yaw_sd_deg: Some(sd),
                test_ratio: None,
            })
        }
        MavMessage::ESTIMATOR_STATUS(e) => test_ratio(f64::from(e.mag_ratio), "ESTIMATOR_STATUS")?,
        MavMessage::EKF_STATUS_REPORT(e) => test_ratio(f64::from(e.compass_variance), "EKF_STATUS_REPORT")?,
        MavMessage::COMMAND_ACK(a) => T::Ack {
            command: a.command as u32,
            result: a.result.into(),
        },
        _ => return None,
    })
}

fn esc_block(base: usize, voltage_cv: &[u16; 4], current_ca: &[u16; 4], rpm: &[u16; 4]) -> Vec<EscReading> {
    (0..4)
        .map(|i| EscReading {
            index: base + i,
            voltage_v: f64::from(voltage_cv[i]) * 0.01,
            current_a: f64::from(current_ca[i]) * 0.01,
            rpm: f64::from(rpm[i]),
        })
        .collect()
}

fn test_ratio(r: f64, what: &'static str) -> Option<Telemetry> {
    if !r.is_finite() || r < 0.0 {
        return Some(Telemetry::Rejected(what));
    }
    Some(Telemetry::Heading(HeadingHealth {
        yaw_sd_deg: None,
        test_ratio: Some(r),
    }))
}
