//! MAVLink in, typed and checked telemetry out: the adapter between the
//! mavlink crate and the core's input types (`windhover_core::input`).
//!
//! The only place that reads MAVLink message structs on the way in. Every
//! value is checked here (finite, in range) so the manoeuvre never sees a
//! NaN; a message that fails is reported as [`Telemetry::Rejected`] and
//! counted, never passed on. Pure: no I/O, no clock.

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavType};

pub use windhover_core::input::*;

/// From HEARTBEAT.autopilot; None for anything that is not a flight controller we drive.
pub fn flavour_of(a: MavAutopilot) -> Option<Flavour> {
    match a {
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Some(Flavour::ArduPilot),
        MavAutopilot::MAV_AUTOPILOT_PX4 => Some(Flavour::Px4),
        _ => None,
    }
}

/// COMMAND_ACK's result as the core cares about it.
pub fn ack_result(r: MavResult) -> AckResult {
    match r {
        MavResult::MAV_RESULT_ACCEPTED | MavResult::MAV_RESULT_IN_PROGRESS => AckResult::Accepted,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => AckResult::TemporarilyRejected,
        MavResult::MAV_RESULT_DENIED => AckResult::Refused("denied"),
        MavResult::MAV_RESULT_UNSUPPORTED => AckResult::Refused("unsupported"),
        MavResult::MAV_RESULT_FAILED => AckResult::Refused("failed"),
        _ => AckResult::Refused("cancelled"),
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
        MavMessage::SCALED_IMU(m) => Some(u64::from(m.time_boot_ms)),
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
            let flavour = flavour_of(h.autopilot)?;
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
        MavMessage::SCALED_IMU(m) => {
            // All zero: an autopilot's placeholder for an IMU it lacks.
            if m.xacc == 0 && m.yacc == 0 && m.zacc == 0 {
                return None;
            }
            // Milli-g, body frame.
            let g = windhover_core::estimator::speed::G / 1000.0;
            T::Imu(SpecificForce {
                body_mps2: [m.xacc, m.yacc, m.zacc].map(|a| f64::from(a) * g),
            })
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
        MavMessage::GPS_RAW_INT(g) => T::Gps {
            receiver: 0,
            fix_type: g.fix_type as u8,
            heading: gnss_heading(g.yaw, g.hdg_acc),
        },
        MavMessage::GPS2_RAW(g) => T::Gps {
            receiver: 1,
            fix_type: g.fix_type as u8,
            heading: gnss_heading(g.yaw, g.hdg_acc),
        },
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
            command: match a.command {
                MavCmd::MAV_CMD_DO_SET_MODE => AckedCommand::SetMode,
                MavCmd::MAV_CMD_CONDITION_YAW => AckedCommand::ConditionYaw,
                MavCmd::MAV_CMD_DO_REPOSITION => AckedCommand::Reposition,
                _ => AckedCommand::Other,
            },
            result: ack_result(a.result),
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

/// GPS_RAW_INT / GPS2_RAW `yaw` (centidegrees, 0 = not available, 36000 =
/// north) and `hdg_acc` (degrees x 1e5, 0 = not known) as a heading. A
/// value beyond 36000 is not a heading.
fn gnss_heading(yaw_cdeg: u16, hdg_acc_e5: u32) -> Option<GnssHeading> {
    if yaw_cdeg == 0 || yaw_cdeg > 36_000 {
        return None;
    }
    Some(GnssHeading {
        heading_deg: (f64::from(yaw_cdeg) / 100.0) % 360.0,
        accuracy_deg: (hdg_acc_e5 > 0).then(|| f64::from(hdg_acc_e5) / 1.0e5),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gnss_yaw_of_36000_is_north_and_0_is_none() {
        assert_eq!(gnss_heading(0, 50_000), None);
        assert_eq!(gnss_heading(36_001, 0), None);
        let north = gnss_heading(36_000, 0).unwrap();
        assert_eq!(north.heading_deg, 0.0);
        assert_eq!(north.accuracy_deg, None);
        let h = gnss_heading(27_050, 35_000).unwrap();
        assert!((h.heading_deg - 270.5).abs() < 1e-9);
        assert!((h.accuracy_deg.unwrap() - 0.35).abs() < 1e-12);
    }
}
