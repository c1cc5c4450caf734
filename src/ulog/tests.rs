//! Unit tests of the ULog reader, on files built byte by byte here. They
//! cover nested formats, damage and resynchronisation, and the time line's
//! GNSS headings and UTC.

use super::timeline::euler_deg;
use super::*;

fn msg(kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut m = (payload.len() as u16).to_le_bytes().to_vec();
    m.push(kind);
    m.extend_from_slice(payload);
    m
}

fn file() -> Vec<u8> {
    let mut b = MAGIC.to_vec();
    b.push(1);
    b.extend(0u64.to_le_bytes());
    b.extend(msg(b'F', b"inner:int32_t rpm;float volt;"));
    b.extend(msg(
        b'F',
        b"outer:uint64_t timestamp;float[4] q;uint8_t n;inner[2] e;uint8_t[3] _padding0;",
    ));
    let mut a = vec![0u8];
    a.extend(7u16.to_le_bytes());
    a.extend(b"outer");
    b.extend(msg(b'A', &a));
    let mut d = 7u16.to_le_bytes().to_vec();
    d.extend(1_000_000u64.to_le_bytes());
    for q in [1.0f32, 0.0, 0.0, 0.0] {
        d.extend(q.to_le_bytes());
    }
    d.push(2);
    for (rpm, v) in [(1000i32, 12.0f32), (-5, 11.5)] {
        d.extend(rpm.to_le_bytes());
        d.extend(v.to_le_bytes());
    }
    // Trailing padding is not logged.
    b.extend(msg(b'D', &d));
    let mut l = vec![6u8];
    l.extend(2_000_000u64.to_le_bytes());
    l.extend(b"windhover: turn of 16 steps");
    b.extend(msg(b'L', &l));
    b
}

#[test]
fn nested_fields_are_found_and_read() {
    let b = file();
    let mut r = Reader::new(&b).unwrap();
    let Some(Item::Data { msg_id, payload }) = r.next() else {
        panic!("no data")
    };
    assert_eq!(msg_id, 7);
    let get = |p: &str| r.locate(msg_id, p).and_then(|l| l.get(payload));
    assert_eq!(get("timestamp"), Some(1e6));
    assert_eq!(get("q[0]"), Some(1.0));
    assert_eq!(get("n"), Some(2.0));
    assert_eq!(get("e[1].rpm"), Some(-5.0));
    assert_eq!(get("e[1].volt"), Some(11.5));
    assert_eq!(get("e[2].rpm"), None);
    assert_eq!(get("nothing"), None);
    match r.next() {
        Some(Item::Text { timestamp_us, text }) => {
            assert_eq!(timestamp_us, 2_000_000);
            assert_eq!(text, b"windhover: turn of 16 steps");
        }
        other => panic!("{other:?}"),
    }
    assert!(r.next().is_none());
    assert_eq!(r.bad_stretches(), 0);
}

#[test]
fn a_self_nesting_format_is_refused_not_a_stack_overflow() {
    let mut f = Formats::default();
    f.add("loop:uint64_t timestamp;loop[2] again;");
    assert_eq!(f.locate("loop", "again[0].timestamp"), None);
    assert_eq!(f.locate("loop", "timestamp").map(|l| l.1), Some(0));
}

#[test]
fn damage_skips_to_the_next_sync() {
    let mut b = file();
    let good_len = b.len();
    b.extend([0xFF; 10]);
    b.extend(msg(b'S', &SYNC));
    b.extend_from_slice(&file()[HEADER_LEN..]);
    b.truncate(b.len() - 5);
    let mut r = Reader::new(&b).unwrap();
    let mut n = 0;
    while r.next().is_some() {
        n += 1;
    }
    assert!(good_len < b.len());
    // The first file's data; its text is followed by garbage, so its
    // size cannot be trusted and it goes with the damage; the second
    // file's data; its text cut short.
    assert_eq!(n, 2);
    assert_eq!(r.bad_stretches(), 2);
    assert_eq!(euler_deg(1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0));
}

/// The GNSS topics' fields that replay reads, in PX4's order, the
/// others left out.
const GPS_FIELDS: &str = "uint64_t timestamp;uint64_t time_utc_usec;float heading;\
    float heading_accuracy;uint8_t fix_type;uint8_t[7] _padding0;";
/// The same before PX4 logged a heading.
const GPS_FIELDS_WITHOUT_HEADING: &str =
    "uint64_t timestamp;uint64_t time_utc_usec;uint8_t fix_type;uint8_t[7] _padding0;";
const ATTITUDE: &str = "vehicle_attitude:uint64_t timestamp;float[4] q;";
/// UTC at boot.
const BOOT_UTC_US: u64 = 1_700_000_000_000_000;

/// A file of `formats`, `subscriptions` (multi id, msg id, format)
/// and `data` (msg id, packed fields).
fn ulog(formats: &[String], subscriptions: &[(u8, u16, &str)], data: &[(u16, Vec<u8>)]) -> Vec<u8> {
    let mut b = MAGIC.to_vec();
    b.push(1);
    b.extend(0u64.to_le_bytes());
    for f in formats {
        b.extend(msg(b'F', f.as_bytes()));
    }
    for &(multi, id, name) in subscriptions {
        let mut a = vec![multi];
        a.extend(id.to_le_bytes());
        a.extend(name.as_bytes());
        b.extend(msg(b'A', &a));
    }
    for (id, fields) in data {
        let mut d = id.to_le_bytes().to_vec();
        d.extend(fields);
        b.extend(msg(b'D', &d));
    }
    b
}

/// A sample of GPS_FIELDS (a 3D fix), its trailing padding left out.
fn gps(t_us: u64, heading: f32, heading_accuracy: f32) -> Vec<u8> {
    let mut d = t_us.to_le_bytes().to_vec();
    d.extend((BOOT_UTC_US + t_us).to_le_bytes());
    d.extend(heading.to_le_bytes());
    d.extend(heading_accuracy.to_le_bytes());
    d.push(3);
    d
}

fn gnss(log: &crate::timeline::Log) -> Vec<(f64, f64, Option<f64>)> {
    log.gnss.iter().map(|g| (g.t, g.heading, g.acc)).collect()
}

#[test]
fn gnss_headings_are_read_in_degrees_0_to_360_with_their_accuracy() {
    use std::f32::consts::FRAC_PI_2;
    let b = ulog(
        &[
            format!("vehicle_gps_position:{GPS_FIELDS}"),
            format!("sensor_gps:{GPS_FIELDS}"),
        ],
        &[(0, 1, "vehicle_gps_position"), (0, 2, "sensor_gps")],
        &[
            // North; an accuracy of 0 is none.
            (1, gps(1_000_000, 0.0, 0.0)),
            // The receiver's own, which vehicle_gps_position repeats.
            (2, gps(1_050_000, 1.0, 0.1)),
            (1, gps(1_200_000, -FRAC_PI_2, 0.5)),
            // No heading.
            (1, gps(1_400_000, f32::NAN, 0.1)),
            (1, gps(1_600_000, 3.0, f32::NAN)),
        ],
    );
    let log = to_log(&b);
    assert_eq!(log.bad_frames, 0);
    let got = gnss(&log);
    assert_eq!(got.len(), 3, "{got:?}");
    assert_eq!(got[0], (1000.0, 0.0, None));
    let (t, h, acc) = got[1];
    assert_eq!(t, 1200.0);
    assert!((h - 270.0).abs() < 1e-4, "{h}");
    assert!(
        acc.is_some_and(|a| (a - 0.5f64.to_degrees()).abs() < 1e-9),
        "{acc:?}"
    );
    let (t, h, acc) = got[2];
    assert_eq!(t, 1600.0);
    assert!((h - 3.0f64.to_degrees()).abs() < 1e-9, "{h}");
    assert_eq!(acc, None);
}

#[test]
fn every_receiver_s_heading_where_vehicle_gps_position_has_none() {
    let b = ulog(
        &[
            format!("vehicle_gps_position:{GPS_FIELDS}"),
            format!("sensor_gps:{GPS_FIELDS}"),
        ],
        &[
            (0, 1, "vehicle_gps_position"),
            (0, 2, "sensor_gps"),
            (1, 3, "sensor_gps"),
        ],
        &[
            (1, gps(1_000_000, f32::NAN, 0.0)),
            (2, gps(1_010_000, f32::NAN, 0.0)),
            // The second receiver (a moving-baseline rover).
            (3, gps(1_020_000, 0.5, 0.125)),
            (1, gps(1_200_000, f32::NAN, 0.0)),
            (3, gps(1_220_000, -0.5, 0.125)),
        ],
    );
    let got = gnss(&to_log(&b));
    assert_eq!(got.len(), 2, "{got:?}");
    let deg = 0.5f64.to_degrees();
    let acc = Some(0.125f64.to_degrees());
    assert_eq!((got[0].0, got[0].2), (1020.0, acc));
    assert!((got[0].1 - deg).abs() < 1e-9, "{got:?}");
    assert_eq!((got[1].0, got[1].2), (1220.0, acc));
    assert!((got[1].1 - (360.0 - deg)).abs() < 1e-9, "{got:?}");
}

#[test]
fn a_gps_topic_without_heading_still_gives_utc_and_no_headings() {
    let mut attitude = 2_000_000u64.to_le_bytes().to_vec();
    for q in [1.0f32, 0.0, 0.0, 0.0] {
        attitude.extend(q.to_le_bytes());
    }
    let mut fix = 900_000u64.to_le_bytes().to_vec();
    fix.extend((BOOT_UTC_US + 900_000).to_le_bytes());
    fix.push(3);
    let b = ulog(
        &[
            format!("vehicle_gps_position:{GPS_FIELDS_WITHOUT_HEADING}"),
            ATTITUDE.to_string(),
        ],
        &[(0, 1, "vehicle_gps_position"), (0, 2, "vehicle_attitude")],
        &[(1, fix), (2, attitude)],
    );
    let log = to_log(&b);
    assert_eq!(log.bad_frames, 0);
    assert!(log.gnss.is_empty(), "{:?}", log.gnss);
    assert_eq!(log.att.len(), 1);
    // UTC from the GPS topic's time_utc_usec.
    assert_eq!(log.att[0].us, BOOT_UTC_US + 2_000_000);
}

#[test]
fn the_sih_log_s_gps_without_a_heading_gives_none() {
    // PX4 SIH's simulated receiver: heading NaN in all 524 of its
    // vehicle_gps_position samples (pyulog reads them so).
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/px4-sih-16step.ulg");
    let log = to_log(&std::fs::read(path).unwrap());
    assert!(!log.att.is_empty());
    assert!(log.gnss.is_empty(), "{} headings", log.gnss.len());
}

#[test]
fn the_specific_force_is_read_from_sensor_combined() {
    let fields = "uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;";
    let sample = |t_us: u64, ax: f32, ay: f32| {
        let mut d = t_us.to_le_bytes().to_vec();
        for g in [0.0f32; 3] {
            d.extend(g.to_le_bytes());
        }
        d.extend(4000u32.to_le_bytes());
        d.extend(0i32.to_le_bytes());
        for a in [ax, ay, -9.8] {
            d.extend(a.to_le_bytes());
        }
        d
    };
    let b = ulog(
        &[format!("sensor_combined:{fields}")],
        &[(0, 1, "sensor_combined")],
        &[
            (1, sample(1_000_000, 0.5, -0.25)),
            (1, sample(1_004_000, f32::NAN, 0.0)),
            (1, sample(1_008_000, 0.75, 0.125)),
        ],
    );
    let log = to_log(&b);
    assert_eq!(log.bad_frames, 0);
    let got: Vec<(f64, f64, f64)> = log.imu.iter().map(|f| (f.t, f.forward, f.right)).collect();
    assert_eq!(got, vec![(1000.0, 0.5, -0.25), (1008.0, 0.75, 0.125)]);
}
