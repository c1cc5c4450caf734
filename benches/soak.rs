//! Soak: a day of vehicle time, points back to back, faults at random.
//!
//! `cargo bench --bench soak` (`-- --hours H` for another length; the
//! default is 24). The daemon's core flies against the simulator in memory
//! as in `benches/accuracy.rs`, but every simulator message goes through
//! the daemon's byte parser (`windhover::daemon::feed_bytes`, where garbage
//! frames are mixed in) and every finished point through the results store
//! the daemon writes with (`windhover::results::ResultsStore`), on a small
//! tmpfs when this machine lets us mount one (a full disk is then a real
//! ENOSPC), else in a temporary folder. Faults, one every 5-15 minutes of
//! vehicle time, drawn from a seeded generator:
//!
//! - link drop (nothing either way for 5-20 s);
//! - the pilot switches to LOITER mid-point, and back to GUIDED 10 s later;
//! - ESC telemetry lost for 30 s;
//! - NaN telemetry (ATTITUDE with NaN roll) for 10 s;
//! - garbage frames (random bytes, and valid frames with a flipped bit) for 20 s;
//! - the results disk full for 60 s.
//!
//! Checked, and printed as a table: no panic; every accepted trigger ends
//! as one record, `ok` or `aborted: reason`; every record reaches the file
//! once the disk has room, in order, each line whole; the process's
//! resident memory after a two-hour warm-up grows by less than 1 MB.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage, MavResult};
use mavlink::MavHeader;
use windhover::config::DaemonConfig;
use windhover::daemon::{feed_bytes, Core, RunMode};
use windhover::results::{read_records, ResultsStore, ResultsWriter};
use windhover_sitl::{Scenario, Sim};

const AIRFRAME: &str = include_str!("../config/airframes/sitl-quad.toml");

#[path = "../tests/common/rng.rs"]
mod rng;
use rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Fault {
    LinkDrop,
    PilotMode,
    EscLost,
    NanTelemetry,
    Garbage,
    DiskFull,
}

const FAULTS: [Fault; 6] = [
    Fault::LinkDrop,
    Fault::PilotMode,
    Fault::EscLost,
    Fault::NanTelemetry,
    Fault::Garbage,
    Fault::DiskFull,
];

struct Tmpfs(PathBuf, bool);

impl Tmpfs {
    fn new() -> Tmpfs {
        let dir = std::env::temp_dir().join(format!("windhover-soak-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mounted = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=256m", "tmpfs"])
            .arg(&dir)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        Tmpfs(dir, mounted)
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        if self.1 {
            let _ = std::process::Command::new("umount").arg(&self.0).status();
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

fn gcs() -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    }
}

fn set_mode(mode: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        param1: 1.0,
        param2: mode,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn user_1() -> MavMessage {
    MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    })
}

/// Fill the file system under `dir`; the filler file.
fn fill(dir: &std::path::Path) -> PathBuf {
    use std::io::Write;
    let p = dir.join("filler");
    if let Ok(mut f) = std::fs::File::create(&p) {
        let chunk = vec![0u8; 1 << 16];
        while f.write_all(&chunk).is_ok() {}
        let _ = f.sync_all();
    }
    p
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let hours: f64 = args
        .iter()
        .position(|a| a == "--hours")
        .and_then(|i| args.get(i + 1))
        .and_then(|h| h.parse().ok())
        .unwrap_or(24.0);
    let fs = Tmpfs::new();
    let cfg_text = r#"
[link]
address = "udpout:127.0.0.1:14550"
[airframe]
file = "inline.toml"
[manoeuvre]
steps = 16
[control]
take_control = true
allow_unsigned_take_control = true
[output]
results = "/nonexistent/never-written.jsonl"
"#;
    let cfg = DaemonConfig::from_text(
        std::path::Path::new("soak.toml"),
        cfg_text,
        std::path::Path::new("."),
        Some(AIRFRAME),
    )
    .expect("config");
    let mut scenario = Scenario::from_toml_str(
        "[wind]\nspeed_mps = 6.0\nfrom_deg = 240.0\nturbulence_sd_mps = 0.5\n\
         [vehicle]\nbattery_capacity_mah = 1.0e9\n[run]\nseed = 2026\n",
        "soak.toml",
    )
    .expect("scenario");
    scenario.run.seed = 2026;
    let mut core = Core::new(&cfg, RunMode::Daemon);
    let mut sim = Sim::new(scenario).expect("sim");
    let results_path = fs.0.join("results.jsonl");
    let mut store = ResultsStore::new(ResultsWriter::new(&results_path));
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);

    let end_s = hours * 3600.0;
    let warmup_s = (2.0 * 3600.0_f64).min(end_s / 4.0);
    let wall = Instant::now();
    let mut next_tick = 0.0;
    let mut next_fault = 300.0;
    let mut fault: Option<(Fault, f64)> = None;
    let mut filler: Option<PathBuf> = None;
    let mut pilot_back_at: Option<f64> = None;
    let mut faults: BTreeMap<Fault, u32> = BTreeMap::new();
    let mut statuses: BTreeMap<String, u32> = BTreeMap::new();
    let mut produced = 0usize;
    let mut accepted = 0usize;
    let mut rejected_triggers = 0usize;
    let mut garbage_frames = 0usize;
    let mut frames_sent = 0usize;
    let mut frames_parsed = 0usize;
    let mut rss_warm = 0u64;
    let mut rss_max_after = 0u64;
    let mut rss_samples: Vec<(f64, u64)> = Vec::new();
    let mut next_rss = 0.0;
    let mut busy_since_ack = false;
    let mut busy_at = 0.0;
    let mut lost_triggers = 0usize;
    let mut waited = 0usize;
    let mut most_waiting = 0usize;
    let mut fell_back = 0usize;
    let mut bytes = Vec::with_capacity(4096);

    while sim.time_s() < end_s {
        sim.step(0.01);
        let t = sim.time_s();
        let now = Duration::from_secs_f64(t);
        // Faults: start one, end one.
        if fault.is_none() && t >= next_fault {
            let f = FAULTS[(rng.next() % FAULTS.len() as u64) as usize];
            let dur = match f {
                Fault::LinkDrop => rng.uniform(5.0, 20.0),
                Fault::PilotMode => 10.0,
                Fault::EscLost => 30.0,
                Fault::NanTelemetry => 10.0,
                Fault::Garbage => 20.0,
                Fault::DiskFull => 60.0,
            };
            *faults.entry(f).or_default() += 1;
            match f {
                Fault::PilotMode => {
                    sim.handle_message(gcs(), set_mode(5.0));
                    pilot_back_at = Some(t + dur);
                }
                Fault::DiskFull => filler = Some(fill(&fs.0)),
                _ => {}
            }
            fault = Some((f, t + dur));
        }
        if let Some((f, until)) = fault {
            if t >= until {
                if f == Fault::DiskFull {
                    if let Some(p) = filler.take() {
                        let _ = std::fs::remove_file(p);
                    }
                }
                fault = None;
                next_fault = t + rng.uniform(300.0, 900.0);
            }
        }
        if pilot_back_at.is_some_and(|b| t >= b) {
            // The pilot hands GUIDED back for the next point.
            sim.handle_message(gcs(), set_mode(4.0));
            pilot_back_at = None;
        }
        let active = fault.map(|(f, _)| f);
        // Downlink: as bytes through the daemon's parser.
        bytes.clear();
        while let Some((h, mut m)) = sim.poll_outgoing() {
            match (active, &mut m) {
                (Some(Fault::LinkDrop), _) => continue,
                (Some(Fault::EscLost), MavMessage::ESC_TELEMETRY_1_TO_4(_)) => continue,
                (Some(Fault::NanTelemetry), MavMessage::ATTITUDE(a)) => a.roll = f32::NAN,
                _ => {}
            }
            let start = bytes.len();
            let _ = mavlink::write_v2_msg(&mut bytes, h, &m);
            frames_sent += 1;
            if active == Some(Fault::Garbage) && rng.next() % 20 == 0 {
                // A flipped bit in a real frame, and a burst of noise.
                let i = start + (rng.next() as usize) % (bytes.len() - start);
                bytes[i] ^= 1 << (rng.next() % 8);
                for _ in 0..(rng.next() % 40) {
                    bytes.push(rng.next() as u8);
                }
                garbage_frames += 1;
            }
        }
        if !bytes.is_empty() {
            let (ok, _) = feed_bytes(&mut core, now, &bytes);
            frames_parsed += ok;
        }
        if t >= next_tick {
            core.handle_tick(now);
            store.retry();
            next_tick += 1.0;
            // Points back to back: ask again whenever the last one is over.
            if busy_since_ack && t - busy_at > 600.0 {
                // A trigger that never ended as a record.
                lost_triggers += 1;
                busy_since_ack = false;
            }
            if !busy_since_ack && pilot_back_at.is_none() {
                core.handle_message(now, gcs(), user_1());
                busy_since_ack = true;
                busy_at = t;
            }
        }
        let header = core.header();
        while let Some(m) = core.poll_transmit() {
            if let MavMessage::COMMAND_ACK(a) = &m {
                if a.command == MavCmd::MAV_CMD_USER_1 {
                    if a.result == MavResult::MAV_RESULT_ACCEPTED {
                        accepted += 1;
                    } else {
                        rejected_triggers += 1;
                        busy_since_ack = false;
                    }
                }
            }
            if active != Some(Fault::LinkDrop) {
                sim.handle_message(header, m);
            }
        }
        while let Some((r, samples)) = core.poll_record() {
            produced += 1;
            let key = if r.status.is_ok() {
                "ok".to_string()
            } else {
                // "aborted: mode changed to LOITER: pilot has control" -> its kind.
                r.status
                    .to_string()
                    .split(':')
                    .take(2)
                    .collect::<Vec<_>>()
                    .join(":")
            };
            *statuses.entry(key).or_default() += 1;
            if r.power_fallback.is_some() {
                fell_back += 1;
            }
            let _ = store.push(r, samples);
            if store.pending() > 0 {
                waited += 1;
                most_waiting = most_waiting.max(store.pending());
            }
            busy_since_ack = false;
        }
        let _ = sim.take_truth_events();
        if t >= next_rss {
            let r = rss_kib();
            rss_samples.push((t, r));
            if t >= warmup_s && rss_warm == 0 {
                rss_warm = r;
            }
            if rss_warm > 0 {
                rss_max_after = rss_max_after.max(r);
            }
            next_rss += 600.0;
        }
    }
    if let Some(p) = filler.take() {
        let _ = std::fs::remove_file(p);
    }
    store.retry();
    let wall_s = wall.elapsed().as_secs_f64();
    let text = std::fs::read_to_string(&results_path).unwrap_or_default();
    let (on_disk, torn) = read_records(&text);
    let bad_status = on_disk
        .iter()
        .filter(|r| !(r.status.is_ok() || r.status.to_string().starts_with("aborted: ")))
        .count();
    let growth_kib = rss_max_after.saturating_sub(rss_warm);
    // The run may end in the middle of a point.
    let in_progress = usize::from(busy_since_ack && accepted > produced);

    println!("## Soak: {hours:.0} h of vehicle time, points back to back, faults at random");
    println!();
    println!("| | |");
    println!("|---|---|");
    println!("| vehicle time | {:.1} h |", sim.time_s() / 3600.0);
    println!(
        "| wall time (release, one core) | {wall_s:.0} s ({:.0}x real time) |",
        sim.time_s() / wall_s
    );
    println!(
        "| results on | {} |",
        if fs.1 {
            "tmpfs, 256 MB (disk full = ENOSPC)"
        } else {
            "a temporary folder"
        }
    );
    for (f, n) in &faults {
        println!("| fault {f:?} | {n} |");
    }
    println!(
        "| frames sent / parsed / lost to {garbage_frames} bit flips and noise bursts | {frames_sent} / {frames_parsed} / {} |",
        frames_sent.saturating_sub(frames_parsed)
    );
    println!("| triggers accepted / refused (busy, pilot's mode) | {accepted} / {rejected_triggers} |");
    for (s, n) in &statuses {
        println!("| points `{s}` | {n} |");
    }
    println!(
        "| points produced / on disk / waiting / torn lines | {produced} / {} / {} / {torn} |",
        on_disk.len(),
        store.pending()
    );
    println!("| points that waited for the disk (most at once) | {waited} ({most_waiting}) |");
    println!("| points with a power fallback (ESC data lost) | {fell_back} |");
    println!("| point still in progress at the end | {in_progress} |");
    println!("| status neither `ok` nor `aborted: ...` | {bad_status} |");
    println!(
        "| resident memory after {:.0} h warm-up / highest after / growth | {} KiB / {} KiB / {} KiB |",
        warmup_s / 3600.0,
        rss_warm,
        rss_max_after,
        growth_kib
    );
    let rss_line: Vec<String> = rss_samples
        .iter()
        .step_by((rss_samples.len() / 12).max(1))
        .map(|(t, r)| format!("{:.0}h {r}", t / 3600.0))
        .collect();
    println!();
    println!("RSS (KiB) over the run: {}", rss_line.join(", "));
    let mut fail = Vec::new();
    if lost_triggers > 0 {
        fail.push(format!(
            "{lost_triggers} accepted triggers never ended as a record"
        ));
    }
    if produced + in_progress != accepted {
        fail.push(format!(
            "{accepted} triggers accepted but {produced} points ended"
        ));
    }
    if on_disk.len() != produced || store.pending() > 0 || torn > 0 {
        fail.push(format!(
            "{produced} points, {} on disk, {torn} torn",
            on_disk.len()
        ));
    }
    if bad_status > 0 {
        fail.push(format!("{bad_status} records with another status"));
    }
    if growth_kib >= 1024 {
        fail.push(format!("resident memory grew {growth_kib} KiB after warm-up"));
    }
    if fail.is_empty() {
        println!("\nPASS");
    } else {
        println!("\nFAIL: {}", fail.join("; "));
        std::process::exit(1);
    }
}
