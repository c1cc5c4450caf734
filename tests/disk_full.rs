//! A full disk under the results file (one of the soak's faults): points that
//! cannot be written wait, in order, and are written once there is room;
//! a line cut off part-way is taken back, so no record is glued to a torn
//! one. A real full disk: a small tmpfs (needs root; skipped with a
//! message where mounting is not allowed).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use windhover::daemon::RunMode;
use windhover::point::Record;
use windhover::results::{read_records, ResultsStore, ResultsWriter};

struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(name: &str, size_kib: u32) -> Option<Tmpfs> {
        let dir = temp_dir(name);
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_kib}k"), "tmpfs"])
            .arg(&dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("skipped: cannot mount a tmpfs here (needs root)");
            return None;
        }
        Some(Tmpfs(dir))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Fill the file system at `dir` to the last byte; the filler's path.
fn fill(dir: &Path) -> PathBuf {
    use std::io::Write;
    let p = dir.join("filler");
    let mut f = std::fs::File::create(&p).unwrap();
    let chunk = [0u8; 1024];
    while f.write_all(&chunk).is_ok() {}
    let _ = f.sync_all();
    p
}

/// Two real points from the simulator, with their samples.
fn points() -> Vec<(Record, windhover::samples::PointSamples)> {
    let mut p = Pair::new(
        &daemon_config(&base_config(4), GUESS_AIRFRAME),
        RunMode::Daemon,
        light_wind(windhover_sitl::scenario::Flavour::Ardupilot, 4.0, 250.0, 3),
    );
    for _ in 0..2 {
        p.run_for(3.0);
        p.deliver_from_gcs(user_1(0.0));
        let n = p.records.len();
        assert!(p.run_until(120.0, |p| p.records.len() > n), "no point");
    }
    p.records.clone()
}

fn on_disk(path: &Path) -> (Vec<Record>, usize) {
    read_records(&std::fs::read_to_string(path).unwrap_or_default())
}

#[test]
fn a_full_disk_keeps_points_and_writes_them_once_there_is_room() {
    let Some(fs) = Tmpfs::mount("disk-full", 512) else {
        return;
    };
    let pts = points();
    let results = fs.0.join("results.jsonl");
    let mut store = ResultsStore::new(ResultsWriter::new(&results));
    let first = store.push(pts[0].0.clone(), pts[0].1.clone());
    assert!(first.samples_file.is_some());
    assert_eq!(store.pending(), 0);

    let filler = fill(&fs.0);
    store.push(pts[1].0.clone(), pts[1].1.clone());
    let mut third = pts[0].0.clone();
    third.time_utc = "2026-12-16T15:00:00.000Z".into();
    store.push(third.clone(), pts[0].1.clone());
    assert_eq!(store.pending(), 2, "both wait for the disk");
    assert_eq!(store.retry(), 0, "still full");
    let (recs, torn) = on_disk(&results);
    assert_eq!((recs.len(), torn), (1, 0), "only the first on disk, nothing torn");
    let names: Vec<String> = std::fs::read_dir(fs.0.join("results-points"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let winds = names.iter().filter(|n| n.ends_with("-wind.csv")).count();
    assert_eq!(
        (names.len() - winds, winds),
        (1, 1),
        "no half-written samples or wind file left behind: {names:?}"
    );

    std::fs::remove_file(&filler).unwrap();
    assert_eq!(store.retry(), 2);
    assert_eq!(store.pending(), 0);
    let (recs, torn) = on_disk(&results);
    assert_eq!(torn, 0);
    let times: Vec<&str> = recs.iter().map(|r| r.time_utc.as_str()).collect();
    assert_eq!(
        times,
        vec![
            pts[0].0.time_utc.as_str(),
            pts[1].0.time_utc.as_str(),
            third.time_utc.as_str()
        ],
        "in order"
    );
    for r in &recs {
        let f = r.samples_file.as_ref().expect("samples written too");
        let text = std::fs::read_to_string(fs.0.join(f)).unwrap();
        assert!(text.lines().count() >= 5, "{f}: a header and a row per step");
    }
}

/// The disk fills in the middle of a line: the part written is cut off
/// again, the file still reads whole, and the record goes in later.
#[test]
fn a_line_cut_by_a_full_disk_is_taken_back() {
    let Some(fs) = Tmpfs::mount("disk-torn", 256) else {
        return;
    };
    let pts = points();
    let results = fs.0.join("results.jsonl");
    let mut store = ResultsStore::new(ResultsWriter::new(&results));
    store.push(pts[0].0.clone(), Default::default());
    let filler = fill(&fs.0);
    // Free one page, and send a line longer than it.
    let len = std::fs::metadata(&filler).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&filler)
        .unwrap()
        .set_len(len - 4096)
        .unwrap();
    let mut long = pts[1].0.clone();
    long.status = windhover::point::Status::Aborted(windhover::status::AbortReason::Logged("x".repeat(9000)));
    store.push(long.clone(), Default::default());
    assert_eq!(store.pending(), 1);
    let (recs, torn) = on_disk(&results);
    assert_eq!((recs.len(), torn), (1, 0), "the cut line is gone");
    std::fs::remove_file(&filler).unwrap();
    store.push(pts[1].0.clone(), Default::default());
    assert_eq!(store.pending(), 2, "a new point waits behind the old one");
    assert_eq!(store.retry(), 2);
    let (recs, torn) = on_disk(&results);
    assert_eq!((recs.len(), torn), (3, 0));
    assert_eq!(recs[1].status, long.status);
}
