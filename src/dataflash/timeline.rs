//! A DataFlash log onto the replay's time line. Owns which message types the
//! replay reads and by which fields, the boot clock and UTC, and the GNSS
//! headings paired with their receiver's accuracy.

use super::{Format, Reader, Value, FMT_TYPE};

/// What the replay reads from a DataFlash log.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Att,
    Rate,
    Pos,
    Xkf1,
    Xkf2,
    Baro,
    Imu,
    Esc,
    Rcou,
    Gps,
    Gpa,
    Msg,
    Other,
}

/// Fields a role reads: the time, then up to eleven more.
const ROLE_FIELDS: usize = 12;

/// A type's role, the indices of the fields it is read by (`f[0]` its
/// time), and the unit of that time.
#[derive(Debug, Clone, Copy)]
struct Role {
    kind: Kind,
    f: [Option<usize>; ROLE_FIELDS],
    /// Microseconds per unit of `f[0]`: 1 for `TimeUS`, 1000 for the
    /// milliseconds ArduCopter logged before 3.3.
    us_per_tick: f64,
}

impl Role {
    fn of(fmt: &Format) -> Role {
        // The fields after the time; "A|B": named A, or B in older firmware.
        let (kind, names): (Kind, &[&str]) = match fmt.name.as_str() {
            "ATT" => (Kind::Att, &["Roll", "Pitch", "Yaw"]),
            "RATE" => (Kind::Rate, &["Y"]),
            // RelAlt in ArduCopter 3.4, RelHomeAlt since.
            "POS" => (Kind::Pos, &["Lat", "Lng", "Alt", "RelHomeAlt|RelAlt"]),
            "XKF1" => (Kind::Xkf1, &["C", "VN", "VE"]),
            "XKF2" => (Kind::Xkf2, &["C", "VWN", "VWE"]),
            "BARO" => (Kind::Baro, &["I", "Press", "Temp"]),
            // The first IMU's specific force, body frame, m/s^2.
            "IMU" => (Kind::Imu, &["I", "AccX", "AccY"]),
            "ESC" => (Kind::Esc, &["Instance", "RPM", "Volt", "Curr"]),
            "RCOU" => (Kind::Rcou, &[]),
            // Before 3.3, GPS's time of week was TimeMS and its week Week.
            "GPS" => (
                Kind::Gps,
                &[
                    "I",
                    "GMS|TimeMS",
                    "GWk|Week",
                    "Status",
                    "Lat",
                    "Lng",
                    "Alt",
                    "RelAlt|RAlt",
                    "Spd",
                    "GCrs",
                    // The receiver's heading, as ArduPilot 4.1 and later log it.
                    "Yaw",
                ],
            ),
            // The GPS's accuracies, the heading's (YAcc, deg) among them.
            "GPA" => (Kind::Gpa, &["I", "YAcc"]),
            "MSG" => (Kind::Msg, &["Message"]),
            _ => (Kind::Other, &[]),
        };
        // The boot clock: TimeUS since ArduCopter 3.3, TimeMS before; but
        // the old GPS's TimeMS is its time of week, its boot time T.
        let clocks: [(&str, f64); 2] = if kind == Kind::Gps && fmt.field("GMS").is_none() {
            [("TimeUS", 1.0), ("T", 1000.0)]
        } else {
            [("TimeUS", 1.0), ("TimeMS", 1000.0)]
        };
        let clock = clocks.iter().find_map(|&(n, us)| fmt.field(n).map(|i| (i, us)));
        let mut f = [None; ROLE_FIELDS];
        f[0] = clock.map(|(i, _)| i);
        for (slot, n) in f[1..].iter_mut().zip(names) {
            *slot = n.split('|').find_map(|n| fmt.field(n));
        }
        // A type without its time cannot be placed on the time line; only
        // texts (MSG has no time before 3.3) are placed where the log is.
        let kind = if kind != Kind::Other && kind != Kind::Msg && f[0].is_none() {
            Kind::Other
        } else {
            kind
        };
        Role {
            kind,
            f,
            us_per_tick: clock.map_or(1.0, |(_, us)| us),
        }
    }
}

/// Seconds between the Unix and GPS epochs, and GPS minus UTC (leap
/// seconds since 1980; 18 since 2017).
const GPS_EPOCH_UNIX_S: f64 = 315_964_800.0;
const GPS_LEAP_S: f64 = 18.0;

/// A DataFlash log as the replay's time line (ms): the vehicle's boot
/// clock, `TimeUS` since ArduCopter 3.3 and `TimeMS` before (see the
/// `dataflash` module docs); UTC from the first GPS fix's week and time of week.
/// Positions come from POS, or where the log has none (ArduCopter before
/// 3.3) from GPS, with the GPS's ground velocity. GNSS headings come from
/// every receiver's GPS (its `Yaw`), with the accuracy of its GPA.
pub fn to_log(bytes: &[u8]) -> crate::timeline::Log {
    use crate::timeline::{Att, Esc, GnssHdg, Imu, Log, Mark, Pos, Press, Servo, Wind};
    let mut log = Log::default();
    let mut r = Reader::new(bytes);
    let mut roles: Vec<Option<Role>> = vec![None; 256];
    let mut vel: Option<(f64, f64)> = None;
    let mut last_yaw: Option<(f64, f64)> = None;
    let mut utc_offset_us: Option<f64> = None;
    let mut last_us: Option<f64> = None;
    let mut gps_pos: Vec<Pos> = Vec::new();
    // (t, receiver, heading deg) of every GPS with a heading, and (t,
    // receiver, YAcc) of every GPA: paired once the whole log is read.
    let mut headings: Vec<(f64, u8, f64)> = Vec::new();
    let mut yaw_acc: Vec<(f64, u8, Option<f64>)> = Vec::new();
    while let Some(m) = r.next() {
        if m.type_id == FMT_TYPE {
            // A type (re)defined: read its role afresh.
            if let Some(&t) = m.payload.first() {
                roles[usize::from(t)] = None;
            }
            continue;
        }
        let id = usize::from(m.type_id);
        if roles[id].is_none() {
            roles[id] = r.format(m.type_id).map(Role::of);
        }
        let (Some(role), Some(fmt)) = (roles[id], r.format(m.type_id)) else {
            continue;
        };
        if role.kind == Kind::Other {
            continue;
        }
        let num = |k: usize| role.f[k].and_then(|i| fmt.num(m.payload, i));
        let time_us = match num(0).filter(|t| t.is_finite()) {
            Some(x) => x * role.us_per_tick,
            // An untimed text: when the last timed message was.
            None if role.f[0].is_none() => match last_us {
                Some(t) => t,
                None => continue,
            },
            None => continue,
        };
        last_us = Some(time_us);
        let t = time_us / 1000.0;
        let ok = |v: &[Option<f64>]| v.iter().all(|x| x.is_some_and(f64::is_finite));
        match role.kind {
            Kind::Att => {
                let (roll, pitch, yaw) = (num(1), num(2), num(3));
                if !ok(&[roll, pitch, yaw]) {
                    log.rejected.push(t);
                    continue;
                }
                let yaw = yaw.unwrap_or(0.0).rem_euclid(360.0);
                // ATT has no rates: the yaw rate from successive samples.
                let yaw_rate = Att::yaw_rate_since(last_yaw, t, yaw);
                last_yaw = Some((t, yaw));
                log.att.push(Att {
                    t,
                    us: time_us as u64,
                    roll: roll.unwrap_or(0.0),
                    pitch: pitch.unwrap_or(0.0),
                    yaw,
                    yaw_rate,
                });
            }
            // The gyro's yaw rate, logged beside each ATT: better than
            // the difference of two headings 0.1 s apart.
            Kind::Rate => {
                if let (Some(a), Some(y)) = (log.att.last_mut(), num(1)) {
                    if (a.t - t).abs() < 5.0 && y.is_finite() {
                        a.yaw_rate = y;
                    }
                }
            }
            Kind::Xkf1 if num(1) == Some(0.0) => {
                if let (Some(n), Some(e)) = (num(2), num(3)) {
                    vel = Some((n, e)).filter(|(n, e)| n.is_finite() && e.is_finite());
                }
            }
            Kind::Xkf2 if num(1) == Some(0.0) => {
                if let (Some(n), Some(e)) = (num(2), num(3)) {
                    if n.is_finite() && e.is_finite() {
                        log.wind.push(Wind { t, n, e });
                    }
                }
            }
            Kind::Pos => {
                let (lat, lon, alt, rel) = (num(1), num(2), num(3), num(4));
                if !ok(&[lat, lon, alt, rel]) {
                    log.rejected.push(t);
                    continue;
                }
                let (vn, ve) = vel.unwrap_or((f64::NAN, f64::NAN));
                log.pos.push(Pos {
                    t,
                    lat: lat.unwrap_or(0.0),
                    lon: lon.unwrap_or(0.0),
                    alt_msl: alt.unwrap_or(0.0),
                    alt_rel: rel.unwrap_or(0.0),
                    vn,
                    ve,
                });
            }
            Kind::Baro if num(1).unwrap_or(0.0) == 0.0 => {
                if let (Some(p), Some(temp)) = (num(2), num(3)) {
                    log.press.push(Press { t, p, temp });
                }
            }
            Kind::Imu if num(1).unwrap_or(0.0) == 0.0 => {
                if let (Some(forward), Some(right)) = (num(2), num(3)) {
                    if forward.is_finite() && right.is_finite() {
                        log.imu.push(Imu { t, forward, right });
                    }
                }
            }
            Kind::Esc => {
                if let (Some(i), Some(rpm), Some(v), Some(c)) = (num(1), num(2), num(3), num(4)) {
                    log.esc.push(Esc {
                        t,
                        index: i as usize,
                        volt: v,
                        curr: c,
                        rpm,
                    });
                }
            }
            Kind::Rcou => {
                // C1.. since ArduCopter 3.4; Ch1.. and Chan1.. before.
                let channel = |k: usize| {
                    ["C", "Ch", "Chan"]
                        .iter()
                        .find_map(|p| fmt.field(&format!("{p}{k}")))
                        .and_then(|i| fmt.num(m.payload, i))
                };
                let pwm: Vec<f64> = (1..=14).map_while(channel).collect();
                log.servo.push(Servo { t, pwm });
            }
            // Status 3 and up: a 3D fix, whose time is GPS time.
            Kind::Gps if num(4).is_some_and(|st| st >= 3.0) => {
                let receiver = num(1).unwrap_or(0.0);
                // Any receiver's heading (a moving-baseline rover is often
                // the second). AP_GPS::Write_GPS logs Yaw as 0 when the
                // receiver has no heading (gps_yaw_deg() leaves it so), so 0
                // is none: a heading of exactly north is lost with it.
                if let Some(yaw) = num(11).filter(|y| y.is_finite() && *y != 0.0) {
                    headings.push((t, receiver as u8, yaw.rem_euclid(360.0)));
                }
                // Time and position from the first receiver (I) only.
                if receiver == 0.0 {
                    if let (None, Some(ms), Some(wk)) = (utc_offset_us, num(2), num(3)) {
                        if wk > 0.0 {
                            let utc_s = GPS_EPOCH_UNIX_S + wk * 604_800.0 + ms / 1000.0 - GPS_LEAP_S;
                            utc_offset_us = Some(utc_s * 1e6 - time_us);
                        }
                    }
                    let (lat, lon, alt, rel, spd, crs) = (num(5), num(6), num(7), num(8), num(9), num(10));
                    if ok(&[lat, lon, alt, rel, spd, crs]) {
                        // Ground speed (m/s) along the ground course (deg).
                        let (spd, crs) = (spd.unwrap_or(0.0), crs.unwrap_or(0.0).to_radians());
                        gps_pos.push(Pos {
                            t,
                            lat: lat.unwrap_or(0.0),
                            lon: lon.unwrap_or(0.0),
                            alt_msl: alt.unwrap_or(0.0),
                            alt_rel: rel.unwrap_or(0.0),
                            vn: spd * crs.cos(),
                            ve: spd * crs.sin(),
                        });
                    }
                }
            }
            // ArduPilot logs YAcc as 0 when the receiver gives no heading.
            Kind::Gpa => {
                let acc = num(2).filter(|a| a.is_finite() && *a > 0.0);
                yaw_acc.push((t, num(1).unwrap_or(0.0) as u8, acc));
            }
            Kind::Msg => {
                if let Some(Value::Text(b)) = role.f[1].and_then(|i| fmt.value(m.payload, i)) {
                    // ArduPilot logs a companion's STATUSTEXT as
                    // "SRC=<system>/<component>:<text>" (GCS_Common.cpp).
                    let text = std::str::from_utf8(b).ok().map(|t| match t.strip_prefix("SRC=") {
                        Some(r) => r.split_once(':').map_or(r, |(_, text)| text),
                        None => t,
                    });
                    if let Some(kind) = text.and_then(crate::timeline::marker) {
                        log.markers.push(Mark { t, kind });
                    }
                }
            }
            _ => {}
        }
    }
    // No POS (ArduCopter before 3.3): where the GPS put the vehicle.
    if log.pos.is_empty() {
        log.pos = gps_pos;
    }
    // Each heading with the accuracy of its receiver's latest GPA at or
    // before it: Write_GPS writes the GPA just after the GPS, at the same
    // TimeUS, so the pairing waits for the whole log.
    yaw_acc.sort_by(|a, b| a.1.cmp(&b.1).then(a.0.total_cmp(&b.0)));
    for (t, receiver, heading) in headings {
        let from = yaw_acc.partition_point(|g| g.1 < receiver);
        let to = yaw_acc.partition_point(|g| g.1 <= receiver);
        let of_receiver = &yaw_acc[from..to];
        let acc = of_receiver
            .partition_point(|g| g.0 <= t)
            .checked_sub(1)
            .and_then(|k| of_receiver[k].2);
        log.gnss.push(GnssHdg { t, heading, acc });
    }
    let offset = utc_offset_us.unwrap_or(0.0);
    for a in &mut log.att {
        a.us = (a.us as f64 + offset).max(0.0) as u64;
    }
    log.frames = r.messages();
    log.bad_frames = r.bad_stretches();
    log.finish();
    log
}
