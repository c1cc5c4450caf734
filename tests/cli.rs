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
