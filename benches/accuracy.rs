//! Accuracy, honest uncertainty and time per point on a zoo of airframes.
//!
//! `cargo bench --bench accuracy` (add `-- --quick` for a short check;
//! `-- --write-airframes DIR` also writes each calibrated airframe TOML;
//! `-- --write-side-force DIR` writes each shipped calibration,
//! `config/airframes/NAME.toml`, with the side force fitted against its
//! drag on the calibration turns (`calibrate::fit_side`);
//! `-- --self-cal-set K` flies the self-calibrations in other directions
//! and turbulence seeds; `--held`, `--pattern-turbulence SD`, `--speeds`,
//! `--calibration` and `--refit SPEC` fly or fit them otherwise:
//! `SelfCalArgs`; `-- --passes P` flies every 16-step turn, the
//! calibration's too, in P passes (`manoeuvre.passes`); `-- --recorded-only`
//! prints only the tables of the calibrations on recorded ArduPilot SITL
//! turns, `recorded_tables`).
//!
//! The daemon's sans-IO core (`windhover::daemon::Core`) flies against the
//! simulator's vehicle (`windhover_sitl::Sim`) in memory, on simulated time,
//! coupled exactly as `tests/common/mod.rs` `Pair` couples them: 10 ms
//! physics slices, every simulator message into `Core::handle_message`, a
//! `handle_tick` once a simulated second, everything the core sends back
//! into the simulator. No sockets, no wall clock: every number printed is a
//! function of the seeds below and nothing else.
//!
//! The simulator's aerodynamics are not the estimator's model: rotors by
//! blade-element momentum theory (inflow, H-force, flapping, wake
//! interference), a body of parts (box, arms, legs) whose drag is not
//! quadratic-plus-linear (sitl/README.md). Nothing here reads the
//! simulator's parameters. Per airframe (`sitl/scenarios/zoo/`):
//!
//! 1. the uncalibrated guess, `config/airframes/NAME-uncalibrated.toml`
//!    (tape measure and spec sheet);
//! 2. calibration flights (winds, directions and seeds not in the test
//!    matrix) -> `windhover::calibrate::calibrate_orders` with the default
//!    orders, the function `windhover calibrate` runs, against the
//!    simulator's mean true wind over each turn as the reference;
//! 3. the test matrix, flown with the calibrated airframe; each point's
//!    step samples are re-estimated with both airframes and each estimator
//!    combination.
//!
//! Truth for a point is the mean true wind at the vehicle over the turn,
//! [vehicle_time_s - duration_s, vehicle_time_s] on the simulator's clock,
//! which is the vehicle clock the daemon timestamps with.

#[path = "common/args.rs"]
mod args;
use args::flag;
#[path = "common/zoo.rs"]
mod zoo;
use zoo::{run_parallel, Zoo, ZOO};

#[path = "common/recorded.rs"]
mod recorded;

use std::path::Path;
use std::sync::OnceLock;
use std::time::Instant;

use windhover::airframe::{Airframe, DirectionMethod, SpeedModel};
use windhover::calibrate::{
    airframe_toml_with, calibrate_spec, default_orders, fit_side, select, speed_rms, Calibration, FitSpec,
    RefTurn, Selection, TiltTerm,
};
use windhover::config::DaemonConfig;
use windhover::daemon::CalibrationOutcome;
use windhover::daemon::{Core, RunMode};
use windhover::estimator::circular::angle_diff;
use windhover::estimator::{estimate, Options};
use windhover::point::Record;
use windhover::samples::StepSample;
use windhover::selfcal::SelfCalibration;
use windhover_sitl::{Scenario, Sim};

/// Turbulence levels of the matrix: (name, horizontal sd in m/s).
const TURBULENCE: [(&str, f64); 3] = [("none", 0.0), ("light", 0.3), ("moderate", 0.8)];
const WINDS: [f64; 7] = [0.0, 2.0, 4.0, 6.0, 9.0, 12.0, 15.0];
/// Wind directions of the matrix: 45 deg apart, offset 10 deg from the
/// 16-step headings' grid so that no direction is specially aligned.
const DIRECTION_OFFSET_DEG: f64 = 10.0;
/// 16: the paper's full turn; 4: the paper's short turn (on a quad it
/// samples the arms' 90 deg windage at one phase, so the 4th harmonic lands
/// in the mean); 5: a short turn that aliases neither a quad nor a hexa.
const STEP_COUNTS: [usize; 3] = [16, 4, 5];
/// Calibration turns: (speed m/s, from deg, seed), light turbulence, 16
/// steps. None of these speeds, directions or seeds is in the matrix. Two
/// turns per speed: at the slow end one turn's error is mostly the
/// position loop chasing its GNSS wander, and a fit that follows one turn
/// there is off by 0.2 m/s for the next.
const CALIBRATION: [(f64, f64, u64); 16] = [
    (1.5, 200.0, 101),
    (3.0, 300.0, 102),
    (5.0, 20.0, 103),
    (7.0, 110.0, 104),
    (8.0, 250.0, 105),
    (10.0, 160.0, 106),
    (11.0, 70.0, 107),
    (13.0, 340.0, 108),
    (2.5, 65.0, 109),
    (3.5, 155.0, 110),
    (4.5, 245.0, 111),
    (5.5, 335.0, 112),
    (6.5, 200.0, 113),
    (8.5, 20.0, 114),
    (9.5, 290.0, 115),
    (12.0, 110.0, 116),
];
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
/// Index of the daemon's own answer (calibrated airframe, drag + tilt) in
/// an outcome's evaluations; the other airframes' blocks follow: the fit
/// without the tilt term (quadratic + linear, `tilt_coeff` 0), the
/// uncalibrated guess, then the fit with the cross-flow tilt term held
/// (`tilt_coeff` -1).
const OWN: usize = 1;
const PLAIN: usize = COMBOS.len();
const UNCAL: usize = 2 * COMBOS.len();
const CROSS: usize = 3 * COMBOS.len();
/// Self-calibrated airframes, one per SELF_CAL wind, then the EKF-style one.
const SELF: usize = 4 * COMBOS.len();
const EKF: usize = (4 + SELF_CAL.len()) * COMBOS.len();
/// Self-calibration flights: (wind m/s, from deg, seed), light turbulence,
/// the daemon's own pattern ([`fly_pattern`]). Not in the matrix.
/// Three flights per wind, each in its own direction and turbulence: one
/// pattern's fitted drag carries that pattern's noise (the same wind with
/// another seed moved a cell's speed RMSE by up to 0.2 m/s), so one flight
/// per wind says little about the next.
const SELF_CAL: [(f64, f64, u64); 12] = [
    (0.0, 0.0, 201),
    (3.0, 200.0, 202),
    (6.0, 75.0, 203),
    (9.0, 310.0, 204),
    (0.0, 0.0, 211),
    (3.0, 110.0, 212),
    (6.0, 165.0, 213),
    (9.0, 40.0, 214),
    (0.0, 0.0, 221),
    (3.0, 290.0, 222),
    (6.0, 255.0, 223),
    (9.0, 130.0, 224),
];
/// How the self-calibration flights are flown and fitted (the bench's
/// arguments; the defaults are what the README's tables show).
#[derive(Debug, Default)]
struct SelfCalArgs {
    /// `--self-cal-set K`: which set of flights (each wind from 37 K deg
    /// on, with other turbulence seeds).
    set: usize,
    /// `--passes P`: the 16-step turns in P passes (one without it).
    passes: Option<usize>,
    /// `--held`: the legs held at their headings (`spin = false`).
    held: bool,
    /// `--pattern-turbulence SD`: the patterns' turbulence, m/s (light, 0.3,
    /// otherwise; the points keep theirs).
    turbulence: Option<f64>,
    /// `--speeds A,B`: the legs' ground speeds, m/s (the default, 2.5 and
    /// 5, otherwise).
    speeds: Option<String>,
    /// `--calibration "key = value;..."`: more `[calibration]` settings for
    /// the patterns (`leg_settle_s = 4.0;max_radius_m = 120.0`).
    calibration: Option<String>,
    /// `--refit "gusts=SD|none;prior=REL|none;prior-scale=X;true-wind;true-gusts;tilt=GAMMA"`: each pattern
    /// fitted again with the default fit changed so (diagnostics: without
    /// the gusts' or the C_D A prior, or given the true mean wind, or each segment's true wind).
    refit: Option<String>,
}

static SELF_CAL_ARGS: OnceLock<SelfCalArgs> = OnceLock::new();

fn self_cal_args() -> &'static SelfCalArgs {
    SELF_CAL_ARGS.get_or_init(SelfCalArgs::default)
}

/// The fit `--refit` asks for, given the pattern's true mean wind.
fn refit_spec(
    what: &str,
    true_wind: (f64, f64),
    segment_winds: &[[f64; 2]],
) -> windhover::selfcal::SelfCalSpec {
    let mut spec = windhover::selfcal::SelfCalSpec::default();
    for kv in what.split(';').filter(|kv| !kv.is_empty()) {
        let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
        match k.trim() {
            "gusts" => spec.gust_sd_mps = v.parse().ok(),
            "prior" => spec.cda_prior_rel_sd = v.parse().ok(),
            "true-wind" => spec.known_wind = Some([true_wind.0, true_wind.1]),
            "true-gusts" => spec.known_segment_winds = Some(segment_winds.to_vec()),
            "tilt" => spec.tilt_coeff = v.parse().expect("--refit tilt=GAMMA"),
            // The guess's C_D A scaled (see `prior_scale`).
            "prior-scale" => {}
            other => {
                panic!("--refit: unknown {other:?} (gusts=SD|none, prior=REL|none, prior-scale=X, true-wind, true-gusts, tilt=GAMMA)")
            }
        }
    }
    spec
}

/// `--refit "prior-scale=X"`: the guess's C_D A (the fit's prior and
/// start) times X, a tape measure that much off (the zoo's guesses are
/// within 3 % of the anemometer's C_D A: the simulator's body drag is C_D
/// 1 on its areas, as the guess assumes).
fn prior_scale(what: &str) -> f64 {
    what.split(';')
        .find_map(|kv| kv.trim().strip_prefix("prior-scale="))
        .map_or(1.0, |v| v.parse().expect("--refit prior-scale=X"))
}

/// Self-calibration winds, m/s (each flown `SELF_CAL.len() / 4` times).
const SELF_CAL_WINDS: [f64; 4] = [0.0, 3.0, 6.0, 9.0];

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
    zoo: usize,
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
    /// Mean true wind over the turn: (north, east) components, where the air goes.
    truth_ne: (f64, f64),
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

/// How the error of the daemon's own answer compares with the uncertainty
/// it reported: errors in units of the reported standard error.
#[derive(Clone, Copy)]
struct Coverage {
    /// |speed error| / speed_se_mps.
    speed: f64,
    /// |direction error| / from_se_deg (None in calm air).
    dir: Option<f64>,
    /// |wind vector error| / WIND_COV horiz_accuracy (sqrt(var_horiz)).
    horiz: f64,
}

struct Outcome {
    case: Case,
    /// None: aborted or no record; the reason.
    evals: Result<Vec<Option<Eval>>, String>,
    coverage: Option<Coverage>,
    duration_s: f64,
}

fn speed_from(n: f64, e: f64) -> (f64, f64) {
    (n.hypot(e), (-e).atan2(-n).to_degrees().rem_euclid(360.0))
}

/// Dwell per step: the paper's 1.5 s for 16 and 4 steps; the short turn
/// that avoids the frames' symmetry spends the time saved on longer
/// dwells, 4 s (3 s read 1.5 x the 16-step speed error on the quad once
/// the dwell's acceleration came out; 4 s 1.2 x, for 5 s more a point),
/// and still takes half to two thirds of the 16-step turn's time.
fn dwell_for(steps: usize) -> f64 {
    if steps == 5 || steps == 6 {
        4.0
    } else {
        1.5
    }
}

fn daemon_text(steps: usize) -> String {
    let spin = !self_cal_args().held;
    let speeds = self_cal_args()
        .speeds
        .as_ref()
        .map_or(String::new(), |v| format!("speeds_mps = [{v}]\n"));
    let more = self_cal_args()
        .calibration
        .as_ref()
        .map_or(String::new(), |v| v.replace(';', "\n"));
    let dwell = dwell_for(steps);
    let passes = self_cal_args()
        .passes
        // `--passes` is checked against 16 steps where it is read.
        .filter(|_| steps == 16)
        .map_or(String::new(), |p| format!("passes = {p}\n"));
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
{passes}[control]
take_control = true
allow_unsigned_take_control = true
restore_mode = true
[output]
results = "/nonexistent/never-written.jsonl"
[safety]
min_alt_m = 5.0
max_alt_m = 120.0
max_tilt_deg = 40.0
[calibration]
spin = {spin}
{speeds}{more}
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

fn scenario(base: &Scenario, speed: f64, from: f64, turb_sd: f64, seed: u64) -> Scenario {
    let mut s = base.clone();
    s.wind.speed_mps = speed;
    s.wind.from_deg = from;
    s.wind.turbulence_sd_mps = turb_sd;
    s.run.seed = seed;
    s
}

/// The core and the simulator coupled in memory (tests/common `Pair`).
struct Coupled {
    core: Core,
    sim: Sim,
    /// (time, wind north, wind east) every 0.1 s.
    truth: Vec<(f64, f64, f64)>,
    next_tick: f64,
    next_truth: f64,
}

impl Coupled {
    fn new(cfg: &DaemonConfig, mode: RunMode, scenario: Scenario) -> Result<Coupled, String> {
        Ok(Coupled {
            core: Core::new(cfg, mode),
            sim: Sim::new(scenario).map_err(|e| e.to_string())?,
            truth: Vec::new(),
            next_tick: 0.0,
            next_truth: 0.0,
        })
    }

    fn step(&mut self) {
        let (core, sim) = (&mut self.core, &mut self.sim);
        sim.step(0.01);
        let t = sim.time_s();
        if t >= self.next_truth {
            let s = sim.truth();
            self.truth.push((s.t_s, s.wind_n_mps, s.wind_e_mps));
            self.next_truth += 0.1;
        }
        zoo::exchange(sim, core, t, &mut self.next_tick);
    }

    /// Mean true wind (north, east) over simulated times [from_s, to_s].
    fn mean_truth(&self, from_s: f64, to_s: f64) -> Result<(f64, f64), String> {
        let sel: Vec<_> = self
            .truth
            .iter()
            .filter(|s| s.0 >= from_s && s.0 <= to_s)
            .collect();
        if sel.is_empty() {
            return Err(format!("no truth in [{from_s}, {to_s}]"));
        }
        let k = sel.len() as f64;
        Ok((
            sel.iter().map(|s| s.1).sum::<f64>() / k,
            sel.iter().map(|s| s.2).sum::<f64>() / k,
        ))
    }
}

/// Fly one point.
fn fly(cfg: &DaemonConfig, scenario: Scenario) -> Result<Flown, String> {
    let mut c = Coupled::new(cfg, RunMode::MeasureOnce, scenario)?;
    while c.sim.time_s() < POINT_LIMIT_S {
        c.step();
        if let Some((record, samples)) = c.core.poll_record() {
            if !record.status.is_ok() {
                return Err(record.status.to_string());
            }
            let (from_s, to_s) = (record.vehicle_time_s - record.duration_s, record.vehicle_time_s);
            let (n, e) = c.mean_truth(from_s, to_s)?;
            return Ok(Flown {
                record,
                samples: samples.steps,
                truth: speed_from(n, e),
                truth_ne: (n, e),
            });
        }
    }
    Err(format!("no record after {POINT_LIMIT_S} s"))
}

/// The daemon flies its self-calibration pattern (`windhover
/// self-calibrate`) and fits it; with the mean true wind over the pattern.
/// Also each segment's true mean wind (north, east) over its averaged
/// part, the `leg_s - leg_settle_s` before its end.
type PatternFlown = (CalibrationOutcome, (f64, f64), Vec<[f64; 2]>);

fn fly_pattern(cfg: &DaemonConfig, scenario: Scenario) -> Result<PatternFlown, String> {
    let mut c = Coupled::new(cfg, RunMode::SelfCalibrateOnce, scenario)?;
    let p = &cfg.manoeuvre.pattern;
    let averaged_s = p.leg_s - p.leg_settle_s;
    while c.sim.time_s() < POINT_LIMIT_S + 300.0 {
        c.step();
        if let Some(out) = c.core.poll_calibration() {
            let (t0, t1) = (
                out.pattern.started_ms as f64 / 1000.0,
                out.pattern.ended_ms as f64 / 1000.0,
            );
            let truth = c.mean_truth(t0, t1)?;
            let segments = out
                .pattern
                .segments
                .iter()
                .map(|s| c.mean_truth(s.t_s - averaged_s, s.t_s).map(|(n, e)| [n, e]))
                .collect::<Result<_, _>>()?;
            return Ok((out, truth, segments));
        }
    }
    Err("no pattern finished".into())
}

/// Every combination with each airframe in turn.
fn evaluate(airframes: &[Option<&Airframe>], f: &Flown) -> Vec<Option<Eval>> {
    let (ts, tf) = f.truth;
    airframes
        .iter()
        .flat_map(|af| {
            COMBOS.iter().map(move |&c| {
                let est = estimate((*af)?, &f.samples, c.options()).ok()?;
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
        })
        .collect()
}

/// The daemon's reported uncertainty against its actual error.
fn coverage(f: &Flown) -> Option<Coverage> {
    let r = &f.record;
    let (speed, from) = (r.speed_mps?, r.from_deg?);
    let (n, e) = (r.wind_n_mps?, r.wind_e_mps?);
    let speed_se = r.speed_se_mps?;
    let horiz = r.var_horiz?.sqrt();
    let dir = (f.truth.0 > 0.5)
        .then(|| r.from_se_deg.map(|se| angle_diff(from, f.truth.1).abs() / se))
        .flatten();
    Some(Coverage {
        speed: (speed - f.truth.0).abs() / speed_se,
        dir,
        horiz: (n - f.truth_ne.0).hypot(e - f.truth_ne.1) / horiz,
    })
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

/// One airframe's calibration.
struct Calibrated {
    uncal: Airframe,
    /// `windhover calibrate`'s default, the model chosen by
    /// cross-validation (`calibrate::select`): what the daemon flies with.
    cal: Airframe,
    /// Quadratic plus linear (`windhover calibrate --model linear`).
    plain: Airframe,
    /// The cross-flow tilt term held (`windhover calibrate --model cross-flow`).
    cross: Airframe,
    fit: Calibration,
    fit_plain: Calibration,
    fit_cross: Calibration,
    /// The candidates and the choice.
    selection: Selection,
    orders: Vec<u32>,
    text: String,
    base: Scenario,
    /// The calibration turns.
    turns: Vec<RefTurn>,
    /// Per SELF_CAL wind: the self-calibrated airframe and the fit, or why
    /// it was refused; and the true wind (speed, from).
    selfcal: SelfCals,
    /// The autopilots' form (BCOEF_X/_Y, MCOEF) of the 6 m/s self-calibration.
    ekf: Option<Airframe>,
}

impl Calibrated {
    /// Every airframe evaluated, in block order (None: a refused self-calibration).
    fn airframes(&self) -> Vec<Option<&Airframe>> {
        let mut v = vec![
            Some(&self.cal),
            Some(&self.plain),
            Some(&self.uncal),
            Some(&self.cross),
        ];
        v.extend(self.selfcal.iter().map(|s| s.fit.as_ref().ok().map(|(a, _)| a)));
        v.push(self.ekf.as_ref());
        v
    }
}

/// Self-calibrate `z` in each SELF_CAL wind; and the EKF-style airframe.
/// One self-calibration flight.
struct SelfCalFlight {
    /// The fitted airframe and fit, or why there is none.
    fit: Result<(Airframe, SelfCalibration), String>,
    /// The true mean wind over the pattern: speed m/s, from deg.
    truth: (f64, f64),
    /// The largest tilt the pattern reached, deg (`PatternData::max_tilt_deg`).
    peak_tilt_deg: f64,
    /// The farthest it went from its start, m.
    farthest_m: f64,
    /// The legs' ground speeds as flown (`PatternData::speeds_mps`), m/s.
    legs_mps: Vec<f64>,
    /// The legs' true gusts: the sd of a component of a segment's true
    /// mean wind about the segments' mean, m/s (what the fit's gust prior
    /// stands for, and `tools/wind_information.py`'s SIGMA_G).
    gust_sd_mps: f64,
}

type SelfCals = Vec<SelfCalFlight>;

fn self_calibrate_zoo(z: &Zoo, base: &Scenario, uncal: &Airframe) -> (SelfCals, Option<Airframe>) {
    // The patterns fly with the default tilt limit (the points allow 40
    // deg for the matrix's 15 m/s), so a pattern that leans too far for a
    // user's vehicle aborts here as it would there.
    let mut cfg = daemon_config(16, z.uncalibrated);
    cfg.manoeuvre.safety.max_tilt_deg = windhover::manoeuvre::Safety::default().max_tilt_deg;
    let flown = run_parallel(&SELF_CAL, |&(speed, from, seed)| {
        // Another set of flights (`-- --self-cal-set K`): each wind from 37 K
        // deg on, with other turbulence seeds.
        let k = self_cal_args().set;
        let from = if speed > 0.0 {
            (from + 37.0 * k as f64).rem_euclid(360.0)
        } else {
            from
        };
        let seed = seed + 1000 * k as u64;
        let turb = self_cal_args().turbulence.unwrap_or(TURBULENCE[1].1);
        fly_pattern(&cfg, scenario(base, speed, from, turb, seed))
            .unwrap_or_else(|e| panic!("{}: pattern {speed} m/s from {from}: {e}", z.name))
    });
    let mut out = Vec::new();
    for (mut o, (n, e), segment_winds) in flown {
        if let Some(what) = &self_cal_args().refit {
            let mut af =
                Airframe::from_str(Path::new("u.toml"), z.uncalibrated).unwrap_or_else(|e| panic!("{e}"));
            if let Some(d) = af.drag.as_mut() {
                d.cd_area_m2 *= prior_scale(what);
            }
            let spec = refit_spec(what, (n, e), &segment_winds);
            o.fit = windhover::selfcal::self_calibrate(&af, &o.pattern.segments, &spec)
                .map_err(|e| e.to_string());
        }
        // The drag model the daemon fitted, on the uncalibrated airframe
        // (its heading correction, when fitted, is judged apart).
        let (peak_tilt_deg, farthest_m) = (o.pattern.max_tilt_deg, o.pattern.max_radius_m);
        let legs_mps = o.pattern.speeds_mps.clone();
        let gust_sd_mps = gust_sd(&segment_winds);
        let sc = o.fit.map(|sc| {
            let text = airframe_toml_with(z.uncalibrated, &sc.drag).unwrap_or_else(|e| panic!("{e}"));
            let af = Airframe::from_str(Path::new("self.toml"), &text).unwrap_or_else(|e| panic!("{e}"));
            (af, sc)
        });
        out.push(SelfCalFlight {
            fit: sc,
            truth: speed_from(n, e),
            peak_tilt_deg,
            farthest_m,
            legs_mps,
            gust_sd_mps,
        });
    }
    // The autopilots' drag model with the 6 m/s self-calibration's values:
    // ballistic coefficients along x and y, and the momentum coefficient.
    let Ok((_, six)) = &out[2].fit else {
        return (out, None);
    };
    let (bx, by, mu) = windhover::selfcal::autopilot_coefficients(uncal.mass_kg, &six.drag);
    let head: String = z
        .uncalibrated
        .split("[speed.drag]")
        .next()
        .unwrap_or_default()
        .to_string();
    let ekf_text =
        format!("{head}[speed.drag]\nbcoef_kg_m2 = {bx}\nbcoef_y_kg_m2 = {by}\nmcoef_per_s = {mu}\n");
    let ekf =
        Airframe::from_str(Path::new("ekf.toml"), &ekf_text).unwrap_or_else(|e| panic!("{e}\n{ekf_text}"));
    (out, Some(ekf))
}

/// The sd of one component of the segments' winds about their mean, m/s.
fn gust_sd(winds: &[[f64; 2]]) -> f64 {
    let n = winds.len().max(1) as f64;
    let mean = winds
        .iter()
        .fold([0.0, 0.0], |a, w| [a[0] + w[0] / n, a[1] + w[1] / n]);
    let ss: f64 = winds
        .iter()
        .map(|w| (w[0] - mean[0]).powi(2) + (w[1] - mean[1]).powi(2))
        .sum();
    (ss / (2.0 * (n - 1.0).max(1.0))).sqrt()
}

fn calibrate_zoo(z: &Zoo) -> Calibrated {
    let base = Scenario::from_toml_str(z.scenario, z.name).unwrap_or_else(|e| panic!("{}: {e}", z.name));
    let cfg = daemon_config(16, z.uncalibrated);
    let flown = run_parallel(&CALIBRATION, |&(speed, from, seed)| {
        fly(&cfg, scenario(&base, speed, from, TURBULENCE[1].1, seed))
    });
    let mut turns = Vec::new();
    for ((speed, from, seed), f) in CALIBRATION.iter().zip(flown) {
        let f = f.unwrap_or_else(|e| {
            panic!(
                "{}: calibration flight {speed} m/s from {from} seed {seed}: {e}",
                z.name
            )
        });
        turns.push(RefTurn {
            name: format!("cal-{speed}-{from}-{seed}"),
            steps: f.samples,
            speed_mps: f.truth.0,
            from_deg: f.truth.1,
        });
    }
    let path = format!("{}-uncalibrated.toml", z.name);
    let uncal = Airframe::from_str(Path::new(&path), z.uncalibrated).unwrap_or_else(|e| panic!("{e}"));
    let orders = default_orders(&uncal, &turns);
    let load = |fit: &Calibration| {
        let text = airframe_toml_with(z.uncalibrated, &fit.drag).unwrap_or_else(|e| panic!("{e}"));
        let af = Airframe::from_str(Path::new("calibrated.toml"), &text).unwrap_or_else(|e| panic!("{e}"));
        (text, af)
    };
    let fit_with = |tilt: TiltTerm| {
        let spec = FitSpec::new(orders.clone(), tilt);
        let fit =
            calibrate_spec(&uncal, &turns, &spec).unwrap_or_else(|e| panic!("{}: calibrate: {e}", z.name));
        let (_, af) = load(&fit);
        (fit, af)
    };
    let (fit, selection) = select(&uncal, &turns).unwrap_or_else(|e| panic!("{}: calibrate: {e}", z.name));
    let (text, cal) = load(&fit);
    let (fit_cross, cross) = fit_with(TiltTerm::Held(windhover::airframe::CROSS_FLOW_TILT_COEFF));
    let (fit_plain, plain) = fit_with(TiltTerm::Held(0.0));
    let (selfcal, ekf) = self_calibrate_zoo(z, &base, &uncal);
    let orders = selection.scores[selection.chosen].spec.orders.clone();
    Calibrated {
        selfcal,
        ekf,
        uncal,
        cal,
        plain,
        cross,
        fit,
        fit_plain,
        fit_cross,
        selection,
        orders,
        text,
        base,
        turns,
    }
}

/// The shipped calibration of `z` with its side force fitted against its
/// own drag on the calibration turns, its header kept.
fn with_side_force(z: &Zoo, c: &Calibrated, command: &str) -> String {
    let path = format!("{}.toml", z.name);
    let shipped = Airframe::from_str(Path::new(&path), z.calibrated).unwrap_or_else(|e| panic!("{e}"));
    let mut drag = shipped.drag.clone().expect("a calibrated drag");
    let refs: Vec<&RefTurn> = c.turns.iter().collect();
    let orders = default_orders(&c.uncal, &c.turns);
    drag.side_harmonics = fit_side(&shipped, &refs, &drag, &orders);
    let header: String = z
        .calibrated
        .lines()
        .take_while(|l| l.starts_with('#'))
        .filter(|l| !(l.contains("side_harmonics") || l.contains("fit_side")))
        .map(|l| format!("{l}\n"))
        .collect();
    let body = airframe_toml_with(z.calibrated, &drag).unwrap_or_else(|e| panic!("{e}"));
    format!(
        "{header}# side_harmonics: fitted against this drag on the same turns by `{command}`\n\
         # (windhover::calibrate::fit_side, orders {orders:?}).\n{body}"
    )
}

/// A turn's timing: label, steps, mode, turns, yaw rate, settle, dwell.
type Variant = (&'static str, usize, &'static str, usize, f64, f64, f64);

/// Candidate turns for the trade-off table (x500-ardupilot, light
/// turbulence): today's stepped defaults and shorter ones, and continuous
/// turns of several lengths.
const VARIANTS: [Variant; 17] = [
    (
        "16 steps, settle 1.0 s, dwell 1.5 s (the bench's matrix)",
        16,
        "steps",
        1,
        45.0,
        1.0,
        1.5,
    ),
    (
        "16 steps, settle 0.5 s, dwell 1.25 s",
        16,
        "steps",
        1,
        45.0,
        0.5,
        1.25,
    ),
    (
        "16 steps, settle 0.5 s, dwell 1.0 s",
        16,
        "steps",
        1,
        45.0,
        0.5,
        1.0,
    ),
    (
        "4 steps, settle 1.0 s, dwell 1.5 s (the bench's matrix)",
        4,
        "steps",
        1,
        45.0,
        1.0,
        1.5,
    ),
    (
        "4 steps, settle 0.5 s, dwell 1.5 s",
        4,
        "steps",
        1,
        45.0,
        0.5,
        1.5,
    ),
    (
        "4 steps, settle 0.5 s, dwell 1.25 s",
        4,
        "steps",
        1,
        45.0,
        0.5,
        1.25,
    ),
    (
        "continuous, 1 turn at 30 deg/s",
        16,
        "continuous",
        1,
        30.0,
        0.0,
        0.0,
    ),
    (
        "continuous, 2 turns at 45 deg/s (cw, ccw)",
        16,
        "continuous",
        2,
        45.0,
        0.0,
        0.0,
    ),
    (
        "continuous, 2 turns at 30 deg/s (cw, ccw)",
        16,
        "continuous",
        2,
        30.0,
        0.0,
        0.0,
    ),
    (
        "continuous, 2 turns at 20 deg/s (cw, ccw)",
        16,
        "continuous",
        2,
        20.0,
        0.0,
        0.0,
    ),
    (
        "continuous, 4 turns at 45 deg/s",
        16,
        "continuous",
        4,
        45.0,
        0.0,
        0.0,
    ),
    (
        "4 steps, settle 0.5 s, dwell 1.5 s, yaw 60 deg/s",
        4,
        "steps",
        1,
        60.0,
        0.5,
        1.5,
    ),
    (
        "4 steps, settle 0.5 s, dwell 1.25 s, yaw 60 deg/s",
        4,
        "steps",
        1,
        60.0,
        0.5,
        1.25,
    ),
    (
        "16 steps, settle 0.5 s, dwell 1.25 s, yaw 60 deg/s",
        16,
        "steps",
        1,
        60.0,
        0.5,
        1.25,
    ),
    (
        "4 steps, settle 0.3 s, dwell 1.5 s",
        4,
        "steps",
        1,
        45.0,
        0.3,
        1.5,
    ),
    (
        "4 steps, settle 0.5 s, dwell 1.5 s, yaw 50 deg/s",
        4,
        "steps",
        1,
        50.0,
        0.5,
        1.5,
    ),
    (
        "4 steps, settle 0.4 s, dwell 1.4 s",
        4,
        "steps",
        1,
        45.0,
        0.4,
        1.4,
    ),
];

/// The continuous turn the side-by-side table flies (the daemon's default
/// for `mode = "continuous"`: 2 turns at 45 deg/s).
const CONTINUOUS: usize = 7;

fn variant_config(v: &Variant, airframe_text: &str) -> DaemonConfig {
    let (_, steps, mode, turns, rate, settle, dwell) = *v;
    let mut text = daemon_text(steps)
        .replace("yaw_rate_dps = 45.0", &format!("yaw_rate_dps = {rate:.1}"))
        .replace("settle_s = 1.0\n", &format!("settle_s = {settle:.2}\n"));
    text = text.replace(
        &format!("dwell_s = {}\n", dwell_for(steps)),
        &format!(
            "dwell_s = {:.2}\nmode = \"{mode}\"\nturns = {turns}\n",
            dwell.max(0.2)
        ),
    );
    DaemonConfig::from_text(
        Path::new("bench-variant.toml"),
        &text,
        Path::new("."),
        Some(airframe_text),
    )
    .unwrap_or_else(|e| panic!("variant config: {e}\n{text}"))
}

/// The continuous turn beside the 16-step one on the same points (every
/// airframe, light and moderate turbulence, 2 to 12 m/s), and the
/// trade-off of accuracy against flight time per point. Returns how many
/// points it flew.
fn continuous_and_tradeoff(zoo: &[Calibrated], cases: &[Case], stepped: &[Outcome]) -> usize {
    let same = |c: &Case| c.steps == 16 && c.turb >= 1 && (2.0..=12.0).contains(&c.speed);
    let picked: Vec<Case> = cases.iter().filter(|c| same(c)).copied().collect();
    let cont_cfgs: Vec<DaemonConfig> = zoo
        .iter()
        .map(|z| variant_config(&VARIANTS[CONTINUOUS], &z.text))
        .collect();
    let flown = |cfg: &DaemonConfig, c: &Case| -> Outcome {
        let z = &zoo[c.zoo];
        match fly(
            cfg,
            scenario(&z.base, c.speed, c.from, TURBULENCE[c.turb].1, c.seed),
        ) {
            Ok(f) => Outcome {
                case: *c,
                duration_s: f.record.duration_s,
                coverage: coverage(&f),
                evals: Ok(evaluate(&z.airframes(), &f)),
            },
            Err(why) => Outcome {
                case: *c,
                duration_s: f64::NAN,
                coverage: None,
                evals: Err(why),
            },
        }
    };
    let cont: Vec<Outcome> = run_parallel(&picked, |c| flown(&cont_cfgs[c.zoo], c));
    println!(
        "## Continuous rotation ({}) against the 16-step turn, on the same points: calibrated airframe, drag + tilt, 2 to 12 m/s",
        VARIANTS[CONTINUOUS].0
    );
    println!("Targets: continuous speed and direction RMSE within 1.1 x the 16-step turn's, in <= 25 s of flight per point.");
    println!("{}", header("airframe, turbulence, turn"));
    for (zi, z) in ZOO.iter().enumerate() {
        for (ti, (tname, _)) in TURBULENCE.iter().enumerate().skip(1) {
            let sel = |o: &&Outcome| o.case.zoo == zi && o.case.turb == ti && same(&o.case);
            let st = stats(stepped.iter().filter(sel), OWN);
            let ct = stats(cont.iter().filter(sel), OWN);
            let ok = ct.speed_rmse() <= 1.1 * st.speed_rmse()
                && ct.dir_rmse().unwrap_or(f64::NAN) <= 1.1 * st.dir_rmse().unwrap_or(f64::NAN)
                && ct.median_duration() <= 25.0
                && ct.failed == 0;
            println!("{}", st.row(&format!("{}, {tname}, 16 steps", z.name)));
            println!(
                "{}",
                ct.row(&format!(
                    "{}, {tname}, continuous {}",
                    z.name,
                    if ok { "PASS" } else { "FAIL" }
                ))
            );
        }
    }
    println!();
    // The trade-off: one airframe, light turbulence, every candidate turn.
    let zi = ZOO.iter().position(|z| z.name == "x500-ardupilot").unwrap_or(0);
    let light: Vec<Case> = picked
        .iter()
        .filter(|c| c.zoo == zi && c.turb == 1)
        .copied()
        .collect();
    let jobs: Vec<(usize, Case)> = (0..VARIANTS.len())
        .flat_map(|v| light.iter().map(move |c| (v, *c)))
        .collect();
    let cfgs: Vec<DaemonConfig> = VARIANTS
        .iter()
        .map(|v| variant_config(v, &zoo[zi].text))
        .collect();
    let out: Vec<(usize, Outcome)> = run_parallel(&jobs, |(v, c)| (*v, flown(&cfgs[*v], c)));
    println!(
        "## Accuracy against flight time per point: {}, calibrated, drag + tilt, light turbulence, 2 to 12 m/s, the same {} points for every turn",
        ZOO[zi].name,
        light.len()
    );
    println!("{}", header("turn"));
    for (vi, v) in VARIANTS.iter().enumerate() {
        let st = stats(out.iter().filter(|(k, _)| *k == vi).map(|(_, o)| o), OWN);
        println!("{}", st.row(v.0));
    }
    println!();
    cont.len() + out.len()
}

/// Link impairments the poor-link table flies: label, loss each way
/// (percent), mean burst length (s; 0: independent losses).
const LINKS: [(&str, f64, f64); 7] = [
    ("clean", 0.0, 0.0),
    ("10 % each way", 10.0, 0.0),
    ("30 % each way", 30.0, 0.0),
    ("50 % each way", 50.0, 0.0),
    ("10 % each way, 2 s bursts", 10.0, 2.0),
    ("30 % each way, 2 s bursts", 30.0, 2.0),
    ("50 % each way, 2 s bursts", 50.0, 2.0),
];

/// The poor-link and GNSS-heading tables' points: every third light-
/// turbulence 16-step case of airframe `zi` from 2 to 12 m/s.
fn x500_sample(cases: &[Case], zi: usize) -> Vec<Case> {
    cases
        .iter()
        .filter(|c| c.zoo == zi && c.turb == 1 && c.steps == 16 && (2.0..=12.0).contains(&c.speed))
        .step_by(3)
        .copied()
        .collect()
}

/// Points over a lossy link (the simulator's `[link]`): the two X500s
/// (ArduPilot and PX4 flavours), calibrated, light turbulence, every third
/// 16-step case from 2 to 12 m/s; per impairment the points that ended
/// ok, the reasons of the others, accuracy, time per point and the loss
/// the records report. Returns how many points it flew.
fn poor_link(zoo: &[Calibrated], cases: &[Case]) -> usize {
    println!(
        "## Poor links: 16-step points through the simulator's `[link]` (loss each way, independent or in bursts), calibrated airframe, light turbulence, 2 to 12 m/s"
    );
    println!(
        "| airframe, link | points | ok | aborted (why) | speed RMSE m/s | dir RMSE deg | median s/point | loss the records report | ACKs inferred per point |"
    );
    println!("|---|---:|---:|---|---:|---:|---:|---:|---:|");
    let mut flown_n = 0;
    for name in ["x500-ardupilot", "x500-px4"] {
        let Some(zi) = ZOO.iter().position(|z| z.name == name) else {
            continue;
        };
        let picked = x500_sample(cases, zi);
        let cfg = daemon_config(16, &zoo[zi].text);
        let jobs: Vec<(usize, Case)> = (0..LINKS.len())
            .flat_map(|l| picked.iter().map(move |c| (l, *c)))
            .collect();
        let out: Vec<(usize, Result<Flown, String>)> = run_parallel(&jobs, |(l, c)| {
            let mut s = scenario(&zoo[zi].base, c.speed, c.from, TURBULENCE[c.turb].1, c.seed);
            s.link.loss_up_pct = LINKS[*l].1;
            s.link.loss_down_pct = LINKS[*l].1;
            s.link.burst_s = LINKS[*l].2;
            (*l, fly(&cfg, s))
        });
        flown_n += out.len();
        for (li, (label, _, _)) in LINKS.iter().enumerate() {
            let mine: Vec<&Result<Flown, String>> =
                out.iter().filter(|(l, _)| *l == li).map(|(_, r)| r).collect();
            let ok: Vec<&Flown> = mine.iter().filter_map(|r| r.as_ref().ok()).collect();
            let mut why: Vec<(String, usize)> = Vec::new();
            for r in &mine {
                if let Err(w) = r {
                    // The reason without its figures, so that alike ones count together.
                    let key = w
                        .trim_start_matches("aborted: ")
                        .split('(')
                        .next()
                        .unwrap_or("")
                        .split_whitespace()
                        .map(|t| {
                            if t.chars().any(|c| c.is_ascii_digit()) {
                                "X"
                            } else {
                                t
                            }
                        })
                        .collect::<Vec<_>>()
                        .join(" ");
                    match why.iter_mut().find(|(k, _)| *k == key) {
                        Some(e) => e.1 += 1,
                        None => why.push((key, 1)),
                    }
                }
            }
            let rms = |e: Vec<f64>| (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt();
            let speed = rms(ok
                .iter()
                .map(|f| f.record.speed_mps.unwrap_or(f64::NAN) - f.truth.0)
                .collect());
            let dir = rms(ok
                .iter()
                .map(|f| angle_diff(f.record.from_deg.unwrap_or(f64::NAN), f.truth.1))
                .collect());
            let mut secs: Vec<f64> = ok.iter().map(|f| f.record.duration_s).collect();
            secs.sort_by(f64::total_cmp);
            let median = secs.get(secs.len() / 2).copied().unwrap_or(f64::NAN);
            let links: Vec<_> = ok.iter().filter_map(|f| f.record.link.as_ref()).collect();
            let n = links.len().max(1) as f64;
            let loss = links.iter().map(|l| l.loss_pct).sum::<f64>() / n;
            let acks = links.iter().map(|l| l.inferred_acks as f64).sum::<f64>() / n;
            let why = if why.is_empty() {
                "-".to_string()
            } else {
                why.iter()
                    .map(|(k, n)| format!("{n}: {k}"))
                    .collect::<Vec<_>>()
                    .join("; ")
            };
            println!(
                "| {name}, {label} | {} | {} | {why} | {speed:.3} | {dir:.2} | {median:.1} | {loss:.1} % | {acks:.1} |",
                mine.len(),
                ok.len()
            );
        }
    }
    println!();
    flown_n
}

/// The compass errors the GNSS-heading table flies, deg.
const COMPASS_ERRORS: [f64; 3] = [0.0, 5.0, 10.0];

/// The airframe text with `[direction] heading_source` set.
fn with_heading_source(text: &str, source: &str) -> String {
    let key = format!("heading_source = \"{source}\"\n");
    if text.contains("[direction]\n") {
        text.replacen("[direction]\n", &format!("[direction]\n{key}"), 1)
    } else {
        format!("{text}\n[direction]\n{key}")
    }
}

/// A dual-antenna GNSS heading against a compass that is off: the same
/// points with the direction from the autopilot's heading and from the
/// GNSS heading, with what the records say of the compass.
fn gnss_heading_table(zoo: &[Calibrated], cases: &[Case]) -> usize {
    println!(
        "## GNSS heading: 16-step points with a dual-antenna GNSS heading (1 m baseline, 0.4 deg per sample), the compass off by a constant error, calibrated airframe, light turbulence, 2 to 12 m/s"
    );
    println!(
        "| airframe, compass error | points | dir RMSE deg, autopilot heading | dir RMSE deg, GNSS heading | GNSS: within 1.96 from_se | compass error recorded deg (mean, sd) | compass_off flagged |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let mut flown_n = 0;
    for name in ["x500-ardupilot", "x500-px4"] {
        let Some(zi) = ZOO.iter().position(|z| z.name == name) else {
            continue;
        };
        let picked = x500_sample(cases, zi);
        let sources = ["autopilot", "gnss"];
        let cfgs: Vec<DaemonConfig> = sources
            .iter()
            .map(|src| daemon_config(16, &with_heading_source(&zoo[zi].text, src)))
            .collect();
        let mut jobs: Vec<(usize, usize, Case)> = Vec::new();
        for e in 0..COMPASS_ERRORS.len() {
            for k in 0..sources.len() {
                jobs.extend(picked.iter().map(|c| (e, k, *c)));
            }
        }
        let out: Vec<(usize, usize, Result<Flown, String>)> = run_parallel(&jobs, |(e, k, c)| {
            let mut s = scenario(&zoo[zi].base, c.speed, c.from, TURBULENCE[c.turb].1, c.seed);
            s.sensors.heading_error_deg = COMPASS_ERRORS[*e];
            s.sensors.gnss_heading = true;
            s.sensors.gnss_baseline_m = 1.0;
            (*e, *k, fly(&cfgs[*k], s))
        });
        flown_n += out.len();
        for (ei, err) in COMPASS_ERRORS.iter().enumerate() {
            let of = |k: usize| -> Vec<&Flown> {
                out.iter()
                    .filter(|(e, kk, _)| *e == ei && *kk == k)
                    .filter_map(|(_, _, r)| r.as_ref().ok())
                    .collect()
            };
            let dir_err = |f: &Flown| angle_diff(f.record.from_deg.unwrap_or(f64::NAN), f.truth.1);
            let rms = |v: &[&Flown]| {
                (v.iter().map(|f| dir_err(f).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
            };
            let (ap, gn) = (of(0), of(1));
            let inside = gn
                .iter()
                .filter(|f| dir_err(f).abs() <= 1.96 * f.record.from_se_deg.unwrap_or(0.0))
                .count();
            let compass: Vec<f64> = gn.iter().filter_map(|f| f.record.compass_error_deg).collect();
            let m = compass.iter().sum::<f64>() / compass.len().max(1) as f64;
            let sd = (compass.iter().map(|c| (c - m).powi(2)).sum::<f64>()
                / (compass.len().max(2) - 1) as f64)
                .sqrt();
            let flagged = gn.iter().filter(|f| f.record.compass_off).count();
            println!(
                "| {name}, {err:.0} deg | {} | {:.2} | {:.2} | {inside} of {} | {m:+.2} ({sd:.2}) | {flagged} of {} |",
                picked.len(),
                rms(&ap),
                rms(&gn),
                gn.len(),
                gn.len()
            );
        }
    }
    println!();
    flown_n
}

/// The calibrations on ArduCopter SITL's own turns (`recorded`): per frame
/// and number of calibration turns, each model's held-out speed RMSE, and
/// the selected model's coverage of its reported speed_se_mps.
fn recorded_tables() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rec = recorded::load(root).unwrap_or_else(|e| panic!("{e}"));
    let (af, _) = recorded::airframe(root).unwrap_or_else(|e| panic!("{e}"));
    let turns: Vec<&RefTurn> = rec.iter().map(|r| &r.turn).collect();
    println!(
        "## Calibration on recorded ArduPilot SITL turns (ArduCopter's own physics: {}, {} turns, {} of them in SIM_WIND_TURB 1, the rest steady; both quad frames, 1-12 m/s, 16 and 5 steps)",
        recorded::FIXTURE,
        rec.len(),
        rec.iter().filter(|r| r.turbulence_mps > 0.0).count()
    );
    println!(
        "Each row: {} calibration sets of N 16-step turns (2.5-12 m/s, drawn reproducibly) per frame; every other turn of that frame (16 and 5 steps, 1-12 m/s) estimated with the calibrated airframe. \
         Held-out speed RMSE m/s: mean over the sets (worst set); after the slash, the held-out 16-step turns flown as 4-step turns (every 4th step), mean over the sets. \"own scatter\": the held-out turns' own standard error without the calibration's term (RMS, mean over the sets).",
        recorded::SETS
    );
    let models = recorded::Model::all();
    println!(
        "| frame | N | own scatter | {} |",
        models.iter().map(|m| m.label()).collect::<Vec<_>>().join(" | ")
    );
    println!("|---|---:|---:|{}", "---:|".repeat(models.len()));
    let mut chosen_rows = Vec::new();
    let mut coverage_rows = Vec::new();
    for frame in ["+", "x"] {
        let (pool, heldout) = recorded::pools(&rec, frame);
        for (k, &n) in recorded::SIZES.iter().enumerate() {
            let sets = recorded::bench_sets(&pool, k);
            let fared: Vec<recorded::Fared> =
                run_parallel(&models, |&m| recorded::fare(&af, m, &turns, &sets, &heldout));
            let cells: Vec<String> = fared
                .iter()
                .map(|f| {
                    let worst = f.rmse.iter().copied().fold(0.0_f64, f64::max);
                    let failed = if f.failed > 0 {
                        format!(", {} failed", f.failed)
                    } else {
                        String::new()
                    };
                    format!(
                        "{:.3} ({worst:.3}{failed}) / {:.3}",
                        f.mean_rmse(),
                        f.mean_rmse4()
                    )
                })
                .collect();
            println!(
                "| {frame} | {n} | {:.3} | {} |",
                fared[0].mean_scatter(),
                cells.join(" | ")
            );
            let sel = &fared[0];
            chosen_rows.push(format!(
                "| {frame} | {n} | {} |",
                sel.chosen
                    .iter()
                    .map(|(l, c)| format!("{l} ({c})"))
                    .collect::<Vec<_>>()
                    .join("; ")
            ));
            // Against the plain model, set by set.
            let plain = models
                .iter()
                .position(|&m| m == recorded::Model::PLAIN)
                .unwrap_or(0);
            let p = &fared[plain];
            let worse = sel
                .rmse
                .iter()
                .zip(&p.rmse)
                .zip(&sel.scatter)
                .filter(|((s, p), sc)| **s - **p > **sc)
                .count();
            coverage_rows.push(format!(
                "| {frame} | {n} | {} | {:.0} % | {:.0} % | {worse} of {} |",
                sel.errors.len(),
                100.0 * sel.coverage(1.0),
                100.0 * sel.coverage(2.0),
                sel.rmse.len()
            ));
        }
    }
    println!();
    println!("Models chosen by the selection (how many of the sets):");
    println!("| frame | N | chosen |");
    println!("|---|---:|---|");
    for r in &chosen_rows {
        println!("{r}");
    }
    println!();
    println!("The selected model's reported speed_se_mps against its held-out errors (coverage), and the sets where it is worse than quadratic + linear by more than the held-out turns' own scatter:");
    println!("| frame | N | held-out estimates | within 1 se | within 2 se | sets worse than plain by more than the scatter |");
    println!("|---|---:|---:|---:|---:|---:|");
    for r in &coverage_rows {
        println!("{r}");
    }
    println!();
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--recorded-only") {
        recorded_tables();
        return;
    }
    let quick = args.iter().any(|a| a == "--quick");
    let write_dir = args
        .iter()
        .position(|a| a == "--write-airframes")
        .and_then(|i| args.get(i + 1).cloned());
    let value = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1));
    SELF_CAL_ARGS
        .set(SelfCalArgs {
            set: flag(
                &args,
                "--self-cal-set K",
                "a pattern set, 0 or more",
                |_: &usize| true,
            )
            .unwrap_or(0),
            passes: flag(
                &args,
                "--passes P",
                "a 16-step turn's passes round its headings: 1, 2, 4 or 8",
                |p: &usize| windhover::manoeuvre::passes_fit(*p, 16),
            ),
            held: args.iter().any(|a| a == "--held"),
            turbulence: flag(
                &args,
                "--pattern-turbulence SD",
                "the pattern's turbulence sigma, 0 m/s or more",
                |v: &f64| v.is_finite() && *v >= 0.0,
            ),
            refit: value("--refit").cloned(),
            speeds: value("--speeds").cloned(),
            calibration: value("--calibration").cloned(),
        })
        .unwrap_or_else(|_| panic!("arguments parsed twice"));
    let wall = Instant::now();
    let seeds: u64 = if quick { 1 } else { 3 };
    let step = if quick { 90.0 } else { 45.0 };
    let directions: Vec<f64> = (0..(360.0 / step) as u32)
        .map(|k| DIRECTION_OFFSET_DEG + step * f64::from(k))
        .collect();
    println!(
        "# windhover accuracy bench: `cargo bench --bench accuracy{}`",
        match (quick, self_cal_args().passes) {
            (false, None) => String::new(),
            (true, None) => " -- --quick".to_owned(),
            (false, Some(p)) => format!(" -- --passes {p}"),
            (true, Some(p)) => format!(" -- --quick --passes {p}"),
        }
    );
    println!(
        "Daemon core + simulator in memory on simulated time (deterministic). Manoeuvre: yaw_rate 45 deg/s, \
         settle 1.0 s, dwell 1.5 s (4 s for 5 steps), tolerance 2 deg; [safety] max_tilt_deg = 40."
    );
    println!(
        "Turbulence (Dryden, horizontal sd): none = 0, light = 0.3 m/s, moderate = 0.8 m/s. \
         Directions: {} deg. Seeds per cell: {seeds}. Airframes: sitl/scenarios/zoo/, every aerodynamic effect on.",
        directions
            .iter()
            .map(|d| format!("{d:.0}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!();

    // 1. Calibration flights, per airframe.
    let zoo: Vec<Calibrated> = ZOO.iter().map(calibrate_zoo).collect();
    println!(
        "## Calibration: `windhover::calibrate::select` (the model chosen by leave-one-turn-out cross-validation, what `windhover calibrate` runs), and `calibrate_spec` with the default orders and the tilt term held at -1 and at 0, on 16 separate 16-step turns per airframe, light turbulence"
    );
    println!(
        "turns (m/s from deg, seed): {}",
        CALIBRATION
            .iter()
            .map(|(s, f, seed)| format!("{s}/{f:.0}/{seed}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("| airframe | model | orders | cd_area_m2 | linear_coeff | tilt_coeff | harmonics (order: cos, sin) | fit RMS m/s | leave-one-out RMS m/s |");
    println!("|---|---|---|---:|---:|---:|---|---:|---:|");
    for (z, c) in ZOO.iter().zip(&zoo) {
        let g = c.uncal.drag.as_ref().expect("the guess has drag");
        println!(
            "| {} | uncalibrated guess | - | {:.4} | {:.3} | 0 | - | - | - |",
            z.name, g.cd_area_m2, g.linear_coeff
        );
        let chosen = format!(
            "selected: {}",
            c.selection.scores[c.selection.chosen].spec.label()
        );
        for (label, fit) in [
            (chosen.as_str(), &c.fit),
            ("cross-flow tilt held (-1)", &c.fit_cross),
            ("quadratic + linear", &c.fit_plain),
        ] {
            let orders: Vec<u32> = fit.drag.harmonics.iter().map(|h| h.order).collect();
            let d = &fit.drag;
            println!(
                "| {} | {label} | {:?} | {:.5} | {:.4} | {:+.3} | {} | {:.3} | {:.3} |",
                z.name,
                orders,
                d.cd_area_m2,
                d.linear_coeff,
                d.tilt_coeff,
                d.harmonics
                    .iter()
                    .map(|h| format!("{}: {:+.3}, {:+.3}", h.order, h.cos, h.sin))
                    .collect::<Vec<_>>()
                    .join("; "),
                speed_rms(&fit.residuals),
                speed_rms(&fit.leave_one_out),
            );
        }
        if let Some(dir) = &write_dir {
            let path = Path::new(dir).join(format!("{}.toml", z.name));
            let text = format!(
                "# Calibrated by `cargo bench --bench accuracy -- --write-airframes {dir}`:\n\
                 # windhover::calibrate::select (what `windhover calibrate` runs), orders {:?},\n\
                 # on 16 separate 16-step turns in the simulator (sitl/scenarios/zoo/{}.toml,\n\
                 # light turbulence), the mean true wind over each turn as the reference.\n\
                 # Speed RMS {:.3} m/s on the fit, {:.3} m/s leave-one-out.\n{}",
                c.orders,
                z.name,
                speed_rms(&c.fit.residuals),
                speed_rms(&c.fit.leave_one_out),
                c.text
            );
            std::fs::write(&path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
    if let Some(dir) = value("--write-side-force") {
        for (z, c) in ZOO.iter().zip(&zoo) {
            let path = Path::new(dir).join(format!("{}.toml", z.name));
            let command = format!("cargo bench --bench accuracy -- --write-side-force {dir}");
            std::fs::write(&path, with_side_force(z, c, &command))
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
    println!();
    recorded_tables();

    // 2. The matrix.
    let mut cases = Vec::new();
    for zi in 0..ZOO.len() {
        for (turb, _) in TURBULENCE.iter().enumerate() {
            for &steps in &STEP_COUNTS {
                for &speed in &WINDS {
                    for &from in &directions {
                        for _ in 0..seeds {
                            // A seed of its own for every point (turbulence and sensor noise).
                            let seed = 10_000 + cases.len() as u64;
                            cases.push(Case {
                                zoo: zi,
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
    }
    let cfgs: Vec<Vec<DaemonConfig>> = zoo
        .iter()
        .map(|c| STEP_COUNTS.iter().map(|&n| daemon_config(n, &c.text)).collect())
        .collect();
    let cfg_for = |c: &Case| {
        let k = STEP_COUNTS
            .iter()
            .position(|&n| n == c.steps)
            .expect("a matrix step count");
        &cfgs[c.zoo][k]
    };
    let fly_case = |c: &Case| {
        let z = &zoo[c.zoo];
        fly(
            cfg_for(c),
            scenario(&z.base, c.speed, c.from, TURBULENCE[c.turb].1, c.seed),
        )
    };
    let outcomes: Vec<Outcome> = run_parallel(&cases, |c| {
        let z = &zoo[c.zoo];
        match fly_case(c) {
            Ok(f) => {
                let evals = evaluate(&z.airframes(), &f);
                // The daemon's own answer is drag + tilt on the same samples.
                if let (Some(s), Some(e)) = (f.record.speed_mps, evals[OWN]) {
                    let own = e.speed_err + f.truth.0;
                    assert!(
                        (s - own).abs() < 1e-9,
                        "re-estimate {own} differs from the daemon's {s}"
                    );
                }
                Outcome {
                    case: *c,
                    duration_s: f.record.duration_s,
                    coverage: coverage(&f),
                    evals: Ok(evals),
                }
            }
            Err(why) => Outcome {
                case: *c,
                duration_s: f64::NAN,
                coverage: None,
                evals: Err(why),
            },
        }
    });
    // Determinism: the first case flown again gives the same numbers to the bit.
    let bits = |evals: &[Option<Eval>]| {
        evals
            .iter()
            .map(|e| e.map(|e| e.speed_err.to_bits()))
            .collect::<Vec<_>>()
    };
    let again = fly_case(&cases[0]).map(|f| bits(&evaluate(&zoo[0].airframes(), &f)));
    let first = outcomes[0].evals.as_ref().map(|v| bits(v));
    assert_eq!(again.ok(), first.ok(), "the same seed flew a different point");
    let flown_s: f64 = outcomes
        .iter()
        .filter(|o| o.evals.is_ok())
        .map(|o| o.duration_s)
        .sum();

    let cell = |zi: usize, steps: usize, turb: usize| {
        outcomes.iter().filter(move |o| {
            o.case.zoo == zi
                && o.case.steps == steps
                && o.case.turb == turb
                && (2.0..=12.0).contains(&o.case.speed)
        })
    };
    let verdict = |ok: bool| if ok { "PASS" } else { "FAIL" };

    // Targets.
    println!("## Targets: calibrated airframe, drag + tilt, 2 to 12 m/s, light turbulence (0.3 m/s)");
    println!("| airframe | 16-step speed RMSE (<= 0.20) | 16-step dir RMSE (<= 3 deg) | 4-step speed (<= 1.5 x 16) | 4-step dir (<= 1.5 x 16) | 5-step speed / dir (x of 16) | 16-step time median / max s | 4-step median s |");
    println!("|---|---|---|---|---|---|---|---|");
    for (zi, z) in ZOO.iter().enumerate() {
        let t16 = stats(cell(zi, 16, 1), OWN);
        let t4 = stats(cell(zi, 4, 1), OWN);
        let t5 = stats(cell(zi, 5, 1), OWN);
        let (s16, d16) = (t16.speed_rmse(), t16.dir_rmse().unwrap_or(f64::NAN));
        let (s4, d4) = (t4.speed_rmse(), t4.dir_rmse().unwrap_or(f64::NAN));
        let (s5, d5) = (t5.speed_rmse(), t5.dir_rmse().unwrap_or(f64::NAN));
        let max16 = cell(zi, 16, 1)
            .filter(|o| o.evals.is_ok())
            .map(|o| o.duration_s)
            .fold(0.0, f64::max);
        println!(
            "| {} | {s16:.3} {} | {d16:.2} {} | {s4:.3} (x {:.2}) {} | {d4:.2} (x {:.2}) {} | x {:.2} / x {:.2} | {:.1} / {max16:.1} | {:.1} |",
            z.name,
            verdict(s16 <= 0.20 && t16.failed == 0),
            verdict(d16 <= 3.0),
            s4 / s16,
            verdict(s4 <= 1.5 * s16 && t4.failed == 0),
            d4 / d16,
            verdict(d4 <= 1.5 * d16),
            s5 / s16,
            d5 / d16,
            t16.median_duration(),
            t4.median_duration(),
        );
    }
    println!();

    // Uncalibrated guess and calibrated airframe, side by side.
    println!("## Uncalibrated guess vs calibrated airframe: drag + tilt, 2 to 12 m/s, by turbulence");
    println!("{}", header("airframe, steps, turbulence, airframe file"));
    for (zi, z) in ZOO.iter().enumerate() {
        for &steps in &STEP_COUNTS {
            for (ti, (tname, _)) in TURBULENCE.iter().enumerate() {
                for (label, k) in [
                    ("uncalibrated guess", UNCAL + OWN),
                    ("calibrated", OWN),
                    ("calibrated, quadratic + linear", PLAIN + OWN),
                    ("calibrated, cross-flow tilt held (-1)", CROSS + OWN),
                ] {
                    println!(
                        "{}",
                        stats(cell(zi, steps, ti), k).row(&format!("{}, {steps}, {tname}, {label}", z.name))
                    );
                }
            }
        }
    }
    println!();

    // Self-calibration.
    let a = self_cal_args();
    println!(
        "## Self-calibration: each flight one pattern (168 s, up to 180 s sped up: 3 axes out and back at {} m/s, sped up by the first hover's wind where the limits allow (`[calibration] adapt_speeds`), {}, flown by the daemon as `windhover self-calibrate` flies it) in a wind it does not know, {} turbulence{}",
        a.speeds.as_deref().unwrap_or("2.5, 5"),
        if a.held {
            "the nose held at twice the leg's direction plus 270 deg, 135 deg on at the second speed"
        } else {
            "the nose turning one full turn in each leg's averaged part"
        },
        a.turbulence.map_or("light".to_string(), |t| format!("{t} m/s")),
        a.refit.as_ref().map_or(String::new(), |r| format!("; refitted: {r}")),
    );
    if let Some(c) = &a.calibration {
        println!("[calibration] also: {c}");
    }
    println!("| airframe | wind flown | legs m/s | legs' gust sd m/s | peak tilt deg | farthest m | wind found (speed +- se, the drag free) | compass bias found (true - reported) | cd_area_m2 +- se | linear_coeff +- se | segment leave-one-out m/s |");
    println!("|---|---|---|---:|---:|---:|---|---|---|---|---:|");
    for (z, c) in ZOO.iter().zip(&zoo) {
        for f in &c.selfcal {
            let ((ts, tf), tilt, far) = (f.truth, f.peak_tilt_deg, f.farthest_m);
            let legs = windhover::pattern::speeds_text(&f.legs_mps);
            let gust = f.gust_sd_mps;
            let sc = match &f.fit {
                Ok((_, sc)) => sc,
                Err(why) => {
                    println!(
                        "| {} | {ts:.2} m/s from {tf:.0} | {legs} | {gust:.2} | {tilt:.1} | {far:.0} | refused: {why} | - | - | - | - |",
                        z.name
                    );
                    continue;
                }
            };
            println!(
                "| {} | {ts:.2} m/s from {tf:.0} | {legs} | {gust:.2} | {tilt:.1} | {far:.0} | {:.2} +- {:.2} m/s from {:.0} | {} | {:.4} +- {:.4} | {:.3} +- {:.3} | {:.3} |",
                z.name,
                sc.wind_speed_mps,
                sc.wind_speed_se_mps,
                sc.wind_from_deg,
                sc.heading_bias_deg.map_or("-".into(), |b| format!("{:+.1} +- {:.1} deg", b.value, b.se)),
                sc.cd_area.value,
                sc.cd_area.se,
                sc.linear.value,
                sc.linear.se,
                windhover::selfcal::rms(&sc.leave_one_out),
            );
        }
    }
    println!();
    println!("## Self-calibrated against anemometer-calibrated, on the same points: drag + tilt, 2 to 12 m/s, light turbulence");
    println!("Targets (16 steps): speed RMSE <= 0.25 m/s and <= 1.3 x the anemometer-calibrated airframe's; direction RMSE <= 3 deg.");
    println!("{}", header("airframe, steps, airframe"));
    for (zi, z) in ZOO.iter().enumerate() {
        for &steps in &STEP_COUNTS {
            let anemometer = stats(cell(zi, steps, 1), OWN);
            let mut rows: Vec<(String, usize)> = vec![("uncalibrated guess".into(), UNCAL + OWN)];
            let c = &zoo[zi];
            for (k, (speed, from, _)) in SELF_CAL.iter().enumerate() {
                let label = format!("self-calibrated in {speed:.0} m/s from {from:.0}");
                if let Err(why) = &c.selfcal[k].fit {
                    println!(
                        "| {}, {steps}, {label}: refused ({why}) | - | - | - | - | - | - | - | - | - |",
                        z.name
                    );
                    continue;
                }
                rows.push((label, SELF + k * COMBOS.len() + OWN));
            }
            if c.ekf.is_some() {
                rows.push((
                    "EKF form (BCOEF_X/_Y, MCOEF) of the 6 m/s self-calibration".into(),
                    EKF + OWN,
                ));
            }
            rows.push(("anemometer-calibrated".into(), OWN));
            for (label, k) in rows {
                let st = stats(cell(zi, steps, 1), k);
                let mark = if steps == 16 && label.starts_with("self") {
                    let ok = st.speed_rmse() <= 0.25
                        && st.speed_rmse() <= 1.3 * anemometer.speed_rmse()
                        && st.dir_rmse().unwrap_or(f64::NAN) <= 3.0;
                    if ok {
                        " PASS"
                    } else {
                        " FAIL"
                    }
                } else {
                    ""
                };
                println!("{}", st.row(&format!("{}, {steps}, {label}{mark}", z.name)));
            }
        }
    }
    println!();

    // The self-calibrations in one table: per wind, the mean speed RMSE of
    // its flights (and their range); over all of them, how many meet the
    // targets.
    let per_wind = SELF_CAL.len() / SELF_CAL_WINDS.len();
    println!(
        "## Self-calibration in sum: {} patterns per airframe ({per_wind} per wind, each its own direction and turbulence seed), then the same 120 16-step points, light turbulence",
        SELF_CAL.len()
    );
    println!("Speed RMSE m/s per wind: mean of its flights (smallest-largest). Targets: speed RMSE <= 0.25 m/s and <= 1.3 x the anemometer-calibrated airframe's; direction RMSE <= 3 deg.");
    println!("| airframe | guess | {} | all: mean | EKF form of the first 6 m/s | anemometer | <= 0.25 | <= 0.25 and <= 1.3 x anemometer | direction RMSE deg (anemometer) | refused | peak tilt deg per wind (largest of its flights) |", SELF_CAL_WINDS.iter().map(|w| format!("self in {w:.0} m/s")).collect::<Vec<_>>().join(" | "));
    println!(
        "|---|---:|{}---:|---:|---:|---:|---:|---|---:|---|",
        "---:|".repeat(SELF_CAL_WINDS.len())
    );
    for (zi, z) in ZOO.iter().enumerate() {
        let anemometer = stats(cell(zi, 16, 1), OWN);
        let guess = stats(cell(zi, 16, 1), UNCAL + OWN).speed_rmse();
        let ekf = zoo[zi].ekf.as_ref().map_or("-".into(), |_| {
            format!("{:.3}", stats(cell(zi, 16, 1), EKF + OWN).speed_rmse())
        });
        let mut cells = Vec::new();
        let mut tilts = Vec::new();
        let (mut all, mut ok25, mut ok_both, mut dirs, mut refused) = (Vec::new(), 0, 0, Vec::new(), 0);
        for &w in &SELF_CAL_WINDS {
            let mut rm = Vec::new();
            let mut tilt: f64 = 0.0;
            for (k, _) in SELF_CAL.iter().enumerate().filter(|(_, c)| c.0 == w) {
                tilt = tilt.max(zoo[zi].selfcal[k].peak_tilt_deg);
                if zoo[zi].selfcal[k].fit.is_err() {
                    refused += 1;
                    continue;
                }
                let st = stats(cell(zi, 16, 1), SELF + k * COMBOS.len() + OWN);
                let r = st.speed_rmse();
                ok25 += usize::from(r <= 0.25);
                ok_both += usize::from(r <= 0.25 && r <= 1.3 * anemometer.speed_rmse());
                dirs.extend(st.dir_rmse());
                rm.push(r);
            }
            all.extend(&rm);
            tilts.push(format!("{tilt:.1}"));
            cells.push(if rm.is_empty() {
                "-".to_string()
            } else {
                let lo = rm.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = rm.iter().copied().fold(0.0, f64::max);
                format!(
                    "{:.3} ({lo:.3}-{hi:.3})",
                    rm.iter().sum::<f64>() / rm.len() as f64
                )
            });
        }
        let dir_range = if dirs.is_empty() {
            "-".to_string()
        } else {
            format!(
                "{:.2}-{:.2} ({:.2})",
                dirs.iter().copied().fold(f64::INFINITY, f64::min),
                dirs.iter().copied().fold(0.0, f64::max),
                anemometer.dir_rmse().unwrap_or(f64::NAN)
            )
        };
        println!(
            "| {} | {guess:.3} | {} | {:.3} | {ekf} | {:.3} | {ok25} of {n} | {ok_both} of {n} | {dir_range} | {refused} | {} |",
            z.name,
            cells.join(" | "),
            all.iter().sum::<f64>() / all.len().max(1) as f64,
            anemometer.speed_rmse(),
            tilts.join(" / "),
            n = all.len(),
        );
    }
    println!();

    // Bias against wind speed: model error shows here.
    println!("## Speed bias (mean error, m/s) by wind speed: drag + tilt, 16 steps, light turbulence");
    println!(
        "| airframe, airframe file | {} |",
        WINDS
            .iter()
            .map(|w| format!("{w:.0} m/s"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|{}", "---:|".repeat(WINDS.len()));
    for (zi, z) in ZOO.iter().enumerate() {
        for (label, k) in [
            ("uncalibrated guess", UNCAL + OWN),
            ("calibrated (selected)", OWN),
            ("quadratic + linear", PLAIN + OWN),
            ("cross-flow tilt held (-1)", CROSS + OWN),
        ] {
            let cols: Vec<String> = WINDS
                .iter()
                .map(|&w| {
                    let s = stats(
                        outcomes.iter().filter(|o| {
                            o.case.zoo == zi && o.case.steps == 16 && o.case.turb == 1 && o.case.speed == w
                        }),
                        k,
                    );
                    format!("{:+.3}", s.speed_sum / s.speed_n.max(1) as f64)
                })
                .collect();
            println!("| {}, {label} | {} |", z.name, cols.join(" | "));
        }
    }
    println!();

    // Honest uncertainty.
    println!("## Reported uncertainty against the error: share of points whose error is within 1 and 2 reported standard errors");
    println!("Calibrated airframe, the daemon's own answer, 2 to 12 m/s, all turbulence levels. Honest: about 68 % / 95 % for speed and direction; for the wind vector against WIND_COV horiz_accuracy (sqrt(var_horiz), a 2-D error) 63 % / 98 %.");
    println!("| airframe | steps | points | speed within 1 / 2 speed_se | direction within 1 / 2 from_se | vector within 1 / 2 horiz_accuracy |");
    println!("|---|---:|---:|---|---|---|");
    for (zi, z) in ZOO.iter().enumerate() {
        for &steps in &STEP_COUNTS {
            let cov: Vec<Coverage> = outcomes
                .iter()
                .filter(|o| o.case.zoo == zi && o.case.steps == steps && (2.0..=12.0).contains(&o.case.speed))
                .filter_map(|o| o.coverage)
                .collect();
            let share = |xs: &[f64], k: f64| {
                100.0 * xs.iter().filter(|x| **x <= k).count() as f64 / xs.len().max(1) as f64
            };
            let sp: Vec<f64> = cov.iter().map(|c| c.speed).collect();
            let di: Vec<f64> = cov.iter().filter_map(|c| c.dir).collect();
            let ho: Vec<f64> = cov.iter().map(|c| c.horiz).collect();
            println!(
                "| {} | {steps} | {} | {:.0} % / {:.0} % | {:.0} % / {:.0} % | {:.0} % / {:.0} % |",
                z.name,
                cov.len(),
                share(&sp, 1.0),
                share(&sp, 2.0),
                share(&di, 1.0),
                share(&di, 2.0),
                share(&ho, 1.0),
                share(&ho, 2.0),
            );
        }
    }
    println!();

    // All combinations, calibrated airframe.
    println!("## All estimator combinations (calibrated airframe), 2 to 12 m/s, by airframe, step count and turbulence");
    println!("{}", header("airframe, steps, turbulence, estimator"));
    for (zi, z) in ZOO.iter().enumerate() {
        for &steps in &STEP_COUNTS {
            for (ti, (tname, _)) in TURBULENCE.iter().enumerate() {
                for (ci, c) in COMBOS.iter().enumerate() {
                    println!(
                        "{}",
                        stats(cell(zi, steps, ti), ci).row(&format!(
                            "{}, {steps}, {tname}, {}",
                            z.name,
                            c.name()
                        ))
                    );
                }
            }
        }
    }
    println!();

    // By wind speed, the daemon's answer.
    for (zi, z) in ZOO.iter().enumerate() {
        println!("## {}: drag + tilt (calibrated) by wind speed", z.name);
        println!("{}", header("steps, turbulence, wind m/s"));
        for &steps in &STEP_COUNTS {
            for (ti, (tname, _)) in TURBULENCE.iter().enumerate() {
                for &w in &WINDS {
                    let s = stats(
                        outcomes.iter().filter(|o| {
                            o.case.zoo == zi
                                && o.case.steps == steps
                                && o.case.turb == ti
                                && o.case.speed == w
                        }),
                        OWN,
                    );
                    println!("{}", s.row(&format!("{steps}, {tname}, {w:.0}")));
                }
            }
        }
        println!();
    }

    // Continuous rotation against the stepped turn, on the same points.
    let tradeoff_outcomes = continuous_and_tradeoff(&zoo, &cases, &outcomes);
    let lossy_points = poor_link(&zoo, &cases);
    let gnss_points = gnss_heading_table(&zoo, &cases);

    let fallbacks: usize = (0..COMBOS.len())
        .map(|ci| stats(outcomes.iter(), ci).fallbacks)
        .sum();
    // Points not flown to the end, grouped by cell, with the first reason as an example.
    let mut failures: Vec<(String, usize, usize, String)> = Vec::new();
    for o in &outcomes {
        let key = format!(
            "{}, {} m/s, {} steps, turbulence {}",
            ZOO[o.case.zoo].name, o.case.speed, o.case.steps, TURBULENCE[o.case.turb].0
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
    println!("- the calibrated drag + tilt numbers are the daemon's own answers (checked equal to the re-estimate on every point).");
    println!("- direction fallbacks to tilt (no usable power data), calibrated airframe: {fallbacks}");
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
        outcomes.len() + tradeoff_outcomes + lossy_points + gnss_points,
        flown_s,
        wall.elapsed().as_secs_f64()
    );
}
