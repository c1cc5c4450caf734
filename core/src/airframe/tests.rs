//! The airframe's unit tests. They cover the presets and both drag
//! spellings, every error pointed at its line, and the tilt term held
//! beyond the lean it was judged on.

use std::path::Path;

use super::parse::KEYS;
use super::*;
use crate::toml_error::{unknown_key, ConfigError};

fn parse(text: &str) -> Result<Airframe, ConfigError> {
    Airframe::from_str(Path::new("test.toml"), text)
}

#[test]
fn preset_and_drag() {
    let a = parse("mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\n[speed.drag]\ncd_area_m2 = 0.05\n").unwrap();
    assert_eq!(a.motors.len(), 4);
    assert_eq!(a.motors[1].azimuth_deg, 225.0);
    assert_eq!(a.drag.unwrap().cd_area_m2, 0.05);
}

#[test]
fn autopilot_spelling_converts() {
    let a = parse(
        "mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\nbcoef_kg_m2 = 40.0\nmcoef_per_s = 0.15\n",
    )
    .unwrap();
    let d = a.drag.unwrap();
    assert!((d.cd_area_m2 - 0.05).abs() < 1e-12);
    assert!((d.linear_coeff - 0.3).abs() < 1e-12);
}

#[test]
fn bcoef_y_becomes_second_harmonic() {
    let a = parse(
        "mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\nbcoef_kg_m2 = 40.0\nbcoef_y_kg_m2 = 20.0\n",
    )
    .unwrap();
    let d = a.drag.unwrap();
    // Air along the body x axis sees CdA_x = m / B_x.
    assert!((d.cd_area_at(0.0) - 0.05).abs() < 1e-12);
    assert!((d.cd_area_at(std::f64::consts::FRAC_PI_2) - 0.1).abs() < 1e-12);
}

#[test]
fn unknown_key_names_its_line() {
    let e = parse("mass_kg = 2.0\nmotors = \"quad-x-px4\"\nmass_lb = 3\n").unwrap_err();
    assert_eq!(e.line(), Some(3), "{e}");
    assert!(e.to_string().contains("mass_lb"), "{e}");
    assert!(e.to_string().starts_with("test.toml:3:"), "{e}");
}

#[test]
fn wrong_type_names_its_line_and_key() {
    let e = parse("mass_kg = \"heavy\"\nmotors = \"quad-x-px4\"\n").unwrap_err();
    assert_eq!(e.line(), Some(1), "{e}");
    assert!(e.to_string().contains("mass_kg: invalid type"), "{e}");
}

#[test]
fn range_error_names_its_line() {
    let e = parse("motors = \"quad-x-px4\"\nmass_kg = -1.0\n[speed]\nmodel = \"paper\"\n").unwrap_err();
    assert_eq!(e.line(), Some(2), "{e}");
    let e = parse("mass_kg = 1.0\nmotors = \"tri\"\n[speed]\nmodel = \"paper\"\n").unwrap_err();
    assert_eq!(e.line(), Some(2), "{e}");
    assert!(e.to_string().contains("unknown motor preset"), "{e}");
}

#[test]
fn drag_model_without_calibration_is_refused() {
    let e = parse("mass_kg = 1.0\nmotors = \"quad-x-px4\"\n").unwrap_err();
    assert!(e.to_string().contains("[speed.drag]"), "{e}");
}

#[test]
fn explicit_motor_list() {
    let a = parse(
        "mass_kg = 1.0\nmotors = [{ number = 2, azimuth_deg = 180.0 }, { number = 1, azimuth_deg = 0.0 }, { number = 3, azimuth_deg = 90.0 }]\n[speed]\nmodel = \"paper\"\n",
    )
    .unwrap();
    assert_eq!(a.motors[0].azimuth_deg, 0.0);
    assert_eq!(a.motors[1].azimuth_deg, 180.0);
}

#[test]
fn air_density_forms() {
    for (v, want) in [
        ("\"isa\"", AirDensity::Isa),
        ("\"samples\"", AirDensity::Samples),
        ("1.1", AirDensity::Fixed(1.1)),
    ] {
        let a = parse(&format!(
            "mass_kg = 1.0\nmotors = \"quad-x-px4\"\nair_density = {v}\n[speed]\nmodel = \"paper\"\n"
        ))
        .unwrap();
        assert_eq!(a.air_density, want);
    }
    let e = parse("mass_kg = 1.0\nmotors = \"quad-x-px4\"\nair_density = 7.0\n").unwrap_err();
    assert_eq!(e.line(), Some(3), "{e}");
}

#[test]
fn keys_are_the_fields_serde_names() {
    let e = parse("zz = 1\nmass_kg = 1.0\nmotors = \"quad-x-px4\"\n").unwrap_err();
    assert!(e.to_string().contains(&unknown_key("zz", KEYS)), "{e}");
}

#[test]
fn calibration_key_is_read() {
    let paper = "mass_kg = 1.0\nmotors = \"quad-x-px4\"\n[speed]\nmodel = \"paper\"\n";
    for (v, want) in [
        ("example", Calibration::Example),
        ("uncalibrated", Calibration::Uncalibrated),
        ("calibrated", Calibration::Calibrated),
    ] {
        let a = parse(&format!("calibration = \"{v}\"\n{paper}")).unwrap();
        assert_eq!(a.calibration, Some(want));
        assert_eq!(a.calibration_warning().is_none(), want == Calibration::Calibrated);
    }
    let a = parse(paper).unwrap();
    assert_eq!(a.calibration, None);
    let warning = a.calibration_warning().unwrap();
    assert!(warning.contains("calibrate this vehicle"), "{warning}");
    let e = parse(&format!("calibration = \"measured\"\n{paper}")).unwrap_err();
    assert_eq!(e.line(), Some(1), "{e}");
    assert!(e.to_string().contains("unknown variant `measured`"), "{e}");
}

#[test]
fn check_str_reports_every_error_at_its_line() {
    let lines = |t: &str| -> Vec<Option<usize>> {
        let e = Airframe::check_str(Path::new("test.toml"), t).unwrap_err();
        e.iter().map(|e| e.line()).collect()
    };
    // Keys and types, each table on its own.
    let t = "mass_kg = \"heavy\"\nmotors = \"quad-x-px4\"\nwingspan = 1\n[speed]\nmodle = \"paper\"\n\
             [direction]\nmethod = \"compass\"\n";
    assert_eq!(lines(t), vec![Some(1), Some(3), Some(5), Some(7)]);
    // Values.
    let t =
        "mass_kg = -1.0\nmotors = \"tri\"\n[speed]\nmodel = \"paper\"\n[direction]\ntie_tolerance = 0.7\n";
    assert_eq!(lines(t), vec![Some(1), Some(2), Some(6)]);
    // A drag error points at its key in [speed.drag].
    let t = "mass_kg = 1.0\nmotors = \"quad-x-px4\"\n[direction]\nheading_correction_deg = 1.0\n\
             [speed.drag]\ncd_area_m2 = 0.05\ntilt_coeff = 9.0\n";
    assert_eq!(lines(t), vec![Some(7)]);
}

#[test]
fn the_tilt_term_is_held_beyond_the_steepest_lean_it_was_judged_on() {
    let af = test_quad("cd_area_m2 = 0.05\ntilt_coeff = -1.0\ntilt_judged_deg = 20.0");
    let d = af.drag.clone().unwrap();
    assert_eq!(d.tilt_judged_deg, Some(20.0));
    let at = |deg: f64| d.tilt_factor(f64::to_radians(deg).tan());
    // Within the judged leans the term acts; beyond them it is held.
    assert!((at(10.0) - tilt_factor(-1.0, 10f64.to_radians().tan())).abs() < 1e-12);
    assert!(at(10.0) > at(20.0));
    assert!((at(35.0) - at(20.0)).abs() < 1e-12);
    let unlimited = DragParams {
        tilt_judged_deg: None,
        ..d.clone()
    };
    assert!(unlimited.tilt_factor(35f64.to_radians().tan()) < at(35.0));
    let e = Airframe::check_str(
        Path::new("t.toml"),
        "mass_kg = 2.0\nmotors = \"quad-x-px4\"\n[speed.drag]\ncd_area_m2 = 0.05\ntilt_judged_deg = 90.0\n",
    )
    .unwrap_err();
    assert_eq!(e.iter().map(|e| e.line()).collect::<Vec<_>>(), vec![Some(5)]);
}
