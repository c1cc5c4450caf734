//! What a person reads: the log of one point flown against the bundled
//! simulator (`windhover demo`, both autopilots) and the demo's summary
//! hold no Rust Debug formatting (`Some(`, `None`) and no figure with more
//! decimals than it carries; and the helpers that write figures and names.

mod common;

use mavlink::dialects::ardupilotmega::MavType;
use windhover::input::{Flavour, FlightMode};
use windhover::logging::{autopilot_name, bearing, figure, quantity, wind};
use windhover::manoeuvre::Command;
use windhover::outbound::{command_name, describe, vehicle_type};

/// The first number in `line` with more than three decimals: a run of
/// digits, a '.', then four digits or more.
fn long_decimal(line: &str) -> Option<&str> {
    let b = line.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if !b[i].is_ascii_digit() {
            i += 1;
            continue;
        }
        let start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        if i < b.len() && b[i] == b'.' {
            let mut j = i + 1;
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            if j - (i + 1) > 3 {
                return Some(&line[start..j]);
            }
            i = j;
        }
    }
    None
}

/// A log line without the timestamp tracing's stderr format begins with
/// ("2026-12-23T14:25:27.753947Z"): its microseconds are no figure.
fn without_timestamp(line: &str) -> &str {
    let looks_like_time = |s: &str| {
        let b = s.as_bytes();
        b.len() >= 20
            && b[..4].iter().all(u8::is_ascii_digit)
            && b[4] == b'-'
            && b[10] == b'T'
            && s.ends_with('Z')
    };
    match line.trim_start().split_once(' ') {
        Some((first, rest)) if looks_like_time(first) => rest,
        _ => line,
    }
}

/// What is wrong with `text`'s lines, one entry per finding. A line that
/// starts with '{' is the record as JSON, for programs: its figures are
/// whole on purpose.
fn problems(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    for line in text.lines() {
        if line.trim_start().starts_with('{') {
            continue;
        }
        let l = without_timestamp(line);
        if l.contains("Some(") || l.contains("None") {
            found.push(format!("Debug formatting: {line}"));
        }
        if let Some(n) = long_decimal(l) {
            found.push(format!("{n} has more than 3 decimals: {line}"));
        }
    }
    found
}

/// `windhover demo` for one autopilot, its log at info as an operator runs
/// it: (stdout, stderr).
#[cfg(feature = "demo")]
fn demo(flavour: &str, name: &str) -> (String, String) {
    let dir = common::temp_dir(name);
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["demo", "--flavour", flavour, "--speedup", "10", "--results"])
        .arg(&dir)
        .env("RUST_LOG", "info")
        // A test run from inside a systemd unit would otherwise log to
        // the journal rather than to the pipe read here.
        .env_remove("JOURNAL_STREAM");
    let (code, out, err) = common::run_with_limit(cmd, std::time::Duration::from_secs(180));
    assert_eq!(
        code,
        Some(0),
        "demo --flavour {flavour}:\nstdout:\n{out}\nstderr:\n{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    (out, err)
}

#[cfg(feature = "demo")]
#[test]
fn one_point_reads_as_a_person_writes() {
    for (flavour, name, autopilot) in [
        ("ardupilot", "log-messages-ap", "ArduPilot"),
        ("px4", "log-messages-px4", "PX4"),
    ] {
        let (out, err) = demo(flavour, name);
        let mut bad = problems(&err);
        bad.extend(problems(&out));
        assert!(bad.is_empty(), "{flavour}:\n{}\n\nstderr:\n{err}", bad.join("\n"));
        assert!(
            err.contains(&format!(
                "autopilot {autopilot} at system 1 component 1 (quadrotor)"
            )),
            "the autopilot by its name:\n{err}"
        );
        assert!(!err.contains("Ardupilot") && !err.contains("Px4"), "{err}");
        assert!(!err.contains("windhover::"), "no module paths:\n{err}");
        let point = err
            .lines()
            .find(|l| l.contains("point 0 at "))
            .unwrap_or_else(|| panic!("no point line:\n{err}"));
        assert!(point.contains(" m: ok; "), "{point}");
        assert!(
            point.contains(" m/s from ") && point.contains(" deg (+-"),
            "{point}"
        );
        assert!(point.contains("; paper ") && point.ends_with(" m/s"), "{point}");
        assert!(err.contains(" s of flight ("), "the demo's summary:\n{err}");
    }
}

#[test]
fn figures_are_rounded_to_their_precision() {
    assert_eq!(
        wind(Some(5.926881506420518), Some(238.04), Some(0.0812), Some(3.2149)),
        "5.93 m/s from 238 deg (+-0.08, +-3.2)"
    );
    assert_eq!(wind(Some(5.9), Some(359.6), None, None), "5.90 m/s from 0 deg");
    assert_eq!(
        wind(Some(5.9), Some(-0.2), Some(0.1), None),
        "5.90 m/s from 0 deg (+-0.10, -)"
    );
    assert_eq!(wind(None, Some(10.0), Some(0.1), Some(2.0)), "no wind estimate");
    assert_eq!(wind(Some(f64::NAN), Some(10.0), None, None), "no wind estimate");
    assert_eq!(figure(Some(20.04), 1), "20.0");
    assert_eq!(figure(Some(-0.04), 1), "0.0");
    assert_eq!(figure(Some(-1.26), 1), "-1.3");
    assert_eq!(figure(None, 2), "-");
    assert_eq!(figure(Some(f64::INFINITY), 2), "-");
    assert_eq!(quantity(Some(55.08), 1, "s"), "55.1 s");
    assert_eq!(quantity(Some(f64::NAN), 1, "m"), "-");
    assert_eq!(quantity(None, 2, "m/s"), "-");
    assert_eq!(bearing(Some(238.04)), "238 deg");
    assert_eq!(bearing(Some(359.5)), "0 deg");
    assert_eq!(bearing(Some(-90.0)), "270 deg");
    assert_eq!(bearing(None), "-");
}

#[test]
fn names_as_the_autopilots_and_mavlink_spell_them() {
    assert_eq!(autopilot_name(Flavour::ArduPilot), "ArduPilot");
    assert_eq!(autopilot_name(Flavour::Px4), "PX4");
    assert_eq!(command_name(31010), "MAV_CMD_USER_1");
    assert_eq!(command_name(115), "MAV_CMD_CONDITION_YAW");
    assert_eq!(command_name(60000), "MAV_CMD 60000");
    assert_eq!(vehicle_type(MavType::MAV_TYPE_QUADROTOR), "quadrotor");
    assert_eq!(vehicle_type(MavType::MAV_TYPE_GCS), "MAV_TYPE 6");
    let ap = Flavour::ArduPilot;
    let px4 = Flavour::Px4;
    assert_eq!(
        describe(&Command::SetMode(FlightMode::measuring(ap)), ap),
        "MAV_CMD_DO_SET_MODE GUIDED"
    );
    assert_eq!(
        describe(&Command::SetMode(FlightMode::measuring(px4)), px4),
        "MAV_CMD_DO_SET_MODE HOLD"
    );
    let yaw = Command::Yaw {
        heading_deg: 22.5,
        rate_dps: 45.0,
        clockwise: true,
    };
    assert_eq!(
        describe(&yaw, ap),
        "MAV_CMD_CONDITION_YAW to 22.5 deg at 45 deg/s, clockwise"
    );
    assert_eq!(
        describe(&yaw, px4),
        "MAV_CMD_DO_REPOSITION here, heading 22.5 deg"
    );
    let climb = Command::GoTo {
        lat_deg: 56.4699009,
        lon_deg: 84.9483026,
        alt_rel_m: 30.0,
        alt_msl_m: 150.04,
    };
    assert_eq!(
        describe(&climb, ap),
        "SET_POSITION_TARGET_GLOBAL_INT to 30.0 m above take-off"
    );
    assert_eq!(
        describe(&climb, px4),
        "MAV_CMD_DO_REPOSITION to 30.0 m above take-off (150.0 m above sea level)"
    );
    let leg = Command::Velocity {
        vn_mps: 4.0,
        ve_mps: -1.234,
        vd_mps: 0.0,
        heading_deg: 90.0,
    };
    assert!(
        problems(&describe(&leg, px4)).is_empty(),
        "{}",
        describe(&leg, px4)
    );
}

#[test]
fn the_check_finds_what_it_should() {
    assert_eq!(
        long_decimal("ok speed Some(5.926881506420518) from"),
        Some("5.926881506420518")
    );
    assert_eq!(long_decimal("at 20.0001 m"), Some("20.0001"));
    assert_eq!(long_decimal("5.93 m/s from 238 deg (+-0.08, +-3.2)"), None);
    assert_eq!(long_decimal("link udpout:127.0.0.1:60361 open"), None);
    assert_eq!(long_decimal("point 0 at 20.0 m"), None);
    let line = "2026-12-23T14:25:27.753947Z  INFO link udpout:127.0.0.1:60361 open";
    assert!(without_timestamp(line).trim_start().starts_with("INFO link"));
    assert!(problems(line).is_empty());
    assert_eq!(problems("point 0 at 20.0 m: ok speed Some(5.9)").len(), 1);
    assert_eq!(problems("paper None").len(), 1);
    assert!(problems("{\"speed_mps\":5.926881506420518}").is_empty());
}
