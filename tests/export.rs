//! `windhover export --format uasdc`: one netCDF file per
//! flight in the WMO UAS Demonstration Campaign convention. Read back by
//! libnetcdf itself (Python's netCDF4; CI installs it and sets
//! WINDHOVER_REQUIRE_NETCDF4), and checked against what the campaign's
//! converter to BUFR (`uas_utils/uas2bufr.py`) needs: its file-name rule,
//! a time unit it can parse, one length for every variable, and no
//! point without a value.

mod common;

use std::process::Command;

use common::*;
use windhover::daemon::RunMode;
use windhover::point::Record;

const READ_BACK: &str = r#"
import json, re, sys
import netCDF4
out = []
for path in sys.argv[1:]:
    name = path.rsplit('/', 1)[-1]
    ds = netCDF4.Dataset(path)
    t = ds.variables['time']
    # The converter takes the third word of the units as the epoch, a date
    # and a time joined by one character.
    epoch = t.units.split(' ')[2]
    n = len(t)
    vars = {}
    nan = []
    for v in ds.variables.values():
        values = [float(x) for x in v[:]]
        nan += [v.name for x in values if x != x]
        vars[v.name] = {"len": len(v), "units": getattr(v, 'units', None), "values": values}
    out.append({"name": name,
                "name_ok": re.fullmatch(r'UASDC_[0-9]{3}_[A-Za-z0-9]{1,5}_[0-9]{14}Z\.nc', name) is not None,
                "epoch": epoch, "n": n, "vars": vars,
                "nan_in": sorted(set(nan)),
                "globals": {k: ds.getncattr(k) for k in ds.ncattrs()},
                "conventions": ds.getncattr('Conventions'),
                "feature_type": ds.getncattr('featureType')})
print(json.dumps(out))
"#;

fn have_netcdf4() -> bool {
    have_python_module("netCDF4", "WINDHOVER_REQUIRE_NETCDF4")
}

/// Two flights: a three-height profile (one point of it aborted), then,
/// after the autopilot rebooted, two more points.
fn flights() -> Vec<Record> {
    let cfg = base_config(4) + "[trigger]\nprofile_alts_m = [25.0, 30.0, 35.0]\n";
    let mut p = Pair::new(
        &daemon_config(&cfg, GUESS_AIRFRAME),
        RunMode::Daemon,
        light_wind(windhover_sitl::scenario::Flavour::Ardupilot, 5.0, 240.0, 11),
    );
    p.run_for(3.0);
    p.deliver_from_gcs(user_1(1.0));
    assert!(
        p.run_until(400.0, |p| p.records.len() >= 3),
        "{:?}",
        p.status_texts()
    );
    let mut recs: Vec<Record> = p.records.iter().map(|(r, _)| r.clone()).collect();
    recs[1].status =
        windhover::point::Status::Aborted(windhover::status::AbortReason::PilotTookOver("LOITER".into()));
    recs[1].speed_mps = None;
    let mut second: Vec<Record> = recs.iter().take(2).cloned().collect();
    for (k, r) in second.iter_mut().enumerate() {
        r.vehicle_time_s = 40.0 + 60.0 * k as f64;
        r.time_utc = format!("2026-12-16T16:0{k}:00.000Z");
        r.status = windhover::point::Status::Ok;
        r.speed_mps = Some(4.0 + k as f64);
    }
    second[1].pressure_pa = None;
    second[1].turbulence = None;
    for (k, r) in recs.iter_mut().enumerate() {
        r.time_utc = format!("2026-12-16T15:0{k}:30.500Z");
    }
    // The first flight's points carry their turbulence; an EDR is set
    // where the short points gave none, so that the column is written.
    for (r, edr) in [(0, 0.12), (2, 0.2)] {
        let t = recs[r].turbulence.as_mut().expect("a point's turbulence");
        t.edr = t.edr.or(Some(edr));
    }
    recs.extend(second);
    recs
}

#[test]
fn one_file_per_flight_that_libnetcdf_reads_back() {
    let dir = temp_dir("export");
    let recs = flights();
    let results = dir.join("results.jsonl");
    let lines: Vec<String> = recs.iter().map(|r| serde_json::to_string(r).unwrap()).collect();
    std::fs::write(&results, lines.join("\n") + "\n").unwrap();
    let out = dir.join("uasdc");
    let run = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args([
            "export",
            "--format",
            "uasdc",
            "--operator-id",
            "007",
            "--airframe-id",
            "wh1",
            "-o",
        ])
        .arg(&out)
        .arg(&results)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let files: Vec<String> = String::from_utf8_lossy(&run.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    let names: Vec<&str> = files.iter().map(|f| f.rsplit('/').next().unwrap()).collect();
    assert_eq!(
        names,
        vec![
            "UASDC_007_wh1_20261216150030Z.nc",
            "UASDC_007_wh1_20261216160000Z.nc"
        ],
        "a file per flight, named by its first point"
    );
    // What the second flight could not carry is said, and nothing of the
    // first's, whose points all have every column.
    let said = String::from_utf8_lossy(&run.stderr);
    for v in ["air_pressure", "turbulent_kinetic_energy"] {
        assert!(
            said.contains(&format!(
                "UASDC_007_wh1_20261216160000Z.nc: {v} left out: 1 of the flight's 2 points without one"
            )),
            "{v}: {said}"
        );
    }
    assert!(!said.contains("20261216150030Z"), "{said}");
    if !have_netcdf4() {
        return;
    }
    let py = Command::new("python3")
        .arg("-c")
        .arg(READ_BACK)
        .args(&files)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let back: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    let f0 = &back[0];
    assert_eq!(f0["name_ok"], true);
    assert_eq!(f0["epoch"], "1970-01-01T00:00:00");
    assert_eq!(f0["conventions"], "CF-1.8, WMO-CF-1.0");
    assert_eq!(f0["feature_type"], "trajectory");
    assert_eq!(f0["nan_in"], serde_json::json!([]), "no NaN in any column");
    let g = &f0["globals"];
    assert_eq!(g["wmo__cf_profile"], "FM 303-2024");
    assert_eq!(g["platform_name"], "wh1");
    assert_eq!(g["flight_id"], "UASDC_007_wh1_20261216150030Z");
    assert_eq!(g["processing_level"], "c1");
    let ground = recs[0].alt_m_msl - recs[0].alt_m_rel;
    assert_eq!(g["site_terrain_elevation_height"], format!("{ground:.0}m"));
    // The aborted point is left out: 2 of the first flight's 3.
    assert_eq!(f0["n"], 2);
    let first: Vec<&Record> = vec![&recs[0], &recs[2]];
    for v in f0["vars"].as_object().unwrap().values() {
        assert_eq!(v["len"], 2, "every variable one length: {v}");
    }
    let col = |name: &str| -> Vec<f64> {
        f0["vars"][name]["values"]
            .as_array()
            .unwrap_or_else(|| panic!("no {name}"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let want_t: Vec<f64> = first
        .iter()
        .map(|r| windhover::export::parse_utc(&r.time_utc).unwrap().floor())
        .collect();
    assert_eq!(col("time"), want_t, "whole seconds, as the converter reads them");
    for (name, get) in [
        ("lat", (|r: &Record| r.lat_deg) as fn(&Record) -> f64),
        ("lon", |r| r.lon_deg),
        ("altitude", |r| r.alt_m_msl),
        ("wind_speed", |r| r.speed_mps.unwrap()),
        ("wind_direction", |r| r.from_deg.unwrap()),
        ("wind_speed_standard_error", |r| r.speed_se_mps.unwrap()),
        ("air_pressure", |r| r.pressure_pa.unwrap()),
        ("turbulent_kinetic_energy", |r| {
            r.turbulence.as_ref().unwrap().tke.value
        }),
        ("eddy_dissipation_rate", |r| {
            r.turbulence.as_ref().unwrap().edr.unwrap()
        }),
    ] {
        let got = col(name);
        for (g, r) in got.iter().zip(&first) {
            assert!((g - get(r)).abs() < 1e-12, "{name}: {g} against {}", get(r));
        }
    }
    assert_eq!(f0["vars"]["wind_speed"]["units"], "m s-1");
    assert_eq!(f0["vars"]["air_pressure"]["units"], "Pa");
    // In Pa, as the standard atmosphere has it at the point's altitude
    // (not hPa, not a pressure altitude).
    for (p, r) in col("air_pressure").iter().zip(&first) {
        let isa = 101_325.0 * (1.0 - 2.255_77e-5 * r.alt_m_msl).powf(5.255_88);
        assert!(
            (p - isa).abs() < 0.01 * isa,
            "air_pressure {p} at {} m: ISA {isa}",
            r.alt_m_msl
        );
    }
    assert!(
        f0["vars"].get("air_temperature").is_none(),
        "the board's temperature is not the air's"
    );
    // The second flight has a point without a barometer: no column with a hole.
    assert_eq!(back[1]["n"], 2);
    assert!(
        back[1]["vars"].get("air_pressure").is_none(),
        "{}",
        back[1]["vars"]
    );
    assert_eq!(back[1]["nan_in"], serde_json::json!([]));
    assert_eq!(f0["vars"]["turbulent_kinetic_energy"]["units"], "m2 s-2");
    assert_eq!(f0["vars"]["eddy_dissipation_rate"]["units"], "m2/3 s-1");
    // A point without turbulence: neither column, never a NaN.
    for v in ["turbulent_kinetic_energy", "eddy_dissipation_rate"] {
        assert!(back[1]["vars"].get(v).is_none(), "{v}: {}", back[1]["vars"]);
    }
}

/// `--format csv` writes the spreadsheet CSV `report --csv` writes, and
/// says how many lines of the results it could not read (here a torn
/// last line).
#[test]
fn csv_is_the_report_csv() {
    let dir = temp_dir("export-csv");
    let recs = flights();
    let results = dir.join("results.jsonl");
    let lines: Vec<String> = recs.iter().map(|r| serde_json::to_string(r).unwrap()).collect();
    std::fs::write(&results, lines.join("\n") + "\n{\"time_utc\": \"2026-").unwrap();
    let out = dir.join("points.csv");
    let run = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["export", "--format", "csv", "-o"])
        .arg(&out)
        .arg(&results)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("1 unreadable lines skipped"), "{stderr}");
    // The same records as the file holds them (JSON's last digits).
    let (back, _) = windhover::results::read_records(&std::fs::read_to_string(&results).unwrap());
    assert_eq!(back.len(), recs.len());
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        windhover::report::to_csv(&back)
    );
}

#[test]
fn ids_come_from_the_config_and_are_checked() {
    let dir = temp_dir("export-ids");
    let results = dir.join("results.jsonl");
    let recs = flights();
    std::fs::write(&results, serde_json::to_string(&recs[0]).unwrap() + "\n").unwrap();
    let export = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_windhover"))
            .arg("export")
            .args(args)
            .arg("-o")
            .arg(dir.join("out"))
            .arg(&results)
            .output()
            .unwrap()
    };
    let cfg = write_daemon_config(
        &dir,
        "udpout:127.0.0.1:14550",
        4,
        "[export]\noperator_id = \"042\"\nairframe_id = \"X5\"\nprocessing_level = \"b1\"\n",
    );
    let ok = export(&["--config", cfg.to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(String::from_utf8_lossy(&ok.stdout).contains("UASDC_042_X5_"));
    let none = export(&[]);
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("operator and airframe ids"));
    let bad = export(&["--operator-id", "42", "--airframe-id", "X5"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("exactly 3 digits"));
    // The older spellings still work for this release, and say so.
    let old = export(&["--operator", "042", "--airframe", "X5"]);
    assert!(old.status.success(), "{}", String::from_utf8_lossy(&old.stderr));
    let warned = String::from_utf8_lossy(&old.stderr);
    assert!(
        warned.contains("`--operator` is deprecated") && warned.contains("--airframe-id"),
        "{warned}"
    );
    let bad_cfg = write_daemon_config(
        &dir,
        "udpout:127.0.0.1:14550",
        4,
        "[export]\noperator_id = \"042\"\nairframe_id = \"toolong\"\n",
    );
    let bad = export(&["--config", bad_cfg.to_str().unwrap()]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("1 to 5 letters or digits"));
}
