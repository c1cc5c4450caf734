//! Resource use: CPU per hour of flight, peak RSS, binary size,
//! replay throughput.
//!
//! `cargo bench --bench resources` (add `-- --quick` for a short check).
//!
//! The release `windhover run` binary (the one `cargo bench` builds,
//! `CARGO_BIN_EXE_windhover`, release settings) flies against the simulator
//! server (`windhover_sitl::bind` + `Server::run`, in-process, UDP) through
//! its real receive and handle path. Between them sits a small UDP relay in
//! this process that
//!
//! - raises ATTITUDE to 50 Hz: after each MAV_CMD_SET_MESSAGE_INTERVAL the
//!   daemon sends for ATTITUDE (it asks for 25 Hz), the relay sends the
//!   simulator its own request for 50 Hz; ESC telemetry and position are
//!   already 10 Hz at the daemon's request;
//! - counts every message the daemon receives, and reads the vehicle clock
//!   (ATTITUDE time_boot_ms) to know how much flight was simulated;
//! - triggers a new measurement (COMMAND_LONG MAV_CMD_USER_1 from a GCS,
//!   system 255) as soon as the previous point is in the results file.
//!
//! The daemon's CPU time (/proc/PID/stat utime + stime) is divided by the
//! simulated flight time over the same window: at a speed-up S the daemon
//! handles S times the message rate per wall second, so the share of one
//! core per second of FLIGHT is cpu_s / sim_s. The run at speed-up 1 also
//! counts the fixed per-wall-second costs (timers, heartbeats).

use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega as apm;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};

const ATTITUDE_ID: u32 = 30;
const ATTITUDE_HZ: f32 = 50.0;

fn gcs_header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: seq,
    }
}

fn frame(seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::with_capacity(64);
    mavlink::write_versioned_msg(&mut v, MavlinkVersion::V2, gcs_header(seq), msg).expect("encode");
    v
}

fn parse_all(bytes: &[u8]) -> Vec<(MavHeader, MavMessage)> {
    let mut r = mavlink::MavlinkReader::new(bytes);
    let mut out = Vec::new();
    loop {
        match r.read_any_message::<MavMessage>() {
            Ok(m) => out.push(m),
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(mavlink::error::MessageReadError::Parse(_)) => continue,
        }
    }
    out
}

/// What the relay saw.
#[derive(Default)]
struct Seen {
    /// Messages delivered to the daemon, by message id.
    to_daemon: BTreeMap<u32, u64>,
    /// Messages the daemon sent.
    from_daemon: u64,
    /// USER_1 answers that were not ACCEPTED (retry).
    user1_refused: u64,
    user1_accepted: u64,
}

struct Relay {
    daemon_side: Arc<UdpSocket>,
    daemon_addr: Arc<Mutex<Option<SocketAddr>>>,
    seen: Arc<Mutex<Seen>>,
    /// Latest vehicle time (ATTITUDE time_boot_ms) seen on the way down.
    vehicle_ms: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    seq: u8,
}

impl Relay {
    fn start(sim: SocketAddr) -> Relay {
        let daemon_side = Arc::new(UdpSocket::bind("127.0.0.1:0").expect("bind relay"));
        let sim_side = Arc::new(UdpSocket::bind("127.0.0.1:0").expect("bind relay"));
        sim_side.connect(sim).expect("connect to the simulator");
        for s in [&daemon_side, &sim_side] {
            s.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
        }
        let daemon_addr = Arc::new(Mutex::new(None::<SocketAddr>));
        let seen = Arc::new(Mutex::new(Seen::default()));
        let vehicle_ms = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        {
            // Up: daemon -> simulator.
            let (d, s, addr, seen, stop) = (
                daemon_side.clone(),
                sim_side.clone(),
                daemon_addr.clone(),
                seen.clone(),
                stop.clone(),
            );
            threads.push(std::thread::spawn(move || {
                let mut buf = vec![0u8; 65_536];
                let mut seq = 0u8;
                while !stop.load(Ordering::Relaxed) {
                    let Ok((n, from)) = d.recv_from(&mut buf) else {
                        continue;
                    };
                    *addr.lock().unwrap() = Some(from);
                    let _ = s.send(&buf[..n]);
                    for (_, m) in parse_all(&buf[..n]) {
                        let mut st = seen.lock().unwrap();
                        st.from_daemon += 1;
                        match m {
                            MavMessage::COMMAND_LONG(c)
                                if c.command == apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                                    && c.param1 as u32 == ATTITUDE_ID =>
                            {
                                let ours = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
                                    param1: ATTITUDE_ID as f32,
                                    param2: 1e6 / ATTITUDE_HZ,
                                    command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                                    target_system: c.target_system,
                                    target_component: c.target_component,
                                    ..Default::default()
                                });
                                seq = seq.wrapping_add(1);
                                let _ = s.send(&frame(seq, &ours));
                            }
                            MavMessage::COMMAND_ACK(a) if a.command == apm::MavCmd::MAV_CMD_USER_1 => {
                                if a.result == apm::MavResult::MAV_RESULT_ACCEPTED {
                                    st.user1_accepted += 1;
                                } else {
                                    st.user1_refused += 1;
                                }
                            }
                            _ => {}
                        }
                    }
                }
            }));
        }
        {
            // Down: simulator -> daemon.
            let (d, s, addr, seen, vms, stop) = (
                daemon_side.clone(),
                sim_side.clone(),
                daemon_addr.clone(),
                seen.clone(),
                vehicle_ms.clone(),
                stop.clone(),
            );
            threads.push(std::thread::spawn(move || {
                let mut buf = vec![0u8; 65_536];
                while !stop.load(Ordering::Relaxed) {
                    let Ok(n) = s.recv(&mut buf) else { continue };
                    let to = *addr.lock().unwrap();
                    if let Some(to) = to {
                        let _ = d.send_to(&buf[..n], to);
                    }
                    let msgs = parse_all(&buf[..n]);
                    let mut st = seen.lock().unwrap();
                    for (_, m) in msgs {
                        if to.is_some() {
                            *st.to_daemon.entry(mavlink::Message::message_id(&m)).or_default() += 1;
                        }
                        if let MavMessage::ATTITUDE(a) = m {
                            vms.store(u64::from(a.time_boot_ms), Ordering::Relaxed);
                        }
                    }
                }
            }));
        }
        Relay {
            daemon_side,
            daemon_addr,
            seen,
            vehicle_ms,
            stop,
            threads,
            seq: 0,
        }
    }

    fn port(&self) -> u16 {
        self.daemon_side.local_addr().unwrap().port()
    }

    /// A GCS's MAV_CMD_USER_1 (measure here) to the daemon, as routed by the autopilot.
    fn trigger(&mut self) {
        let Some(to) = *self.daemon_addr.lock().unwrap() else {
            return;
        };
        let m = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            command: apm::MavCmd::MAV_CMD_USER_1,
            target_system: 1,
            target_component: 191,
            ..Default::default()
        });
        self.seq = self.seq.wrapping_add(1);
        let _ = self.daemon_side.send_to(&frame(self.seq, &m), to);
    }

    fn vehicle_s(&self) -> f64 {
        self.vehicle_ms.load(Ordering::Relaxed) as f64 / 1000.0
    }

    fn counts(&self) -> BTreeMap<u32, u64> {
        self.seen.lock().unwrap().to_daemon.clone()
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The simulator server on a background runtime.
struct SimServer {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl SimServer {
    fn start(scenario: windhover_sitl::Scenario) -> SimServer {
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                let server = windhover_sitl::bind(scenario, "udpin:127.0.0.1:0")
                    .await
                    .expect("bind the simulator");
                addr_tx.send(server.local_addr()).unwrap();
                let _ = server
                    .run(None, async {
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
            stop: Some(stop_tx),
            thread: Some(thread),
        }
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

fn clock_ticks_per_s() -> f64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse::<f64>().ok())
        .unwrap_or(100.0)
}

/// utime + stime of a process, seconds.
fn cpu_s(pid: u32, tck: f64) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("/proc/PID/stat");
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = &stat[stat.rfind(')').expect("stat format") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // rest starts at field 3 (state); utime is field 14, stime field 15.
    let utime: f64 = f[11].parse().unwrap();
    let stime: f64 = f[12].parse().unwrap();
    (utime + stime) / tck
}

/// A /proc/PID/status field in kB.
fn status_kb(pid: u32, key: &str) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("/proc/PID/status");
    s.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

fn results_lines(p: &Path) -> usize {
    std::fs::read_to_string(p).map_or(0, |t| t.lines().filter(|l| !l.trim().is_empty()).count())
}

struct RunResult {
    speedup: f64,
    wall_s: f64,
    sim_s: f64,
    cpu_s: f64,
    cpu_total_s: f64,
    sim_total_s: f64,
    hwm_kb: u64,
    rss_kb: u64,
    points: usize,
    ok_points: usize,
    not_ok: Vec<String>,
    rates: BTreeMap<u32, f64>,
    msgs_per_sim_s: f64,
    exit: String,
}

fn run_daemon(exe: &Path, dir: &Path, speedup: f64, window: Duration) -> RunResult {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    std::fs::copy(
        root.join("config/airframes/sitl-quad.toml"),
        dir.join("airframe.toml"),
    )
    .unwrap();
    let mut scenario = windhover_sitl::Scenario::default(); // 6 m/s from 240, light turbulence
    scenario.run.seed = 1;
    scenario.run.speedup = speedup;
    let sim = SimServer::start(scenario);
    let mut relay = Relay::start(sim.addr);
    let cfg = dir.join("windhover.toml");
    std::fs::write(
        &cfg,
        format!(
            r#"[link]
address = "udpout:127.0.0.1:{}"
[airframe]
file = "airframe.toml"
[manoeuvre]
steps = 16
yaw_rate_dps = 45.0
settle_s = 1.0
dwell_s = 1.5
[control]
take_control = true
allow_unsigned_take_control = true
[trigger]
on_start = true
[output]
results = "results.jsonl"
[safety]
min_alt_m = 5.0
"#,
            relay.port()
        ),
    )
    .unwrap();
    let results = dir.join("results.jsonl");
    let log = std::fs::File::create(dir.join("daemon.log")).unwrap();
    let mut child = Command::new(exe)
        .args(["run", "--config"])
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap_or_else(|e| panic!("starting {}: {e}", exe.display()));
    let pid = child.id();
    let tck = clock_ticks_per_s();
    let started = Instant::now();

    // Warm-up: streams requested and flowing at the full rates.
    let warm = Duration::from_secs_f64((30.0 / speedup).clamp(3.0, 10.0));
    while started.elapsed() < warm {
        std::thread::sleep(Duration::from_millis(50));
    }
    let (cpu0, sim0, counts0) = (cpu_s(pid, tck), relay.vehicle_s(), relay.counts());
    let w0 = Instant::now();
    let mut done = results_lines(&results);
    let mut last_trigger = Instant::now();
    while w0.elapsed() < window {
        std::thread::sleep(Duration::from_millis(100));
        let n = results_lines(&results);
        let refused = std::mem::take(&mut relay.seen.lock().unwrap().user1_refused);
        if n > done || (refused > 0 && last_trigger.elapsed() > Duration::from_secs(1)) {
            done = n;
            relay.trigger();
            last_trigger = Instant::now();
        }
    }
    let (cpu1, sim1, counts1) = (cpu_s(pid, tck), relay.vehicle_s(), relay.counts());
    let wall_s = w0.elapsed().as_secs_f64();
    let hwm_kb = status_kb(pid, "VmHWM:");
    let rss_kb = status_kb(pid, "VmRSS:");
    let _ = Command::new("kill").arg("-TERM").arg(pid.to_string()).status();
    let deadline = Instant::now() + Duration::from_secs(10);
    let exit = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break format!("{s}");
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break "killed after 10 s".to_string();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = std::fs::read_to_string(&results).unwrap_or_default();
    let (recs, _) = windhover::results::read_records(&text);
    let sim_s = sim1 - sim0;
    let rates = counts1
        .iter()
        .map(|(id, n)| (*id, (*n - counts0.get(id).copied().unwrap_or(0)) as f64 / sim_s))
        .collect::<BTreeMap<_, _>>();
    let msgs_per_sim_s = rates.values().sum();
    drop(relay);
    drop(sim);
    RunResult {
        speedup,
        wall_s,
        sim_s,
        cpu_s: cpu1 - cpu0,
        cpu_total_s: cpu1,
        sim_total_s: sim1,
        hwm_kb,
        rss_kb,
        points: recs.len(),
        ok_points: recs.iter().filter(|r| r.status.is_ok()).count(),
        not_ok: recs
            .iter()
            .filter(|r| !r.status.is_ok())
            .map(|r| r.status.to_string())
            .collect(),
        rates,
        msgs_per_sim_s,
        exit,
    }
}

fn size_line(label: &str, p: &Path) -> String {
    match std::fs::metadata(p) {
        Ok(m) => {
            let stripped = std::env::temp_dir().join(format!("windhover-bench-strip-{}", std::process::id()));
            let s = Command::new("strip")
                .arg("-o")
                .arg(&stripped)
                .arg(p)
                .status()
                .ok()
                .filter(|s| s.success())
                .and_then(|_| std::fs::metadata(&stripped).ok())
                .map(|m| m.len());
            let _ = std::fs::remove_file(&stripped);
            format!(
                "| {label} | {:.2} MB ({} bytes) | {} |",
                m.len() as f64 / 1e6,
                m.len(),
                s.map_or("-".to_string(), |s| format!("{:.2} MB", s as f64 / 1e6))
            )
        }
        Err(_) => format!("| {label} | not built ({}) | - |", p.display()),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_windhover"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let nodemo = root.join("target/nodemo/release/windhover");
    let dir = std::env::temp_dir().join(format!("windhover-bench-resources-{}", std::process::id()));
    println!(
        "# windhover resources bench: `cargo bench --bench resources{}`",
        if quick { " -- --quick" } else { "" }
    );
    println!("daemon binary: {}", exe.display());
    println!();
    if std::env::args().any(|a| a == "--readers") {
        log_readers(root, quick);
        return;
    }

    // CPU and memory through the real receive path.
    let runs: Vec<(f64, u64)> = if quick {
        vec![(10.0, 15), (1.0, 10)]
    } else {
        vec![(10.0, 60), (1.0, 60)]
    };
    let mut results = Vec::new();
    for (speedup, secs) in runs {
        results.push(run_daemon(&exe, &dir, speedup, Duration::from_secs(secs)));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let name = |id: u32| match id {
        0 => "HEARTBEAT",
        1 => "SYS_STATUS",
        24 => "GPS_RAW_INT",
        29 => "SCALED_PRESSURE",
        30 => "ATTITUDE",
        32 => "LOCAL_POSITION_NED",
        33 => "GLOBAL_POSITION_INT",
        36 => "SERVO_OUTPUT_RAW",
        77 => "COMMAND_ACK",
        147 => "BATTERY_STATUS",
        193 => "EKF_STATUS_REPORT",
        253 => "STATUSTEXT",
        11030 => "ESC_TELEMETRY_1_TO_4",
        11031 => "ESC_TELEMETRY_5_TO_8",
        _ => "other",
    };
    println!("## Daemon CPU and memory (`windhover run`, release, against the simulator over UDP)");
    println!(
        "Scenario: default simulator vehicle, 6 m/s from 240 deg, light turbulence, seed 1; 16-step points back to back \
         (on_start, then MAV_CMD_USER_1 after each point). Window starts after the streams are up."
    );
    println!(
        "| speed-up | wall s | flight s | points (ok) | msgs/flight s | daemon CPU s | % of one core per flight s | CPU s per flight hour | peak RSS (VmHWM) | RSS at end | target | exit |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|");
    for r in &results {
        let pct = r.cpu_s / r.sim_s * 100.0;
        let ok = pct < 1.0 && r.hwm_kb < 16 * 1024;
        println!(
            "| {:.0}x | {:.1} | {:.1} | {} ({}) | {:.0} | {:.2} | {:.3} % | {:.1} | {:.1} MB | {:.1} MB | < 1 %, < 16 MB: {} | {} |",
            r.speedup,
            r.wall_s,
            r.sim_s,
            r.points,
            r.ok_points,
            r.msgs_per_sim_s,
            r.cpu_s,
            pct,
            r.cpu_s / r.sim_s * 3600.0,
            r.hwm_kb as f64 / 1024.0,
            r.rss_kb as f64 / 1024.0,
            if ok { "PASS" } else { "FAIL" },
            r.exit,
        );
    }
    println!();
    println!("Whole run including start-up: ");
    for r in &results {
        println!(
            "- {:.0}x: {:.2} s CPU over {:.1} s of flight = {:.3} % of one core",
            r.speedup,
            r.cpu_total_s,
            r.sim_total_s,
            r.cpu_total_s / r.sim_total_s * 100.0
        );
    }
    for r in &results {
        if !r.not_ok.is_empty() {
            println!("- {:.0}x, points not ok: {}", r.speedup, r.not_ok.join("; "));
        }
    }
    println!();
    println!("Message rates the daemon received (per second of flight, the 10x run):");
    println!("| message | Hz |\n|---|---:|");
    for (id, hz) in &results[0].rates {
        println!("| {} ({id}) | {hz:.1} |", name(*id));
    }
    println!();

    // Binary sizes.
    println!("## Release binary size");
    println!("| build | size | stripped |\n|---|---:|---:|");
    println!(
        "{}",
        size_line("default features (with the demo simulator)", &exe)
    );
    println!(
        "{}",
        size_line(
            "`--no-default-features` (built with `cargo build --release --no-default-features --target-dir target/nodemo`)",
            &nodemo
        )
    );
    println!();

    // Replay throughput.
    let one = std::fs::read(root.join("tests/data/sitl-4step.tlog")).expect("tests/data/sitl-4step.tlog");
    let copies = if quick { 20 } else { 200 };
    let mut log = Vec::with_capacity(one.len() * copies);
    for _ in 0..copies {
        log.extend_from_slice(&one);
    }
    let af = windhover::airframe::Airframe::load(&root.join("config/airframes/sitl-quad.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let opts = windhover::estimator::Options::from_airframe(&af);
    let frames = windhover::replay::read_tlog(&log).count();
    let reps = if quick { 1 } else { 5 };
    let mut parse_t = Vec::new();
    let mut replay_t = Vec::new();
    let mut turns = 0;
    for _ in 0..reps {
        let t = Instant::now();
        let n = windhover::replay::read_tlog(&log).count();
        parse_t.push(t.elapsed().as_secs_f64());
        assert_eq!(n, frames);
        let t = Instant::now();
        let out = windhover::replay::replay(&log, &af, opts).expect("replay");
        replay_t.push(t.elapsed().as_secs_f64());
        assert_eq!(out.frames, frames);
        turns = out.records.len();
    }
    let (pt, rt) = (median(parse_t), median(replay_t));
    println!("## Replay throughput (`windhover::replay::replay`, one thread)");
    println!(
        "Input: tests/data/sitl-4step.tlog joined {copies} times: {:.1} MB, {frames} frames, {turns} turns found; median of {reps}.",
        log.len() as f64 / 1e6
    );
    println!("| stage | time s | messages per second |\n|---|---:|---:|");
    println!(
        "| read frames only (`read_tlog`) | {pt:.3} | {:.0} |",
        frames as f64 / pt
    );
    println!(
        "| full replay (find turns, estimate each) | {rt:.3} | {:.0} |",
        frames as f64 / rt
    );
    println!();
    log_readers(root, quick);
}

/// The autopilots' own logs: each fixture read `reps` times over.
fn log_readers(root: &Path, quick: bool) {
    println!("## Log readers (one thread; the fixtures of tests/dataflash.rs and tests/ulog.rs, read over and over)");
    println!("| log | MB | messages | read messages only: per second | full replay: per second |\n|---|---:|---:|---:|---:|");
    let reps = if quick { 5 } else { 50 };
    let throughput = |label: &str, file: &str, airframe: &str, count: &dyn Fn(&[u8]) -> usize| {
        let bytes = std::fs::read(root.join("tests/data").join(file)).expect(file);
        let af = windhover::airframe::Airframe::load(&root.join("config/airframes").join(airframe))
            .unwrap_or_else(|e| panic!("{e}"));
        let opts = windhover::estimator::Options::from_airframe(&af);
        let n = count(&bytes);
        let t = Instant::now();
        for _ in 0..reps {
            assert_eq!(count(&bytes), n);
        }
        let read = t.elapsed().as_secs_f64() / reps as f64;
        let t = Instant::now();
        for _ in 0..reps {
            let out = windhover::replay::replay(&bytes, &af, opts).expect("replay");
            assert_eq!(out.records.len(), 1);
        }
        let full = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "| {label} | {:.2} | {n} | {:.0} | {:.0} |",
            bytes.len() as f64 / 1e6,
            n as f64 / read,
            n as f64 / full
        );
    };
    throughput(
        "ArduPilot DataFlash (`ardupilot-sitl-16step.bin`)",
        "ardupilot-sitl-16step.bin",
        "ardupilot-sitl-quad.toml",
        &|b| {
            let mut r = windhover::dataflash::Reader::new(b);
            let mut n = 0;
            while r.next().is_some() {
                n += 1;
            }
            n
        },
    );
    throughput(
        "PX4 ULog (`px4-sih-16step.ulg`)",
        "px4-sih-16step.ulg",
        "px4-sih-quadx.toml",
        &|b| {
            let mut r = windhover::ulog::Reader::new(b).expect("ULog");
            while r.next().is_some() {}
            r.messages()
        },
    );
    throughput(
        "MAVLink tlog (`sitl-4step.tlog`)",
        "sitl-4step.tlog",
        "sitl-quad.toml",
        &|b| windhover::replay::read_tlog(b).count(),
    );
}
