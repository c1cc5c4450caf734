//! The continuous-rotation turn: `[manoeuvre] mode =
//! "continuous"`, the core and the simulator in memory for both autopilot
//! flavours, then the binary over a real socket, and the pilot taking over
//! mid-turn.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

fn config(extra: &str) -> String {
    base_config(16).replace(
        "[manoeuvre]\n",
        &format!("[manoeuvre]\nmode = \"continuous\"\nyaw_rate_dps = 40.0\n{extra}"),
    )
}

fn scenario(flavour: Flavour, speed: f64, from: f64, seed: u64) -> Scenario {
    light_wind(flavour, speed, from, seed)
}

fn fly(flavour: Flavour, speed: f64, from: f64, seed: u64) -> (windhover::point::Record, (f64, f64)) {
    let cfg = daemon_config(&config(""), include_str!("../config/airframes/sitl-quad.toml"));
    let mut pair = Pair::new(&cfg, RunMode::MeasureOnce, scenario(flavour, speed, from, seed));
    assert!(pair.run_until(200.0, |p| !p.records.is_empty()), "no record");
    let r = pair.records[0].0.clone();
    let t_end = pair.sim.time_s();
    let (n, e) = pair.mean_true_wind(t_end - r.duration_s, t_end);
    (r, speed_from(n, e))
}

fn check(flavour: Flavour) {
    let (r, (ts, tf)) = fly(flavour, 6.0, 240.0, 21);
    eprintln!(
        "{flavour:?} continuous: {} {:?} m/s from {:?} (truth {ts:.2} from {tf:.1}), {:.1} s",
        r.status, r.speed_mps, r.from_deg, r.duration_s
    );
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(r.steps.len(), 16);
    let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
    assert!((s - ts).abs() < 0.4, "{s} vs {ts}");
    assert!(angle_diff(f, tf).abs() < 6.0, "{f} vs {tf}");
    assert!(r.duration_s <= 25.0, "{:.1} s", r.duration_s);
}

#[test]
fn continuous_turn_on_ardupilot() {
    check(Flavour::Ardupilot);
}

#[test]
fn continuous_turn_on_px4() {
    check(Flavour::Px4);
}

/// The binary over a real socket: `measure` with `mode = "continuous"`.
/// Exit code, stdout, stderr, the simulator, the folder.
type Flight = (Option<i32>, String, String, SimServer, std::path::PathBuf);

fn measure_over_socket(flavour: Flavour, link_kind: &str, name: &str, fault: Option<&str>) -> Flight {
    let dir = temp_dir(name);
    let mut sc = scenario(flavour, 6.0, 240.0, 31);
    sc.run.speedup = 15.0;
    if let Some(f) = fault {
        let fl = if flavour == Flavour::Px4 {
            "px4"
        } else {
            "ardupilot"
        };
        let text = format!("[autopilot]\nflavour = \"{fl}\"\n{f}");
        let faults = Scenario::from_toml_str(&text, name).unwrap_or_else(|e| panic!("{e}"));
        sc.faults = faults.faults;
    }
    let sim = SimServer::start(sc, &format!("{link_kind}in:127.0.0.1:0"), &dir);
    let text = daemon_text(&format!("{link_kind}out:{}", sim.addr), 16, "results.jsonl", "")
        .replace("[manoeuvre]\n", "[manoeuvre]\nmode = \"continuous\"\n")
        .replace("[output]\n", "[output]\ntlog = \"link.tlog\"\n");
    let cfg = write_config_files(&dir, "sitl-quad.toml", &text);
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(["measure", "--config"]).arg(&cfg);
    let (code, out, err) = run_with_limit(cmd, std::time::Duration::from_secs(60));
    (code, out, err, sim, dir)
}

#[test]
fn continuous_over_udp_ardupilot_and_tcp_px4() {
    for (flavour, kind, name) in [
        (Flavour::Ardupilot, "udp", "cont-ap"),
        (Flavour::Px4, "tcp", "cont-px4"),
    ] {
        let (code, out, err, sim, dir) = measure_over_socket(flavour, kind, name, None);
        assert_eq!(code, Some(0), "{flavour:?} stderr:\n{err}");
        let r: windhover::point::Record = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(r.turn_mode, windhover::manoeuvre::TurnMode::Continuous);
        assert_eq!(r.steps.len(), 16);
        let (ts, tf) = sim.mean_truth(r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
        let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
        eprintln!(
            "{flavour:?} over {kind}: {s:.2} m/s from {f:.1} (truth {ts:.2} from {tf:.1}), {:.1} s",
            r.duration_s
        );
        assert!((s - ts).abs() < 0.4, "{s} vs {ts}");
        assert!(angle_diff(f, tf).abs() < 6.0, "{f} vs {tf}");
        assert!(r.duration_s <= 25.0);
        // `replay` finds the continuous turn in the daemon's own tlog.
        let rep = std::process::Command::new(env!("CARGO_BIN_EXE_windhover"))
            .args(["replay", "--airframe"])
            .arg(dir.join("airframe.toml"))
            .arg(dir.join("link.tlog"))
            .output()
            .unwrap();
        assert!(rep.status.success(), "{}", String::from_utf8_lossy(&rep.stderr));
        let lines: Vec<windhover::point::Record> = String::from_utf8_lossy(&rep.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 1, "{lines:?}");
        let l = &lines[0];
        eprintln!(
            "replayed: {} {:?} m/s from {:?}, {} bins",
            l.status,
            l.speed_mps,
            l.from_deg,
            l.steps.len()
        );
        assert_eq!(l.status, windhover::point::Status::Ok);
        assert_eq!(l.steps.len(), 16);
        assert!((l.speed_mps.unwrap() - s).abs() < 0.2, "{:?} vs {s}", l.speed_mps);
        assert!(
            angle_diff(l.from_deg.unwrap(), f).abs() < 3.0,
            "{:?} vs {f}",
            l.from_deg
        );
    }
}

/// The pilot switches mode mid-turn: the point aborts at once, with the
/// bins it had, and nothing more is commanded.
#[test]
fn the_pilot_takes_over_mid_turn() {
    for (flavour, mode, name) in [
        (Flavour::Ardupilot, "LOITER", "cont-pilot-ap"),
        (Flavour::Px4, "POSCTL", "cont-pilot-px4"),
    ] {
        let fault = format!("[[fault]]\nat_s = 12.0\nkind = \"mode_change\"\nmode = \"{mode}\"\n");
        let (code, out, err, _sim, _) = measure_over_socket(flavour, "udp", name, Some(&fault));
        assert_eq!(code, Some(1), "{flavour:?} stderr:\n{err}");
        let r: windhover::point::Record = serde_json::from_str(out.trim()).unwrap();
        assert!(
            r.status.to_string().contains(mode) && r.status.to_string().contains("pilot"),
            "{}",
            r.status
        );
        assert!(!r.steps.is_empty(), "partial bins kept");
    }
}

/// `target_speed_se_mps`: the turn goes on, up to `max_turns`, while the
/// speed's standard error is above it; a target already met stops at
/// `turns`.
#[test]
fn adaptive_length_turns_until_the_speed_is_sure_enough() {
    let fly_with = |extra: &str| {
        let cfg = daemon_config(&config(extra), include_str!("../config/airframes/sitl-quad.toml"));
        let mut pair = Pair::new(
            &cfg,
            RunMode::MeasureOnce,
            scenario(Flavour::Ardupilot, 6.0, 240.0, 22),
        );
        assert!(pair.run_until(300.0, |p| !p.records.is_empty()), "no record");
        (pair.records[0].0.clone(), pair.status_texts())
    };
    let (easy, _) = fly_with("turns = 1\nmax_turns = 4\ntarget_speed_se_mps = 5.0\n");
    let (hard, texts) = fly_with("turns = 1\nmax_turns = 4\ntarget_speed_se_mps = 0.01\n");
    eprintln!(
        "easy target: {:.1} s, se {:?}; unreachable: {:.1} s, se {:?}",
        easy.duration_s, easy.speed_se_mps, hard.duration_s, hard.speed_se_mps
    );
    assert_eq!(easy.status, windhover::point::Status::Ok);
    assert_eq!(hard.status, windhover::point::Status::Ok);
    // One turn at 40 deg/s is 9 s; four are 36 s.
    assert!(easy.duration_s < 15.0, "{}", easy.duration_s);
    assert!(hard.duration_s > 30.0, "{}", hard.duration_s);
    assert_eq!(
        texts.iter().filter(|t| t.contains("speed se")).count(),
        3,
        "{texts:?}"
    );
}
