//! The autopilot's MAVLink behaviour: which messages it accepts, how it
//! answers commands, and what each command does to the flight.
//!
//! Follows ArduCopter (GCS_MAVLink_Copter.cpp, mode_guided.cpp, autoyaw) and
//! PX4 (commander, navigator) as observed from outside; written anew here.

use mavlink::dialects::ardupilotmega::*;
use mavlink::MavHeader;
use nalgebra::Vector3;
use serde_json::{json, Value};

use crate::modes::{Behaviour, Mode};
use crate::scenario::Flavour;
use crate::sim::{wrap_pi, Sim, PX4_TAKEOFF_ALT_M};
use crate::telemetry::id;
use crate::truth::TruthEvent;

/// MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in flight.
const FORCE_DISARM: f32 = 21196.0;
/// How long a guided velocity or yaw-rate demand lasts without a refresh, s.
const SETPOINT_TIMEOUT_S: f64 = 3.0;
/// Highest take-off we fly, m: a bad command must not send the vehicle to space.
const MAX_TAKEOFF_M: f64 = 3000.0;
/// PX4 MPC_YAWRAUTO_MAX, deg/s.
const PX4_YAW_RATE_DPS: f64 = 45.0;

/// The position part of a COMMAND_INT: x, y as degE7 (INT32_MAX = unset), z.
#[derive(Debug, Clone, Copy)]
struct IntPosition {
    x: i32,
    y: i32,
    z: f32,
}

/// How a message without an ACK (setpoints, SET_MODE) was taken, for the truth log.
fn outcome(applied: bool) -> &'static str {
    if applied {
        "APPLIED"
    } else {
        "IGNORED"
    }
}

/// A message id carried in a float parameter; nonsense maps to an id nobody has.
fn message_id(p: f32) -> u32 {
    if p.is_finite() && p >= 0.0 {
        p as u32
    } else {
        u32::MAX
    }
}

/// Who sent a message, as (system, component) to answer to.
fn sender(h: &MavHeader) -> (u8, u8) {
    (u8::try_from(h.system_id).unwrap_or(0), h.component_id)
}

/// Degrees to degE7; not-a-number is 0 (= "where the vehicle is").
fn deg_e7(d: f32) -> i32 {
    let v = f64::from(d) * 1e7;
    if v.is_finite() {
        v.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    } else {
        0
    }
}

/// A float as JSON; NaN and infinities become null.
fn num(x: f32) -> Value {
    serde_json::Number::from_f64(f64::from(x)).map_or(Value::Null, Value::Number)
}

impl Sim {
    /// Handles one message from the companion or a GCS: it enters the link
    /// now, and is acted on at once, or when the scenario's `[link]` latency
    /// has passed (in [`Sim::step`]), or never if the link loses it or a
    /// `link_drop` fault is cutting the link.
    pub fn handle_message(&mut self, header: MavHeader, msg: MavMessage) {
        if self.link_down() {
            return;
        }
        let now = self.time_s();
        if let Some((header, msg)) = self.link.uplink(now, header, msg) {
            self.apply_message(header, msg);
        }
    }

    /// Acts on a message that has arrived over the link.
    // SET_MODE and the older frame names are deprecated but still sent by
    // ground stations, and both autopilots still accept them.
    #[allow(deprecated)]
    pub(crate) fn apply_message(&mut self, header: MavHeader, msg: MavMessage) {
        let us_sys = self.scenario.autopilot.system_id;
        let us_comp = self.scenario.autopilot.component_id;
        let from_us = header.system_id == u32::from(us_sys) && header.component_id == us_comp;
        let for_us = |sys: u8, comp: u8| (sys == 0 || sys == us_sys) && (comp == 0 || comp == us_comp);
        match msg {
            MavMessage::HEARTBEAT(_) if !from_us => {
                self.heard_heartbeat = true;
            }
            MavMessage::COMMAND_LONG(c) if for_us(c.target_system, c.target_component) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                self.command(header, c.command, p, None);
            }
            MavMessage::COMMAND_INT(c) if for_us(c.target_system, c.target_component) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                let pos = IntPosition {
                    x: c.x,
                    y: c.y,
                    z: c.z,
                };
                self.command(header, c.command, p, Some(pos));
            }
            MavMessage::SET_MODE(m) if m.target_system == us_sys || m.target_system == 0 => {
                let custom = m
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
                let result = match Mode::from_custom_mode(self.flavour, m.custom_mode) {
                    Some(mode) if custom => self.set_mode(mode).is_ok(),
                    _ => false,
                };
                self.record(
                    header,
                    "SET_MODE",
                    json!({ "base_mode": m.base_mode.bits(), "custom_mode": m.custom_mode }),
                    outcome(result),
                );
            }
            MavMessage::MISSION_COUNT(m) if for_us(m.target_system, m.target_component) => {
                self.mission_count(sender(&header), m.count);
            }
            MavMessage::MISSION_ITEM_INT(m) if for_us(m.target_system, m.target_component) => {
                self.mission_item(sender(&header), &m);
            }
            MavMessage::MISSION_ITEM(m) if for_us(m.target_system, m.target_component) => {
                // The float form: degrees, as ground stations still send it.
                let int = MISSION_ITEM_INT_DATA {
                    param1: m.param1,
                    param2: m.param2,
                    param3: m.param3,
                    param4: m.param4,
                    x: deg_e7(m.x),
                    y: deg_e7(m.y),
                    z: m.z,
                    seq: m.seq,
                    command: m.command,
                    target_system: m.target_system,
                    target_component: m.target_component,
                    frame: m.frame,
                    current: m.current,
                    autocontinue: m.autocontinue,
                    ..Default::default()
                };
                self.mission_item(sender(&header), &int);
            }
            MavMessage::MISSION_REQUEST_LIST(m) if for_us(m.target_system, m.target_component) => {
                self.mission_request_list(sender(&header));
            }
            MavMessage::MISSION_REQUEST_INT(m) if for_us(m.target_system, m.target_component) => {
                self.mission_request(sender(&header), m.seq, false);
            }
            MavMessage::MISSION_REQUEST(m) if for_us(m.target_system, m.target_component) => {
                self.mission_request(sender(&header), m.seq, true);
            }
            MavMessage::MISSION_ACK(m) if for_us(m.target_system, m.target_component) => {
                self.mission_download_ack(sender(&header));
            }
            MavMessage::MISSION_CLEAR_ALL(m) if for_us(m.target_system, m.target_component) => {
                self.mission_clear(sender(&header));
            }
            MavMessage::MISSION_SET_CURRENT(m) if for_us(m.target_system, m.target_component) => {
                let applied = self.mission_set_current(m.seq);
                self.record(
                    header,
                    "MISSION_SET_CURRENT",
                    json!({ "seq": m.seq }),
                    outcome(applied),
                );
            }
            MavMessage::REQUEST_DATA_STREAM(r) if for_us(r.target_system, r.target_component) => {
                let applied = self.flavour == Flavour::Ardupilot && self.request_data_stream(&r);
                self.record(
                    header,
                    "REQUEST_DATA_STREAM",
                    json!({
                        "req_stream_id": format!("{:?}", r.req_stream_id),
                        "req_message_rate": r.req_message_rate,
                        "start_stop": r.start_stop,
                    }),
                    outcome(applied),
                );
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) if for_us(s.target_system, s.target_component) => {
                let applied = self.position_target_local(&s);
                self.record(
                    header,
                    "SET_POSITION_TARGET_LOCAL_NED",
                    json!({
                        "frame": format!("{:?}", s.coordinate_frame), "type_mask": s.type_mask.bits(),
                        "x": num(s.x), "y": num(s.y), "z": num(s.z),
                        "vx": num(s.vx), "vy": num(s.vy), "vz": num(s.vz),
                        "yaw": num(s.yaw), "yaw_rate": num(s.yaw_rate),
                    }),
                    outcome(applied),
                );
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(s) if for_us(s.target_system, s.target_component) => {
                let applied = self.position_target_global(&s);
                self.record(
                    header,
                    "SET_POSITION_TARGET_GLOBAL_INT",
                    json!({
                        "frame": format!("{:?}", s.coordinate_frame), "type_mask": s.type_mask.bits(),
                        "lat_int": s.lat_int, "lon_int": s.lon_int, "alt": num(s.alt),
                        "vx": num(s.vx), "vy": num(s.vy), "vz": num(s.vz),
                        "yaw": num(s.yaw), "yaw_rate": num(s.yaw_rate),
                    }),
                    outcome(applied),
                );
            }
            _ => {}
        }
    }

    fn record(&mut self, header: MavHeader, command: &str, params: Value, result: &str) {
        self.events.push(TruthEvent {
            t_s: self.time_s(),
            from_system: header.system_id,
            from_component: header.component_id,
            command: command.to_owned(),
            params,
            result: result.to_owned(),
        });
    }

    /// Runs a COMMAND_LONG / COMMAND_INT and answers it with COMMAND_ACK.
    fn command(&mut self, header: MavHeader, cmd: MavCmd, p: [f32; 7], int_pos: Option<IntPosition>) {
        let name = format!("{cmd:?}");
        let (result, after) = if self.command_denied(&name, cmd as u32) {
            (MavResult::MAV_RESULT_DENIED, Vec::new())
        } else {
            self.execute(cmd, p, int_pos)
        };
        // Addressed to the sender, as both autopilots do (MAVLink 2's
        // extension fields), on the link the command came from.
        let ack = COMMAND_ACK_DATA {
            command: cmd,
            result,
            target_system: u8::try_from(header.system_id).unwrap_or(0),
            target_component: header.component_id,
            ..Default::default()
        };
        self.send(MavMessage::COMMAND_ACK(ack));
        for m in after {
            self.send(m);
        }
        let params = Value::Array(p.iter().map(|x| num(*x)).collect());
        self.record(header, &name, params, &format!("{result:?}"));
    }

    /// The effect of a command and the messages to send after its ACK.
    // REQUEST_AUTOPILOT_CAPABILITIES is deprecated but still sent by GCSs.
    #[allow(deprecated)]
    fn execute(
        &mut self,
        cmd: MavCmd,
        p: [f32; 7],
        int_pos: Option<IntPosition>,
    ) -> (MavResult, Vec<MavMessage>) {
        use MavResult::*;
        let px4 = self.flavour == Flavour::Px4;
        let refused = if px4 {
            MAV_RESULT_TEMPORARILY_REJECTED
        } else {
            MAV_RESULT_FAILED
        };
        let r = match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                if (p[0].max(0.0) as u32) & 1 == 0 {
                    // Only custom modes: there is no mapping from MAV_MODE.
                    MAV_RESULT_UNSUPPORTED
                } else {
                    match Mode::from_set_mode_params(self.flavour, p[1], p[2]) {
                        Some(m) => match self.set_mode(m) {
                            Ok(()) => MAV_RESULT_ACCEPTED,
                            Err(_) => refused,
                        },
                        None => refused,
                    }
                }
            }
            MavCmd::MAV_CMD_CONDITION_YAW if !px4 => self.condition_yaw(p),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(p),
            MavCmd::MAV_CMD_NAV_TAKEOFF => self.takeoff(p),
            MavCmd::MAV_CMD_NAV_LAND => self.mode_by_name("LAND", refused),
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => self.mode_by_name("RTL", refused),
            MavCmd::MAV_CMD_DO_REPOSITION => self.reposition(p, int_pos),
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let now = self.time_s();
                if self.streams.set_interval(message_id(p[0]), p[1], now) {
                    MAV_RESULT_ACCEPTED
                } else {
                    // ArduPilot: no such stream -> DENIED.
                    MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let msgs = self.build_messages(message_id(p[0]));
                if msgs.is_empty() {
                    return (MAV_RESULT_FAILED, Vec::new());
                }
                return (MAV_RESULT_ACCEPTED, msgs);
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                return (MAV_RESULT_ACCEPTED, self.build_messages(id::AUTOPILOT_VERSION));
            }
            _ => MAV_RESULT_UNSUPPORTED,
        };
        (r, Vec::new())
    }

    fn mode_by_name(&mut self, name: &str, refused: MavResult) -> MavResult {
        match Mode::from_name(self.flavour, name).map(|m| self.set_mode(m)) {
            Some(Ok(())) => MavResult::MAV_RESULT_ACCEPTED,
            _ => refused,
        }
    }

    /// MAV_CMD_CONDITION_YAW as ArduCopter: param1 angle 0..360, param2 rate
    /// (0 = default), param3 direction (-1 ccw, 0 shortest, 1 cw), param4
    /// 0 absolute / 1 relative. Accepted in every mode, acted on in GUIDED.
    fn condition_yaw(&mut self, p: [f32; 7]) -> MavResult {
        let (angle, rate, dir, relative) = (p[0], p[1], p[2], p[3]);
        if !(angle.is_finite() && (0.0..=360.0).contains(&angle) && (relative == 0.0 || relative == 1.0)) {
            return MavResult::MAV_RESULT_FAILED;
        }
        if self.mode.behaviour != Behaviour::Guided {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let dir = if dir.is_finite() { (dir as i8).signum() } else { 0 };
        let angle = f64::from(angle);
        let offset_deg = if relative == 1.0 {
            // Relative turns go clockwise unless told otherwise.
            if dir == 0 {
                angle
            } else {
                angle * f64::from(dir)
            }
        } else {
            let mut off = wrap_pi(angle.to_radians() - self.yaw.sp_rad).to_degrees();
            if dir < 0 && off > 0.0 {
                off -= 360.0;
            } else if dir > 0 && off < 0.0 {
                off += 360.0;
            }
            off
        };
        // A new command replaces the one in progress, from the current setpoint.
        self.yaw.turn_by(offset_deg.to_radians(), f64::from(rate));
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn arm_disarm(&mut self, p: [f32; 7]) -> MavResult {
        if p[0] == 1.0 {
            match self.arm() {
                Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
                Err(why) => {
                    let text = match self.flavour {
                        Flavour::Ardupilot => format!("Arm: {why}"),
                        Flavour::Px4 => format!("Arming denied: {why}"),
                    };
                    self.queue_statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &text);
                    MavResult::MAV_RESULT_FAILED
                }
            }
        } else if p[0] == 0.0 {
            if !self.body.on_ground && p[1] != FORCE_DISARM {
                self.queue_statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "Disarm: vehicle is flying");
                return MavResult::MAV_RESULT_FAILED;
            }
            self.disarm("Disarming motors");
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            MavResult::MAV_RESULT_FAILED
        }
    }

    /// NAV_TAKEOFF: ArduCopter takes param7 as height above home and only in
    /// GUIDED; PX4 takes param7 as AMSL altitude (NaN = MIS_TAKEOFF_ALT) and
    /// switches to AUTO.TAKEOFF. Both need the vehicle armed and on the ground.
    fn takeoff(&mut self, p: [f32; 7]) -> MavResult {
        if !self.armed || !self.body.on_ground {
            return MavResult::MAV_RESULT_FAILED;
        }
        match self.flavour {
            Flavour::Ardupilot => {
                if self.mode.behaviour != Behaviour::Guided || !(p[6].is_finite() && p[6] > 0.0) {
                    return MavResult::MAV_RESULT_FAILED;
                }
                self.start_takeoff(f64::from(p[6]).min(MAX_TAKEOFF_M));
            }
            Flavour::Px4 => {
                let Some(m) = Mode::from_name(self.flavour, "TAKEOFF") else {
                    return MavResult::MAV_RESULT_FAILED;
                };
                if self.set_mode(m).is_err() {
                    return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                let height = if p[6].is_finite() {
                    (f64::from(p[6]) - self.scenario.start.alt_m_msl).clamp(1.0, MAX_TAKEOFF_M)
                } else {
                    PX4_TAKEOFF_ALT_M
                };
                self.start_takeoff(height);
            }
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_DO_REPOSITION. PX4 flies to param5/6/7 (NaN = stay) and turns
    /// to param4, in radians as PX4's navigator implements it (the MAVLink
    /// spec said degrees until 2025 and now says radians); it acts in HOLD, or
    /// switches to HOLD when bit 1 of param2 asks. ArduCopter ignores the yaw
    /// and acts in GUIDED (or switches to it on request).
    fn reposition(&mut self, p: [f32; 7], int_pos: Option<IntPosition>) -> MavResult {
        let change_mode = p[1].is_finite() && (p[1] as u32) & 1 == 1;
        let hold_name = match self.flavour {
            Flavour::Px4 => "HOLD",
            Flavour::Ardupilot => "GUIDED",
        };
        if change_mode {
            if let Some(m) = Mode::from_name(self.flavour, hold_name) {
                if self.set_mode(m).is_err() {
                    return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                }
            }
        }
        if self.mode.name != hold_name {
            return match self.flavour {
                // PX4 acknowledges and its navigator does nothing outside HOLD.
                Flavour::Px4 => MavResult::MAV_RESULT_ACCEPTED,
                Flavour::Ardupilot => MavResult::MAV_RESULT_DENIED,
            };
        }
        let (lat, lon, alt) = match int_pos {
            Some(ip) => {
                let missing = |v: i32| v == i32::MAX;
                (
                    (!missing(ip.x)).then(|| f64::from(ip.x) * 1e-7),
                    (!missing(ip.y)).then(|| f64::from(ip.y) * 1e-7),
                    ip.z.is_finite().then(|| f64::from(ip.z)),
                )
            }
            None => (
                p[4].is_finite().then(|| f64::from(p[4])),
                p[5].is_finite().then(|| f64::from(p[5])),
                p[6].is_finite().then(|| f64::from(p[6])),
            ),
        };
        if let (Some(lat), Some(lon)) = (lat, lon) {
            let (n, e) = self.geo_to_ne(lat, lon);
            self.guidance.target.x = n;
            self.guidance.target.y = e;
        }
        if let Some(alt) = alt {
            self.guidance.target.z = -(alt - self.scenario.start.alt_m_msl);
        }
        if self.flavour == Flavour::Px4 && p[3].is_finite() {
            self.yaw.turn_to(f64::from(p[3]), PX4_YAW_RATE_DPS);
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// The legacy stream groups ground stations still ask ArduPilot for,
    /// mapped as ArduCopter groups its messages (GCS_Mavlink.cpp STREAM_*).
    #[allow(deprecated)]
    fn request_data_stream(&mut self, r: &REQUEST_DATA_STREAM_DATA) -> bool {
        use MavDataStream::*;
        let group: &[u32] = match r.req_stream_id {
            MAV_DATA_STREAM_RAW_SENSORS => &[id::SCALED_PRESSURE],
            MAV_DATA_STREAM_EXTENDED_STATUS => &[id::SYS_STATUS, id::GPS_RAW_INT, id::GPS2_RAW],
            MAV_DATA_STREAM_RC_CHANNELS => &[id::SERVO_OUTPUT_RAW],
            MAV_DATA_STREAM_POSITION => &[id::GLOBAL_POSITION_INT, id::LOCAL_POSITION_NED],
            MAV_DATA_STREAM_EXTRA1 => &[id::ATTITUDE],
            MAV_DATA_STREAM_EXTRA3 => &[
                id::BATTERY_STATUS,
                id::EKF_STATUS_REPORT,
                id::WIND,
                id::ESC_TELEMETRY_1_TO_4,
            ],
            MAV_DATA_STREAM_ALL => &[
                id::SCALED_PRESSURE,
                id::SYS_STATUS,
                id::GPS_RAW_INT,
                id::GPS2_RAW,
                id::SERVO_OUTPUT_RAW,
                id::GLOBAL_POSITION_INT,
                id::LOCAL_POSITION_NED,
                id::ATTITUDE,
                id::BATTERY_STATUS,
                id::EKF_STATUS_REPORT,
                id::WIND,
                id::ESC_TELEMETRY_1_TO_4,
            ],
            _ => return false,
        };
        let interval_us = if r.start_stop == 0 || r.req_message_rate == 0 {
            -1.0
        } else {
            1e6 / f32::from(r.req_message_rate)
        };
        let now = self.time_s();
        for msg_id in group {
            self.streams.set_interval(*msg_id, interval_us, now);
        }
        true
    }

    /// Can the companion steer with SET_POSITION_TARGET_* now?
    fn accepts_setpoints(&self) -> bool {
        self.mode.behaviour == Behaviour::Guided && self.armed
    }

    fn apply_setpoint(
        &mut self,
        mask: PositionTargetTypemask,
        pos: Option<Vector3<f64>>,
        vel: Vector3<f64>,
        yaw: f32,
        yaw_rate: f32,
    ) {
        let t = self.time_s();
        let pos_ignored = mask.intersects(
            PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE,
        );
        let vel_ignored = mask.intersects(
            PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
        );
        match pos {
            Some(p) if !pos_ignored && p.iter().all(|x| x.is_finite()) => {
                self.guidance.target = p;
                self.guidance.velocity = None;
            }
            _ if !vel_ignored && vel.iter().all(|x| x.is_finite()) => {
                self.guidance.velocity = Some((vel, t + SETPOINT_TIMEOUT_S));
            }
            _ => {}
        }
        if !mask.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE) && yaw.is_finite() {
            self.yaw.turn_to(f64::from(yaw), 0.0);
        } else if !mask.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
            && yaw_rate.is_finite()
        {
            self.yaw.rate_cmd = Some((f64::from(yaw_rate), t + SETPOINT_TIMEOUT_S));
        }
    }

    // The BODY_NED frames are deprecated but still used by companions.
    #[allow(deprecated)]
    fn position_target_local(&mut self, s: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> bool {
        // PX4 takes any setpoint as the offboard signal, in whatever mode.
        self.guidance.last_setpoint_s = Some(self.time_s());
        if !self.accepts_setpoints() {
            return false;
        }
        let raw = Vector3::new(f64::from(s.x), f64::from(s.y), f64::from(s.z));
        let vel_raw = Vector3::new(f64::from(s.vx), f64::from(s.vy), f64::from(s.vz));
        let (_, _, yaw) = self.est.att.euler_angles();
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let (pos, vel) = match s.coordinate_frame {
            MavFrame::MAV_FRAME_LOCAL_NED => (raw, vel_raw),
            MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => (self.est.pos + raw, vel_raw),
            MavFrame::MAV_FRAME_BODY_OFFSET_NED => (self.est.pos + rot * raw, rot * vel_raw),
            MavFrame::MAV_FRAME_BODY_NED => (self.est.pos + rot * raw, rot * vel_raw),
            _ => return false,
        };
        self.apply_setpoint(s.type_mask, Some(pos), vel, s.yaw, s.yaw_rate);
        true
    }

    // The *_INT frame names are deprecated synonyms still in use.
    #[allow(deprecated)]
    fn position_target_global(&mut self, s: &SET_POSITION_TARGET_GLOBAL_INT_DATA) -> bool {
        self.guidance.last_setpoint_s = Some(self.time_s());
        if !self.accepts_setpoints() {
            return false;
        }
        let down = match s.coordinate_frame {
            MavFrame::MAV_FRAME_GLOBAL_INT | MavFrame::MAV_FRAME_GLOBAL => {
                -(f64::from(s.alt) - self.scenario.start.alt_m_msl)
            }
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT => -f64::from(s.alt),
            _ => return false,
        };
        let (n, e) = self.geo_to_ne(f64::from(s.lat_int) * 1e-7, f64::from(s.lon_int) * 1e-7);
        let vel = Vector3::new(f64::from(s.vx), f64::from(s.vy), f64::from(s.vz));
        self.apply_setpoint(
            s.type_mask,
            Some(Vector3::new(n, e, down)),
            vel,
            s.yaw,
            s.yaw_rate,
        );
        true
    }
}
