//! Unit tests of the DataFlash reader, on logs built byte by byte here.
//! They cover formats and damage, and the time line's GNSS headings and UTC
//! from GPS and GPA, through the text form.

use super::*;

fn fmt(id: u8, name: &str, format: &str, labels: &str) -> Vec<u8> {
    let len: usize = 3 + format.bytes().map(|c| size_of(c).unwrap()).sum::<usize>();
    let mut m = vec![0xA3, 0x95, FMT_TYPE, id, len as u8];
    let mut put = |s: &str, n: usize| {
        let mut b = s.as_bytes().to_vec();
        b.resize(n, 0);
        m.extend(b);
    };
    put(name, 4);
    put(format, 16);
    put(labels, 64);
    m
}

fn att(t_us: u64, roll: f32) -> Vec<u8> {
    let mut m = vec![0xA3, 0x95, 200];
    m.extend(t_us.to_le_bytes());
    m.extend(roll.to_le_bytes());
    m.extend((-1234i16).to_le_bytes());
    m
}

fn log() -> Vec<u8> {
    let mut b = fmt(200, "ATT", "Qfc", "TimeUS,Roll,Yaw");
    b.extend(att(1_000, 1.5));
    b.extend(att(2_000, -2.5));
    b
}

#[test]
fn reads_what_it_is_told() {
    let bytes = log();
    let mut r = Reader::new(&bytes);
    let m = r.next().unwrap();
    assert_eq!(m.type_id, FMT_TYPE);
    let f = r.format(200).unwrap().clone();
    assert_eq!((f.name.as_str(), f.length), ("ATT", 17));
    let m = r.next().unwrap();
    assert_eq!(f.num(m.payload, f.field("TimeUS").unwrap()), Some(1000.0));
    assert_eq!(f.num(m.payload, f.field("Roll").unwrap()), Some(1.5));
    assert_eq!(f.num(m.payload, f.field("Yaw").unwrap()), Some(-12.34));
    let m = r.next().unwrap();
    assert_eq!(f.num(m.payload, 1), Some(-2.5));
    assert!(r.next().is_none());
    assert_eq!((r.messages(), r.bad_stretches()), (3, 0));
    assert_eq!(r.type_named("ATT"), Some(200));
}

#[test]
fn damage_is_skipped_and_counted() {
    let good = log();
    let mut bytes = good[..good.len() - 17].to_vec();
    bytes.extend([1, 2, 3, 0xA3, 7]);
    bytes.extend(&good[good.len() - 17..]);
    bytes.extend(&good[good.len() - 17..good.len() - 4]);
    let mut r = Reader::new(&bytes);
    let mut n = 0;
    while r.next().is_some() {
        n += 1;
    }
    // FMT and the second ATT. The first ATT is followed by garbage, so
    // its length cannot be trusted and it goes with the garbage; that
    // and the truncated copy are two stretches.
    assert_eq!((n, r.bad_stretches()), (2, 2));
}

#[test]
fn a_type_without_fmt_is_skipped() {
    let mut bytes = att(5, 1.0);
    bytes.extend(log());
    let mut r = Reader::new(&bytes);
    let mut names = Vec::new();
    while let Some(m) = r.next() {
        names.push(m.type_id);
    }
    assert_eq!(names, vec![FMT_TYPE, 200, 200]);
    assert_eq!(r.bad_stretches(), 1);
}

/// GPS as ArduPilot 4.1 and later define it, with Yaw; GPA as the
/// ArduCopter SITL of `tests/data` defines it; GPS as before Yaw.
const GPS_FMT: &str = "FMT, 130, 51, GPS, QBBIHBcLLeffffB, \
    TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U";
const GPA_FMT: &str = "FMT, 131, 39, GPA, QBCCCCfBIHeHH, \
    TimeUS,I,VDop,HAcc,VAcc,SAcc,YAcc,VV,SMS,Delta,AEl,RTCMFU,RTCMFD";
const GPS_FMT_WITHOUT_YAW: &str = "FMT, 130, 47, GPS, QBBIHBcLLefffB, \
    TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,U";
const ATT_FMT: &str = "FMT, 140, 17, ATT, QccC, TimeUS,Roll,Pitch,Yaw";
/// UTC of the ATT below, from the first receiver's fix at 1 s (week
/// 2300, 345600 s into it): 1707350382 s, 1.5 s after that fix.
const ATT_UTC_US: u64 = 1_707_350_383_500_000;

/// A GPS row of receiver `i`; `yaw` None for the format without Yaw.
fn gps_row(t_us: u64, i: u8, status: u8, yaw: Option<&str>) -> String {
    let yaw = yaw.map(|y| format!("{y}, ")).unwrap_or_default();
    format!("GPS, {t_us}, {i}, {status}, 345600000, 2300, 14, 0.9, 47.1, 8.5, 430.5, 1.5, 90, 0, {yaw}1")
}

fn gpa_row(t_us: u64, i: u8, yaw_acc: &str) -> String {
    format!("GPA, {t_us}, {i}, 1.2, 0.5, 0.8, 0.2, {yaw_acc}, 1, 1000, 200, 0, 0, 0")
}

fn text_log(rows: &[String]) -> crate::timeline::Log {
    let (bytes, bad) = from_text(&rows.join("\n"));
    assert_eq!(bad, 0);
    let log = to_log(&bytes);
    assert_eq!(log.bad_frames, 0);
    log
}

#[test]
fn gnss_headings_from_every_receiver_with_a_fix_and_its_gpa_accuracy() {
    let log = text_log(&[
        GPS_FMT.into(),
        GPA_FMT.into(),
        ATT_FMT.into(),
        // Before any GPA of its receiver: no accuracy.
        gps_row(300_000, 1, 6, Some("10.25")),
        gpa_row(500_000, 1, "5"),
        // The first receiver (a moving-baseline base) logs no heading
        // as 0.
        gps_row(1_000_000, 0, 3, Some("0")),
        gpa_row(1_000_000, 0, "0"),
        // The GPA that follows, at the same TimeUS, is this heading's.
        gps_row(1_000_050, 1, 6, Some("271.5")),
        gpa_row(1_000_050, 1, "0.25"),
        // The first receiver's GPA is not the second's.
        gpa_row(1_200_000, 0, "9"),
        gps_row(1_200_000, 1, 6, Some("359.75")),
        // No 3D fix; no heading.
        gps_row(1_400_000, 1, 2, Some("100")),
        gps_row(1_600_000, 1, 6, Some("NaN")),
        gps_row(1_800_000, 0, 4, Some("45.5")),
        // YAcc 0: no accuracy.
        gps_row(2_000_000, 1, 6, Some("90")),
        gpa_row(2_000_000, 1, "0"),
        "ATT, 2500000, 1.5, -2, 123.45".into(),
    ]);
    let got: Vec<(f64, f64, Option<f64>)> = log.gnss.iter().map(|g| (g.t, g.heading, g.acc)).collect();
    let want = [
        (300.0, 10.25, None),
        (1000.05, 271.5, Some(0.25)),
        (1200.0, 359.75, Some(0.25)),
        (1800.0, 45.5, Some(9.0)),
        (2000.0, 90.0, None),
    ];
    assert_eq!(got.len(), want.len(), "{got:?}");
    for (g, w) in got.iter().zip(&want) {
        assert!(
            (g.0 - w.0).abs() < 1e-9 && (g.1 - w.1).abs() < 1e-9 && g.2 == w.2,
            "{g:?} against {w:?}"
        );
    }
    // UTC still from the first receiver's first fix alone.
    assert_eq!(log.att.len(), 1);
    assert_eq!(log.att[0].us, ATT_UTC_US);
}

#[test]
fn a_gps_without_yaw_gives_no_gnss_headings_and_the_rest_as_before() {
    let log = text_log(&[
        GPS_FMT_WITHOUT_YAW.into(),
        ATT_FMT.into(),
        gps_row(300_000, 1, 6, None),
        gps_row(1_000_000, 0, 3, None),
        gps_row(1_000_050, 1, 6, None),
        "ATT, 2500000, 1.5, -2, 123.45".into(),
    ]);
    assert!(log.gnss.is_empty(), "{:?}", log.gnss);
    assert_eq!(log.att.len(), 1);
    let a = log.att[0];
    assert_eq!(a.us, ATT_UTC_US);
    assert!((a.roll - 1.5).abs() < 1e-9 && (a.pitch + 2.0).abs() < 1e-9 && (a.yaw - 123.45).abs() < 1e-9);
}

#[test]
fn the_sitl_log_s_gps_without_a_heading_gives_none() {
    // ArduCopter SITL's single GPS: Status 6 and Yaw 0 in all its 272
    // GPS messages (pymavlink reads them so).
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/ardupilot-sitl-16step.bin"
    );
    let bytes = std::fs::read(path).unwrap();
    let log = to_log(&bytes);
    assert!(!log.att.is_empty());
    assert!(log.gnss.is_empty(), "{} headings", log.gnss.len());
}

/// ArduPilot 4's IMU: every IMU's gyros and specific force, body frame.
const IMU_FMT: &str = "FMT, 141, 54, IMU, QBffffffIIfBBHH, \
    TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz";

#[test]
fn the_first_imus_specific_force_and_no_other() {
    let row = |t_us: u64, i: u8, ax: &str| {
        format!("IMU, {t_us}, {i}, 0, 0, 0.1, {ax}, -0.75, -9.7, 0, 0, 31, 1, 1, 1000, 1000")
    };
    let log = text_log(&[
        IMU_FMT.into(),
        row(1_000_000, 0, "0.5"),
        row(1_000_000, 1, "0.9"),
        row(1_040_000, 0, "NaN"),
        row(1_080_000, 0, "0.25"),
    ]);
    let got: Vec<(f64, f64, f64)> = log.imu.iter().map(|f| (f.t, f.forward, f.right)).collect();
    assert_eq!(got, vec![(1000.0, 0.5, -0.75), (1080.0, 0.25, -0.75)]);
}
