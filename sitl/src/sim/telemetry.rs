//! The autopilot's telemetry streams, built from the simulator's state
//! (the stream table and message ids are in `crate::telemetry`).

use mavlink::dialects::ardupilotmega::*;

use crate::scenario::{EscCurrent, Flavour};
use crate::sim::Sim;
use crate::telemetry::*;

// Several of these messages gain MAVLink 2 extension fields when the mavlink
// crate is built with `mav2-message-extensions`; `..Default::default()` keeps
// this compiling with or without that feature, which clippy sees as needless
// in one of the two builds.
#[allow(clippy::needless_update)]
impl Sim {
    pub(crate) fn time_boot_ms(&self) -> u32 {
        // Round: the step count times 2.5 ms is not exact in binary, and
        // truncating would make a 250 ms stream read 249 ms now and then.
        (self.time_s() * 1000.0).round() as u32
    }

    pub(crate) fn time_usec(&self) -> u64 {
        (self.time_s() * 1e6).round() as u64
    }

    /// Sends the periodic messages that are due.
    pub(crate) fn run_streams(&mut self, t: f64) {
        // PX4 stays silent on a link until it has heard from the other end.
        if self.flavour == Flavour::Px4 && !self.heard_heartbeat {
            return;
        }
        if !self.statustext_boot_sent {
            self.statustext_boot_sent = true;
            let banner = match self.flavour {
                Flavour::Ardupilot => "ArduCopter V4.6.0 (windhover-sitl)",
                Flavour::Px4 => "PX4 v1.15.0 (windhover-sitl)",
            };
            self.queue_statustext(MavSeverity::MAV_SEVERITY_INFO, banner);
        }
        self.send_radio_status(t);
        for k in 0..self.streams.list.len() {
            let s = &self.streams.list[k];
            let Some(interval) = s.interval_s else { continue };
            if t + 1e-9 < s.next_s {
                continue;
            }
            let id = s.id;
            // Catch up without bursts after a stall.
            let next = s.next_s + interval;
            self.streams.list[k].next_s = if next < t { t + interval } else { next };
            for msg in self.build_messages(id) {
                self.send(msg);
            }
        }
    }

    /// Builds message `id` from the current estimate; empty if we cannot.
    pub(crate) fn build_messages(&mut self, msg_id: u32) -> Vec<MavMessage> {
        use crate::telemetry::id::*;
        let esc = matches!(
            msg_id,
            ESC_TELEMETRY_1_TO_4 | ESC_TELEMETRY_5_TO_8 | ESC_TELEMETRY_9_TO_12 | ESC_STATUS
        );
        if esc && self.esc_telemetry_off() {
            return Vec::new();
        }
        match (self.flavour, msg_id) {
            (_, HEARTBEAT) => vec![self.heartbeat()],
            (_, SYS_STATUS) => vec![self.sys_status()],
            (_, GPS_RAW_INT) => vec![self.gps_raw_int()],
            (_, GPS2_RAW) => self.gps2_raw().into_iter().collect(),
            (_, SCALED_PRESSURE) => vec![self.scaled_pressure()],
            (_, SCALED_IMU) => vec![self.scaled_imu()],
            (_, ATTITUDE) => vec![self.attitude()],
            (_, LOCAL_POSITION_NED) => vec![self.local_position_ned()],
            (_, GLOBAL_POSITION_INT) => vec![self.global_position_int()],
            (_, SERVO_OUTPUT_RAW) => vec![self.servo_output_raw()],
            (_, RC_CHANNELS) => vec![self.rc_channels()],
            (_, MISSION_CURRENT) => vec![MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
                seq: u16::try_from(self.mission.current).unwrap_or(u16::MAX),
                ..Default::default()
            })],
            (_, BATTERY_STATUS) => vec![self.battery_status()],
            (_, AUTOPILOT_VERSION) => vec![self.autopilot_version()],
            (_, HOME_POSITION) => vec![self.home_position()],
            (Flavour::Ardupilot, WIND) => vec![MavMessage::WIND(WIND_DATA {
                // ArduCopter without EK3 drag fusion has no wind estimate and
                // reports zero; the wind is what the companion must measure.
                direction: 0.0,
                speed: 0.0,
                speed_z: 0.0,
            })],
            (Flavour::Ardupilot, EKF_STATUS_REPORT) => vec![self.ekf_status_report()],
            (Flavour::Px4, ODOMETRY) => vec![self.odometry()],
            // ArduPilot sends every block of four ESCs together on the
            // 1_TO_4 schedule; the 5_TO_8 id is accepted for requests.
            (Flavour::Ardupilot, ESC_TELEMETRY_1_TO_4) => (0..self.af.motors.len().div_ceil(4))
                .map(|b| self.esc_telemetry(b))
                .collect(),
            (Flavour::Ardupilot, ESC_TELEMETRY_5_TO_8) if self.af.motors.len() > 4 => {
                vec![self.esc_telemetry(1)]
            }
            (Flavour::Ardupilot, ESC_TELEMETRY_9_TO_12) if self.af.motors.len() > 8 => {
                vec![self.esc_telemetry(2)]
            }
            (Flavour::Px4, ESC_STATUS) => (0..self.af.motors.len().div_ceil(4))
                .map(|b| self.esc_status(b))
                .collect(),
            _ => Vec::new(),
        }
    }

    pub(crate) fn queue_statustext(&mut self, severity: MavSeverity, text: &str) {
        // PX4 also stays silent for STATUSTEXT before it knows its peer.
        if self.flavour == Flavour::Px4 && !self.heard_heartbeat {
            return;
        }
        let mut bytes = [0u8; 50];
        for (b, c) in bytes.iter_mut().zip(text.bytes()) {
            *b = c;
        }
        self.send(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: bytes.into(),
            ..Default::default()
        }));
    }

    fn heartbeat(&self) -> MavMessage {
        let n = self.af.motors.len();
        let mavtype = match n {
            6 => MavType::MAV_TYPE_HEXAROTOR,
            8 => MavType::MAV_TYPE_OCTOROTOR,
            10 => MavType::MAV_TYPE_DECAROTOR,
            12 => MavType::MAV_TYPE_DODECAROTOR,
            _ => MavType::MAV_TYPE_QUADROTOR,
        };
        let mut base =
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        if matches!(self.mode.behaviour, crate::modes::Behaviour::Guided) {
            base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        }
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode,
            mavtype,
            autopilot: match self.flavour {
                Flavour::Ardupilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                Flavour::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
            },
            base_mode: base,
            system_status: if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn sys_status(&mut self) -> MavMessage {
        let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY;
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: sensors,
            load: 250,
            voltage_battery: sat_u16(self.battery.voltage_v * 1000.0),
            current_battery: sat_i16(self.battery.current_a * 100.0),
            battery_remaining: self.battery.remaining_pct().round().clamp(0.0, 100.0) as i8,
            ..Default::default()
        })
    }

    /// Does the GNSS have a position fix (it takes 2 s from a cold start
    /// on the ground)?
    fn gnss_fix(&self) -> bool {
        self.time_s() >= 2.0 || self.scenario.start.airborne_alt_m.is_some()
    }

    /// The receivers' fix type, `yaw` (cdeg, 0 = none, 36000 = north) and
    /// `hdg_acc` (degE5, the heading's 1 sigma; 0 without a heading). With
    /// a dual-antenna receiver the fix is RTK: fixed while it gives the
    /// heading, float while it cannot (before the RTK fix, in a dropout, in
    /// a `gnss_heading_lost` fault); without one, a plain 3D fix and no yaw.
    fn gnss_fix_and_heading(&self) -> (GpsFixType, u16, u32) {
        if !self.gnss_fix() {
            return (GpsFixType::GPS_FIX_TYPE_NO_FIX, 0, 0);
        }
        if !self.gnss_heading.enabled() {
            return (GpsFixType::GPS_FIX_TYPE_3D_FIX, 0, 0);
        }
        match self
            .gnss_heading
            .heading_deg(self.time_s(), self.gnss_heading_lost())
        {
            Some(deg) => (
                GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
                cdeg_yaw(deg),
                (self.gnss_heading.sd_deg() * 1e5).round() as u32,
            ),
            None => (GpsFixType::GPS_FIX_TYPE_RTK_FLOAT, 0, 0),
        }
    }

    /// A raw fix of an antenna `offset` (north, east, down, m) from the
    /// vehicle's reference point: raw fixes scatter round the (correlated)
    /// estimate.
    fn raw_fix(&mut self, offset: nalgebra::Vector3<f64>) -> RawFix {
        let sd = self.scenario.sensors.gnss_position_noise_m;
        let p = self.est.pos
            + offset
            + nalgebra::Vector3::new(
                self.report_noise.normal(0.3 * sd),
                self.report_noise.normal(0.3 * sd),
                self.report_noise.normal(0.6 * sd),
            );
        let (lat, lon) = self.ned_to_geo(&p);
        let v = self.est.vel;
        RawFix {
            lat: (lat * 1e7).round() as i32,
            lon: (lon * 1e7).round() as i32,
            alt: ((self.scenario.start.alt_m_msl - p.z) * 1000.0).round() as i32,
            vel: sat_u16(v.x.hypot(v.y) * 100.0),
            cog: cdeg_heading(v.y.atan2(v.x)),
        }
    }

    fn gps_raw_int(&mut self) -> MavMessage {
        let fix = self.gnss_fix();
        let (fix_type, yaw, hdg_acc) = self.gnss_fix_and_heading();
        let f = self.raw_fix(nalgebra::Vector3::zeros());
        MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            time_usec: self.time_usec(),
            lat: f.lat,
            lon: f.lon,
            alt: f.alt,
            eph: 70,
            epv: 120,
            vel: f.vel,
            cog: f.cog,
            fix_type,
            satellites_visible: if fix { 14 } else { 0 },
            yaw,
            hdg_acc,
            ..Default::default()
        })
    }

    /// GPS2_RAW: the second receiver of a dual-antenna GNSS, the
    /// moving-baseline rover, with the same RTK state and heading as the
    /// first (the pair works out one baseline between them). A vehicle
    /// without `gnss_heading` has one receiver and sends none.
    fn gps2_raw(&mut self) -> Option<MavMessage> {
        if !self.scenario.sensors.gnss_heading {
            return None;
        }
        let fix = self.gnss_fix();
        let (fix_type, yaw, hdg_acc) = self.gnss_fix_and_heading();
        let s = &self.scenario.sensors;
        let (baseline_m, mount_rad) = (s.gnss_baseline_m, s.gnss_heading_mount_deg.to_radians());
        // Its antenna sits a baseline away from the first one (the vehicle's
        // reference point), along the mount direction as the vehicle really
        // points.
        let (_, _, yaw_true) = self.body.euler();
        let along = yaw_true + mount_rad;
        let f = self.raw_fix(nalgebra::Vector3::new(
            baseline_m * along.cos(),
            baseline_m * along.sin(),
            0.0,
        ));
        Some(MavMessage::GPS2_RAW(GPS2_RAW_DATA {
            time_usec: self.time_usec(),
            lat: f.lat,
            lon: f.lon,
            alt: f.alt,
            // Age and count of the corrections: not modelled.
            dgps_age: 0,
            dgps_numch: 0,
            eph: 70,
            epv: 120,
            vel: f.vel,
            cog: f.cog,
            fix_type,
            satellites_visible: if fix { 14 } else { 0 },
            yaw,
            hdg_acc,
            ..Default::default()
        }))
    }

    fn scaled_pressure(&mut self) -> MavMessage {
        let p = self.air.pressure_pa + self.report_noise.normal(self.scenario.sensors.baro_noise_pa);
        // The baro sits on the autopilot board, which runs warmer than the air.
        let board_c = self.air.temperature_k - 273.15 + self.scenario.sensors.board_temperature_offset_c;
        MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
            time_boot_ms: self.time_boot_ms(),
            press_abs: (p / 100.0) as f32,
            press_diff: 0.0,
            temperature: sat_i16(board_c * 100.0),
            ..Default::default()
        })
    }

    /// The accelerometers: the body's true specific force (every force
    /// but gravity, per unit mass) in the body frame, with their errors,
    /// in milli-g.
    fn scaled_imu(&mut self) -> MavMessage {
        let f = self.body.att.inverse_transform_vector(&self.body.accel) + self.accel_noise.sample();
        let mg = |a: f64| sat_i16(a / crate::atmosphere::G * 1000.0);
        MavMessage::SCALED_IMU(SCALED_IMU_DATA {
            time_boot_ms: self.time_boot_ms(),
            xacc: mg(f.x),
            yacc: mg(f.y),
            zacc: mg(f.z),
            ..Default::default()
        })
    }

    fn attitude(&mut self) -> MavMessage {
        let (r, p, y) = self.est.att.euler_angles();
        let w = self.est.rates;
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: self.time_boot_ms(),
            roll: r as f32,
            pitch: p as f32,
            yaw: crate::sim::wrap_pi(y) as f32,
            rollspeed: w.x as f32,
            pitchspeed: w.y as f32,
            yawspeed: w.z as f32,
        })
    }

    /// PX4's ODOMETRY: the estimate, with the EKF's claimed yaw variance in
    /// the pose covariance's upper triangle, index 20 (rad^2); the rest
    /// unknown (NaN in the first element means "no covariance", so only
    /// the yaw term is filled, the others left 0).
    fn odometry(&self) -> MavMessage {
        let (p, v) = (self.est.pos, self.est.vel);
        let q = self.est.att;
        let mut pose_covariance = [0.0f32; 21];
        pose_covariance[20] = self.scenario.sensors.heading_sd_reported_deg.to_radians().powi(2) as f32;
        MavMessage::ODOMETRY(ODOMETRY_DATA {
            time_usec: self.time_usec(),
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            vx: v.x as f32,
            vy: v.y as f32,
            vz: v.z as f32,
            pose_covariance,
            velocity_covariance: [f32::NAN; 21],
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            ..Default::default()
        })
    }

    fn local_position_ned(&self) -> MavMessage {
        let (p, v) = (self.est.pos, self.est.vel);
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: self.time_boot_ms(),
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            vx: v.x as f32,
            vy: v.y as f32,
            vz: v.z as f32,
        })
    }

    fn global_position_int(&self) -> MavMessage {
        let (p, v) = (self.est.pos, self.est.vel);
        let (lat, lon) = self.ned_to_geo(&p);
        let (_, _, yaw) = self.est.att.euler_angles();
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: self.time_boot_ms(),
            lat: (lat * 1e7).round() as i32,
            lon: (lon * 1e7).round() as i32,
            alt: ((self.scenario.start.alt_m_msl - p.z) * 1000.0).round() as i32,
            relative_alt: (-p.z * 1000.0).round() as i32,
            vx: sat_i16(v.x * 100.0),
            vy: sat_i16(v.y * 100.0),
            vz: sat_i16(v.z * 100.0),
            hdg: cdeg_heading(yaw),
        })
    }

    /// PWM of a motor: throttle is close to linear in rotor speed.
    fn pwm(&self, i: usize) -> u16 {
        if !self.armed {
            return 1000;
        }
        let frac = (self.motor_rpm[i] / self.power.max_rpm()).clamp(0.0, 1.0);
        (1000.0 + 1000.0 * frac).round() as u16
    }

    fn servo_output_raw(&self) -> MavMessage {
        let n = self.af.motors.len();
        let ch = |i: usize| if i < n { self.pwm(i) } else { 0 };
        MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            // SERVO_OUTPUT_RAW's time_usec is 32 bits and wraps, as on real autopilots.
            time_usec: self.time_usec() as u32,
            servo1_raw: ch(0),
            servo2_raw: ch(1),
            servo3_raw: ch(2),
            servo4_raw: ch(3),
            servo5_raw: ch(4),
            servo6_raw: ch(5),
            servo7_raw: ch(6),
            servo8_raw: ch(7),
            port: 0,
            ..Default::default()
        })
    }

    /// RC_CHANNELS: the receiver's channels; with the transmitter lost,
    /// no channels and no signal strength (both autopilots then report
    /// chancount 0 / rssi 0 and stop passing the sticks on).
    fn rc_channels(&self) -> MavMessage {
        let lost = self.rc_lost();
        let c = |i: usize| if lost { u16::MAX } else { self.rc_us[i] };
        MavMessage::RC_CHANNELS(RC_CHANNELS_DATA {
            time_boot_ms: self.time_boot_ms(),
            chan1_raw: c(0),
            chan2_raw: c(1),
            chan3_raw: c(2),
            chan4_raw: c(3),
            chan5_raw: c(4),
            chan6_raw: c(5),
            chan7_raw: c(6),
            chan8_raw: c(7),
            chan9_raw: c(8),
            chan10_raw: c(9),
            chan11_raw: c(10),
            chan12_raw: c(11),
            chan13_raw: c(12),
            chan14_raw: c(13),
            chan15_raw: c(14),
            chan16_raw: c(15),
            chan17_raw: c(16),
            chan18_raw: c(17),
            chancount: if lost { 0 } else { 16 },
            rssi: if lost { 0 } else { 200 },
        })
    }

    fn battery_status(&self) -> MavMessage {
        let mut voltages = [u16::MAX; 10];
        voltages[0] = sat_u16(self.battery.voltage_v * 1000.0);
        MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
            current_consumed: self.battery.consumed_mah.round() as i32,
            energy_consumed: (self.battery.consumed_j / 100.0).round() as i32,
            temperature: i16::MAX,
            voltages,
            current_battery: sat_i16(self.battery.current_a * 100.0),
            id: 0,
            battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
            mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
            battery_remaining: self.battery.remaining_pct().round().clamp(0.0, 100.0) as i8,
            ..Default::default()
        })
    }

    fn ekf_status_report(&self) -> MavMessage {
        let mut flags = EkfStatusFlags::EKF_ATTITUDE
            | EkfStatusFlags::EKF_VELOCITY_HORIZ
            | EkfStatusFlags::EKF_VELOCITY_VERT
            | EkfStatusFlags::EKF_POS_VERT_ABS;
        if self.position_ready() {
            flags |= EkfStatusFlags::EKF_POS_HORIZ_REL
                | EkfStatusFlags::EKF_POS_HORIZ_ABS
                | EkfStatusFlags::EKF_PRED_POS_HORIZ_REL
                | EkfStatusFlags::EKF_PRED_POS_HORIZ_ABS;
        } else {
            flags |= EkfStatusFlags::EKF_CONST_POS_MODE;
        }
        if self.gps_glitching() {
            flags |= EkfStatusFlags::EKF_GPS_GLITCHING;
        }
        MavMessage::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
            velocity_variance: 0.05,
            pos_horiz_variance: if self.gps_glitching() { 0.9 } else { 0.05 },
            pos_vert_variance: 0.05,
            compass_variance: 0.03,
            terrain_alt_variance: 0.0,
            flags,
            ..Default::default()
        })
    }

    /// Per-ESC voltage (V), current (A) and rpm as the ESC reports them.
    fn esc_reading(&mut self, i: usize) -> (f64, f64, f64) {
        let s = self.scenario.sensors.clone();
        let constant = self.scenario.autopilot.esc_current == EscCurrent::Constant;
        if self.motor_rpm[i] <= 0.0 {
            // A stopped motor reads zero, without noise.
            let v = if constant { 16.0 } else { self.battery.voltage_v };
            return (v, 0.0, 0.0);
        }
        let rpm = (self.motor_rpm[i] + self.report_noise.normal(s.esc_rpm_noise)).max(0.0);
        if constant {
            // ArduPilot's SITL ESC telemetry: fixed voltage and current on every ESC.
            return (16.0, 1.0, rpm);
        }
        let v = self.battery.voltage_v + self.report_noise.normal(s.esc_voltage_noise_v);
        let a = self.motor_power_w[i] / self.battery.voltage_v.max(1.0);
        let a = a + self.report_noise.normal(s.esc_current_noise_a + 0.01 * a);
        (v.max(0.0), a.max(0.0), rpm)
    }

    /// Readings of the (up to four) ESCs of block `block`: (slot, V, A, rpm).
    fn esc_block(&mut self, block: usize) -> Vec<(usize, f64, f64, f64)> {
        let n = self.af.motors.len();
        (0..4)
            .filter(|k| 4 * block + k < n)
            .map(|k| {
                let (v, a, rpm) = self.esc_reading(4 * block + k);
                (k, v, a, rpm)
            })
            .collect()
    }

    fn esc_telemetry(&mut self, block: usize) -> MavMessage {
        let mut d = ESC_TELEMETRY_1_TO_4_DATA::default();
        let n = self.af.motors.len();
        for (k, v, a, rpm) in self.esc_block(block) {
            // ESC_TELEMETRY: voltage in cV, current in cA, whole rpm.
            d.voltage[k] = sat_u16(v * 100.0);
            d.current[k] = sat_u16(a * 100.0);
            d.rpm[k] = sat_u16(rpm);
            d.totalcurrent[k] = sat_u16(self.battery.consumed_mah / n as f64);
            // Packets received from the ESC, at 10 Hz, wrapping as the field does.
            d.count[k] = ((self.time_s() * 10.0) as u64 % 65_536) as u16;
            d.temperature[k] = 35;
        }
        // The three messages share one layout; only the block differs.
        match block {
            0 => MavMessage::ESC_TELEMETRY_1_TO_4(d),
            1 => MavMessage::ESC_TELEMETRY_5_TO_8(ESC_TELEMETRY_5_TO_8_DATA {
                voltage: d.voltage,
                current: d.current,
                totalcurrent: d.totalcurrent,
                rpm: d.rpm,
                count: d.count,
                temperature: d.temperature,
            }),
            _ => MavMessage::ESC_TELEMETRY_9_TO_12(ESC_TELEMETRY_9_TO_12_DATA {
                voltage: d.voltage,
                current: d.current,
                totalcurrent: d.totalcurrent,
                rpm: d.rpm,
                count: d.count,
                temperature: d.temperature,
            }),
        }
    }

    fn esc_status(&mut self, block: usize) -> MavMessage {
        let mut d = ESC_STATUS_DATA {
            time_usec: self.time_usec(),
            index: (4 * block) as u8,
            ..Default::default()
        };
        for (k, v, a, rpm) in self.esc_block(block) {
            // Real ESCs report in steps; keep the same resolution as ESC_TELEMETRY.
            d.voltage[k] = ((v * 100.0).round() / 100.0) as f32;
            d.current[k] = ((a * 100.0).round() / 100.0) as f32;
            d.rpm[k] = rpm.round() as i32;
        }
        MavMessage::ESC_STATUS(d)
    }

    fn autopilot_version(&self) -> MavMessage {
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
            flight_sw_version: match self.flavour {
                Flavour::Ardupilot => (4 << 24) | (6 << 16),
                Flavour::Px4 => (1 << 24) | (15 << 16),
            },
            uid: 0x5717_0000_0000_0001,
            ..Default::default()
        })
    }

    fn home_position(&self) -> MavMessage {
        let st = &self.scenario.start;
        MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: (st.lat_deg * 1e7).round() as i32,
            longitude: (st.lon_deg * 1e7).round() as i32,
            altitude: (st.alt_m_msl * 1000.0).round() as i32,
            q: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
    }
}

/// A receiver's raw fix in GPS_RAW_INT / GPS2_RAW units.
struct RawFix {
    lat: i32,
    lon: i32,
    alt: i32,
    vel: u16,
    cog: u16,
}
