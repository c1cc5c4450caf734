//! The motors' geometry: each motor's number as the autopilot reports it
//! and its azimuth. The presets number the common layouts as ArduPilot and
//! PX4 do.

use serde::{Deserialize, Serialize};

/// One motor: its number as the autopilot reports it and its azimuth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    /// 1-based motor number (ESC index + 1, SERVO output order).
    pub number: u8,
    /// Degrees clockwise from the nose.
    pub azimuth_deg: f64,
}

/// Motor layouts as the autopilots number them (azimuth clockwise from the nose).
pub fn motor_preset(name: &str) -> Option<Vec<Motor>> {
    // ArduPilot AP_MotorsMatrix: quad X M1 front-right, M2 rear-left,
    // M3 front-left, M4 rear-right; PX4's quad_x mixer numbers the same way.
    let az: &[f64] = match name {
        "quad-x-ardupilot" | "quad-x-px4" => &[45.0, 225.0, 315.0, 135.0],
        // ArduPilot hexa X: M1 90 (right), M2 270, M3 330, M4 150, M5 30, M6 210.
        "hexa-x" => &[90.0, 270.0, 330.0, 150.0, 30.0, 210.0],
        // ArduPilot octo X: 22.5, 202.5, 337.5, 157.5, 67.5, 247.5, 292.5, 112.5.
        "octo-x" => &[22.5, 202.5, 337.5, 157.5, 67.5, 247.5, 292.5, 112.5],
        _ => return None,
    };
    Some(
        az.iter()
            .enumerate()
            .map(|(i, &a)| Motor {
                number: (i + 1) as u8,
                azimuth_deg: a,
            })
            .collect(),
    )
}
