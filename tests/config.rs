//! Every wrong key, type or range in a daemon config stops startup with
//! the file, the line and the reason; `windhover check-config FILE` checks
//! a file without flying: exit 0, "ok", what the config will do and its
//! warnings; or exit 2 and every error it finds, each with its line.

use std::path::{Path, PathBuf};
use std::process::Command;

use windhover::config::DaemonConfig;
use windhover::toml_error::ConfigError;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("windhover-config-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A good config, every table present, one key a line.
const GOOD: &str = r#"# a daemon config for the tests
[link]
address = "udpout:127.0.0.1:14550"
component_id = 191

[airframe]
file = "airframe.toml"

[manoeuvre]
steps = 16
first_heading_deg = 0.0
yaw_rate_dps = 30.0
heading_tolerance_deg = 2.0
settle_s = 1.5
dwell_s = 2.0
step_timeout_s = 15.0

[control]
take_control = true
allow_unsigned_take_control = true
restore_mode = true

[trigger]
on_start = false
mavlink_command = true
profile_alts_m = [10.0, 30.0, 50.0]

[output]
results = "results.jsonl"

[safety]
max_tilt_deg = 30.0
max_drift_m = 8.0
min_battery_pct = 30.0
min_alt_m = 5.0
max_alt_m = 120.0
"#;

/// `GOOD` with the line starting `old` replaced by `new` (which may be
/// several lines, or empty to delete).
fn edit(old: &str, new: &str) -> String {
    let mut hit = 0;
    let out: Vec<String> = GOOD
        .lines()
        .map(|l| {
            if l.starts_with(old) {
                hit += 1;
                new.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert_eq!(hit, 1, "`{old}` is not one line of GOOD");
    out.join("\n") + "\n"
}

/// `GOOD` with `line` added right after the `[table]` header.
fn add_to(table: &str, line: &str) -> String {
    let header = format!("[{table}]");
    assert!(GOOD.contains(&header), "{header}");
    GOOD.replacen(&header, &format!("{header}\n{line}"), 1)
}

/// 1-based line of the first line of `text` starting with `start`.
fn line_of(text: &str, start: &str) -> usize {
    text.lines()
        .position(|l| l.trim_start().starts_with(start))
        .unwrap_or_else(|| panic!("no line `{start}` in:\n{text}"))
        + 1
}

/// Write `text` as windhover.toml (with the simulator airframe beside
/// it) and load it as the daemon does.
fn load(name: &str, text: &str) -> (PathBuf, Result<DaemonConfig, ConfigError>) {
    let dir = temp_dir(name);
    std::fs::copy(
        root().join("config/airframes/sitl-quad.toml"),
        dir.join("airframe.toml"),
    )
    .unwrap();
    let p = dir.join("windhover.toml");
    std::fs::write(&p, text).unwrap();
    let r = DaemonConfig::load(&p);
    (p, r)
}

/// The load fails naming `file`, the line of `at` in `text`, and a reason
/// that contains every one of `reason`.
fn assert_error(name: &str, text: &str, at: &str, reason: &[&str]) -> String {
    let (path, r) = load(name, text);
    let e = match r {
        Ok(_) => panic!("{name}: accepted:\n{text}"),
        Err(e) => e,
    };
    let msg = e.to_string();
    let line = line_of(text, at);
    assert_eq!(e.line(), Some(line), "{name}: wrong line in `{msg}`");
    let prefix = format!("{}:{line}:", path.display());
    assert!(
        msg.starts_with(&prefix),
        "{name}: `{msg}` does not start with `{prefix}`"
    );
    for r in reason {
        assert!(msg.contains(r), "{name}: `{msg}` does not say `{r}`");
    }
    eprintln!("{name}: {msg}");
    msg
}

#[test]
fn the_good_config_loads() {
    let (_, r) = load("good", GOOD);
    let c = r.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c.manoeuvre.steps, 16);
    assert_eq!(c.airframe.motors.len(), 4);
    assert_eq!(c.trigger.profile_alts_m, vec![10.0, 30.0, 50.0]);
    // Relative paths start at the config's folder.
    assert!(c.output.results.ends_with("results.jsonl"));
    assert!(c.output.results.is_absolute());
}

#[test]
fn unknown_keys_name_their_line_in_every_table() {
    for (table, key) in [
        ("link", "baud = 57600"),
        ("manoeuvre", "dwel_s = 2.0"),
        ("safety", "max_tilt = 30.0"),
        ("control", "takecontrol = true"),
        ("trigger", "on_boot = true"),
        ("output", "result = \"x.jsonl\""),
    ] {
        let text = add_to(table, key);
        let name = key.split(' ').next().unwrap();
        let msg = assert_error(
            &format!("unknown-{table}"),
            &text,
            key,
            &["unknown field", &format!("`{name}`")],
        );
        // The reason lists what would have been right.
        assert!(msg.contains("expected"), "{msg}");
    }
    // An unknown table too.
    assert_error(
        "unknown-table",
        &format!("{GOOD}[wind]\nspeed = 3\n"),
        "[wind]",
        &["unknown field", "`wind`"],
    );
}

#[test]
fn wrong_types_name_the_line_and_the_key() {
    for (old, new, key, want) in [
        ("steps = 16", "steps = \"many\"", "steps", "expected usize"),
        ("dwell_s = 2.0", "dwell_s = \"long\"", "dwell_s", "expected f64"),
        (
            "take_control = true",
            "take_control = \"yes\"",
            "take_control",
            "expected a boolean",
        ),
        ("component_id = 191", "component_id = 300", "component_id", "u8"),
        (
            "profile_alts_m = [10.0, 30.0, 50.0]",
            "profile_alts_m = 10.0",
            "profile_alts_m",
            "expected a sequence",
        ),
    ] {
        let text = edit(old, new);
        assert_error(&format!("type-{key}"), &text, new, &[want, key]);
    }
}

#[test]
fn out_of_range_values_name_the_line_and_the_limits() {
    for (old, new, want) in [
        ("steps = 16", "steps = 1", "steps = 1: need 2 to 72"),
        ("steps = 16", "steps = 73", "need 2 to 72"),
        (
            "dwell_s = 2.0",
            "dwell_s = -1",
            "dwell_s = -1 is outside 0.2..120",
        ),
        (
            "max_tilt_deg = 30.0",
            "max_tilt_deg = 80",
            "max_tilt_deg = 80 is outside 5..45",
        ),
        ("yaw_rate_dps = 30.0", "yaw_rate_dps = 0.0", "yaw_rate_dps"),
        (
            "min_battery_pct = 30.0",
            "min_battery_pct = 101",
            "min_battery_pct",
        ),
        ("max_drift_m = 8.0", "max_drift_m = nan", "max_drift_m = NaN"),
        ("settle_s = 1.5", "settle_s = inf", "settle_s = inf"),
    ] {
        let text = edit(old, new);
        assert_error(&format!("range-{new}"), &text, new, &[want]);
    }
    let text = edit("max_drift_m = 8.0", "max_drift_m = 8.0\nabort_drift_m = 4.0");
    let want = "abort_drift_m = 4 must not be below max_drift_m = 8";
    assert_error("abort-below-max-drift", &text, "abort_drift_m", &[want]);
    let text = edit(
        "heading_tolerance_deg = 2.0",
        "heading_tolerance_deg = 2.0\nheading_bound_deg = 90",
    );
    let want = "heading_bound_deg = 90 is outside 1..45";
    assert_error("heading-bound", &text, "heading_bound_deg", &[want]);
    // Passes must share the steps out evenly, two headings or more each.
    for passes in [3, 16, 0] {
        let text = edit("steps = 16", &format!("steps = 16\npasses = {passes}"));
        let want = format!("passes = {passes}: need a count that divides steps = 16");
        assert_error(&format!("passes-{passes}"), &text, "passes", &[&want]);
    }
    let text = edit("steps = 16", "steps = 16\npasses = 4");
    let (_, r) = load("passes-4", &text);
    assert_eq!(
        r.map(|c| c.manoeuvre.passes).ok(),
        Some(4),
        "4 passes of 16 steps load"
    );
}

#[test]
fn height_limits_and_profile_heights() {
    // min_alt_m at or above max_alt_m.
    let text = edit("min_alt_m = 5.0", "min_alt_m = 120.0");
    assert_error("min-eq-max", &text, "min_alt_m", &["must be below max_alt_m"]);
    let text = edit("max_alt_m = 120.0", "max_alt_m = 4.0");
    let text = text.replace("profile_alts_m = [10.0, 30.0, 50.0]\n", "");
    assert_error("max-below-min", &text, "min_alt_m", &["must be below max_alt_m"]);
    // Only max_alt_m given, below the default min_alt_m (3 m): the error
    // points at the key that is there.
    let text = edit("min_alt_m = 5.0", "")
        .replace("max_alt_m = 120.0", "max_alt_m = 2.0")
        .replace("profile_alts_m = [10.0, 30.0, 50.0]\n", "");
    assert_error("max-below-default-min", &text, "max_alt_m", &["below max_alt_m"]);
    // A profile height outside the limits, above and below.
    for bad in ["[10.0, 130.0]", "[2.0, 30.0]", "[10.0, nan]"] {
        let new = format!("profile_alts_m = {bad}");
        let text = edit("profile_alts_m", &new);
        assert_error(
            &format!("profile-{bad}"),
            &text,
            &new,
            &["profile height", "outside min_alt_m..max_alt_m"],
        );
    }
}

#[test]
fn a_bad_link_address_names_the_line() {
    for (bad, why) in [
        ("bogus:127.0.0.1:14550", "unknown protocol `bogus`"),
        ("udpout:nohostport", "need udpout:HOST:PORT"),
        ("tcpout:127.0.0.1:http", "need tcpout:HOST:PORT"),
        ("udpin::14550", "need udpin:HOST:PORT"),
        ("serial:/dev/ttyUSB0", "need serial:DEVICE:BAUD"),
        ("serial:/dev/ttyUSB0:fast", "need serial:DEVICE:BAUD"),
        ("", "need one of serial:DEVICE:BAUD"),
    ] {
        let new = format!("address = \"{bad}\"");
        let text = edit("address =", &new);
        assert_error(
            &format!("address-{}", bad.replace('/', "_")),
            &text,
            &new,
            &[&format!("link address \"{bad}\""), why],
        );
    }
    // Every documented form passes.
    for good in [
        "serial:/dev/serial0:921600",
        "udpout:127.0.0.1:14550",
        "udpin:0.0.0.0:14540",
        "tcpout:localhost:5760",
        "tcpin:0.0.0.0:5760",
    ] {
        let text = edit("address =", &format!("address = \"{good}\""));
        let (_, r) = load("address-good", &text);
        assert_eq!(
            r.map(|c| c.link.address).map_err(|e| e.to_string()),
            Ok(good.to_string())
        );
    }
    // And a missing one says it is required, in the [link] table.
    let text = edit("address =", "");
    let (path, r) = load("address-missing", &text);
    let msg = r.expect_err("accepted without an address").to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    assert!(msg.contains("missing field `address`"), "{msg}");
}

#[test]
fn airframe_file_and_inline_keys_together_is_an_error() {
    let text = add_to("airframe", "mass_kg = 2.0");
    assert_error(
        "airframe-both",
        &text,
        "[airframe]",
        &["[airframe] has `file` and other keys"],
    );
    // `file` that is not a string.
    let text = edit("file = ", "file = 3");
    assert_error(
        "airframe-file-type",
        &text,
        "file = 3",
        &["file must be a string"],
    );
}

#[test]
fn inline_airframe_errors_name_the_daemon_config() {
    let text = edit(
        "file = ",
        "mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\nmass_g = 3",
    );
    assert_error("airframe-inline-unknown", &text, "[airframe]", &["mass_g"]);
}

#[test]
fn a_missing_airframe_file_names_the_config_line_and_the_file() {
    let text = edit("file = ", "file = \"airframes/nowhere.toml\"");
    let msg = assert_error(
        "airframe-missing",
        &text,
        "file = ",
        &["airframes/nowhere.toml", "cannot read"],
    );
    // The path tried is the one relative to the config's folder.
    assert!(msg.contains("windhover-config-airframe-missing"), "{msg}");
}

#[test]
fn a_bad_airframe_file_names_the_airframe_file_and_its_line() {
    let dir = temp_dir("airframe-bad");
    let p = dir.join("windhover.toml");
    std::fs::write(&p, GOOD).unwrap();
    let af = "mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\nwingspan_m = 1.0\n";
    std::fs::write(dir.join("airframe.toml"), af).unwrap();
    let msg = DaemonConfig::load(&p).expect_err("accepted").to_string();
    let want = format!("{}:3:", dir.join("airframe.toml").display());
    assert!(msg.contains(&want), "`{msg}` does not name `{want}`");
    assert!(msg.contains("wingspan_m"), "{msg}");
}

#[test]
fn syntax_errors_and_duplicate_keys_name_the_line() {
    let text = edit("dwell_s = 2.0", "dwell_s = 2.0.0");
    assert_error("syntax", &text, "dwell_s", &[]);
    let text = edit("dwell_s = 2.0", "dwell_s = 2.0\ndwell_s = 3.0");
    let (path, r) = load("duplicate", &text);
    let e = r.expect_err("a duplicate key was accepted");
    let msg = e.to_string();
    assert!(msg.starts_with(&format!("{}:", path.display())), "{msg}");
    assert!(
        e.line() == Some(line_of(&text, "dwell_s")) || e.line() == Some(line_of(&text, "dwell_s") + 1),
        "{msg}"
    );
}

#[test]
fn from_text_names_the_given_path() {
    let airframe = std::fs::read_to_string(root().join("config/airframes/sitl-quad.toml")).unwrap();
    let text = edit("steps = 16", "steps = 1");
    let e = DaemonConfig::from_text(Path::new("embedded.toml"), &text, Path::new("."), Some(&airframe))
        .expect_err("accepted");
    assert_eq!(
        e.to_string(),
        format!(
            "embedded.toml:{}:1: steps = 1: need 2 to 72",
            line_of(&text, "steps")
        )
    );
}

fn check_config(file: &Path) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .arg("check-config")
        .arg(file)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn check_config_accepts_the_shipped_examples() {
    for (name, steps) in [("ardupilot.toml", 16), ("px4.toml", 5)] {
        let p = root().join("config").join(name);
        let (code, out, err) = check_config(&p);
        assert_eq!(code, Some(0), "{name}: stderr:\n{err}");
        assert!(out.contains(": ok ("), "{out}");
        assert!(out.contains(&format!("{steps} steps")), "{out}");
        assert!(out.contains("4 motors"), "{out}");
    }
    // Also from another working directory: airframes are relative to the
    // config's folder, not to where it is run.
    let out = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .arg("check-config")
        .arg(root().join("config/ardupilot.toml"))
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn check_config_rejects_a_bad_file_with_exit_2_and_the_location() {
    let text = add_to("manoeuvre", "dwel_s = 2.0");
    let (path, r) = load("cli-bad", &text);
    assert!(r.is_err());
    let (code, out, err) = check_config(&path);
    assert_eq!(code, Some(2), "stdout:\n{out}\nstderr:\n{err}");
    assert!(out.is_empty(), "{out}");
    let want = format!("{}:{}:", path.display(), line_of(&text, "dwel_s"));
    assert!(err.contains(&want), "`{err}` does not name `{want}`");
    assert!(err.contains("unknown field `dwel_s`"), "{err}");
    // A file that is not there.
    let (code, _, err) = check_config(&path.with_file_name("absent.toml"));
    assert_eq!(code, Some(2));
    assert!(err.contains("absent.toml: cannot read"), "{err}");
    // A good file in the same folder passes.
    let good = path.with_file_name("good.toml");
    std::fs::write(&good, GOOD).unwrap();
    let (code, out, err) = check_config(&good);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("ok"), "{out}");
}

/// `[calibration]`: its keys checked like the others, and a pattern that
/// cannot keep its own limits refused at load, at the table's line.
#[test]
fn calibration_limits_are_checked_at_load() {
    let with = |body: &str| format!("{GOOD}\n[calibration]\n{body}\n");
    let ok = with("speeds_mps = [2.0, 4.0]\nmax_radius_m = 70.0");
    let (_, r) = load("cal-ok", &ok);
    let c = r.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c.manoeuvre.pattern.speeds_mps, vec![2.0, 4.0]);
    let small = with("max_radius_m = 40.0");
    assert_error(
        "cal-radius",
        &small,
        "[calibration]",
        &["max_radius_m", "reaches"],
    );
    let fast = with("speeds_mps = [3.0, 12.0]");
    assert_error("cal-speed", &fast, "[calibration]", &["max_ground_speed_mps"]);
    let typo = with("max_radius = 90.0");
    let (_, r) = load("cal-typo", &typo);
    assert!(r.unwrap_err().to_string().contains("max_radius"));
    let nan = with("max_height_error_m = nan");
    assert_error("cal-nan", &nan, "max_height_error_m", &["outside"]);
    // The legs adapt to the first hover's wind unless told not to; the
    // hover reads it with the airframe's own drag.
    let p = &c.manoeuvre.pattern;
    assert_eq!(p.top_air_speed_mps, Some(windhover::pattern::TOP_AIR_SPEED_MPS));
    let d = p.hover_drag.expect("hover drag from the airframe");
    assert_eq!(
        (d.cd_area_m2, d.linear_coeff),
        windhover::selfcal::drag_guess(&c.airframe)
    );
    assert!((d.weight_n - c.airframe.mass_kg * windhover::estimator::speed::G).abs() < 1e-9);
    let pattern = |name: &str, body: &str| {
        let (_, r) = load(name, &with(body));
        r.unwrap_or_else(|e| panic!("{e}")).manoeuvre.pattern
    };
    let top = |name: &str, body: &str| pattern(name, body).top_air_speed_mps;
    assert_eq!(
        top("cal-adapt", "adapt_speeds = true"),
        Some(windhover::pattern::TOP_AIR_SPEED_MPS)
    );
    assert_eq!(
        top("cal-top", "adapt_speeds = true\ntop_air_speed_mps = 11.0"),
        Some(11.0)
    );
    assert_error(
        "cal-top-far",
        &with("adapt_speeds = true\ntop_air_speed_mps = 40.0"),
        "top_air_speed_mps",
        &["outside"],
    );
    let budget = |name: &str, body: &str| pattern(name, body).max_duration_s;
    assert_eq!(budget("cal-time", ""), 180.0);
    assert_eq!(budget("cal-time-long", "max_duration_s = 400.0"), 400.0);
    assert_error(
        "cal-time-short",
        &with("max_duration_s = 10.0"),
        "max_duration_s",
        &["outside"],
    );
    // Adapted legs are the default; off, a top speed is an error.
    assert_eq!(
        top("cal-default", ""),
        Some(windhover::pattern::TOP_AIR_SPEED_MPS)
    );
    assert_eq!(top("cal-top-alone", "top_air_speed_mps = 11.0"), Some(11.0));
    assert_eq!(top("cal-off", "adapt_speeds = false"), None);
    assert_error(
        "cal-top-off",
        &with("adapt_speeds = false\ntop_air_speed_mps = 11.0"),
        "top_air_speed_mps",
        &["adapt_speeds = false"],
    );
}

/// `[trigger] rc_channel` and its thresholds, checked at load.
#[test]
fn rc_trigger_keys_are_checked() {
    let ok = add_to("trigger", "rc_channel = 7\nrc_high_us = 1800");
    let (_, r) = load("rc-ok", &ok);
    let c = r.unwrap_or_else(|e| panic!("{e}"));
    let rc = c.trigger.rc.expect("rc trigger");
    assert_eq!((rc.channel, rc.high_us, rc.low_us), (7, 1800, 1300));
    assert_error(
        "rc-channel",
        &add_to("trigger", "rc_channel = 19"),
        "rc_channel",
        &["1 to 18"],
    );
    assert_error(
        "rc-order",
        &add_to("trigger", "rc_channel = 7\nrc_high_us = 1200"),
        "rc_high_us",
        &["low < high"],
    );
    assert_error(
        "rc-orphan",
        &add_to("trigger", "rc_low_us = 1200"),
        "rc_low_us",
        &["without rc_channel"],
    );
}

/// `[trigger] mission`: true, a list, and what it needs.
#[test]
fn mission_trigger_keys_are_checked() {
    // GOOD takes control (on an unsigned link, by its opt-in).
    let with_control = |trigger: &str| add_to("trigger", trigger);
    let (_, r) = load("mission-all", &with_control("mission = true"));
    let c = r.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c.trigger.mission.expect("mission trigger").items, None);
    let (_, r) = load("mission-list", &with_control("mission = [2, 4]"));
    let c = r.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        c.trigger.mission.expect("mission trigger").items,
        Some(vec![2, 4])
    );
    let (_, r) = load("mission-off", &with_control("mission = false"));
    assert_eq!(r.unwrap_or_else(|e| panic!("{e}")).trigger.mission, None);
    assert_error(
        "mission-empty",
        &with_control("mission = []"),
        "mission",
        &["list item numbers"],
    );
    assert_error(
        "mission-no-control",
        &add_to("trigger", "mission = true").replacen("take_control = true", "take_control = false", 1),
        "mission",
        &["take_control = true", "restore_mode = true"],
    );
    assert_error(
        "mission-no-restore",
        &with_control("mission = true").replacen("restore_mode = true", "restore_mode = false", 1),
        "mission",
        &["restore_mode = true"],
    );
}

/// Write `text` as windhover.toml with `airframe` (its text) beside it,
/// and check it as `check-config` does.
fn check_all_with(
    name: &str,
    text: &str,
    airframe: &str,
) -> (PathBuf, Result<DaemonConfig, Vec<ConfigError>>) {
    let dir = temp_dir(name);
    std::fs::write(dir.join("airframe.toml"), airframe).unwrap();
    let p = dir.join("windhover.toml");
    std::fs::write(&p, text).unwrap();
    let r = DaemonConfig::check_all(&p);
    (p, r)
}

fn shipped_airframe(name: &str) -> String {
    std::fs::read_to_string(root().join("config/airframes").join(name)).unwrap()
}

fn messages(errors: &[ConfigError]) -> Vec<String> {
    errors.iter().map(|e| e.to_string()).collect()
}

/// The line and column an error message gives after `path:`.
fn position(msg: &str, path: &Path) -> Option<(usize, usize)> {
    let rest = msg.strip_prefix(&format!("{}:", path.display()))?;
    let mut parts = rest.splitn(3, ':');
    let line = parts.next()?.parse().ok()?;
    let col = parts.next()?.parse().ok()?;
    Some((line, col))
}

/// The error of `errors` in `path` at the line of `at` in `text` that says
/// `reason`; its line and column.
fn error_at(errors: &[String], path: &Path, text: &str, at: &str, reason: &str) -> (usize, usize) {
    let line = line_of(text, at);
    errors
        .iter()
        .filter(|m| m.contains(reason))
        .find_map(|m| position(m, path).filter(|(l, _)| *l == line))
        .unwrap_or_else(|| {
            panic!(
                "no error at {}:{line} saying `{reason}` in:\n{}",
                path.display(),
                errors.join("\n")
            )
        })
}

#[test]
fn every_shipped_airframe_says_where_its_numbers_come_from() {
    use windhover::airframe::{Airframe, Calibration};
    let mut seen = 0;
    for f in std::fs::read_dir(root().join("config/airframes")).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&p).unwrap();
        let a = Airframe::from_str_uncalibrated(&p, &text).unwrap_or_else(|e| panic!("{e}"));
        // The starting points carry another vehicle's numbers; the
        // tape-measure guesses were never fitted; the rest were fitted
        // against the vehicle they describe (a simulator's, or its firmware's).
        let want = if name.ends_with("-uncalibrated.toml") {
            Calibration::Uncalibrated
        } else if ["quad-ardupilot.toml", "quad-px4.toml", "hexa-x.toml"].contains(&name.as_str()) {
            Calibration::Example
        } else {
            Calibration::Calibrated
        };
        assert_eq!(a.calibration, Some(want), "{name}");
        seen += 1;
    }
    assert!(seen >= 15, "{seen} airframes");
}

#[test]
fn check_config_warns_about_numbers_that_are_not_this_vehicle_s() {
    let warnings = |name: &str, text: &str, airframe: &str| -> Vec<String> {
        let (_, r) = check_all_with(name, text, airframe);
        r.unwrap_or_else(|e| panic!("{}", messages(&e).join("\n")))
            .warnings()
    };
    let calibrate =
        "calibrate this vehicle (windhover calibrate or self-calibrate) before trusting its speeds";
    let example = warnings("warn-example", GOOD, &shipped_airframe("quad-ardupilot.toml"));
    assert!(
        example
            .iter()
            .any(|w| w.contains("example numbers") && w.contains(calibrate)),
        "{example:?}"
    );
    let guess = warnings(
        "warn-guess",
        GOOD,
        &shipped_airframe("x500-ardupilot-uncalibrated.toml"),
    );
    assert!(
        guess
            .iter()
            .any(|w| w.contains("uncalibrated") && w.contains(calibrate)),
        "{guess:?}"
    );
    // A file that does not say is warned about too.
    let unsaid: String = shipped_airframe("sitl-quad.toml")
        .lines()
        .filter(|l| !l.starts_with("calibration"))
        .map(|l| format!("{l}\n"))
        .collect();
    let unsaid = warnings("warn-unsaid", GOOD, &unsaid);
    assert!(
        unsaid
            .iter()
            .any(|w| w.contains("no calibration key") && w.contains(calibrate)),
        "{unsaid:?}"
    );
    let calibrated = shipped_airframe("sitl-quad.toml");
    assert_eq!(warnings("warn-none", GOOD, &calibrated), Vec::<String>::new());
    // The other warnings: a turn that samples the arms at one phase, and
    // no trigger at all.
    let four = warnings("warn-alias", &edit("steps = 16", "steps = 4"), &calibrated);
    assert!(
        four.iter()
            .any(|w| w.contains("harmonic 4 lands in the mean") && w.contains("5 steps avoid it")),
        "{four:?}"
    );
    // The WMO export set up, and points too short for an EDR: a continuous
    // point of two turns (24 s at 30 deg/s) is; six turns and the 16
    // steps are not.
    let export = "\n[export]\noperator_id = \"123\"\nairframe_id = \"WH1\"\n";
    let continuous = |turns: usize| {
        edit(
            "steps = 16",
            &format!("steps = 16\nmode = \"continuous\"\nturns = {turns}"),
        ) + export
    };
    let short = warnings("warn-edr", &continuous(2), &calibrated);
    assert!(
        short
            .iter()
            .any(|w| w.contains("about 24 s, under the 30 s an EDR needs")
                && w.contains("turns = 6 gives one")),
        "{short:?}"
    );
    assert_eq!(
        warnings("warn-edr-six", &continuous(6), &calibrated),
        Vec::<String>::new()
    );
    // The 16 steps have an EDR; in one pass their TKE reads low in a
    // light wind, in eight it does not.
    let one_pass = warnings("warn-edr-steps", &(GOOD.to_string() + export), &calibrated);
    assert!(
        one_pass.len() == 1 && one_pass[0].contains("in one pass") && one_pass[0].contains("passes = 8"),
        "{one_pass:?}"
    );
    assert_eq!(
        warnings(
            "warn-edr-passes",
            &(edit("steps = 16", "steps = 16\npasses = 8") + export),
            &calibrated
        ),
        Vec::<String>::new()
    );
    let silent = warnings(
        "warn-silent",
        &edit("mavlink_command = true", "mavlink_command = false"),
        &calibrated,
    );
    assert!(
        silent.iter().any(|w| w.contains("the daemon will never measure")),
        "{silent:?}"
    );
}

#[test]
fn check_all_reports_every_error_each_at_its_line_and_column() {
    let airframe = shipped_airframe("sitl-quad.toml");
    // Two tables' keys and types: an unknown key in [manoeuvre], a wrong
    // type in [safety].
    let text = add_to("manoeuvre", "dwel_s = 2.0").replace("max_tilt_deg = 30.0", "max_tilt_deg = \"steep\"");
    let (path, r) = check_all_with("all-keys", &text, &airframe);
    let errors = messages(&r.expect_err("accepted"));
    assert_eq!(errors.len(), 2, "{}", errors.join("\n"));
    assert_eq!(
        error_at(&errors, &path, &text, "dwel_s", "unknown field `dwel_s`"),
        (line_of(&text, "dwel_s"), 1)
    );
    let (_, col) = error_at(
        &errors,
        &path,
        &text,
        "max_tilt_deg",
        "max_tilt_deg: invalid type",
    );
    assert!(col > 1, "the column of the value: {col}");
    // The daemon stops at the first of them, in the file's order.
    let (_, first) = load("all-keys-first", &text);
    let first = first.expect_err("accepted").to_string();
    assert!(first.contains("unknown field `dwel_s`"), "{first}");

    // Two tables' values.
    let text = edit("steps = 16", "steps = 1").replace("max_tilt_deg = 30.0", "max_tilt_deg = 80");
    let (path, r) = check_all_with("all-values", &text, &airframe);
    let errors = messages(&r.expect_err("accepted"));
    assert_eq!(errors.len(), 2, "{}", errors.join("\n"));
    assert_eq!(
        error_at(&errors, &path, &text, "steps", "steps = 1: need 2 to 72"),
        (line_of(&text, "steps"), 1)
    );
    assert_eq!(
        error_at(
            &errors,
            &path,
            &text,
            "max_tilt_deg",
            "max_tilt_deg = 80 is outside 5..45"
        ),
        (line_of(&text, "max_tilt_deg"), 1)
    );

    // A key, a value and the airframe file's own mistakes, all at once.
    let text = add_to("trigger", "on_boot = true").replace("max_tilt_deg = 30.0", "max_tilt_deg = 80");
    let bad_airframe =
        "mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\nwingspan_m = 1.0\n[speed]\nmodle = \"drag\"\n";
    let (path, r) = check_all_with("all-files", &text, bad_airframe);
    let errors = messages(&r.expect_err("accepted"));
    error_at(&errors, &path, &text, "on_boot", "unknown field `on_boot`");
    error_at(&errors, &path, &text, "max_tilt_deg", "is outside 5..45");
    let af = path.with_file_name("airframe.toml");
    error_at(
        &errors,
        &af,
        bad_airframe,
        "wingspan_m",
        "unknown field `wingspan_m`",
    );
    error_at(&errors, &af, bad_airframe, "modle", "unknown field `modle`");
    assert_eq!(errors.len(), 4, "{}", errors.join("\n"));

    // A syntax error stops there: the rest of the file cannot be read.
    let text = edit("dwell_s = 2.0", "dwell_s = 2.0.0").replace("max_tilt_deg = 30.0", "max_tilt_deg = 80");
    let (path, r) = check_all_with("all-syntax", &text, &airframe);
    let errors = messages(&r.expect_err("accepted"));
    assert_eq!(errors.len(), 1, "{}", errors.join("\n"));
    error_at(&errors, &path, &text, "dwell_s", "");
}

#[test]
fn the_summary_says_in_words_what_the_config_will_do() {
    let text = add_to("trigger", "rc_channel = 7\nrc_high_us = 1800\nmission = [2, 4]")
        + "\n[export]\noperator_id = \"123\"\nairframe_id = \"WH1\"\n";
    let (path, r) = check_all_with("summary", &text, &shipped_airframe("sitl-quad.toml"));
    let c = r.unwrap_or_else(|e| panic!("{}", messages(&e).join("\n")));
    let all = c.summary().join("\n");
    eprintln!("{all}");
    let airframe_file = format!(
        "airframe file: {}",
        path.with_file_name("airframe.toml").display()
    );
    for want in [
        airframe_file.as_str(),
        "\"windhover-sitl default quad (X500-class, calibrated)\", 2 kg, 4 motors, quad-x-ardupilot",
        "calibration: calibrated against this vehicle",
        "UNSIGNED link",
        "MAVLink command on: MAV_CMD_USER_1 from systems 255",
        "RC channel 7: at or above 1800 us measures a point, at or below 1300 us calls it off",
        "mission: a point at items 2, 4",
        "on start off",
        "profile: 10, 30, 50 m above take-off",
        "turn: 16 steps of 22.5 deg",
        "operator_id 123, airframe_id WH1, processing level c1",
    ] {
        assert!(all.contains(want), "`{want}` is not in:\n{all}");
    }
    // No Rust notation: no Option, no Debug of a list, no long floats.
    for bad in ["Some(", "None", "[2, 4]", "[10.0", "[255]"] {
        assert!(!all.contains(bad), "`{bad}` in:\n{all}");
    }
    for word in all.split(|ch: char| !(ch.is_ascii_digit() || ch == '.')) {
        if let Some((_, decimals)) = word.rsplit_once('.') {
            assert!(decimals.len() <= 4, "`{word}` in:\n{all}");
        }
    }
    // Without those: said to be off, or absent.
    let (_, r) = check_all_with("summary-plain", GOOD, &shipped_airframe("sitl-quad.toml"));
    let all = r
        .unwrap_or_else(|e| panic!("{}", messages(&e).join("\n")))
        .summary()
        .join("\n");
    for want in ["RC switch off", "mission off", "no [export] ids"] {
        assert!(all.contains(want), "`{want}` is not in:\n{all}");
    }
    assert!(!all.contains("passes"), "{all}");
    let text = add_to("manoeuvre", "passes = 4");
    let (_, r) = check_all_with("summary-passes", &text, &shipped_airframe("sitl-quad.toml"));
    let all = r
        .unwrap_or_else(|e| panic!("{}", messages(&e).join("\n")))
        .summary()
        .join("\n");
    let want = "turn: 16 steps of 22.5 deg from 0 deg in 4 passes of 90 deg, every other one flown back";
    assert!(all.contains(want), "`{want}` is not in:\n{all}");
}

/// The command itself: every error on stderr with exit 2; the summary and
/// the warnings on stdout with exit 0.
#[test]
fn check_config_prints_every_error_or_the_summary_and_the_warnings() {
    let text = add_to("manoeuvre", "dwel_s = 2.0").replace("max_tilt_deg = 30.0", "max_tilt_deg = 80");
    let (path, _) = load("cli-all", &text);
    let (code, out, err) = check_config(&path);
    assert_eq!(code, Some(2), "stdout:\n{out}\nstderr:\n{err}");
    assert!(out.is_empty(), "{out}");
    for at in ["dwel_s", "max_tilt_deg"] {
        let want = format!("{}:{}:", path.display(), line_of(&text, at));
        assert!(err.contains(&want), "`{err}` does not name `{want}`");
    }
    let good = path.with_file_name("good.toml");
    std::fs::write(&good, GOOD).unwrap();
    std::fs::copy(
        root().join("config/airframes/quad-ardupilot.toml"),
        path.with_file_name("airframe.toml"),
    )
    .unwrap();
    let (code, out, err) = check_config(&good);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains(": ok ("), "{out}");
    assert!(out.contains("profile: 10, 30, 50 m above take-off"), "{out}");
    assert!(
        out.contains("warning: airframe \"example quad-x (ArduPilot)\": example numbers"),
        "{out}"
    );
}
