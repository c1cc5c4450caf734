//! Flight modes as each autopilot names and numbers them, and what they make
//! the simulated vehicle do.
//!
//! ArduCopter numbers modes in HEARTBEAT.custom_mode (COPTER_MODE enum); PX4
//! packs `(main_mode << 16) | (sub_mode << 24)` (px4_custom_mode.h).

/// Autopilot flavour.
#[derive(Debug, Clone, Copy, serde::Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// ArduCopter.
    #[default]
    Ardupilot,
    /// PX4 multicopter.
    Px4,
}

/// What the vehicle does in a mode (the sim has no RC pilot, so "manual"
/// modes behave as with centred sticks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Behaviour {
    /// Level attitude, altitude held, horizontal position free: drifts with the wind.
    Level,
    /// Hold the position where the mode was entered (LOITER, POSHOLD, BRAKE, HOLD, POSCTL).
    PositionHold,
    /// Follow the companion's targets (GUIDED, OFFBOARD).
    Guided,
    /// Climb to the take-off altitude, then hold (PX4 AUTO.TAKEOFF).
    Takeoff,
    /// Return above home and land.
    ReturnToLaunch,
    /// Descend and land where it is.
    Land,
    /// Fly the stored mission (ArduCopter AUTO, PX4 AUTO.MISSION).
    Mission,
}

/// A flight mode of one flavour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    /// Name as the ground stations show it ("GUIDED", "HOLD", ...).
    pub name: &'static str,
    /// HEARTBEAT.custom_mode value.
    pub custom_mode: u32,
    /// What the vehicle does.
    pub behaviour: Behaviour,
    /// A hold entered at speed brakes along a trajectory at this rate,
    /// m/s^2: PX4's HOLD and POSCTL at MPC_ACC_HOR's default, ArduCopter's
    /// LOITER and POSHOLD at LOIT_BRK_ACCEL's. `None`: the position loop
    /// stops it unshaped (ArduCopter's BRAKE is meant to stop hard).
    pub braking_mps2: Option<f64>,
}

const fn px4(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

/// ArduCopter modes we simulate (COPTER_MODE numbers).
const ARDUPILOT: &[Mode] = &[
    Mode {
        name: "STABILIZE",
        custom_mode: 0,
        behaviour: Behaviour::Level,
        braking_mps2: None,
    },
    Mode {
        name: "ALT_HOLD",
        custom_mode: 2,
        behaviour: Behaviour::Level,
        braking_mps2: None,
    },
    Mode {
        name: "AUTO",
        custom_mode: 3,
        behaviour: Behaviour::Mission,
        braking_mps2: None,
    },
    Mode {
        name: "GUIDED",
        custom_mode: 4,
        behaviour: Behaviour::Guided,
        braking_mps2: None,
    },
    Mode {
        name: "LOITER",
        custom_mode: 5,
        behaviour: Behaviour::PositionHold,
        braking_mps2: Some(2.5),
    },
    Mode {
        name: "RTL",
        custom_mode: 6,
        behaviour: Behaviour::ReturnToLaunch,
        braking_mps2: None,
    },
    Mode {
        name: "LAND",
        custom_mode: 9,
        behaviour: Behaviour::Land,
        braking_mps2: None,
    },
    Mode {
        name: "POSHOLD",
        custom_mode: 16,
        behaviour: Behaviour::PositionHold,
        braking_mps2: Some(2.5),
    },
    Mode {
        name: "BRAKE",
        custom_mode: 17,
        behaviour: Behaviour::PositionHold,
        braking_mps2: None,
    },
];

/// PX4 modes we simulate (main mode, sub mode).
const PX4: &[Mode] = &[
    Mode {
        name: "MANUAL",
        custom_mode: px4(1, 0),
        behaviour: Behaviour::Level,
        braking_mps2: None,
    },
    Mode {
        name: "ALTCTL",
        custom_mode: px4(2, 0),
        behaviour: Behaviour::Level,
        braking_mps2: None,
    },
    Mode {
        name: "POSCTL",
        custom_mode: px4(3, 0),
        behaviour: Behaviour::PositionHold,
        braking_mps2: Some(3.0),
    },
    Mode {
        name: "TAKEOFF",
        custom_mode: px4(4, 2),
        behaviour: Behaviour::Takeoff,
        braking_mps2: None,
    },
    Mode {
        name: "HOLD",
        custom_mode: px4(4, 3),
        behaviour: Behaviour::PositionHold,
        braking_mps2: Some(3.0),
    },
    Mode {
        name: "MISSION",
        custom_mode: px4(4, 4),
        behaviour: Behaviour::Mission,
        braking_mps2: None,
    },
    Mode {
        name: "RTL",
        custom_mode: px4(4, 5),
        behaviour: Behaviour::ReturnToLaunch,
        braking_mps2: None,
    },
    Mode {
        name: "LAND",
        custom_mode: px4(4, 6),
        behaviour: Behaviour::Land,
        braking_mps2: None,
    },
    Mode {
        name: "OFFBOARD",
        custom_mode: px4(6, 0),
        behaviour: Behaviour::Guided,
        braking_mps2: None,
    },
];

impl Mode {
    /// All modes of a flavour.
    pub fn all(flavour: Flavour) -> &'static [Mode] {
        match flavour {
            Flavour::Ardupilot => ARDUPILOT,
            Flavour::Px4 => PX4,
        }
    }

    /// Looks a mode up by name, case-insensitively ("AUTO.LOITER" is PX4's HOLD).
    pub fn from_name(flavour: Flavour, name: &str) -> Option<Mode> {
        let name = name.trim().to_ascii_uppercase();
        let name = match (flavour, name.as_str()) {
            (Flavour::Px4, "AUTO.LOITER" | "LOITER") => "HOLD".to_owned(),
            (Flavour::Px4, "AUTO.RTL") => "RTL".to_owned(),
            (Flavour::Px4, "AUTO.LAND") => "LAND".to_owned(),
            (Flavour::Px4, "AUTO.TAKEOFF") => "TAKEOFF".to_owned(),
            (Flavour::Px4, "AUTO.MISSION" | "AUTO") => "MISSION".to_owned(),
            _ => name,
        };
        Self::all(flavour).iter().copied().find(|m| m.name == name)
    }

    /// Looks a mode up by its HEARTBEAT.custom_mode value.
    pub fn from_custom_mode(flavour: Flavour, custom_mode: u32) -> Option<Mode> {
        Self::all(flavour)
            .iter()
            .copied()
            .find(|m| m.custom_mode == custom_mode)
    }

    /// The mode a MAV_CMD_DO_SET_MODE asks for (param2 = ArduCopter mode or
    /// PX4 main mode, param3 = PX4 sub mode).
    pub fn from_set_mode_params(flavour: Flavour, param2: f32, param3: f32) -> Option<Mode> {
        if !param2.is_finite() || param2 < 0.0 {
            return None;
        }
        let main = param2.round() as u32;
        match flavour {
            Flavour::Ardupilot => Self::from_custom_mode(flavour, main),
            Flavour::Px4 => {
                let sub = if param3.is_finite() && param3 >= 0.0 {
                    param3.round() as u32
                } else {
                    0
                };
                // Only AUTO has sub modes; PX4 ignores param3 for the others.
                let sub = if main == 4 { sub } else { 0 };
                Self::from_custom_mode(flavour, px4(main, sub))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_hold_encoding() {
        let hold = Mode::from_name(Flavour::Px4, "HOLD").unwrap();
        assert_eq!(hold.custom_mode, (4 << 16) | (3 << 24));
        assert_eq!(Mode::from_set_mode_params(Flavour::Px4, 4.0, 3.0), Some(hold));
        assert_eq!(Mode::from_name(Flavour::Px4, "auto.loiter"), Some(hold));
    }

    #[test]
    fn ardupilot_numbers() {
        for (name, n) in [
            ("STABILIZE", 0),
            ("GUIDED", 4),
            ("LOITER", 5),
            ("RTL", 6),
            ("LAND", 9),
            ("POSHOLD", 16),
            ("BRAKE", 17),
        ] {
            assert_eq!(Mode::from_name(Flavour::Ardupilot, name).unwrap().custom_mode, n);
        }
        assert_eq!(Mode::from_set_mode_params(Flavour::Ardupilot, 7.0, 0.0), None);
        assert_eq!(
            Mode::from_name(Flavour::Ardupilot, "AUTO").unwrap().custom_mode,
            3
        );
        let mission = Mode::from_set_mode_params(Flavour::Px4, 4.0, 4.0).unwrap();
        assert_eq!(mission.behaviour, Behaviour::Mission);
        assert_eq!(Mode::from_name(Flavour::Px4, "auto.mission"), Some(mission));
    }
}
