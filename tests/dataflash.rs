//! ArduPilot DataFlash logs. The fixture
//! `tests/data/ardupilot-sitl-16step.bin` was written by real ArduCopter
//! SITL (2598e9d4) while windhover measured one 16-step point in 6 m/s from
//! 230 deg, and cut to that point with `dataflash::excerpt` (every message
//! kept byte for byte); `ardupilot-sitl-16step.expected.json` is the
//! daemon's own record of it. Both made by
//! `cargo test --test firmware -- --ignored record_dataflash_fixture`.

mod common;

use std::path::Path;
use std::process::Command;

use proptest::prelude::*;
use windhover::airframe::Airframe;
use windhover::dataflash::{Reader, Value};
use windhover::estimator::Options;
use windhover::replay::{replay, LogFormat, ReplayError};

fn data(name: &str) -> std::path::PathBuf {
    common::test_data(name)
}

fn fixture() -> Vec<u8> {
    std::fs::read(data("ardupilot-sitl-16step.bin")).unwrap()
}

/// A log of ArduCopter before 3.3, which timed its messages in
/// milliseconds (`TimeMS`): cut from a real flight of "ArduCopter V3.3-dev
/// (834f90e8)" on an Erle-Brain PXF, `pxf/copter/5-12-2014/218.BIN` of
/// github.com/erlerobot/logs, hovering at 6 m in Guided mode and yawing to
/// one heading after another. Every FMT, PARM, MSG and MODE is kept, and
/// the ATT, BARO, RCOU and GPS of boot time 100 to 210 s, byte for byte.
const TIMEMS: &str = "arducopter-3.3-dev-timems.bin";

fn airframe() -> Airframe {
    common::config_airframe("ardupilot-sitl-quad.toml")
}

#[test]
fn the_firmware_s_log_replays_as_the_daemon_measured_it() {
    // The same turn from the log's 10 Hz ATT instead of the link's stream;
    // ArduPilot's own estimate (XKF2) of the wind SITL blew beside it.
    common::replays_as_the_daemon_measured_it(&common::FirmwareFixture {
        log: "ardupilot-sitl-16step.bin",
        expected: "ardupilot-sitl-16step.expected.json",
        airframe: "ardupilot-sitl-quad.toml",
        format: LogFormat::Dataflash,
        label: "DataFlash (EKF3)",
        tol: (0.05, 1.0, 0.5),
        truth: (6.0, 230.0),
        autopilot_tol: (1.5, 10.0),
    });
}

/// Every message's fields as pymavlink's DFReader (an independent reader)
/// reads them: per type, the count and the sum of each numeric field.
const PY_SUMS: &str = r#"
import json, sys
from pymavlink import DFReader
r = DFReader.DFReader_binary(sys.argv[1])
out = {}
while True:
    m = r.recv_msg()
    if m is None:
        break
    t = m.get_type()
    if t in ("FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG", "MODE"):
        continue
    d = out.setdefault(t, {"n": 0, "sum": {}})
    d["n"] += 1
    for f in m.get_fieldnames():
        v = getattr(m, f)
        if isinstance(v, (int, float)):
            d["sum"][f] = d["sum"].get(f, 0.0) + float(v)
print(json.dumps(out))
"#;

#[test]
fn the_reader_agrees_with_pymavlink_dfreader() {
    if !common::have_python_module("pymavlink", "WINDHOVER_REQUIRE_PYMAVLINK") {
        return;
    }
    agrees_with_pymavlink("ardupilot-sitl-16step.bin", 9, 80);
    // ATT, GPS, BARO and RCOU of ArduCopter before 3.3: 40 fields.
    agrees_with_pymavlink(TIMEMS, 4, 35);
}

/// The fixture `name` read by this reader and by pymavlink's: per type,
/// the same count and field sums; at least `min_types` types and more
/// than `min_fields` fields compared.
fn agrees_with_pymavlink(name: &str, min_types: usize, min_fields: usize) {
    let path = data(name);
    let py = Command::new("python3")
        .arg("-c")
        .arg(PY_SUMS)
        .arg(&path)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let theirs: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut r = Reader::new(&bytes);
    let mut ours: std::collections::BTreeMap<String, (u64, Vec<(String, f64)>)> = Default::default();
    while let Some(m) = r.next() {
        let f = r.format(m.type_id).unwrap().clone();
        if ["FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG", "MODE"].contains(&f.name.as_str()) {
            continue;
        }
        let e = ours.entry(f.name.clone()).or_insert_with(|| (0, Vec::new()));
        e.0 += 1;
        for (i, label) in f.labels.iter().enumerate() {
            if let Some(Value::Num(x)) = f.value(m.payload, i) {
                match e.1.iter_mut().find(|(l, _)| l == label) {
                    Some((_, s)) => *s += x,
                    None => e.1.push((label.clone(), x)),
                }
            }
        }
    }
    assert!(ours.len() >= min_types, "{name}: {:?}", ours.keys());
    let mut compared = 0;
    for (type_name, (n, sums)) in &ours {
        let t = &theirs[type_name];
        assert_eq!(t["n"].as_u64(), Some(*n), "{name}: {type_name}: count");
        for (label, s) in sums {
            let Some(ts) = t["sum"][label].as_f64() else {
                continue;
            };
            // pymavlink scales lat/lon ('L') to degrees too; float32 sums.
            assert!(
                (s - ts).abs() <= 1e-6 * ts.abs().max(1.0),
                "{name}: {type_name}.{label}: {s} against {ts}"
            );
            compared += 1;
        }
    }
    assert!(compared > min_fields, "{name}: only {compared} fields compared");
}

#[test]
fn damage_is_skipped_and_counted_and_the_turn_still_found() {
    let good = fixture();
    let af = airframe();
    let opts = Options::from_airframe(&af);
    // Garbage between two messages mid-turn, 40 bytes of the hover before
    // the turn overwritten (after the FMTs, which come first), and the
    // last message cut short.
    let head = |from: usize| from + good[from..].windows(2).position(|w| w == [0xA3, 0x95]).unwrap();
    let mid = head(good.len() / 2);
    let mut bytes = good[..mid].to_vec();
    bytes.extend([0xA3, 0x95, 0xFF, 1, 2, 3, 0xA3, 0x00, 9, 9, 9]);
    bytes.extend(&good[mid..good.len() - 7]);
    let early = good.len() / 10;
    bytes[early..early + 40].fill(0x55);
    let out = replay(&bytes, &af, opts).unwrap_or_else(|e| panic!("{e}"));
    assert!((3..=5).contains(&out.bad_frames), "{}", out.bad_frames);
    assert_eq!(out.records.len(), 1);
    assert_eq!(out.records[0].status, windhover::point::Status::Ok);
    // Truncated anywhere: never a panic.
    for cut in [0, 1, 2, 3, 50, 89, 90, 1000, good.len() / 3, good.len() / 2] {
        let _ = replay(&good[..cut], &af, opts);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// Any bytes, or the fixture with bytes overwritten: an error or
    /// records, never a panic.
    #[test]
    fn arbitrary_bytes_never_panic(
        junk in proptest::collection::vec(any::<u8>(), 0..2000),
        at in 0usize..590_000,
        with_header in any::<bool>(),
    ) {
        let af = airframe();
        let opts = Options::from_airframe(&af);
        let mut b = if with_header { vec![0xA3, 0x95, 0x80] } else { Vec::new() };
        b.extend(&junk);
        let _ = replay(&b, &af, opts);
        // The text form too: an FMT line, then anything.
        let mut t = b"FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\nFMT, 200, 3, EMPT, , \nEMPT\n".to_vec();
        t.extend(&junk);
        let _ = replay(&t, &af, opts);
        let mut f = fixture();
        let at = at.min(f.len());
        let end = (at + junk.len()).min(f.len());
        f[at..end].copy_from_slice(&junk[..end - at]);
        let _ = replay(&f, &af, opts);
    }
}

/// The same log as ArduPilot's text form (`.log`, as Mission Planner
/// writes a `.bin` out: `NAME, v1, v2, ...`, scaled values), written from
/// the fixture by pymavlink's DFReader, which must read it back.
const PY_TO_TEXT: &str = r#"
import sys
from pymavlink import DFReader
r = DFReader.DFReader_binary(sys.argv[1])
out = open(sys.argv[2], "w")
n = 0
while True:
    m = r.recv_msg()
    if m is None:
        break
    t = m.get_type()
    if t == "FMT":
        out.write("FMT, %d, %d, %s, %s, %s\n" % (m.Type, m.Length, m.Name, m.Format, m.Columns))
    else:
        out.write(", ".join([t] + [str(getattr(m, f)) for f in m.get_fieldnames()]) + "\n")
        n += 1
out.close()
back = DFReader.DFReader_text(sys.argv[2])
k = 0
while back.recv_msg() is not None:
    k += 1
print(n, k)
"#;

#[test]
fn the_text_form_replays_as_the_binary() {
    if !common::have_python_module("pymavlink", "WINDHOVER_REQUIRE_PYMAVLINK") {
        return;
    }
    let dir = common::temp_dir("dataflash-text");
    let text = dir.join("ardupilot-sitl-16step.log");
    let py = Command::new("python3")
        .arg("-c")
        .arg(PY_TO_TEXT)
        .arg(data("ardupilot-sitl-16step.bin"))
        .arg(&text)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let counts = String::from_utf8_lossy(&py.stdout).to_string();
    eprintln!("pymavlink wrote and read back (messages written, read): {counts}");
    let bytes = std::fs::read(&text).unwrap();
    assert_eq!(LogFormat::of(&bytes), LogFormat::DataflashText);
    let af = airframe();
    let opts = Options::from_airframe(&af);
    let from_text = replay(&bytes, &af, opts).unwrap_or_else(|e| panic!("{e}"));
    let from_bin = replay(&fixture(), &af, opts).unwrap();
    assert_eq!(from_text.bad_frames, 0);
    assert_eq!(from_text.frames, from_bin.frames);
    assert_eq!(from_text.records.len(), 1);
    let (t, b) = (&from_text.records[0], &from_bin.records[0]);
    assert_eq!(t.status, windhover::point::Status::Ok);
    for (what, x, y) in [
        ("speed", t.speed_mps.unwrap(), b.speed_mps.unwrap()),
        ("from", t.from_deg.unwrap(), b.from_deg.unwrap()),
        ("lat", t.lat_deg, b.lat_deg),
        ("alt", t.alt_m_msl, b.alt_m_msl),
        (
            "EKF3 wind",
            t.autopilot_wind_speed_mps.unwrap(),
            b.autopilot_wind_speed_mps.unwrap(),
        ),
    ] {
        assert!(
            (x - y).abs() < 1e-6 * y.abs().max(1.0),
            "{what}: {x} from text against {y}"
        );
    }
    // A line that does not fit its format is counted, not fatal.
    let mut broken = bytes.clone();
    broken.extend(b"ATT, 1, 2\nNOPE, 3\n");
    let out = replay(&broken, &af, opts).unwrap();
    assert_eq!(out.bad_frames, 2);
}

#[test]
fn arducopter_before_3_3_is_read_on_its_millisecond_clock() {
    let bytes = std::fs::read(data(TIMEMS)).unwrap();
    assert_eq!(LogFormat::of(&bytes), LogFormat::Dataflash);
    let log = windhover::dataflash::to_log(&bytes);
    assert_eq!((log.frames, log.bad_frames), (4344, 0));
    // pymavlink's DFReader reads 1100 ATT, TimeMS 100064 to 209965, the
    // first at roll 3.51, pitch 2.00 and yaw 174.80 deg.
    assert_eq!(log.att.len(), 1100);
    let (first, last) = (log.att[0], log.att[1099]);
    assert!((first.t / 1000.0 - 100.064).abs() < 1e-9, "{} ms", first.t);
    assert!((last.t / 1000.0 - 209.965).abs() < 1e-9, "{} ms", last.t);
    assert!(log.att.windows(2).all(|w| w[1].t > w[0].t));
    assert!((first.roll - 3.51).abs() < 1e-9 && (first.pitch - 2.0).abs() < 1e-9);
    assert!((first.yaw - 174.8).abs() < 1e-9);
    // UTC from the first fix's GPS week (1821) and time of week (its
    // TimeMS): 5 December 2014.
    assert_eq!(first.us / 86_400_000_000, 16_409);
    // No POS yet: the 596 GPS fixes, on the boot clock by their T, the
    // first at 42.8537696 N 2.6449927 W, 523.48 m (2.69 m above home),
    // 0.17 m/s along 166.67 deg.
    assert_eq!(log.pos.len(), 596);
    let p = log.pos[0];
    assert_eq!(p.t, 100_033.0);
    assert!((p.lat - 42.853_769_6).abs() < 1e-9 && (p.lon + 2.644_992_7).abs() < 1e-9);
    assert!((p.alt_msl - 523.48).abs() < 1e-9 && (p.alt_rel - 2.69).abs() < 1e-9);
    assert!((p.vn.hypot(p.ve) - 0.17).abs() < 1e-9);
    assert!((p.ve.atan2(p.vn).to_degrees() - 166.67).abs() < 1e-6);
    // BARO without an instance, RCOU's channels named Ch1 to Ch12.
    assert_eq!(log.press.len(), 1100);
    assert!((log.press[0].p - 96_126.132_812_5).abs() < 1e-6);
    assert!((log.press[0].temp - 20.93).abs() < 1e-9);
    assert_eq!(log.servo.len(), 1100);
    assert_eq!(log.servo[0].pwm.len(), 12);
    assert_eq!(log.servo[0].pwm[..4], [1700.0, 1694.0, 1709.0, 1659.0]);
}

#[test]
fn arducopter_before_3_3_replays_to_its_heading_plateaus() {
    let bytes = std::fs::read(data(TIMEMS)).unwrap();
    let af = airframe();
    let opts = Options::from_airframe(&af);
    // It held about 183, 233, 104, 74 and 352 deg in turn, never stepping
    // round a circle: the plateau rule on pymavlink's ATT gives 7.
    match replay(&bytes, &af, opts) {
        Err(ReplayError::NoTurns {
            frames,
            bad_frames,
            plateaus,
        }) => {
            assert_eq!((frames, bad_frames), (4344, 0));
            assert!((5..=9).contains(&plateaus), "{plateaus} plateaus");
        }
        other => panic!("{other:?}"),
    }
    // The command line says the same, in DataFlash's terms.
    let out = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .arg("replay")
        .arg("--airframe")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/airframes/ardupilot-sitl-quad.toml"))
        .arg(data(TIMEMS))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(!stderr.contains("MAVLink frames"), "{stderr}");
    assert!(
        stderr.contains("no turn found in 4344 frames (0 damaged stretches skipped)"),
        "{stderr}"
    );
}

/// An FMT message: type `id`, `length` bytes a message (header included),
/// named `name`, its fields' format characters and their columns.
fn fmt_message(id: u8, length: u8, name: &str, format: &str, columns: &str) -> Vec<u8> {
    let mut m = vec![0xA3, 0x95, 0x80, id, length];
    for (s, n) in [(name, 4), (format, 16), (columns, 64)] {
        let mut b = s.as_bytes().to_vec();
        b.resize(n, 0);
        m.extend(b);
    }
    m
}

#[test]
fn dataflash_without_timed_attitude_is_refused_by_name() {
    let af = airframe();
    let opts = Options::from_airframe(&af);
    // The old fixture without its ATT: DataFlash messages, not MAVLink frames.
    let bytes = std::fs::read(data(TIMEMS)).unwrap();
    let mut r = Reader::new(&bytes);
    let mut no_att: Vec<u8> = Vec::new();
    while let Some(m) = r.next() {
        if r.format(m.type_id).is_some_and(|f| f.name != "ATT") {
            no_att.extend([0xA3, 0x95, m.type_id]);
            no_att.extend_from_slice(m.payload);
        }
    }
    let e = replay(&no_att, &af, opts).unwrap_err();
    assert!(
        matches!(
            e,
            ReplayError::NoAttitude {
                format: LogFormat::Dataflash,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(
        e.to_string(),
        "3244 DataFlash messages but no ATT: cannot find turns"
    );
    // ArduCopter 3.1 and older logged ATT with no time at all
    // (RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw): refused, by name.
    let columns = "RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw";
    let mut old = fmt_message(1, 17, "ATT", "cccccCC", columns);
    for k in 0..50u16 {
        old.extend([0xA3, 0x95, 1]);
        for v in [0i16, 150, 0, -200, 0] {
            old.extend(v.to_le_bytes());
        }
        old.extend((9000 + k).to_le_bytes());
        old.extend(9000u16.to_le_bytes());
    }
    let e = replay(&old, &af, opts).unwrap_err();
    assert!(
        matches!(e, ReplayError::UntimedAttitude { frames: 51, .. }),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.contains("DataFlash from ArduCopter 3.1 or older") && text.contains(columns),
        "{text}"
    );
}
