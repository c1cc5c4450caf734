//! A ULog file onto the replay's time line. Owns which PX4 topics the
//! replay reads and where their fields lie, the attitude from its
//! quaternion, UTC from GPS time or the boot time, and which GNSS headings are kept.

use std::collections::HashMap;

use super::{Item, Loc, Reader};

/// Roll, pitch, yaw (deg, yaw in [0, 360)) of a unit quaternion (w, x, y, z),
/// body to NED, in the ZYX order MAVLink's ATTITUDE uses.
pub(super) fn euler_deg(w: f64, x: f64, y: f64, z: f64) -> (f64, f64, f64) {
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    (
        roll.to_degrees(),
        pitch.to_degrees(),
        yaw.to_degrees().rem_euclid(360.0),
    )
}

/// Where esc_status keeps what replay reads: the time, the count, and per
/// ESC its rpm, voltage and current.
#[derive(Debug, Clone)]
struct EscLocs {
    ts: Loc,
    count: Loc,
    each: Vec<[Loc; 3]>,
}

/// The topics replay reads and how.
#[derive(Debug, Clone)]
enum Topic {
    Attitude([Loc; 5]),
    Global([Loc; 4]),
    Local([Loc; 3]),
    Air([Loc; 3]),
    Accel([Loc; 3]),
    Esc(Box<EscLocs>),
    Outputs(Loc, Loc, Vec<Loc>),
    Wind([Loc; 3]),
    Gps(GpsLocs),
    Ignored,
}

/// Where a GNSS topic keeps what replay reads. The heading fields are
/// optional: PX4 added them to the topic later than the rest.
#[derive(Debug, Clone, Copy)]
struct GpsLocs {
    ts: Loc,
    utc: Loc,
    heading: Option<Loc>,
    heading_accuracy: Option<Loc>,
    /// vehicle_gps_position (the receiver PX4 selected, or the blend),
    /// rather than one receiver's sensor_gps.
    selected: bool,
}

fn topic(r: &Reader<'_>, msg_id: u16) -> Topic {
    let Some((name, multi)) = r.subscriptions.get(&msg_id) else {
        return Topic::Ignored;
    };
    // Only the first instance of each (the primary EKF, baro, GPS); but
    // every GNSS receiver, whose headings are each their own.
    if *multi != 0 && name != "sensor_gps" {
        return Topic::Ignored;
    }
    let l = |p: &str| r.locate(msg_id, p);
    let all = |ps: &[&str]| ps.iter().map(|p| l(p)).collect::<Option<Vec<Loc>>>();
    let t = match name.as_str() {
        "vehicle_attitude" => all(&["timestamp", "q[0]", "q[1]", "q[2]", "q[3]"])
            .map(|v| Topic::Attitude([v[0], v[1], v[2], v[3], v[4]])),
        "vehicle_global_position" => {
            all(&["timestamp", "lat", "lon", "alt"]).map(|v| Topic::Global([v[0], v[1], v[2], v[3]]))
        }
        "vehicle_local_position" => all(&["vx", "vy", "z"]).map(|v| Topic::Local([v[0], v[1], v[2]])),
        // The specific force, body frame (FRD), m/s^2.
        "sensor_combined" => all(&["timestamp", "accelerometer_m_s2[0]", "accelerometer_m_s2[1]"])
            .map(|v| Topic::Accel([v[0], v[1], v[2]])),
        "vehicle_air_data" => all(&["timestamp", "baro_pressure_pa", "baro_temp_celcius"])
            .map(|v| Topic::Air([v[0], v[1], v[2]])),
        "esc_status" => {
            let each = (0..8)
                .map_while(|i| {
                    let f = |n: &str| l(&format!("esc[{i}].{n}"));
                    Some([f("esc_rpm")?, f("esc_voltage")?, f("esc_current")?])
                })
                .collect();
            match (l("timestamp"), l("esc_count")) {
                (Some(ts), Some(count)) => Some(Topic::Esc(Box::new(EscLocs { ts, count, each }))),
                _ => None,
            }
        }
        "actuator_outputs" => match (l("timestamp"), l("noutputs")) {
            (Some(ts), Some(n)) => {
                let outs = (0..16).map_while(|i| l(&format!("output[{i}]"))).collect();
                Some(Topic::Outputs(ts, n, outs))
            }
            _ => None,
        },
        "wind" => {
            all(&["timestamp", "windspeed_north", "windspeed_east"]).map(|v| Topic::Wind([v[0], v[1], v[2]]))
        }
        "vehicle_gps_position" | "sensor_gps" => match (l("timestamp"), l("time_utc_usec")) {
            (Some(ts), Some(utc)) => Some(Topic::Gps(GpsLocs {
                ts,
                utc,
                heading: l("heading"),
                heading_accuracy: l("heading_accuracy"),
                selected: name == "vehicle_gps_position",
            })),
            _ => None,
        },
        _ => None,
    };
    t.unwrap_or(Topic::Ignored)
}

/// A ULog file as the replay's time line: PX4's boot clock (ms), UTC from
/// GPS time, else the file's `boot_time_utc_us`.
pub(crate) fn to_log(bytes: &[u8]) -> crate::timeline::Log {
    use crate::timeline::{Att, Esc, GnssHdg, Imu, Log, Mark, Pos, Press, Servo, Wind};
    let mut log = Log::default();
    let Some(mut r) = Reader::new(bytes) else {
        return log;
    };
    let mut topics: HashMap<u16, Topic> = HashMap::new();
    let mut local: Option<[f64; 3]> = None;
    let mut last_yaw: Option<(f64, f64)> = None;
    let mut utc_offset_us: Option<f64> = None;
    // GNSS headings from vehicle_gps_position and from the receivers' own
    // sensor_gps, kept apart: where a log has both, vehicle_gps_position
    // repeats one receiver's (or their blend), and only one is kept.
    let mut gnss_selected: Vec<GnssHdg> = Vec::new();
    let mut gnss_receivers: Vec<GnssHdg> = Vec::new();
    while let Some(item) = r.next() {
        let (msg_id, p) = match item {
            Item::Text { timestamp_us, text } => {
                let text = String::from_utf8_lossy(text);
                if let Some(kind) = crate::timeline::marker(&text) {
                    log.markers.push(Mark {
                        t: timestamp_us as f64 / 1000.0,
                        kind,
                    });
                }
                continue;
            }
            Item::Data { msg_id, payload } => (msg_id, payload),
        };
        let topic = &*topics.entry(msg_id).or_insert_with(|| topic(&r, msg_id));
        let t_of = |loc: &Loc| loc.get(p).map(|us| us / 1000.0);
        match topic {
            Topic::Attitude([ts, w, x, y, z]) => {
                let (Some(t), Some(w), Some(x), Some(y), Some(z)) =
                    (t_of(ts), w.get(p), x.get(p), y.get(p), z.get(p))
                else {
                    continue;
                };
                let norm = (w * w + x * x + y * y + z * z).sqrt();
                if !(norm.is_finite() && (0.9..1.1).contains(&norm)) {
                    log.rejected.push(t);
                    continue;
                }
                let (roll, pitch, yaw) = euler_deg(w / norm, x / norm, y / norm, z / norm);
                let yaw_rate = Att::yaw_rate_since(last_yaw, t, yaw);
                last_yaw = Some((t, yaw));
                log.att.push(Att {
                    t,
                    us: (t * 1000.0) as u64,
                    roll,
                    pitch,
                    yaw,
                    yaw_rate,
                });
            }
            Topic::Local([vx, vy, z]) => {
                if let (Some(a), Some(b), Some(c)) = (vx.get(p), vy.get(p), z.get(p)) {
                    local = Some([a, b, c]).filter(|v| v.iter().all(|x| x.is_finite()));
                }
            }
            Topic::Global([ts, lat, lon, alt]) => {
                let (Some(t), Some(lat), Some(lon), Some(alt)) =
                    (t_of(ts), lat.get(p), lon.get(p), alt.get(p))
                else {
                    continue;
                };
                if !(lat.is_finite() && lon.is_finite() && alt.is_finite()) {
                    log.rejected.push(t);
                    continue;
                }
                let [vn, ve, z] = local.unwrap_or([f64::NAN; 3]);
                log.pos.push(Pos {
                    t,
                    lat,
                    lon,
                    alt_msl: alt,
                    // Height above the EKF's origin, where PX4 took off.
                    alt_rel: -z,
                    vn,
                    ve,
                });
            }
            Topic::Accel([ts, x, y]) => {
                if let (Some(t), Some(forward), Some(right)) = (t_of(ts), x.get(p), y.get(p)) {
                    if forward.is_finite() && right.is_finite() {
                        log.imu.push(Imu { t, forward, right });
                    }
                }
            }
            Topic::Air([ts, pr, temp]) => {
                if let (Some(t), Some(pr), Some(temp)) = (t_of(ts), pr.get(p), temp.get(p)) {
                    log.press.push(Press { t, p: pr, temp });
                }
            }
            Topic::Esc(e) => {
                let Some(t) = t_of(&e.ts) else { continue };
                let n = e.count.get(p).unwrap_or(0.0) as usize;
                for (index, [rpm, v, c]) in e.each.iter().enumerate().take(n) {
                    if let (Some(rpm), Some(v), Some(c)) = (rpm.get(p), v.get(p), c.get(p)) {
                        log.esc.push(Esc {
                            t,
                            index,
                            volt: v,
                            curr: c,
                            rpm,
                        });
                    }
                }
            }
            Topic::Outputs(ts, n, outs) => {
                let Some(t) = t_of(ts) else { continue };
                let n = n.get(p).unwrap_or(0.0) as usize;
                let pwm: Vec<f64> = outs.iter().take(n).map_while(|l| l.get(p)).collect();
                log.servo.push(Servo { t, pwm });
            }
            Topic::Wind([ts, n, e]) => {
                if let (Some(t), Some(n), Some(e)) = (t_of(ts), n.get(p), e.get(p)) {
                    if n.is_finite() && e.is_finite() {
                        log.wind.push(Wind { t, n, e });
                    }
                }
            }
            Topic::Gps(g) => {
                if let (None, Some(t), Some(utc)) = (utc_offset_us, g.ts.get(p), g.utc.get(p)) {
                    if utc > 1e15 {
                        utc_offset_us = Some(utc - t);
                    }
                }
                // The heading is NaN unless the receiver has one
                // (dual-antenna or moving baseline), in radians -pi..pi,
                // its antennas' offset already taken off; its accuracy is
                // 0 (or NaN) where the receiver gives none.
                let heading = g.heading.and_then(|l| l.get(p)).filter(|h| h.is_finite());
                if let (Some(t), Some(h)) = (t_of(&g.ts), heading) {
                    let acc = g
                        .heading_accuracy
                        .and_then(|l| l.get(p))
                        .filter(|a| a.is_finite() && *a > 0.0)
                        .map(f64::to_degrees);
                    let s = GnssHdg {
                        t,
                        heading: h.to_degrees().rem_euclid(360.0),
                        acc,
                    };
                    if g.selected {
                        gnss_selected.push(s);
                    } else {
                        gnss_receivers.push(s);
                    }
                }
            }
            Topic::Ignored => {}
        }
    }
    let boot_utc = r
        .info
        .get("boot_time_utc_us")
        .and_then(|v| v.get(..8))
        .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f64)
        .filter(|&u| u > 1e15);
    let offset = utc_offset_us.or(boot_utc).unwrap_or(0.0);
    for a in &mut log.att {
        a.us = (a.us as f64 + offset).max(0.0) as u64;
    }
    // The headings PX4's estimator used (vehicle_gps_position), where the
    // log has them; else every receiver's.
    log.gnss = if gnss_selected.is_empty() {
        gnss_receivers
    } else {
        gnss_selected
    };
    log.frames = r.messages();
    log.bad_frames = r.bad_stretches();
    log.finish();
    log
}
