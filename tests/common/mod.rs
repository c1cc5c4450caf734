//! Test support: the daemon's core coupled to the simulator in memory, on
//! simulated time (quinn's `Pair` idea). Deterministic for a seed and far
//! faster than real time; real-socket tests are separate.

#![allow(dead_code)]

pub mod rng;

use std::path::Path;
use std::time::Duration;

use windhover::config::DaemonConfig;
use windhover::daemon::{Core, RunMode};
use windhover::point::Record;
use windhover_sitl::{Scenario, Sim, TruthState};

/// A daemon config from text, with the airframe given inline as text.
pub fn daemon_config(text: &str, airframe: &str) -> DaemonConfig {
    DaemonConfig::from_text(
        Path::new("test-config.toml"),
        text,
        Path::new("."),
        Some(airframe),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// A filter on what the simulator sends: true drops the message.
pub type Downlink = dyn FnMut(f64, &mut mavlink::dialects::ardupilotmega::MavMessage) -> bool;

/// Core + Sim, stepped together.
pub struct Pair {
    pub core: Core,
    pub sim: Sim,
    pub records: Vec<(Record, windhover::samples::PointSamples)>,
    /// Truth sampled every 0.1 s of simulated time.
    pub truth: Vec<TruthState>,
    next_tick: f64,
    next_truth: f64,
    /// Drop everything the daemon sends while this returns true (fault injection).
    pub drop_uplink: Box<dyn FnMut(f64) -> bool>,
    /// Drop (true) or alter what the simulator sends before the daemon sees it.
    pub downlink: Box<Downlink>,
    /// Everything the daemon sent, with the simulated time.
    pub sent: Vec<(f64, mavlink::dialects::ardupilotmega::MavMessage)>,
    /// Self-calibration flights finished.
    pub calibrations: Vec<windhover::daemon::CalibrationOutcome>,
}

impl Pair {
    pub fn new(cfg: &DaemonConfig, mode: RunMode, scenario: Scenario) -> Pair {
        Pair {
            core: Core::new(cfg, mode),
            sim: Sim::new(scenario).unwrap_or_else(|e| panic!("{e}")),
            records: Vec::new(),
            truth: Vec::new(),
            next_tick: 0.0,
            next_truth: 0.0,
            drop_uplink: Box::new(|_| false),
            downlink: Box::new(|_, _| false),
            sent: Vec::new(),
            calibrations: Vec::new(),
        }
    }

    fn link_now(&self) -> Duration {
        Duration::from_secs_f64(self.sim.time_s())
    }

    /// Advance `seconds` of simulated time in 10 ms slices.
    pub fn run_for(&mut self, seconds: f64) {
        let end = self.sim.time_s() + seconds;
        while self.sim.time_s() < end {
            self.step();
        }
    }

    /// Advance until `done` holds or `limit_s` of simulated time passed; true if it held.
    pub fn run_until(&mut self, limit_s: f64, mut done: impl FnMut(&Pair) -> bool) -> bool {
        let end = self.sim.time_s() + limit_s;
        while self.sim.time_s() < end {
            self.step();
            if done(self) {
                return true;
            }
        }
        false
    }

    fn step(&mut self) {
        self.sim.step(0.01);
        let t = self.sim.time_s();
        if t >= self.next_truth {
            self.truth.push(self.sim.truth());
            self.next_truth += 0.1;
        }
        let now = self.link_now();
        while let Some((h, mut m)) = self.sim.poll_outgoing() {
            if !(self.downlink)(t, &mut m) {
                self.core.handle_message(now, h, m);
            }
        }
        if t >= self.next_tick {
            self.core.handle_tick(now);
            self.next_tick += 1.0;
        }
        let header = self.core.header();
        while let Some(m) = self.core.poll_transmit() {
            self.sent.push((t, m.clone()));
            if !(self.drop_uplink)(t) {
                self.sim.handle_message(header, m);
            }
        }
        while let Some(r) = self.core.poll_record() {
            self.records.push(r);
        }
        while let Some(c) = self.core.poll_calibration() {
            self.calibrations.push(c);
        }
    }

    /// A GCS (system 255) message delivered to the daemon as if routed by the autopilot.
    pub fn deliver_from_gcs(&mut self, msg: mavlink::dialects::ardupilotmega::MavMessage) {
        let h = mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let now = self.link_now();
        self.core.handle_message(now, h, msg);
    }

    /// COMMAND_ACKs the daemon sent for `command`.
    pub fn acks(
        &self,
        command: mavlink::dialects::ardupilotmega::MavCmd,
    ) -> Vec<mavlink::dialects::ardupilotmega::MavResult> {
        use mavlink::dialects::ardupilotmega::MavMessage;
        self.sent
            .iter()
            .filter_map(|(_, m)| match m {
                MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
                _ => None,
            })
            .collect()
    }

    /// The texts of every STATUSTEXT the daemon sent.
    pub fn status_texts(&self) -> Vec<String> {
        self.sent
            .iter()
            .filter_map(|(_, m)| match m {
                mavlink::dialects::ardupilotmega::MavMessage::STATUSTEXT(s) => {
                    Some(s.text.to_str().unwrap_or("").to_string())
                }
                _ => None,
            })
            .collect()
    }

    /// Mean true wind (north, east) over simulated times [from_s, to_s].
    pub fn mean_true_wind(&self, from_s: f64, to_s: f64) -> (f64, f64) {
        let sel: Vec<&TruthState> = self
            .truth
            .iter()
            .filter(|s| s.t_s >= from_s && s.t_s <= to_s)
            .collect();
        let n = sel.len().max(1) as f64;
        (
            sel.iter().map(|s| s.wind_n_mps).sum::<f64>() / n,
            sel.iter().map(|s| s.wind_e_mps).sum::<f64>() / n,
        )
    }
}

/// MAV_CMD_USER_1 to the daemon (system 1, component 191) with `param1`:
/// 0 measure, 1 profile, 2 self-calibrate.
pub fn user_1(param1: f32) -> mavlink::dialects::ardupilotmega::MavMessage {
    use mavlink::dialects::ardupilotmega as apm;
    apm::MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1,
        command: apm::MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    })
}

/// The default vehicle of `flavour` in a steady wind with light
/// turbulence (0.3 m/s), seeded.
pub fn light_wind(flavour: windhover_sitl::scenario::Flavour, speed: f64, from: f64, seed: u64) -> Scenario {
    let mut s = Scenario::default();
    s.autopilot.flavour = flavour;
    s.wind.speed_mps = speed;
    s.wind.from_deg = from;
    s.wind.turbulence_sd_mps = 0.3;
    s.run.seed = seed;
    s
}

/// Speed and from-direction of an air-motion vector.
pub fn speed_from(n: f64, e: f64) -> (f64, f64) {
    (n.hypot(e), (-e).atan2(-n).to_degrees().rem_euclid(360.0))
}

pub use windhover::estimator::circular::angle_diff;

/// The daemon config the pair tests use: GUIDED already, quick steps.
pub fn base_config(steps: usize) -> String {
    format!(
        r#"
[link]
address = "udpout:127.0.0.1:14550"
[airframe]
file = "inline.toml"
[manoeuvre]
steps = {steps}
settle_s = 1.5
dwell_s = 3.0
[control]
take_control = true
allow_unsigned_take_control = true
[output]
results = "/nonexistent/never-written.jsonl"
"#
    )
}

/// An airframe for the simulator's default vehicle: the mass is weighed,
/// the drag numbers are whatever the caller calibrated.
/// The uncalibrated guess for the simulator's default vehicle (tape
/// measure and spec sheet, `config/airframes/x500-ardupilot-uncalibrated.toml`):
/// for tests of commands and safety, where the estimate's accuracy is not
/// the point. No test hands the estimator the simulator's own parameters.
pub const GUESS_AIRFRAME: &str = include_str!("../../config/airframes/x500-ardupilot-uncalibrated.toml");

/// A simulator serving a real socket in a background runtime.
pub struct SimServer {
    pub addr: std::net::SocketAddr,
    pub truth: std::path::PathBuf,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl SimServer {
    /// Bind `listen` ("udpin:127.0.0.1:0" or "tcpin:127.0.0.1:0") and run.
    pub fn start(scenario: Scenario, listen: &str, dir: &Path) -> SimServer {
        let truth = dir.join("truth.jsonl");
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let listen = listen.to_string();
        let truth_path = truth.clone();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let server = windhover_sitl::bind(scenario, &listen).await.unwrap();
                addr_tx.send(server.local_addr()).unwrap();
                let _ = server
                    .run(Some(truth_path), async {
                        let _ = stop_rx.await;
                    })
                    .await;
            });
        });
        let addr = addr_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("simulator did not bind");
        SimServer {
            addr,
            truth,
            stop: Some(stop_tx),
            thread: Some(thread),
        }
    }

    /// Mean true wind (speed, from) between simulated times.
    pub fn mean_truth(&self, from_s: f64, to_s: f64) -> (f64, f64) {
        let text = std::fs::read_to_string(&self.truth).unwrap_or_default();
        let (mut n, mut e, mut k) = (0.0, 0.0, 0.0);
        for l in text.lines() {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(l) else {
                continue;
            };
            let (Some(t), Some(wn), Some(we)) = (
                v["t_s"].as_f64(),
                v["wind_n_mps"].as_f64(),
                v["wind_e_mps"].as_f64(),
            ) else {
                continue;
            };
            if t >= from_s && t <= to_s {
                n += wn;
                e += we;
                k += 1.0;
            }
        }
        assert!(k > 0.0, "no truth between {from_s} and {to_s}");
        speed_from(n / k, e / k)
    }
}

impl Drop for SimServer {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("windhover-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Copy `config/airframes/<airframe>` into `dir` as `airframe.toml` and
/// write `text` (which names it) beside it as `windhover.toml`.
pub fn write_config_files(dir: &Path, airframe: &str, text: &str) -> std::path::PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("config/airframes").join(airframe),
        dir.join("airframe.toml"),
    )
    .unwrap();
    let p = dir.join("windhover.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The daemon config the real-socket tests fly (the default manoeuvre
/// timing, take_control on an unsigned loopback link), naming
/// `airframe.toml`; `extra` is appended.
pub fn daemon_text(link: &str, steps: usize, results: &str, extra: &str) -> String {
    format!(
        r#"
[link]
address = "{link}"
[airframe]
file = "airframe.toml"
[manoeuvre]
steps = {steps}
yaw_rate_dps = 45.0
settle_s = 1.0
dwell_s = 1.5
[control]
take_control = true
allow_unsigned_take_control = true
[output]
results = "{results}"
{extra}
"#
    )
}

/// Write a daemon config (with the calibrated simulator airframe) into `dir`.
pub fn write_daemon_config(dir: &Path, link: &str, steps: usize, extra: &str) -> std::path::PathBuf {
    let text = daemon_text(link, steps, "results.jsonl", extra);
    write_config_files(dir, "sitl-quad.toml", &text)
}

/// `windhover run --config cfg`, its log discarded.
pub fn spawn_daemon(cfg: &Path) -> std::process::Child {
    std::process::Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["run", "--config"])
        .arg(cfg)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

/// The records of a results file once it holds `n`, or whatever it holds
/// after `limit`.
pub fn wait_for_records(results: &Path, n: usize, limit: Duration) -> Vec<Record> {
    let deadline = std::time::Instant::now() + limit;
    loop {
        let text = std::fs::read_to_string(results).unwrap_or_default();
        let (recs, _) = windhover::results::read_records(&text);
        if recs.len() >= n || std::time::Instant::now() > deadline {
            return recs;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// SIGTERM, as systemd stops the service, and wait for the exit.
pub fn terminate(mut child: std::process::Child) -> std::process::ExitStatus {
    let _ = std::process::Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
    child.wait().unwrap()
}

/// Run a command, killing it after `limit`; (exit code, stdout, stderr).
pub fn run_with_limit(mut cmd: std::process::Command, limit: Duration) -> (Option<i32>, String, String) {
    use std::io::Read;
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (mut out, mut err) = (String::new(), String::new());
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    (status.and_then(|s| s.code()), out, err)
}

/// Whether python3 can import `module`; when not, a test skips with a
/// message, unless `require_env` is set (CI sets it), where it fails.
pub fn have_python_module(module: &str, require_env: &str) -> bool {
    let ok = std::process::Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var(require_env).is_err(),
            "{module} is required ({require_env} is set) but not importable"
        );
        eprintln!("skipping: python3 with {module} not found");
    }
    ok
}

/// A file in tests/data.
pub fn test_data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// An airframe from config/airframes.
pub fn config_airframe(name: &str) -> windhover::airframe::Airframe {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/airframes")
        .join(name);
    windhover::airframe::Airframe::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// A log the real firmware wrote while the daemon measured one point, and
/// how close its replay must come to the daemon's own record.
pub struct FirmwareFixture {
    /// The log in tests/data.
    pub log: &'static str,
    /// The daemon's record beside it.
    pub expected: &'static str,
    /// Its airframe in config/airframes.
    pub airframe: &'static str,
    /// What `LogFormat::of` must say.
    pub format: windhover::replay::LogFormat,
    /// Printed before the figures.
    pub label: &'static str,
    /// Speed (m/s), direction (deg) and height (m) against the daemon's.
    pub tol: (f64, f64, f64),
    /// The wind the simulator blew (speed, from) and how near the
    /// autopilot's own estimate must come (m/s, deg).
    pub truth: (f64, f64),
    pub autopilot_tol: (f64, f64),
}

/// Replay the fixture: one turn, `ok`, 16 steps, near the daemon's record,
/// and the autopilot's own wind beside it near the truth; the replay.
pub fn replays_as_the_daemon_measured_it(f: &FirmwareFixture) -> windhover::point::Record {
    use windhover::estimator::Options;
    let bytes = std::fs::read(test_data(f.log)).unwrap();
    assert_eq!(windhover::replay::LogFormat::of(&bytes), f.format);
    let af = config_airframe(f.airframe);
    let out =
        windhover::replay::replay(&bytes, &af, Options::from_airframe(&af)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.bad_frames, 0);
    assert_eq!(out.records.len(), 1, "{:#?}", out.records);
    let r = out.records[0].clone();
    let want: Record =
        serde_json::from_str(&std::fs::read_to_string(test_data(f.expected)).unwrap()).unwrap();
    eprintln!(
        "{}: {:.3} m/s from {:.2}; daemon {:.3} from {:.2}; the autopilot {:.2} from {:.1}",
        f.label,
        r.speed_mps.unwrap(),
        r.from_deg.unwrap(),
        want.speed_mps.unwrap(),
        want.from_deg.unwrap(),
        r.autopilot_wind_speed_mps.unwrap_or(f64::NAN),
        r.autopilot_wind_from_deg.unwrap_or(f64::NAN)
    );
    assert!(r.status.is_ok(), "{}", r.status);
    assert_eq!(r.steps.len(), 16);
    let (ts, tf, ta) = f.tol;
    assert!((r.speed_mps.unwrap() - want.speed_mps.unwrap()).abs() < ts);
    assert!(angle_diff(r.from_deg.unwrap(), want.from_deg.unwrap()).abs() < tf);
    assert!(
        (r.alt_m_rel - want.alt_m_rel).abs() < ta,
        "{} {}",
        r.alt_m_rel,
        want.alt_m_rel
    );
    assert!((r.lat_deg - want.lat_deg).abs() < 1e-5 && (r.lon_deg - want.lon_deg).abs() < 1e-5);
    assert!((r.duration_s - want.duration_s).abs() < 1.0);
    assert_eq!(r.power_signal, windhover::point::PowerSignal::EscRpm);
    let (s, from) = (
        r.autopilot_wind_speed_mps.unwrap(),
        r.autopilot_wind_from_deg.unwrap(),
    );
    assert!(
        (s - f.truth.0).abs() < f.autopilot_tol.0 && angle_diff(from, f.truth.1).abs() < f.autopilot_tol.1,
        "the autopilot's {s} from {from}"
    );
    // UTC from GPS time (the SITLs' GPS clocks run at their speed-up, so
    // only the date is the daemon's).
    assert_eq!(r.time_utc[..10], want.time_utc[..10]);
    r
}

/// Index in `sent` of the daemon's "aborted" STATUSTEXT.
pub fn abort_index(p: &Pair) -> usize {
    p.sent
        .iter()
        .position(|(_, m)| matches!(m, mavlink::dialects::ardupilotmega::MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains("aborted")))
        .expect("no abort STATUSTEXT")
}

/// Commands that move the vehicle or change its mode (stream-rate requests
/// after a reconnect are not control).
pub fn commands_after(p: &Pair, i: usize) -> Vec<String> {
    use mavlink::dialects::ardupilotmega::MavCmd;
    p.sent[i..]
        .iter()
        .filter(|(_, m)| match m {
            mavlink::dialects::ardupilotmega::MavMessage::COMMAND_LONG(c) => {
                c.command != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
            }
            mavlink::dialects::ardupilotmega::MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_) => true,
            _ => false,
        })
        .map(|(t, m)| format!("{t:.2}: {m:?}"))
        .collect()
}
