//! The samples in `examples/` are what a user gets and can rerun: the
//! results file of a three-height profile flown by `windhover run` on
//! ArduCopter SITL (`record_profile_example` in tests/firmware.rs), the
//! picture `windhover report` draws of it and the WMO UAS export. Both
//! commands run on the results file as shipped, and give what is shipped.

use std::path::{Path, PathBuf};
use std::process::Command;

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples")
}

fn run(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn the_example_profile_is_three_good_points() {
    let text = std::fs::read_to_string(examples().join("ardupilot-sitl-profile.jsonl")).unwrap();
    let (records, bad) = windhover::results::read_records(&text);
    assert_eq!(bad, 0);
    assert_eq!(records.len(), 3);
    let mut heights: Vec<f64> = records.iter().map(|r| r.alt_m_rel).collect();
    heights.sort_by(f64::total_cmp);
    for (h, want) in heights.iter().zip([20.0, 40.0, 60.0]) {
        assert!((h - want).abs() < 2.0, "{heights:?}");
    }
    for r in &records {
        assert_eq!(r.status, windhover::point::Status::Ok);
        // The firmware blew 7 m/s from 250 deg.
        let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
        assert!((s - 7.0).abs() < 0.6, "{s}");
        assert!(((f - 250.0 + 540.0).rem_euclid(360.0) - 180.0).abs() < 8.0, "{f}");
    }
}

#[test]
fn report_draws_the_shipped_picture_from_the_example() {
    let dir = std::env::temp_dir().join(format!("windhover-examples-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("profile.svg");
    let out = run(&[
        "report".as_ref(),
        "-o".as_ref(),
        svg.as_os_str(),
        examples().join("ardupilot-sitl-profile.jsonl").as_os_str(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let drawn = std::fs::read_to_string(&svg).unwrap();
    assert!(drawn.starts_with("<svg") || drawn.contains("<svg"), "not an SVG");
    let shipped = std::fs::read_to_string(examples().join("ardupilot-sitl-profile.svg")).unwrap();
    assert_eq!(
        drawn, shipped,
        "examples/ardupilot-sitl-profile.svg is not what report draws"
    );
}

#[test]
fn export_writes_the_shipped_uasdc_file_from_the_example() {
    let dir = std::env::temp_dir().join(format!("windhover-examples-nc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = run(&[
        "export".as_ref(),
        "--operator-id".as_ref(),
        "001".as_ref(),
        "--airframe-id".as_ref(),
        "WH1".as_ref(),
        "-o".as_ref(),
        dir.as_os_str(),
        examples().join("ardupilot-sitl-profile.jsonl").as_os_str(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let written: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(written.len(), 1, "one flight, one file: {written:?}");
    let name = Path::new(&written[0]).file_name().unwrap().to_owned();
    assert!(name.to_string_lossy().starts_with("UASDC_001_WH1_"), "{name:?}");
    let shipped = std::fs::read(examples().join("uasdc").join(&name)).unwrap();
    assert_eq!(
        std::fs::read(&written[0]).unwrap(),
        shipped,
        "the shipped export differs"
    );
}
