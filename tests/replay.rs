//! `windhover replay`: turns found in telemetry logs recorded from the simulator.
//!
//! The fixture `tests/data/sitl-4step.tlog` is one 4-step point recorded by
//! `make_fixture` (run it with `cargo test --test replay -- --ignored
//! make_fixture` to record it again); `sitl-4step.expected.json` beside it is
//! the record the daemon itself computed during that run.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::{angle_diff, base_config, daemon_config};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use windhover::airframe::Airframe;
use windhover::daemon::{Core, RunMode};
use windhover::estimator::Options;
use windhover::point::Record;
use windhover::replay::{read_tlog, replay, Replay, ReplayError};
use windhover::samples::StepSample;
use windhover_sitl::{Scenario, Sim};

/// 2026-06-01T12:00:00Z: the fixture's tlog clock at simulated time 0.
const EPOCH_US: u64 = 1_780_315_200_000_000;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn fixture() -> PathBuf {
    root().join("tests/data/sitl-4step.tlog")
}

fn airframe_path() -> PathBuf {
    root().join("config/airframes/sitl-quad.toml")
}

fn airframe() -> Airframe {
    Airframe::load(&airframe_path()).unwrap_or_else(|e| panic!("{e}"))
}

fn run_replay(bytes: &[u8]) -> Result<Replay, ReplayError> {
    let af = airframe();
    replay(bytes, &af, Options::from_airframe(&af))
}

fn push_frame(out: &mut Vec<u8>, us: u64, header: MavHeader, msg: &MavMessage) {
    out.extend_from_slice(&us.to_be_bytes());
    mavlink::write_v2_msg(out, header, msg).unwrap();
}

/// What a GCS-side tlog of a daemon run holds: everything the autopilot
/// sent, and everything the companion sent (forwarded, with its own header).
struct Recording {
    tlog: Vec<u8>,
    records: Vec<(Record, Vec<StepSample>)>,
}

/// Fly the daemon against the simulator in memory (like `common::Pair`),
/// writing every message on the link to a tlog.
fn record(
    config_text: &str,
    scenario: Scenario,
    mode: RunMode,
    limit_s: f64,
    done: impl Fn(&Core, usize) -> bool,
) -> Recording {
    let af_text = std::fs::read_to_string(airframe_path()).unwrap();
    let cfg = daemon_config(config_text, &af_text);
    let mut core = Core::new(&cfg, mode);
    let mut sim = Sim::new(scenario).unwrap();
    let mut rec = Recording {
        tlog: Vec::new(),
        records: Vec::new(),
    };
    let mut next_tick = 0.0;
    let mut finished_at: Option<f64> = None;
    while sim.time_s() < limit_s {
        sim.step(0.01);
        let t = sim.time_s();
        let now = Duration::from_secs_f64(t);
        let us = EPOCH_US + (t * 1e6).round() as u64;
        while let Some((h, m)) = sim.poll_outgoing() {
            push_frame(&mut rec.tlog, us, h, &m);
            core.handle_message(now, h, m);
        }
        if t >= next_tick {
            core.handle_tick(now);
            next_tick += 1.0;
        }
        let header = core.header();
        while let Some(m) = core.poll_transmit() {
            push_frame(&mut rec.tlog, us, header, &m);
            sim.handle_message(header, m);
        }
        while let Some(r) = core.poll_record() {
            rec.records.push((r.0, r.1.steps));
        }
        if finished_at.is_none() && done(&core, rec.records.len()) {
            finished_at = Some(t);
        }
        // A few seconds of hover after the last point, as a real log has.
        if finished_at.is_some_and(|f| t > f + 4.0) {
            break;
        }
    }
    assert!(
        finished_at.is_some(),
        "the recording did not finish in {limit_s} s"
    );
    rec
}

fn record_one_point() -> Recording {
    // Starting 30 deg off the first step's heading, as a pilot hands over:
    // the hover before the turn is a plateau of its own.
    let mut scenario = Scenario::default();
    scenario.start.heading_deg = 30.0;
    record(&base_config(4), scenario, RunMode::MeasureOnce, 200.0, |c, n| {
        c.is_finished() && n > 0
    })
}

fn record_profile() -> Recording {
    let text = format!(
        "{}\n[trigger]\non_start = true\nprofile_alts_m = [15.0, 25.0]\n",
        base_config(4)
    );
    record(&text, Scenario::default(), RunMode::Daemon, 400.0, |_, n| n >= 2)
}

/// The same log without the daemon's messages (a tlog of the companion's
/// own link has only what the autopilot sent).
fn without_daemon(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    for f in read_tlog(bytes) {
        if f.header.component_id != windhover::replay::DAEMON_COMPONENT_ID {
            push_frame(&mut out, f.timestamp_us, f.header, &f.message);
        }
    }
    out
}

fn assert_close(got: &Record, want: &Record, what: &str) {
    let (gs, ws) = (got.speed_mps.unwrap(), want.speed_mps.unwrap());
    let (gf, wf) = (got.from_deg.unwrap(), want.from_deg.unwrap());
    eprintln!("{what}: replay {gs:.2} m/s from {gf:.1}, daemon {ws:.2} m/s from {wf:.1}");
    assert!(
        (gs - ws).abs() <= 0.5,
        "{what}: speed {gs:.2} vs the daemon's {ws:.2}"
    );
    assert!(
        angle_diff(gf, wf).abs() <= 8.0,
        "{what}: from {gf:.1} vs the daemon's {wf:.1}"
    );
}

#[test]
#[ignore = "records tests/data/sitl-4step.tlog afresh"]
fn make_fixture() {
    let rec = record_one_point();
    assert_eq!(rec.records.len(), 1);
    let (r, _) = &rec.records[0];
    assert_eq!(r.status, windhover::point::Status::Ok);
    std::fs::create_dir_all(root().join("tests/data")).unwrap();
    std::fs::write(fixture(), &rec.tlog).unwrap();
    let json = serde_json::to_string_pretty(r).unwrap();
    std::fs::write(root().join("tests/data/sitl-4step.expected.json"), json + "\n").unwrap();
    eprintln!("{} bytes", rec.tlog.len());
}

fn expected() -> Record {
    let text = std::fs::read_to_string(root().join("tests/data/sitl-4step.expected.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn the_fixture_replays_as_the_daemon_measured_it() {
    let bytes = std::fs::read(fixture()).unwrap();
    assert!(bytes.len() < 500_000, "fixture is {} bytes", bytes.len());
    let out = run_replay(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.bad_frames, 0);
    assert!(out.frames > 1000);
    assert_eq!(out.records.len(), 1, "{:#?}", out.records);
    let r = &out.records[0];
    eprintln!("{}", serde_json::to_string_pretty(r).unwrap());
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(r.steps.len(), 4);
    assert_eq!(r.steps_planned, 4);
    assert_eq!(out.samples[0].len(), 4);
    let want = expected();
    assert_close(r, &want, "with markers");
    assert_eq!(r.power_signal, want.power_signal);
    assert!(r.time_utc.starts_with("2026-06-01T12:"), "{}", r.time_utc);
    assert!((r.lat_deg - want.lat_deg).abs() < 1e-4 && (r.lon_deg - want.lon_deg).abs() < 1e-4);
    assert!((r.alt_m_rel - want.alt_m_rel).abs() < 1.0);
    // The samples are what `windhover estimate` reads back.
    let csv = windhover::samples::to_csv(&out.samples[0]);
    let back = windhover::samples::parse_csv(&csv, 4).unwrap();
    assert_eq!(back.len(), 4);
    assert!(back.iter().all(|s| s.power.iter().all(|p| p.is_finite())));
}

#[test]
fn without_markers_the_turn_is_found_from_headings() {
    let bytes = without_daemon(&std::fs::read(fixture()).unwrap());
    let out = run_replay(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.records.len(), 1, "{:#?}", out.records);
    let r = &out.records[0];
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(r.steps.len(), 4);
    assert_close(r, &expected(), "headings only");
}

#[test]
fn a_damaged_log_still_replays() {
    let mut bytes = std::fs::read(fixture()).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 40] {
        *b ^= 0x5A;
    }
    // Garbage in the first hover, and a truncated last frame.
    let q = bytes.len() / 10;
    bytes.splice(q..q, std::iter::repeat_n(0xFD, 300));
    bytes.truncate(bytes.len() - 7);
    let out = run_replay(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert!(out.bad_frames >= 3, "bad_frames {}", out.bad_frames);
    assert_eq!(out.records.len(), 1);
    eprintln!("damaged: {} frames, {} bad", out.frames, out.bad_frames);
    // And what the same damage does without the markers.
    let stripped = without_daemon(&bytes);
    let out = run_replay(&stripped).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.records.len(), 1);
}

#[test]
fn nonsense_is_an_error_not_a_panic() {
    assert!(matches!(run_replay(&[]), Err(ReplayError::NoFrames { .. })));
    let noise: Vec<u8> = (0..20_000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    assert!(matches!(run_replay(&noise), Err(ReplayError::NoFrames { .. })));
    // Frames, but only the first 5 s: the first step, no turn.
    let bytes = std::fs::read(fixture()).unwrap();
    let head: Vec<u8> = {
        let mut out = Vec::new();
        for f in read_tlog(&bytes).take_while(|f| f.timestamp_us < EPOCH_US + 5_000_000) {
            push_frame(&mut out, f.timestamp_us, f.header, &f.message);
        }
        out
    };
    let e = run_replay(&without_daemon(&head)).unwrap_err();
    assert!(matches!(e, ReplayError::NoTurns { .. }), "{e}");
    // With the daemon's start marker it is a turn cut short: reported, as aborted.
    let out = run_replay(&head).unwrap();
    assert_eq!(out.records.len(), 1);
    assert!(
        out.records[0]
            .status
            .to_string()
            .starts_with("aborted: the log ends"),
        "{}",
        out.records[0].status
    );
    // Everything but ATTITUDE: no headings, no turns.
    let mut no_att = Vec::new();
    for f in read_tlog(&bytes).filter(|f| !matches!(f.message, MavMessage::ATTITUDE(_))) {
        push_frame(&mut no_att, f.timestamp_us, f.header, &f.message);
    }
    assert!(matches!(run_replay(&no_att), Err(ReplayError::NoAttitude { .. })));
    // Every prefix of the start of the log: never a panic.
    for n in (0..4000).step_by(37) {
        let _ = run_replay(&bytes[..n]);
    }
}

#[test]
fn mavlink_1_frames_read_the_same() {
    // An older ground station logs MAVLink 1 where the message fits it.
    let bytes = std::fs::read(fixture()).unwrap();
    let mut v1 = Vec::new();
    let mut n_v1 = 0;
    for f in read_tlog(&bytes) {
        v1.extend_from_slice(&f.timestamp_us.to_be_bytes());
        if mavlink::Message::message_id(&f.message) < 256 {
            mavlink::write_v1_msg(&mut v1, f.header, &f.message).unwrap();
            n_v1 += 1;
        } else {
            mavlink::write_v2_msg(&mut v1, f.header, &f.message).unwrap();
        }
    }
    assert!(n_v1 > 1000);
    let a = run_replay(&bytes).unwrap();
    let b = run_replay(&v1).unwrap();
    assert_eq!(b.bad_frames, 0);
    assert_eq!(a.frames, b.frames);
    assert_eq!(a.records.len(), 1);
    assert_eq!(b.records.len(), 1);
    assert_close(&b.records[0], &a.records[0], "MAVLink 1");
}

#[test]
fn a_log_joined_to_itself_gives_two_turns() {
    let one = std::fs::read(fixture()).unwrap();
    let mut two = one.clone();
    two.extend_from_slice(&one);
    // Joined at a damaged frame, the second log an hour and more earlier.
    let mut damaged = one.clone();
    damaged.truncate(damaged.len() - 5);
    damaged.extend(read_tlog(&one).flat_map(|f| {
        let mut b = Vec::new();
        push_frame(&mut b, f.timestamp_us - 7_200_000_000, f.header, &f.message);
        b
    }));
    for (label, bytes) in [
        ("joined", two.clone()),
        ("joined, headings only", without_daemon(&two)),
        ("joined at damage", damaged),
    ] {
        let out = run_replay(&bytes).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out.records.len(), 2, "{label}: {:#?}", out.records);
        assert_eq!(out.records[0].speed_mps, out.records[1].speed_mps, "{label}");
        assert!(out.records[0].vehicle_time_s < out.records[1].vehicle_time_s);
    }
}

#[test]
fn a_two_height_profile_gives_two_records_in_time_order() {
    let rec = record_profile();
    assert_eq!(rec.records.len(), 2);
    for (label, bytes) in [
        ("markers", rec.tlog.clone()),
        ("headings", without_daemon(&rec.tlog)),
    ] {
        let out = run_replay(&bytes).unwrap_or_else(|e| panic!("{label}: {e}"));
        assert_eq!(out.records.len(), 2, "{label}: {:#?}", out.records);
        assert!(out.records[0].time_utc < out.records[1].time_utc);
        for (got, (want, _)) in out.records.iter().zip(&rec.records) {
            assert_eq!(got.status, windhover::point::Status::Ok, "{label}");
            assert_eq!(got.steps.len(), 4, "{label}");
            assert!(
                (got.alt_m_rel - want.alt_m_rel).abs() < 1.5,
                "{label}: height {} vs {}",
                got.alt_m_rel,
                want.alt_m_rel
            );
            assert_close(got, want, label);
        }
    }
}

#[test]
fn px4_sixteen_steps_from_another_heading() {
    // ESC_STATUS instead of ESC_TELEMETRY, and a hover at 120 deg before
    // the turn swings to north: the unmarked search must not take it for a step.
    let scenario = Scenario::from_toml_str(
        "[autopilot]\nflavour = \"px4\"\n[start]\nairborne_alt_m = 20.0\nheading_deg = 120.0\n",
        "px4.toml",
    )
    .unwrap();
    let rec = record(&base_config(16), scenario, RunMode::MeasureOnce, 400.0, |c, n| {
        c.is_finished() && n > 0
    });
    let (want, want_samples) = &rec.records[0];
    assert_eq!(want.status, windhover::point::Status::Ok);
    for (label, bytes) in [
        ("px4 markers", rec.tlog.clone()),
        ("px4 headings", without_daemon(&rec.tlog)),
    ] {
        let out = run_replay(&bytes).unwrap_or_else(|e| panic!("{label}: {e}"));
        assert_eq!(out.records.len(), 1, "{label}: {:#?}", out.records);
        let got = &out.records[0];
        assert_eq!(got.status, windhover::point::Status::Ok, "{label}");
        assert_eq!(got.steps.len(), 16, "{label}");
        assert_eq!(got.power_signal, want.power_signal, "{label}");
        for (g, w) in out.samples[0].iter().zip(want_samples) {
            assert!(
                angle_diff(g.heading_deg, w.heading_deg).abs() < 1.0,
                "{label}: {g:?} vs {w:?}"
            );
        }
        assert_close(got, want, label);
    }
}

#[test]
fn a_vehicle_clock_that_does_not_run_falls_back_to_the_tlog_clock() {
    let bytes = without_daemon(&std::fs::read(fixture()).unwrap());
    let mut zeroed = Vec::new();
    for mut f in read_tlog(&bytes) {
        match &mut f.message {
            MavMessage::ATTITUDE(m) => m.time_boot_ms = 0,
            MavMessage::GLOBAL_POSITION_INT(m) => m.time_boot_ms = 0,
            MavMessage::SCALED_PRESSURE(m) => m.time_boot_ms = 0,
            _ => {}
        }
        push_frame(&mut zeroed, f.timestamp_us, f.header, &f.message);
    }
    let out = run_replay(&zeroed).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.records.len(), 1);
    assert_eq!(out.records[0].steps.len(), 4);
    assert_close(&out.records[0], &expected(), "tlog clock");
}

#[test]
fn many_joined_logs_give_one_record_each() {
    let one = std::fs::read(fixture()).unwrap();
    let many: Vec<u8> = std::iter::repeat_n(one.as_slice(), 20)
        .flatten()
        .copied()
        .collect();
    let t = std::time::Instant::now();
    let out = run_replay(&many).unwrap_or_else(|e| panic!("{e}"));
    eprintln!("{} bytes in {:?}", many.len(), t.elapsed());
    assert_eq!(out.records.len(), 20);
    assert!(out.records.iter().all(|r| r.status.is_ok()));
    assert!(out
        .records
        .windows(2)
        .all(|w| w[0].vehicle_time_s < w[1].vehicle_time_s));
}

/// A turn flown without the daemon: a GCS logging at ArduPilot's default
/// stream rates (ATTITUDE 4 Hz, no ESC telemetry) while someone yaws the
/// vehicle counter-clockwise in 8 steps of 45 deg with CONDITION_YAW.
fn record_manual_ccw_turn() -> (Vec<u8>, Sim) {
    use mavlink::dialects::ardupilotmega::{MavCmd, COMMAND_LONG_DATA};
    let mut sim = Sim::new(Scenario::default()).unwrap();
    let gcs = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let mut tlog = Vec::new();
    let headings: Vec<f64> = (0..8).map(|k| (360.0 - 45.0 * f64::from(k)) % 360.0).collect();
    let (first_s, dwell_s) = (10.0, 7.0);
    let mut next = 0;
    while sim.time_s() < first_s + dwell_s * 8.0 + 5.0 {
        sim.step(0.01);
        let t = sim.time_s();
        let us = EPOCH_US + (t * 1e6).round() as u64;
        while let Some((h, m)) = sim.poll_outgoing() {
            push_frame(&mut tlog, us, h, &m);
        }
        if next < headings.len() && t >= first_s + dwell_s * next as f64 {
            let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                target_system: 1,
                target_component: 1,
                command: MavCmd::MAV_CMD_CONDITION_YAW,
                param1: headings[next] as f32,
                param2: 30.0,
                param3: if next == 0 { 0.0 } else { -1.0 },
                param4: 0.0,
                ..Default::default()
            });
            push_frame(&mut tlog, us, gcs, &cmd);
            sim.handle_message(gcs, cmd);
            next += 1;
        }
    }
    (tlog, sim)
}

#[test]
fn a_hand_flown_counter_clockwise_turn_at_default_rates() {
    let (tlog, _sim) = record_manual_ccw_turn();
    let out = run_replay(&tlog).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.records.len(), 1, "{:#?}", out.records);
    let r = &out.records[0];
    eprintln!("{}", serde_json::to_string_pretty(r).unwrap());
    assert_eq!(r.status, windhover::point::Status::Ok);
    assert_eq!(r.steps.len(), 8);
    let headings: Vec<f64> = out.samples[0].iter().map(|s| s.heading_deg).collect();
    for (k, h) in headings.iter().enumerate() {
        let want = (360.0 - 45.0 * k as f64) % 360.0;
        assert!(
            angle_diff(*h, want).abs() < 3.0,
            "step {k}: heading {h:.1}, want {want}"
        );
    }
    // The simulator's default wind, 6 m/s from 240, with turbulence.
    let (speed, from) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
    assert!((speed - 6.0).abs() < 1.0, "speed {speed:.2}");
    assert!(angle_diff(from, 240.0).abs() < 12.0, "from {from:.1}");
}

#[test]
fn rough_air_sixteen_steps() {
    let scenario = Scenario::from_toml_str(
        "[wind]\nspeed_mps = 9.0\nfrom_deg = 300.0\nturbulence_sd_mps = 1.2\n[sensors]\nattitude_noise_deg = 1.0\n",
        "rough.toml",
    )
    .unwrap();
    let rec = record(&base_config(16), scenario, RunMode::MeasureOnce, 400.0, |c, n| {
        c.is_finished() && n > 0
    });
    let (want, _) = &rec.records[0];
    assert_eq!(want.status, windhover::point::Status::Ok);
    for (label, bytes) in [
        ("rough markers", rec.tlog.clone()),
        ("rough headings", without_daemon(&rec.tlog)),
    ] {
        let out = run_replay(&bytes).unwrap_or_else(|e| panic!("{label}: {e}"));
        assert_eq!(out.records.len(), 1, "{label}: {:#?}", out.records);
        let got = &out.records[0];
        assert_eq!(got.status, windhover::point::Status::Ok, "{label}");
        assert_eq!(got.steps.len(), 16, "{label}");
        assert_close(got, want, label);
    }
}

/// A stepped turn in passes stops at its headings out of order; the
/// daemon's markers delimit it, so its log replays as the daemon measured
/// it, each heading once; without them the daemon's order finds it, not
/// each pass as a turn of its own.
#[test]
fn a_turn_in_passes_replays_from_its_markers_or_its_headings() {
    let text = base_config(8).replacen("[manoeuvre]\n", "[manoeuvre]\npasses = 2\n", 1);
    let rec = record(&text, Scenario::default(), RunMode::MeasureOnce, 400.0, |c, n| {
        c.is_finished() && n > 0
    });
    let (want, want_samples) = &rec.records[0];
    assert_eq!(want.status, windhover::point::Status::Ok);
    let out = run_replay(&rec.tlog).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.records.len(), 1, "{:#?}", out.records);
    let got = &out.records[0];
    assert_eq!(got.status, windhover::point::Status::Ok, "{:?}", got.status);
    assert_eq!(got.steps.len(), 8);
    assert_eq!(out.samples[0].len(), want_samples.len());
    for (g, w) in out.samples[0].iter().zip(want_samples) {
        assert!(
            angle_diff(g.heading_deg, w.heading_deg).abs() < 1.0,
            "{g:?} vs {w:?}"
        );
    }
    // The second step is a quarter turn on: the order flown, not the
    // compass's.
    assert!(angle_diff(want_samples[1].heading_deg, want_samples[0].heading_deg + 90.0).abs() < 3.0);
    assert_close(got, want, "passes");
    let out = run_replay(&without_daemon(&rec.tlog)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.records.len(), 1, "{:#?}", out.records);
    let got = &out.records[0];
    assert_eq!(got.status, windhover::point::Status::Ok, "{:?}", got.status);
    assert_eq!(got.steps.len(), 8);
    for (g, w) in out.samples[0].iter().zip(want_samples) {
        assert!(
            angle_diff(g.heading_deg, w.heading_deg).abs() < 1.0,
            "{g:?} vs {w:?}"
        );
    }
    assert_close(got, want, "passes, headings only");
}

/// Sixteen steps in four passes, without the daemon's messages: one turn
/// of 16, where each pass alone steps round a circle of four.
#[test]
fn sixteen_steps_in_four_passes_replay_from_their_headings() {
    let text = base_config(16).replacen("[manoeuvre]\n", "[manoeuvre]\npasses = 4\n", 1);
    let rec = record(&text, Scenario::default(), RunMode::MeasureOnce, 600.0, |c, n| {
        c.is_finished() && n > 0
    });
    let (want, _) = &rec.records[0];
    assert_eq!(want.status, windhover::point::Status::Ok);
    let out = run_replay(&without_daemon(&rec.tlog)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.records.len(), 1, "{:#?}", out.records);
    assert_eq!(out.records[0].steps.len(), 16);
    assert_close(&out.records[0], want, "four passes, headings only");
}
