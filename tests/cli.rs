//! The `windhover` binary's offline commands, run as a user would.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_windhover"))
}

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn write_turn(dir: &std::path::Path, extra_col: Option<&str>) -> std::path::PathBuf {
    let mut csv = String::from("t_s,heading_deg,roll_deg,pitch_deg,p1,p2,p3,p4");
    if let Some(c) = extra_col {
        csv.push(',');
        csv.push_str(c);
    }
    csv.push('\n');
    // Leaning toward the north-east at every heading: wind from ~45 deg.
    for i in 0..16 {
        let h = i as f64 * 22.5;
        let (n, e) = (4f64, 4f64); // thrust leans north-east (degrees, small-angle)
        let hr = h.to_radians();
        // Small angles: pitch down toward the lean along the nose, roll toward the right.
        let pitch = -(n * hr.cos() + e * hr.sin());
        let roll = -n * hr.sin() + e * hr.cos();
        // Downwind motors (ArduPilot quad-X azimuths) work harder.
        let downwind = 45.0 + 180.0 - h;
        let p: Vec<String> = [45.0f64, 225.0, 315.0, 135.0]
            .iter()
            .map(|az| format!("{:.2}", 100.0 + 4.0 * (az - downwind).to_radians().cos()))
            .collect();
        csv.push_str(&format!("{},{h},{roll},{pitch},{}", i as f64 * 3.0, p.join(",")));
        if extra_col.is_some() {
            csv.push_str(",1");
        }
        csv.push('\n');
    }
    let p = dir.join("turn.csv");
    std::fs::write(&p, csv).unwrap();
    p
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("windhover-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn estimate_prints_the_documented_json() {
    let d = tempdir("ok");
    let csv = write_turn(&d, None);
    let out = bin()
        .args(["estimate", "--airframe"])
        .arg(root().join("config/airframes/quad-ardupilot.toml"))
        .arg(&csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "speed_mps",
        "from_deg",
        "speed_sd_mps",
        "from_sd_deg",
        "wind_n_mps",
        "wind_e_mps",
        "speed_model",
        "direction_method",
        "steps",
        "paper",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let from = v["from_deg"].as_f64().unwrap();
    assert!((from - 45.0).abs() < 1.0, "{from}");
    assert_eq!(v["steps"].as_array().unwrap().len(), 16);
    for key in [
        "heading_deg",
        "tilt_deg",
        "beta_deg",
        "theta_deg",
        "power_from_deg",
        "tilt_from_deg",
        "speed_mps",
    ] {
        assert!(v["steps"][0].get(key).is_some(), "steps[0] missing {key}");
    }
    for key in ["speed_mps", "from_deg", "from_deg_circular"] {
        assert!(v["paper"].get(key).is_some(), "paper missing {key}");
    }
    // The override reaches the estimator.
    let out = bin()
        .args([
            "estimate",
            "--speed-model",
            "paper",
            "--direction",
            "table",
            "--airframe",
        ])
        .arg(root().join("config/airframes/quad-ardupilot.toml"))
        .arg(&csv)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["speed_model"], "paper");
    assert_eq!(v["direction_method"], "table");
    assert_eq!(v["speed_mps"], v["paper"]["speed_mps"]);
}

#[test]
fn estimate_names_an_unknown_column() {
    let d = tempdir("badcol");
    let csv = write_turn(&d, Some("windspeed"));
    let out = bin()
        .args(["estimate", "--airframe"])
        .arg(root().join("config/airframes/quad-ardupilot.toml"))
        .arg(&csv)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown column(s): windspeed"), "{err}");
}

#[test]
fn a_bad_airframe_names_file_and_line() {
    let d = tempdir("badair");
    let csv = write_turn(&d, None);
    let air = d.join("air.toml");
    std::fs::write(
        &air,
        "mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\ncd_area = 0.05\n",
    )
    .unwrap();
    let out = bin()
        .args(["estimate", "--airframe"])
        .arg(&air)
        .arg(&csv)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("air.toml:3:"), "{err}");
    assert!(err.contains("cd_area"), "{err}");
}

#[test]
fn example_airframes_load() {
    for f in std::fs::read_dir(root().join("config/airframes")).unwrap() {
        let p = f.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap();
        // The input of `windhover calibrate` has no drag numbers yet, by design.
        let loaded = if p.to_string_lossy().contains("uncalibrated") {
            windhover::airframe::Airframe::from_str_uncalibrated(&p, &text)
        } else {
            windhover::airframe::Airframe::load(&p)
        };
        loaded.unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn version_names_the_release_and_the_commit() {
    let out = bin().arg("--version").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(
        text.starts_with(&format!("windhover {} (", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
    assert!(text.contains("commit"), "{text}");
}

#[test]
fn every_subcommand_s_help_ends_with_examples_and_exit_codes() {
    for sub in [
        "run",
        "measure",
        "self-calibrate",
        "calibrate",
        "replay",
        "report",
        "export",
        "check-config",
        "estimate",
        "adopt",
        "demo",
    ] {
        let out = bin().args([sub, "--help"]).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{sub}");
        let examples = text
            .find("Examples:")
            .unwrap_or_else(|| panic!("{sub}: no examples\n{text}"));
        assert!(
            text[examples..].contains(&format!("windhover {sub} ")),
            "{sub}:\n{text}"
        );
        assert!(text.contains("Exit codes:"), "{sub}:\n{text}");
    }
}

#[test]
fn check_config_takes_config_like_every_other_subcommand_and_the_positional_form() {
    let cfg = root().join("config/ardupilot.toml");
    let by_flag = bin()
        .args(["check-config", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(
        by_flag.status.success(),
        "{}",
        String::from_utf8_lossy(&by_flag.stderr)
    );
    let positional = bin().arg("check-config").arg(&cfg).output().unwrap();
    assert!(positional.status.success());
    assert_eq!(by_flag.stdout, positional.stdout);
    // An airframe file alone, and the older `FILE --airframe` form with a warning.
    let af = root().join("config/airframes/quad-ardupilot.toml");
    let alone = bin()
        .args(["check-config", "--airframe"])
        .arg(&af)
        .output()
        .unwrap();
    assert!(
        alone.status.success(),
        "{}",
        String::from_utf8_lossy(&alone.stderr)
    );
    let old = bin()
        .arg("check-config")
        .arg(&af)
        .arg("--airframe")
        .output()
        .unwrap();
    assert!(old.status.success(), "{}", String::from_utf8_lossy(&old.stderr));
    assert_eq!(alone.stdout, old.stdout);
    assert!(String::from_utf8_lossy(&old.stderr).contains("deprecated"));
}

#[test]
fn enum_values_are_spelt_as_in_the_config_and_the_old_spelling_warns() {
    let d = tempdir("spelling");
    let csv = write_turn(&d, None);
    let af = root().join("config/airframes/quad-ardupilot.toml");
    let run = |value: &str| {
        bin()
            .args(["estimate", "--direction", value, "--airframe"])
            .arg(&af)
            .arg(&csv)
            .output()
            .unwrap()
    };
    let new = run("power_vector");
    assert!(new.status.success(), "{}", String::from_utf8_lossy(&new.stderr));
    let v: serde_json::Value = serde_json::from_slice(&new.stdout).unwrap();
    assert_eq!(v["direction_method"], "power_vector");
    let old = run("power-vector");
    assert!(old.status.success());
    assert_eq!(old.stdout, new.stdout);
    assert!(String::from_utf8_lossy(&old.stderr).contains("`power-vector` is deprecated"));
}
