//! What windhover says on the link, as MAVLink messages.
//!
//! Encodes the manoeuvre's abstract commands for the autopilot's flavour,
//! our own HEARTBEAT, stream requests, STATUSTEXT, WIND and WIND_COV. Pure.

use apm::{MavCmd, MavMessage};
use mavlink::dialects::ardupilotmega as apm;
use mavlink::MessageData;

use crate::estimator::circular::wrap_180;
use crate::manoeuvre::{Command, Severity};
use crate::telemetry::{px4_main_sub, Flavour};

/// DO_SET_MODE's param1: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, so that param2
/// (and PX4's param3) is the autopilot's own mode.
const CUSTOM_MODE: f32 = apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;

/// Who we talk to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    /// The autopilot's system id.
    pub system: u8,
    /// The autopilot's component id.
    pub component: u8,
}

/// A COMMAND_LONG to `t` with params 1-7 (first transmission).
pub fn command_long(t: Target, command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: t.system,
        target_component: t.component,
        confirmation: 0,
    })
}

/// Encode a manoeuvre command for this autopilot.
pub fn encode(cmd: &Command, flavour: Flavour, t: Target, time_boot_ms: u32) -> MavMessage {
    match (cmd, flavour) {
        (Command::SetMode(m), Flavour::ArduPilot) => command_long(
            t,
            MavCmd::MAV_CMD_DO_SET_MODE,
            // param2 = copter mode.
            [CUSTOM_MODE, m.0 as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        (Command::SetMode(m), Flavour::Px4) => {
            let (main, sub) = px4_main_sub(m.0);
            command_long(
                t,
                MavCmd::MAV_CMD_DO_SET_MODE,
                [CUSTOM_MODE, f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0],
            )
        }
        (
            Command::Yaw {
                heading_deg,
                rate_dps,
                clockwise,
            },
            Flavour::ArduPilot,
        ) => command_long(
            t,
            MavCmd::MAV_CMD_CONDITION_YAW,
            // angle, rate, direction (1 cw, 0 shortest), 0 = absolute.
            [
                *heading_deg as f32,
                *rate_dps as f32,
                if *clockwise { 1.0 } else { 0.0 },
                0.0,
                0.0,
                0.0,
                0.0,
            ],
        ),
        (Command::Yaw { heading_deg, .. }, Flavour::Px4) => command_long(
            t,
            MavCmd::MAV_CMD_DO_REPOSITION,
            // Ground speed default, no flags, yaw, NaN position = stay here.
            // PX4's navigator copies param4 into the position setpoint's yaw
            // unconverted (rep->current.yaw = cmd.param4), which is radians.
            [
                -1.0,
                0.0,
                0.0,
                wrap_180(*heading_deg).to_radians() as f32,
                f32::NAN,
                f32::NAN,
                f32::NAN,
            ],
        ),
        (
            Command::GoTo {
                lat_deg,
                lon_deg,
                alt_rel_m,
                ..
            },
            Flavour::ArduPilot,
        ) => {
            use apm::PositionTargetTypemask as M;
            // Position only: ignore velocity, acceleration, yaw and yaw rate,
            // so the heading stays where the turn left it.
            let mask = M::POSITION_TARGET_TYPEMASK_VX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | M::POSITION_TARGET_TYPEMASK_YAW_IGNORE
                | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(apm::SET_POSITION_TARGET_GLOBAL_INT_DATA {
                time_boot_ms,
                lat_int: (lat_deg * 1e7).round() as i32,
                lon_int: (lon_deg * 1e7).round() as i32,
                alt: *alt_rel_m as f32,
                type_mask: mask,
                target_system: t.system,
                target_component: t.component,
                coordinate_frame: apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                ..Default::default()
            })
        }
        (
            Command::GoTo {
                lat_deg,
                lon_deg,
                alt_msl_m,
                ..
            },
            Flavour::Px4,
        ) => command_long(
            t,
            MavCmd::MAV_CMD_DO_REPOSITION,
            // PX4 takes COMMAND_LONG lat/lon as float degrees and AMSL altitude.
            [
                -1.0,
                0.0,
                0.0,
                f32::NAN,
                *lat_deg as f32,
                *lon_deg as f32,
                *alt_msl_m as f32,
            ],
        ),
        (
            Command::Velocity {
                vn_mps,
                ve_mps,
                vd_mps,
                heading_deg,
            },
            _,
        ) => {
            use apm::PositionTargetTypemask as M;
            // Velocity and yaw, in the local NED frame: what ArduCopter's
            // GUIDED (mode_guided.cpp, velocity control) and PX4's OFFBOARD
            // both take. Yaw in radians.
            let mask = M::POSITION_TARGET_TYPEMASK_X_IGNORE
                | M::POSITION_TARGET_TYPEMASK_Y_IGNORE
                | M::POSITION_TARGET_TYPEMASK_Z_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms,
                vx: *vn_mps as f32,
                vy: *ve_mps as f32,
                vz: *vd_mps as f32,
                yaw: wrap_180(*heading_deg).to_radians() as f32,
                type_mask: mask,
                target_system: t.system,
                target_component: t.component,
                coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
                ..Default::default()
            })
        }
    }
}

/// What [`encode`] sends for a command, in words for the log: the message
/// or MAV_CMD by its MAVLink name, and its figures.
pub fn describe(cmd: &Command, flavour: Flavour) -> String {
    match (cmd, flavour) {
        (Command::SetMode(m), _) => format!("MAV_CMD_DO_SET_MODE {}", m.name(flavour)),
        (
            Command::Yaw {
                heading_deg,
                rate_dps,
                clockwise,
            },
            Flavour::ArduPilot,
        ) => format!(
            "MAV_CMD_CONDITION_YAW to {heading_deg:.1} deg at {rate_dps:.0} deg/s{}",
            if *clockwise { ", clockwise" } else { "" }
        ),
        (Command::Yaw { heading_deg, .. }, Flavour::Px4) => {
            format!("MAV_CMD_DO_REPOSITION here, heading {heading_deg:.1} deg")
        }
        (Command::GoTo { alt_rel_m, .. }, Flavour::ArduPilot) => {
            format!("SET_POSITION_TARGET_GLOBAL_INT to {alt_rel_m:.1} m above take-off")
        }
        (
            Command::GoTo {
                alt_rel_m, alt_msl_m, ..
            },
            Flavour::Px4,
        ) => format!(
            "MAV_CMD_DO_REPOSITION to {alt_rel_m:.1} m above take-off ({alt_msl_m:.1} m above sea level)"
        ),
        (
            Command::Velocity {
                vn_mps,
                ve_mps,
                vd_mps,
                heading_deg,
            },
            _,
        ) => format!(
            "SET_POSITION_TARGET_LOCAL_NED {vn_mps:.2} m/s north, {ve_mps:.2} east, {vd_mps:.2} down, \
             heading {heading_deg:.1} deg"
        ),
    }
}

/// Each MAV_CMD beside its name, the variant's own identifier.
macro_rules! named_commands {
    ($($cmd:ident),* $(,)?) => {
        [$((MavCmd::$cmd, stringify!($cmd))),*]
    };
}

/// The commands [`command_name`] names: those a ground station, a mission
/// or windhover itself uses. A few are deprecated in the spec; missions and
/// ground stations still send them.
#[allow(deprecated)]
const NAMED_COMMANDS: [(MavCmd, &str); 40] = named_commands![
    MAV_CMD_NAV_WAYPOINT,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_LOITER_TURNS,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_LOITER_TO_ALT,
    MAV_CMD_NAV_SPLINE_WAYPOINT,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_CONDITION_DELAY,
    MAV_CMD_CONDITION_CHANGE_ALT,
    MAV_CMD_CONDITION_DISTANCE,
    MAV_CMD_CONDITION_YAW,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_DO_JUMP,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_SET_HOME,
    MAV_CMD_DO_SET_RELAY,
    MAV_CMD_DO_SET_SERVO,
    MAV_CMD_DO_REPOSITION,
    MAV_CMD_DO_SET_ROI_LOCATION,
    MAV_CMD_DO_SET_ROI,
    MAV_CMD_DO_DIGICAM_CONTROL,
    MAV_CMD_DO_MOUNT_CONTROL,
    MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_REQUEST_PROTOCOL_VERSION,
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    MAV_CMD_IMAGE_START_CAPTURE,
    MAV_CMD_USER_1,
    MAV_CMD_USER_2,
    MAV_CMD_USER_3,
    MAV_CMD_USER_4,
    MAV_CMD_USER_5,
];

/// A MAV_CMD by the name the MAVLink spec gives it ("MAV_CMD_USER_1"),
/// for the commands a ground station, a mission or windhover itself uses;
/// any other as `MAV_CMD` and its number. The mavlink crate names its
/// enums only through Debug, which is not for people.
pub fn command_name(id: u32) -> String {
    match NAMED_COMMANDS.iter().find(|(cmd, _)| *cmd as u32 == id) {
        Some((_, name)) => name.to_string(),
        None => format!("MAV_CMD {id}"),
    }
}

/// A HEARTBEAT's vehicle type in words ("quadrotor"); `MAV_TYPE` and its
/// number for one a multicopter's autopilot would not send.
pub fn vehicle_type(t: apm::MavType) -> String {
    use apm::MavType as T;
    let name = match t {
        T::MAV_TYPE_GENERIC => "generic vehicle",
        T::MAV_TYPE_FIXED_WING => "fixed wing",
        T::MAV_TYPE_QUADROTOR => "quadrotor",
        T::MAV_TYPE_COAXIAL => "coaxial helicopter",
        T::MAV_TYPE_HELICOPTER => "helicopter",
        T::MAV_TYPE_HEXAROTOR => "hexarotor",
        T::MAV_TYPE_OCTOROTOR => "octorotor",
        T::MAV_TYPE_TRICOPTER => "tricopter",
        T::MAV_TYPE_VTOL_TAILSITTER_DUOROTOR
        | T::MAV_TYPE_VTOL_TAILSITTER_QUADROTOR
        | T::MAV_TYPE_VTOL_TILTROTOR
        | T::MAV_TYPE_VTOL_FIXEDROTOR
        | T::MAV_TYPE_VTOL_TAILSITTER
        | T::MAV_TYPE_VTOL_TILTWING
        | T::MAV_TYPE_VTOL_RESERVED5 => "VTOL",
        T::MAV_TYPE_DODECAROTOR => "dodecarotor",
        T::MAV_TYPE_DECAROTOR => "decarotor",
        T::MAV_TYPE_GENERIC_MULTIROTOR => "multirotor",
        _ => return format!("MAV_TYPE {}", t as u32),
    };
    name.to_string()
}

/// Our 1 Hz HEARTBEAT: an onboard computer, not an autopilot.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: apm::MavModeFlag::empty(),
        system_status: apm::MavState::MAV_STATE_ACTIVE,
        mavlink_version: apm::MINOR_MAVLINK_VERSION,
    })
}

/// Message ids and rates (Hz) the measurement needs.
pub fn stream_requests(flavour: Flavour) -> Vec<(u32, f32)> {
    let esc = match flavour {
        Flavour::ArduPilot => apm::ESC_TELEMETRY_1_TO_4_DATA::ID,
        Flavour::Px4 => apm::ESC_STATUS_DATA::ID,
    };
    let mut v = vec![
        (apm::ATTITUDE_DATA::ID, 25.0),
        (apm::GLOBAL_POSITION_INT_DATA::ID, 10.0),
        (apm::SCALED_PRESSURE_DATA::ID, 5.0),
        (esc, 10.0),
        (apm::SERVO_OUTPUT_RAW_DATA::ID, 10.0),
        // 5 Hz: a dual-antenna receiver's heading comes with it, and a
        // dwell averages it.
        (apm::GPS_RAW_INT_DATA::ID, 5.0),
        (apm::GPS2_RAW_DATA::ID, 5.0),
        (apm::BATTERY_STATUS_DATA::ID, 1.0),
        // The accelerometers: the wind's time series through a turn.
        (apm::SCALED_IMU_DATA::ID, 25.0),
    ];
    match flavour {
        Flavour::ArduPilot => {
            // For hexa and octo frames.
            v.push((apm::ESC_TELEMETRY_5_TO_8_DATA::ID, 10.0));
            // The compass test ratio.
            v.push((apm::EKF_STATUS_REPORT_DATA::ID, 1.0));
        }
        Flavour::Px4 => {
            // The EKF's yaw variance.
            v.push((apm::ODOMETRY_DATA::ID, 2.0));
            // The heading test ratio.
            v.push((apm::ESTIMATOR_STATUS_DATA::ID, 1.0));
        }
    }
    v
}

/// MAV_CMD_SET_MESSAGE_INTERVAL for one stream.
pub fn set_message_interval(t: Target, message_id: u32, hz: f32) -> MavMessage {
    command_long(
        t,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [message_id as f32, 1.0e6 / hz, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// A STATUSTEXT (cut to the 50 characters MAVLink allows).
pub fn statustext(severity: Severity, text: &str) -> MavMessage {
    let sev = match severity {
        Severity::Info => apm::MavSeverity::MAV_SEVERITY_INFO,
        Severity::Warning => apm::MavSeverity::MAV_SEVERITY_WARNING,
    };
    let mut cut = String::new();
    for ch in text.chars() {
        if cut.len() + ch.len_utf8() > 50 {
            break;
        }
        cut.push(ch);
    }
    MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
        severity: sev,
        text: cut.as_str().into(),
        ..Default::default()
    })
}

/// WIND (168): direction the wind comes from in -180..180 as ArduPilot
/// sends it, horizontal speed, no vertical speed.
pub fn wind(from_deg: f64, speed_mps: f64) -> MavMessage {
    MavMessage::WIND(apm::WIND_DATA {
        direction: wrap_180(from_deg) as f32,
        speed: speed_mps as f32,
        speed_z: 0.0,
    })
}

/// WIND_COV (231): the air's motion north/east, the wind's variability
/// (`var_horiz`: despite the name a 1-sigma, m/s, of the wind's horizontal
/// fluctuation; NaN where unknown), the estimate's 1-sigma
/// (`horiz_accuracy`, m/s; 0 where unknown) and the altitude it was
/// measured at.
pub fn wind_cov(
    time_usec: u64,
    wind_n: f64,
    wind_e: f64,
    variability: f64,
    accuracy: f64,
    alt_msl: f64,
) -> MavMessage {
    MavMessage::WIND_COV(apm::WIND_COV_DATA {
        time_usec,
        wind_x: wind_n as f32,
        wind_y: wind_e as f32,
        wind_z: 0.0,
        var_horiz: variability as f32,
        var_vert: f32::NAN,
        wind_alt: alt_msl as f32,
        horiz_accuracy: accuracy as f32,
        vert_accuracy: 0.0,
    })
}

/// COMMAND_ACK to a GCS command addressed to us.
pub fn command_ack(command: MavCmd, result: apm::MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
        command,
        result,
        ..Default::default()
    })
}

/// MISSION_REQUEST_LIST: ask the autopilot how long its mission is.
pub fn mission_request_list(t: Target) -> MavMessage {
    MavMessage::MISSION_REQUEST_LIST(apm::MISSION_REQUEST_LIST_DATA {
        target_system: t.system,
        target_component: t.component,
        ..Default::default()
    })
}

/// MISSION_REQUEST_INT: one item of the autopilot's mission.
pub fn mission_request_int(t: Target, seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(apm::MISSION_REQUEST_INT_DATA {
        seq,
        target_system: t.system,
        target_component: t.component,
        ..Default::default()
    })
}

/// MISSION_ACK OPERATION_CANCELLED: ends the download a
/// MISSION_REQUEST_LIST opened, as the mission protocol cancels one (we
/// wanted a few items, not all).
pub fn mission_ack(t: Target) -> MavMessage {
    MavMessage::MISSION_ACK(apm::MISSION_ACK_DATA {
        target_system: t.system,
        target_component: t.component,
        mavtype: apm::MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
        ..Default::default()
    })
}
