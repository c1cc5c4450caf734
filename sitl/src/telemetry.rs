//! What the autopilot streams: the message set of each flavour, their
//! default rates on a fresh link, MAV_CMD_SET_MESSAGE_INTERVAL, and the
//! builders that turn the *estimated* state (never the truth) into messages.

use crate::scenario::Flavour;

/// Message ids we can stream or send on request.
pub mod id {
    /// HEARTBEAT.
    pub const HEARTBEAT: u32 = 0;
    /// SYS_STATUS.
    pub const SYS_STATUS: u32 = 1;
    /// GPS_RAW_INT.
    pub const GPS_RAW_INT: u32 = 24;
    /// GPS2_RAW (only with a dual-antenna GNSS, `sensors.gnss_heading`).
    pub const GPS2_RAW: u32 = 124;
    /// SCALED_IMU (off until asked for).
    pub const SCALED_IMU: u32 = 26;
    /// SCALED_PRESSURE.
    pub const SCALED_PRESSURE: u32 = 29;
    /// ATTITUDE.
    pub const ATTITUDE: u32 = 30;
    /// LOCAL_POSITION_NED.
    pub const LOCAL_POSITION_NED: u32 = 32;
    /// GLOBAL_POSITION_INT.
    pub const GLOBAL_POSITION_INT: u32 = 33;
    /// SERVO_OUTPUT_RAW.
    pub const SERVO_OUTPUT_RAW: u32 = 36;
    /// MISSION_CURRENT.
    pub const MISSION_CURRENT: u32 = 42;
    /// RC_CHANNELS.
    pub const RC_CHANNELS: u32 = 65;
    /// BATTERY_STATUS.
    pub const BATTERY_STATUS: u32 = 147;
    /// AUTOPILOT_VERSION (on request only).
    pub const AUTOPILOT_VERSION: u32 = 148;
    /// WIND (ArduPilot).
    pub const WIND: u32 = 168;
    /// EKF_STATUS_REPORT (ArduPilot).
    pub const EKF_STATUS_REPORT: u32 = 193;
    /// HOME_POSITION (on request only).
    pub const HOME_POSITION: u32 = 242;
    /// ESC_STATUS (PX4).
    pub const ESC_STATUS: u32 = 291;
    /// ODOMETRY (PX4 sends it; its pose covariance carries the EKF's yaw variance).
    pub const ODOMETRY: u32 = 331;
    /// ESC_TELEMETRY_1_TO_4 (ArduPilot).
    pub const ESC_TELEMETRY_1_TO_4: u32 = 11030;
    /// ESC_TELEMETRY_5_TO_8 (ArduPilot).
    pub const ESC_TELEMETRY_5_TO_8: u32 = 11031;
    /// ESC_TELEMETRY_9_TO_12 (ArduPilot).
    pub const ESC_TELEMETRY_9_TO_12: u32 = 11032;
}

/// One periodic message.
#[derive(Debug, Clone)]
pub(crate) struct Stream {
    pub id: u32,
    pub default_interval_s: Option<f64>,
    pub interval_s: Option<f64>,
    pub next_s: f64,
}

/// The periodic messages of a link.
#[derive(Debug, Clone)]
pub(crate) struct Streams {
    pub list: Vec<Stream>,
}

/// Default rates (Hz; 0 = off until asked for) on a fresh link.
pub(crate) fn defaults(flavour: Flavour) -> &'static [(u32, f64)] {
    use id::*;
    match flavour {
        // Like ArduCopter's SRx_* defaults on a GCS link: position and
        // attitude at a few Hz, ESC and servo telemetry off until requested.
        Flavour::Ardupilot => &[
            (HEARTBEAT, 1.0),
            (SYS_STATUS, 1.0),
            (GPS_RAW_INT, 1.0),
            // In the same group as GPS_RAW_INT (SR_EXT_STAT); sent only
            // when there is a second receiver.
            (GPS2_RAW, 1.0),
            (SCALED_PRESSURE, 1.0),
            (SCALED_IMU, 0.0),
            (ATTITUDE, 4.0),
            (LOCAL_POSITION_NED, 2.0),
            (GLOBAL_POSITION_INT, 2.0),
            (SERVO_OUTPUT_RAW, 0.0),
            (RC_CHANNELS, 2.0),
            (MISSION_CURRENT, 1.0),
            (BATTERY_STATUS, 1.0),
            (WIND, 0.0),
            (EKF_STATUS_REPORT, 1.0),
            (ESC_TELEMETRY_1_TO_4, 0.0),
            (ESC_TELEMETRY_5_TO_8, 0.0),
            (ESC_TELEMETRY_9_TO_12, 0.0),
        ],
        // Like PX4's "normal" MAVLink mode, trimmed to what we model.
        Flavour::Px4 => &[
            (HEARTBEAT, 1.0),
            (SYS_STATUS, 1.0),
            (GPS_RAW_INT, 1.0),
            // Sent only when there is a second receiver.
            (GPS2_RAW, 1.0),
            (SCALED_PRESSURE, 1.0),
            (SCALED_IMU, 0.0),
            (ATTITUDE, 10.0),
            (LOCAL_POSITION_NED, 5.0),
            (GLOBAL_POSITION_INT, 5.0),
            (SERVO_OUTPUT_RAW, 0.0),
            (RC_CHANNELS, 2.0),
            (MISSION_CURRENT, 1.0),
            (BATTERY_STATUS, 0.5),
            (ESC_STATUS, 0.0),
            (ODOMETRY, 0.0),
        ],
    }
}

impl Streams {
    pub fn new(flavour: Flavour) -> Self {
        let list = defaults(flavour)
            .iter()
            .map(|&(id, hz)| {
                let interval = (hz > 0.0).then(|| 1.0 / hz);
                Stream {
                    id,
                    default_interval_s: interval,
                    interval_s: interval,
                    next_s: 0.0,
                }
            })
            .collect();
        Self { list }
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, else the
    /// interval in microseconds. False if we cannot stream that message.
    pub fn set_interval(&mut self, msg_id: u32, interval_us: f32, now_s: f64) -> bool {
        let Some(s) = self.list.iter_mut().find(|s| s.id == msg_id) else {
            return false;
        };
        if !interval_us.is_finite() {
            return false;
        }
        s.interval_s = if interval_us < -0.5 {
            None
        } else if interval_us.abs() < 0.5 {
            s.default_interval_s
        } else if interval_us > 0.0 {
            // Faster than the physics rate makes no sense; clamp like a
            // real scheduler would.
            Some((f64::from(interval_us) * 1e-6).max(1.0 / crate::physics::PHYSICS_HZ))
        } else {
            return false;
        };
        s.next_s = now_s;
        true
    }

    /// Current interval of a message, s (None = off or unknown).
    pub fn interval_s(&self, msg_id: u32) -> Option<f64> {
        self.list
            .iter()
            .find(|s| s.id == msg_id)
            .and_then(|s| s.interval_s)
    }
}

pub(crate) fn cdeg_heading(yaw_rad: f64) -> u16 {
    let d = yaw_rad.to_degrees().rem_euclid(360.0);
    ((d * 100.0).round() as u32 % 36000) as u16
}

/// A heading as the GNSS messages' `yaw` carries it: centidegrees in
/// 1..=36000, north sent as 36000 because 0 means "no heading".
pub(crate) fn cdeg_yaw(deg: f64) -> u16 {
    // rem_euclid leaves [0, 360): at most 36000 once rounded.
    let c = (deg.rem_euclid(360.0) * 100.0).round() as u16;
    if c == 0 {
        36000
    } else {
        c
    }
}

pub(crate) fn sat_u16(x: f64) -> u16 {
    x.round().clamp(0.0, f64::from(u16::MAX - 1)) as u16
}

pub(crate) fn sat_i16(x: f64) -> i16 {
    x.round().clamp(f64::from(i16::MIN + 1), f64::from(i16::MAX - 1)) as i16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gnss_yaw_sends_north_as_36000_and_never_0() {
        assert_eq!(cdeg_yaw(0.0), 36000);
        assert_eq!(cdeg_yaw(360.0), 36000);
        // Rounds to 0 or to 36000: north either way.
        assert_eq!(cdeg_yaw(0.004), 36000);
        assert_eq!(cdeg_yaw(359.996), 36000);
        assert_eq!(cdeg_yaw(0.01), 1);
        assert_eq!(cdeg_yaw(90.0), 9000);
        assert_eq!(cdeg_yaw(-90.0), 27000);
        assert_eq!(cdeg_yaw(359.99), 35999);
        // The course over ground keeps 0..35999.
        assert_eq!(cdeg_heading(0.0), 0);
    }
}
