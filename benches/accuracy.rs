//! Accuracy and time per point, side by side (issue 7).
//!
//! `cargo bench --bench accuracy` (add `-- --quick` for a short check).
//!
//! The daemon's sans-IO core (`windhover::daemon::Core`) flies against the
//! simulator's vehicle (`windhover_sitl::Sim`) in memory, on simulated time,
//! coupled exactly as `tests/common/mod.rs` `Pair` couples them: 10 ms
//! physics slices, every simulator message into `Core::handle_message`, a
//! `handle_tick` once a simulated second, everything the core sends back
//! into the simulator. No sockets, no wall clock: every number printed is a
//! function of the seeds below and nothing else.
//!
//! 1. Calibration flights (winds, directions and seeds that are not in the
//!    test matrix) -> `windhover::calibrate::calibrate`, the function
//!    `windhover calibrate` runs, with the simulator's mean true wind over
//!    each turn as the reference. The simulator's own drag parameters are
//!    never read.
//! 2. The test matrix, flown with the calibrated airframe; each point's step
//!    samples are re-estimated with each estimator combination.
//!
//! Truth for a point is the mean true wind at the vehicle over the turn,
//! [vehicle_time_s - duration_s, vehicle_time_s] on the simulator's clock,
//! which is the vehicle clock the daemon timestamps with.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use windhover::airframe::{Airframe, DirectionMethod, SpeedModel};
use windhover::calibrate::{airframe_toml_with, calibrate, RefTurn};
use windhover::config::DaemonConfig;
use windhover::daemon::{Core, RunMode};
use windhover::estimator::{estimate, Options};
use windhover::point::Record;
use windhover::samples::StepSample;
use windhover_sitl::{Scenario, Sim};

const UNCALIBRATED: &str = include_str!("../config/airframes/sitl-quad-uncalibrated.toml");

/// Turbulence levels of the matrix: (name, horizontal sd in m/s).
const TURBULENCE: [(&str, f64); 3] = [("none", 0.0), ("light", 0.3), ("moderate", 0.8)];
const WINDS: [f64; 7] = [0.0, 2.0, 4.0, 6.0, 9.0, 12.0, 15.0];
/// Wind directions of the matrix: 8 directions 45 deg apart, offset 10 deg
/// from the 16-step headings' grid so that no direction is specially aligned.
const DIRECTION_OFFSET_DEG: f64 = 10.0;
/// 16: the paper's full turn; 4: the paper's short turn (on a quad it
/// samples the arms' 90 deg windage at one phase, so the 4th harmonic lands
/// in the mean); 5 and 6: short turns that do not alias a quad's symmetry.
const STEP_COUNTS: [usize; 4] = [16, 4, 5, 6];
/// Calibration turns: (speed m/s, from deg, seed), light turbulence, 16
/// steps. None of these speeds, directions or seeds is in the matrix.
const CALIBRATION: [(f64, f64, u64); 8] = [
    (1.5, 200.0, 101),
    (3.0, 300.0, 102),
    (5.0, 20.0, 103),
    (7.0, 110.0, 104),
    (8.0, 250.0, 105),
    (10.0, 160.0, 106),
    (11.0, 70.0, 107),
    (13.0, 340.0, 108),
];
/// Harmonic orders fitted: up to the quad's 4-fold arm windage, which the
/// 16-step calibration turns resolve and the short turns then correct with.
const CAL_ORDERS: u32 = 4;
/// Simulated seconds allowed for one point before it counts as not flown.
const POINT_LIMIT_S: f64 = 400.0;

/// The estimator combinations compared.
#[derive(Clone, Copy)]
enum Combo {
    /// Eq. 12 speed, eq. 13 table directions averaged by eq. 14 as written.
    Paper,
    DragTilt,
    DragPowerVector,
    /// Eq. 13 table directions, circular mean.
    DragTable,
}

const COMBOS: [Combo; 4] = [
    Combo::Paper,
    Combo::DragTilt,
    Combo::DragPowerVector,
    Combo::DragTable,
];

impl Combo {
    fn name(self) -> &'static str {
        match self {
            Combo::Paper => "paper (eq. 12 + table, eq. 14)",
            Combo::DragTilt => "drag + tilt",
            Combo::DragPowerVector => "drag + power_vector",
            Combo::DragTable => "drag + table (circular)",
        }
    }

    fn options(self) -> Options {
        let (speed_model, direction_method) = match self {
            Combo::Paper => (SpeedModel::Paper, DirectionMethod::Table),
            Combo::DragTilt => (SpeedModel::Drag, DirectionMethod::Tilt),
            Combo::DragPowerVector => (SpeedModel::Drag, DirectionMethod::PowerVector),
            Combo::DragTable => (SpeedModel::Drag, DirectionMethod::Table),
        };
        Options {
            speed_model,
            direction_method,
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Case {
    speed: f64,
    from: f64,
    turb: usize,
    steps: usize,
    seed: u64,
}

/// One flown point.
struct Flown {
    record: Record,
    samples: Vec<StepSample>,
    /// Mean true wind over the turn: (speed, from).
    truth: (f64, f64),
}

/// Errors of one combination on one point.
#[derive(Clone, Copy)]
struct Eval {
    speed_err: f64,
    /// None when the method gave no direction (the stats skip 0 m/s cases).
    dir_err: Option<f64>,
    /// The method fell back to another (power data said nothing).
    fallback: bool,
}

struct Outcome {
    case: Case,
    /// None: aborted or no record; the reason.
    evals: Result<Vec<Option<Eval>>, String>,
    duration_s: f64,
}

fn speed_from(n: f64, e: f64) -> (f64, f64) {
    (n.hypot(e), (-e).atan2(-n).to_degrees().rem_euclid(360.0))
}

fn angle_diff(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

/// Dwell per step: the paper's 1.5 s for 16 and 4 steps; the short turns
/// that avoid the quad's symmetry (5, 6) spend the time saved on longer
/// dwells, 3 s, and still take half the 16-step turn's time.
fn dwell_for(steps: usize) -> f64 {
    if steps == 5 || steps == 6 {
        3.0
    } else {
        1.5
    }
}

fn daemon_text(steps: usize) -> String {
    let dwell = dwell_for(steps);
    format!(
        r#"
[link]
address = "udpout:127.0.0.1:14550"
[airframe]
file = "airframe.toml"
[manoeuvre]
steps = {steps}
first_heading_deg = 0.0
yaw_rate_dps = 45.0
heading_tolerance_deg = 2.0
settle_s = 1.0
dwell_s = {dwell}
step_timeout_s = 15.0
[control]
take_control = true
allow_unsigned_take_control = true
restore_mode = true
[output]
results = "/nonexistent/never-written.jsonl"
[safety]
min_alt_m = 5.0
max_alt_m = 120.0
max_tilt_deg = 40.0
"#
    )
}

fn daemon_config(steps: usize, airframe_text: &str) -> DaemonConfig {
    DaemonConfig::from_text(
        Path::new("bench-config.toml"),
        &daemon_text(steps),
        Path::new("."),
        Some(airframe_text),
    )
    .unwrap_or_else(|e| panic!("daemon config: {e}"))
}

fn scenario(speed: f64, from: f64, turb_sd: f64, seed: u64) -> Scenario {
    let mut s = Scenario::default();
    s.wind.speed_mps = speed;
    s.wind.from_deg = from;
    s.wind.turbulence_sd_mps = turb_sd;
    s.run.seed = seed;
    s
}

/// Fly one point: the core and the simulator coupled in memory (tests/common `Pair`).
fn fly(cfg: &DaemonConfig, scenario: Scenario) -> Result<Flown, String> {
    let mut core = Core::new(cfg, RunMode::MeasureOnce);
    let mut sim = Sim::new(scenario).map_err(|e| e.to_string())?;
    let mut truth: Vec<(f64, f64, f64)> = Vec::new();
    let (mut next_tick, mut next_truth) = (0.0, 0.0);
    while sim.time_s() < POINT_LIMIT_S {
        sim.step(0.01);
        let t = sim.time_s();
        if t >= next_truth {
            let s = sim.truth();
            truth.push((s.t_s, s.wind_n_mps, s.wind_e_mps));
            next_truth += 0.1;
        }
        let now = Duration::from_secs_f64(t);
        while let Some((h, m)) = sim.poll_outgoing() {
            core.handle_message(now, h, m);
        }
        if t >= next_tick {
            core.handle_tick(now);
            next_tick += 1.0;
        }
        let header = core.header();
        while let Some(m) = core.poll_transmit() {
            sim.handle_message(header, m);
        }
        if let Some((record, samples)) = core.poll_record() {
            if record.status != "ok" {
                return Err(record.status);
            }
            let (from_s, to_s) = (record.vehicle_time_s - record.duration_s, record.vehicle_time_s);
            let sel: Vec<_> = truth.iter().filter(|s| s.0 >= from_s && s.0 <= to_s).collect();
            if sel.is_empty() {
                return Err(format!("no truth in [{from_s}, {to_s}]"));
            }
            let k = sel.len() as f64;
            let n = sel.iter().map(|s| s.1).sum::<f64>() / k;
            let e = sel.iter().map(|s| s.2).sum::<f64>() / k;
            return Ok(Flown {
                record,
                samples,
                truth: speed_from(n, e),
            });
        }
    }
    Err(format!("no record after {POINT_LIMIT_S} s"))
}

fn evaluate(af: &Airframe, f: &Flown) -> Vec<Option<Eval>> {
    let (ts, tf) = f.truth;
    COMBOS
        .iter()
        .map(|&c| {
            let est = estimate(af, &f.samples, c.options()).ok()?;
            let (from, fallback) = match c {
                // Eq. 14 as written: the arithmetic mean of the theta_i.
                Combo::Paper => (est.paper.from_deg, est.paper.from_deg.is_none()),
                _ => (Some(est.from_deg), est.direction_fallback.is_some()),
            };
            Some(Eval {
                speed_err: est.speed_mps - ts,
                dir_err: from.map(|d| angle_diff(d, tf)),
                fallback,
            })
        })
        .collect()
}

/// Run `cases` on two threads; results in case order (deterministic).
fn run_parallel<T: Send, C: Sync>(cases: &[C], work: impl Fn(&C) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<T>>> = Mutex::new((0..cases.len()).map(|_| None).collect());
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()).min(2);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= cases.len() {
                    break;
                }
                let r = work(&cases[i]);
                out.lock().unwrap()[i] = Some(r);
            });
        }
    });
    out.into_inner()
        .unwrap()
        .into_iter()
        .map(|r| r.expect("every case ran"))
        .collect()
}

#[derive(Default)]
struct Stats {
    points: usize,
    failed: usize,
    speed_sq: f64,
    speed_sum: f64,
    speed_n: usize,
    within_speed: usize,
    dir_sq: f64,
    dir_n: usize,
    within_dir: usize,
    both_n: usize,
    within_both: usize,
    fallbacks: usize,
    durations: Vec<f64>,
}

impl Stats {
    fn add(&mut self, o: &Outcome, combo: usize) {
        self.points += 1;
        let evals = match &o.evals {
            Ok(e) => e,
            Err(_) => {
                self.failed += 1;
                return;
            }
        };
        self.durations.push(o.duration_s);
        let Some(e) = evals[combo] else {
            self.failed += 1;
            return;
        };
        self.speed_n += 1;
        self.speed_sq += e.speed_err * e.speed_err;
        self.speed_sum += e.speed_err;
        let speed_ok = e.speed_err.abs() <= 0.5;
        self.within_speed += usize::from(speed_ok);
        self.fallbacks += usize::from(e.fallback);
        if o.case.speed > 0.0 {
            self.both_n += 1;
            if let Some(d) = e.dir_err {
                self.dir_n += 1;
                self.dir_sq += d * d;
                let dir_ok = d.abs() <= 5.0;
                self.within_dir += usize::from(dir_ok);
                self.within_both += usize::from(dir_ok && speed_ok);
            }
        }
    }

    fn speed_rmse(&self) -> f64 {
        (self.speed_sq / self.speed_n.max(1) as f64).sqrt()
    }

    fn dir_rmse(&self) -> Option<f64> {
        (self.dir_n > 0).then(|| (self.dir_sq / self.dir_n as f64).sqrt())
    }

    fn median_duration(&self) -> f64 {
        let mut d = self.durations.clone();
        d.sort_by(f64::total_cmp);
        match d.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => d[n / 2],
            n => 0.5 * (d[n / 2 - 1] + d[n / 2]),
        }
    }

    fn row(&self, label: &str) -> String {
        let pct = |a: usize, b: usize| {
            if b == 0 {
                "-".to_string()
            } else {
                format!("{:.0} %", 100.0 * a as f64 / b as f64)
            }
        };
        format!(
            "| {label} | {} | {} | {:.3} | {:+.3} | {} | {} | {} | {} | {:.1} |",
            self.points,
            self.failed,
            self.speed_rmse(),
            self.speed_sum / self.speed_n.max(1) as f64,
            self.dir_rmse().map_or("-".into(), |d| format!("{d:.2}")),
            pct(self.within_speed, self.speed_n),
            pct(self.within_dir, self.dir_n),
            pct(self.within_both, self.both_n),
            self.median_duration(),
        )
    }
}

const HEADER: &str = "| {} | points | failed | speed RMSE m/s | speed bias m/s | dir RMSE deg | within 0.5 m/s | within 5 deg | both | median s/point |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|";

fn header(first: &str) -> String {
    HEADER.replacen("{}", first, 1)
}

fn stats<'a>(outcomes: impl Iterator<Item = &'a Outcome>, combo: usize) -> Stats {
    let mut s = Stats::default();
    for o in outcomes {
        s.add(o, combo);
    }
    s
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let wall = Instant::now();
    let seeds: u64 = if quick { 1 } else { 8 };
    let directions: Vec<f64> = if quick {
        (0..4)
            .map(|k| DIRECTION_OFFSET_DEG + 90.0 * f64::from(k))
            .collect()
    } else {
        (0..8)
            .map(|k| DIRECTION_OFFSET_DEG + 45.0 * f64::from(k))
            .collect()
    };
    println!(
        "# windhover accuracy bench: `cargo bench --bench accuracy{}`",
        if quick { " -- --quick" } else { "" }
    );
    println!(
        "Daemon core + simulator in memory on simulated time (deterministic). Manoeuvre: yaw_rate 45 deg/s, \
         settle 1.0 s, dwell 1.5 s, tolerance 2 deg; [safety] max_tilt_deg = 40 (for the 15 m/s cases)."
    );
    println!(
        "Turbulence (Dryden, horizontal sd): none = 0, light = 0.3 m/s, moderate = 0.8 m/s. \
         Directions: {} deg. Seeds per cell: {seeds}.",
        directions
            .iter()
            .map(|d| format!("{d:.0}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!();

    // 1. Calibration flights.
    let placeholder = format!("{UNCALIBRATED}\n[speed.drag]\ncd_area_m2 = 0.1\n");
    let cal_cfg = daemon_config(16, &placeholder);
    let cal_flown = run_parallel(&CALIBRATION, |&(speed, from, seed)| {
        fly(&cal_cfg, scenario(speed, from, TURBULENCE[1].1, seed))
    });
    let mut turns = Vec::new();
    for ((speed, from, seed), f) in CALIBRATION.iter().zip(cal_flown) {
        let f = f.unwrap_or_else(|e| panic!("calibration flight {speed} m/s from {from} seed {seed}: {e}"));
        turns.push(RefTurn {
            name: format!("cal-{speed}-{from}-{seed}"),
            steps: f.samples,
            speed_mps: f.truth.0,
            from_deg: f.truth.1,
        });
    }
    let uncal = Airframe::from_str_uncalibrated(Path::new("sitl-quad-uncalibrated.toml"), UNCALIBRATED)
        .unwrap_or_else(|e| panic!("{e}"));
    let cal = calibrate(&uncal, &turns, CAL_ORDERS).unwrap_or_else(|e| panic!("calibrate: {e}"));
    let airframe_text = airframe_toml_with(UNCALIBRATED, &cal.drag).unwrap_or_else(|e| panic!("{e}"));
    let af =
        Airframe::from_str(Path::new("calibrated.toml"), &airframe_text).unwrap_or_else(|e| panic!("{e}"));
    let rms = windhover::calibrate::speed_rms;
    println!(
        "## Calibration: `windhover::calibrate::calibrate` (harmonics up to order {CAL_ORDERS}) on {} separate 16-step turns, light turbulence",
        turns.len()
    );
    println!(
        "turns (m/s from deg, seed): {}",
        CALIBRATION
            .iter()
            .map(|(s, f, seed)| format!("{s}/{f:.0}/{seed}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "cd_area_m2 = {:.6}, linear_coeff = {:.5}, harmonics: {}",
        cal.drag.cd_area_m2,
        cal.drag.linear_coeff,
        cal.drag
            .harmonics
            .iter()
            .map(|h| format!("order {} cos {:+.5} sin {:+.5}", h.order, h.cos, h.sin))
            .collect::<Vec<_>>()
            .join("; ")
    );
    println!(
        "speed RMS error: {:.3} m/s on the fit, {:.3} m/s leave-one-out",
        rms(&cal.residuals),
        rms(&cal.leave_one_out)
    );
    println!();

    // 2. The matrix.
    let mut cases = Vec::new();
    for (turb, _) in TURBULENCE.iter().enumerate() {
        for &steps in &STEP_COUNTS {
            for &speed in &WINDS {
                for &from in &directions {
                    for _ in 0..seeds {
                        // A seed of its own for every point (turbulence and sensor noise).
                        let seed = 10_000 + cases.len() as u64;
                        cases.push(Case {
                            speed,
                            from,
                            turb,
                            steps,
                            seed,
                        });
                    }
                }
            }
        }
    }
    let cfg16 = daemon_config(16, &airframe_text);
    let cfg4 = daemon_config(4, &airframe_text);
    let cfg5 = daemon_config(5, &airframe_text);
    let cfg6 = daemon_config(6, &airframe_text);
    let outcomes: Vec<Outcome> = run_parallel(&cases, |c| {
        let cfg = match c.steps {
            16 => &cfg16,
            4 => &cfg4,
            5 => &cfg5,
            _ => &cfg6,
        };
        let flown = fly(cfg, scenario(c.speed, c.from, TURBULENCE[c.turb].1, c.seed));
        match flown {
            Ok(f) => {
                let evals = evaluate(&af, &f);
                // The daemon's own answer is drag + tilt on the same samples.
                if let (Some(s), Some(e)) = (f.record.speed_mps, evals[1]) {
                    let own = e.speed_err + f.truth.0;
                    assert!(
                        (s - own).abs() < 1e-9,
                        "re-estimate {own} differs from the daemon's {s}"
                    );
                }
                Outcome {
                    case: *c,
                    duration_s: f.record.duration_s,
                    evals: Ok(evals),
                }
            }
            Err(why) => Outcome {
                case: *c,
                duration_s: f64::NAN,
                evals: Err(why),
            },
        }
    });
    // Determinism: the first case flown again gives the same numbers to the bit.
    let again = fly(
        &cfg16,
        scenario(
            cases[0].speed,
            cases[0].from,
            TURBULENCE[cases[0].turb].1,
            cases[0].seed,
        ),
    )
    .map(|f| {
        evaluate(&af, &f)
            .iter()
            .map(|e| e.map(|e| e.speed_err.to_bits()))
            .collect::<Vec<_>>()
    });
    let first = outcomes[0].evals.as_ref().map(|v| {
        v.iter()
            .map(|e| e.map(|e| e.speed_err.to_bits()))
            .collect::<Vec<_>>()
    });
    assert_eq!(again.ok(), first.ok(), "the same seed flew a different point");
    let flown_s: f64 = outcomes
        .iter()
        .filter(|o| o.evals.is_ok())
        .map(|o| o.duration_s)
        .sum();

    // Target slice.
    let slice = |steps: usize| {
        outcomes.iter().filter(move |o| {
            o.case.steps == steps && o.case.turb == 1 && (2.0..=12.0).contains(&o.case.speed)
        })
    };
    let t16 = stats(slice(16), 1);
    let t4 = stats(slice(4), 1);
    let t5 = stats(slice(5), 1);
    let t6 = stats(slice(6), 1);
    let verdict = |ok: bool| if ok { "PASS" } else { "FAIL" };
    let d16 = t16.dir_rmse().unwrap_or(f64::NAN);
    let d4 = t4.dir_rmse().unwrap_or(f64::NAN);
    let d5 = t5.dir_rmse().unwrap_or(f64::NAN);
    let d6 = t6.dir_rmse().unwrap_or(f64::NAN);
    println!("## Targets: drag + tilt, 2 to 12 m/s, light turbulence (0.3 m/s)");
    println!("| quantity | measured | target | verdict |\n|---|---:|---:|---|");
    println!(
        "| 16-step speed RMSE | {:.3} m/s | <= 0.25 m/s | {} |",
        t16.speed_rmse(),
        verdict(t16.speed_rmse() <= 0.25 && t16.failed == 0)
    );
    println!(
        "| 16-step direction RMSE | {d16:.2} deg | <= 5 deg | {} |",
        verdict(d16 <= 5.0)
    );
    println!(
        "| 4-step speed RMSE | {:.3} m/s | <= 0.375 m/s (1.5 x) | {} |",
        t4.speed_rmse(),
        verdict(t4.speed_rmse() <= 0.375 && t4.failed == 0)
    );
    println!(
        "| 4-step direction RMSE | {d4:.2} deg | <= 7.5 deg (1.5 x) | {} |",
        verdict(d4 <= 7.5)
    );
    // The short turns that do not alias the quad's 4-fold windage, against
    // 1.5 x the 16-step turn measured on the same points.
    for (steps, t, d, label) in [(5, &t5, d5, " (quad short turn)"), (6, &t6, d6, "")] {
        println!(
            "| {steps}-step speed RMSE{label} | {:.3} m/s | <= 1.5 x 16-step = {:.3} | {} |",
            t.speed_rmse(),
            1.5 * t16.speed_rmse(),
            verdict(t.speed_rmse() <= 1.5 * t16.speed_rmse() && t.failed == 0)
        );
        println!(
            "| {steps}-step direction RMSE{label} | {d:.2} deg | <= 1.5 x 16-step = {:.2} | {} |",
            1.5 * d16,
            verdict(d <= 1.5 * d16)
        );
    }
    let max16 = slice(16)
        .filter(|o| o.evals.is_ok())
        .map(|o| o.duration_s)
        .fold(0.0, f64::max);
    println!(
        "| 16-step flight time per point | median {:.1} s, max {max16:.1} s | < 60 s | {} |",
        t16.median_duration(),
        verdict(max16 < 60.0)
    );
    println!(
        "| 4-step flight time per point | median {:.1} s | - | - |",
        t4.median_duration()
    );
    println!(
        "| 5-step flight time per point | median {:.1} s | - | - |",
        t5.median_duration()
    );
    println!(
        "| 4-step / 16-step, measured (information) | speed x {:.2}, direction x {:.2} | - | - |",
        t4.speed_rmse() / t16.speed_rmse(),
        d4 / d16
    );
    println!(
        "| 5-step / 16-step, measured (information) | speed x {:.2}, direction x {:.2} | - | - |",
        t5.speed_rmse() / t16.speed_rmse(),
        d5 / d16
    );
    println!(
        "| 6-step flight time per point | median {:.1} s | - | - |",
        t6.median_duration()
    );
    println!(
        "| 6-step / 16-step, measured (information) | speed x {:.2}, direction x {:.2} | - | - |",
        t6.speed_rmse() / t16.speed_rmse(),
        d6 / d16
    );
    println!(
        "({} 16-step and {} 4-step points in the slice; failed = aborted or not estimated)",
        t16.points, t4.points
    );
    println!();

    // Summary by turbulence and step count, 2..12 m/s.
    println!("## All estimator combinations, 2 to 12 m/s, by step count and turbulence");
    println!("{}", header("steps, turbulence, estimator"));
    for &steps in &STEP_COUNTS {
        for (ti, (tname, _)) in TURBULENCE.iter().enumerate() {
            for (ci, c) in COMBOS.iter().enumerate() {
                let s = stats(
                    outcomes.iter().filter(|o| {
                        o.case.steps == steps && o.case.turb == ti && (2.0..=12.0).contains(&o.case.speed)
                    }),
                    ci,
                );
                println!("{}", s.row(&format!("{steps}, {tname}, {}", c.name())));
            }
        }
    }
    println!();

    // Full tables: per step count and turbulence, by wind speed.
    for &steps in &STEP_COUNTS {
        for (ti, (tname, sd)) in TURBULENCE.iter().enumerate() {
            println!("## {steps}-step turns, turbulence {tname} ({sd} m/s), by wind speed");
            println!("{}", header("wind m/s, estimator"));
            for &w in &WINDS {
                for (ci, c) in COMBOS.iter().enumerate() {
                    let s = stats(
                        outcomes
                            .iter()
                            .filter(|o| o.case.steps == steps && o.case.turb == ti && o.case.speed == w),
                        ci,
                    );
                    println!("{}", s.row(&format!("{w:.0}, {}", c.name())));
                }
            }
            println!();
        }
    }

    let fallbacks: usize = (0..COMBOS.len())
        .map(|ci| stats(outcomes.iter(), ci).fallbacks)
        .sum();
    // Points not flown to the end, grouped by cell, with the first reason as an example.
    let mut failures: Vec<(String, usize, usize, String)> = Vec::new();
    for o in &outcomes {
        let key = format!(
            "{} m/s, {} steps, turbulence {}",
            o.case.speed, o.case.steps, TURBULENCE[o.case.turb].0
        );
        if failures.last().is_none_or(|f| f.0 != key) {
            failures.push((key, 0, 0, String::new()));
        }
        let f = failures.last_mut().expect("pushed");
        f.2 += 1;
        if let Err(why) = &o.evals {
            f.1 += 1;
            if f.3.is_empty() {
                f.3 = why.clone();
            }
        }
    }
    failures.retain(|f| f.1 > 0);
    println!("Notes:");
    println!("- direction RMSE and 'within 5 deg' skip the 0 m/s rows: direction is undefined in calm air.");
    println!("- 'both' = within 0.5 m/s and 5 deg, over the points with wind.");
    println!(
        "- the drag + tilt numbers are the daemon's own answers (checked equal to the re-estimate on every point)."
    );
    println!("- direction fallbacks to tilt (no usable power data): {fallbacks}");
    println!("- determinism: the first point flown again gave bit-identical estimates.");
    println!(
        "- points not flown to the end: {}",
        failures.iter().map(|f| f.1).sum::<usize>()
    );
    for (cell, n, of, why) in &failures {
        println!("  - {cell}: {n} of {of}, e.g. `{why}`");
    }
    println!(
        "- {} points, {:.0} s of simulated flight in the turns, {:.1} s wall here",
        outcomes.len(),
        flown_s,
        wall.elapsed().as_secs_f64()
    );
}
