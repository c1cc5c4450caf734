//! Results survive a crash: the real daemon flies a five-height profile
//! against the simulator over loopback UDP and is killed with SIGKILL
//! while it keeps working (at a different moment in each run, so one of
//! them lands near a write); every line already in the results file must
//! parse, and every record's step CSV must exist and parse.

mod common;

use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use windhover::results::read_records;
use windhover_sitl::Scenario;

/// The daemon child; killed (SIGKILL) and reaped when dropped, so a failing
/// assertion never leaves it running.
struct Daemon(Option<Child>);

impl Daemon {
    fn start(cfg: &Path, log: &Path) -> Daemon {
        let child = Command::new(env!("CARGO_BIN_EXE_windhover"))
            .args(["run", "--config"])
            .arg(cfg)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap();
        Daemon(Some(child))
    }

    fn pid(&self) -> u32 {
        self.0.as_ref().unwrap().id()
    }

    fn still_running(&mut self) -> bool {
        matches!(self.0.as_mut().unwrap().try_wait(), Ok(None))
    }

    /// `kill -KILL pid`, then reap; the signal that ended it.
    fn sigkill(mut self) -> Option<i32> {
        let mut child = self.0.take().unwrap();
        let sent = Command::new("kill")
            .args(["-KILL", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success(), "kill -KILL failed");
        child.wait().unwrap().signal()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

const ALTS: [f64; 5] = [8.0, 12.0, 16.0, 20.0, 24.0];

/// Lines in the file (complete or not).
fn line_count(p: &Path) -> usize {
    std::fs::read_to_string(p).map_or(0, |t| t.lines().count())
}

/// Step CSVs in the points folder (not the wind series beside them).
fn csv_count(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("results-points")).map_or(0, |d| {
        d.filter_map(Result::ok)
            .filter(|e| !e.file_name().to_string_lossy().ends_with("-wind.csv"))
            .count()
    })
}

/// When to kill.
#[derive(Debug, Clone, Copy)]
enum Moment {
    /// This long after the second results line appears.
    AfterSecondLine(Duration),
    /// As soon as the third point's CSV appears: the CSV is written (and
    /// synced) before its results line, so this aims between the two.
    OnThirdCsv,
}

/// One run: start, wait for the moment, SIGKILL, check. Returns how many
/// records survived.
fn crash_run(name: &str, seed: u64, moment: Moment) -> usize {
    let dir = temp_dir(name);
    let mut s = Scenario::default();
    s.wind.speed_mps = 5.0;
    s.wind.from_deg = 250.0;
    s.wind.turbulence_sd_mps = 0.3;
    s.run.seed = seed;
    s.run.speedup = 15.0;
    let sim = SimServer::start(s, "udpin:127.0.0.1:0", &dir);
    let cfg = write_daemon_config(
        &dir,
        &format!("udpout:{}", sim.addr),
        4,
        &format!(
            "[trigger]\non_start = true\nprofile_alts_m = {ALTS:?}\n[safety]\nmin_alt_m = 5.0\nmax_alt_m = 60.0\n"
        ),
    );
    let log = dir.join("daemon.log");
    let results = dir.join("results.jsonl");
    let mut daemon = Daemon::start(&cfg, &log);
    let deadline = Instant::now() + Duration::from_secs(150);
    let ready = |dir: &Path| match moment {
        Moment::AfterSecondLine(_) => line_count(&results) >= 2,
        Moment::OnThirdCsv => csv_count(dir) >= 3,
    };
    while !ready(&dir) {
        assert!(
            daemon.still_running(),
            "the daemon exited early:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        assert!(
            Instant::now() < deadline,
            "{moment:?} not reached in 150 s:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    if let Moment::AfterSecondLine(extra) = moment {
        std::thread::sleep(extra);
    }
    assert!(
        daemon.still_running(),
        "the daemon finished before the kill (a five-height profile should still be flying)"
    );
    let pid = daemon.pid();
    let signal = daemon.sigkill();
    assert_eq!(signal, Some(9), "pid {pid} ended by SIGKILL");
    drop(sim);

    let text = std::fs::read_to_string(&results).unwrap_or_default();
    let (recs, bad) = read_records(&text);
    eprintln!(
        "{name}: killed at {moment:?}: {} records, {} step CSVs, {bad} bad lines, file ends with newline: {}",
        recs.len(),
        csv_count(&dir),
        text.ends_with('\n')
    );
    assert_eq!(bad, 0, "a torn or corrupt line in:\n{text}");
    assert!(recs.len() >= 2, "{} records", recs.len());
    assert!(recs.len() <= ALTS.len());
    assert!(text.ends_with('\n'), "the last line is whole");
    for (i, r) in recs.iter().enumerate() {
        assert_eq!(r.point_index, i, "points in order");
        let f = r
            .samples_file
            .as_ref()
            .unwrap_or_else(|| panic!("point {i} has no samples file: {r:?}"));
        let csv = std::fs::read_to_string(dir.join(f)).unwrap_or_else(|e| panic!("point {i}: {f}: {e}"));
        let samples =
            windhover::samples::parse_csv(&csv, 4).unwrap_or_else(|e| panic!("point {i}: {f}: {e}"));
        assert_eq!(samples.len(), r.steps.len(), "point {i}: one CSV row per step");
    }
    recs.len()
}

#[test]
fn results_survive_sigkill_at_several_moments() {
    // Right after the second line (while the third point's samples are
    // being taken), a little later, well into the profile (near the third
    // write at this speed-up), and aimed between a CSV and its line.
    let moments = [
        Moment::AfterSecondLine(Duration::ZERO),
        Moment::AfterSecondLine(Duration::from_millis(700)),
        Moment::AfterSecondLine(Duration::from_millis(1600)),
        Moment::OnThirdCsv,
    ];
    let mut survived = Vec::new();
    for (i, m) in moments.into_iter().enumerate() {
        survived.push(crash_run(&format!("crash{i}"), 40 + i as u64, m));
    }
    eprintln!("records surviving each kill: {survived:?}");
}
