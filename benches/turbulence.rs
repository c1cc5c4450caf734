//! The turbulence bench: `cargo bench --bench turbulence` (add `-- --quick`
//! for one wind, one length scale and one sigma per airframe, and
//! `--points` for every point's figures as CSV before the tables;
//! `--dump AIRFRAME,TURN,SIGMA,LENGTH,WIND,SEED` flies one point and prints
//! its wind series beside the truth's, with the true updraft, the rotors'
//! summed thrust and mean speed, the tilt and the ground velocity; `--vertical
//! SHARE` makes the vertical sigma that share of the horizontal, where
//! isotropy is the default; `--turns N` flies the continuous points with
//! N turns, six without it; `--dwell S` the stepped points with S s at
//! each step, the daemon's default without it; `--passes P` the stepped
//! points in P passes, one (the paper's order) without it; `--accel-noise
//! SD` gives the accelerometers SD m/s^2 of white noise, the zoo's 0.15
//! without it).
//!
//! Each point is flown by the daemon's core against the simulator in a von
//! Kármán field (the simulator's own model: it shares nothing with the
//! estimator), over sigma 0.3-2.0 m/s, length scales 30-300 m, mean winds
//! 2-12 m/s, every zoo airframe with its calibration from
//! `config/airframes/`, stepped and continuous turns. The point's
//! horizontal TKE is judged against the variances the vehicle met over the
//! point's window (the simulator's true wind at the vehicle), its EDR
//! against the field's (from the spectrum's parameters); the reported
//! standard errors against those errors. A table regresses each series'
//! along-wind error on the true updraft at the vehicle; a last one flies
//! the same points with no turbulence at all: what each reads there is its
//! floor.

use std::path::Path;
use std::time::Instant;

use windhover::config::DaemonConfig;
use windhover::daemon::{Core, RunMode};
use windhover::point::Record;
use windhover_sitl::scenario::TurbulenceModel;
use windhover_sitl::{realised_turbulence, Scenario, Sim, TruthState};

#[path = "common/args.rs"]
mod args;
use args::flag;
#[path = "common/zoo.rs"]
mod zoo;
use zoo::{run_parallel, ZOO};

const SIGMAS: [f64; 3] = [0.3, 1.0, 2.0];
const LENGTHS: [f64; 3] = [30.0, 100.0, 300.0];
const WINDS: [f64; 3] = [2.0, 6.0, 12.0];
const TURNS: [&str; 2] = ["steps", "continuous"];
const POINT_LIMIT_S: f64 = 400.0;

/// How many turns a continuous point flies unless `--turns` says: six
/// (about 54 s at 45 deg/s, a little longer than the 16 steps' 43 s),
/// the configuration for turbulence (`docs/src/validation.md`); the
/// daemon's default of two serves the mean wind.
const CONTINUOUS_TURNS: usize = 6;

fn daemon_text(turn: &str, turns: usize, dwell_s: Option<f64>, passes: usize) -> String {
    let continuous = if turn == "continuous" {
        format!("mode = \"continuous\"\nturns = {turns}\n")
    } else {
        dwell_s.map_or(String::new(), |d| format!("dwell_s = {d}\n")) + &format!("passes = {passes}\n")
    };
    format!(
        r#"
[link]
address = "udpout:127.0.0.1:14550"
[airframe]
file = "airframe.toml"
[manoeuvre]
steps = 16
yaw_rate_dps = 45.0
step_timeout_s = 15.0
{continuous}
[control]
take_control = true
allow_unsigned_take_control = true
[output]
results = "/nonexistent/never-written.jsonl"
[safety]
min_alt_m = 5.0
max_alt_m = 120.0
max_tilt_deg = 40.0
max_drift_m = 12.0
abort_drift_m = 24.0
"#
    )
}

#[derive(Clone)]
struct Case {
    zoo: usize,
    turn: &'static str,
    sigma: f64,
    length: f64,
    wind: f64,
    seed: u64,
    /// The vertical sigma as a share of the horizontal (1: isotropic).
    vertical: f64,
    /// A continuous point's turns.
    turns: usize,
    /// A stepped point's dwell at each step, s (the daemon's default
    /// without it).
    dwell_s: Option<f64>,
    /// A stepped point's passes round the compass.
    passes: usize,
    /// The accelerometers' white noise, m/s^2 per axis (the zoo
    /// scenario's without it).
    accel_noise: Option<f64>,
}

/// What one point gave, against its truth.
struct Outcome {
    case: Case,
    /// (estimated horizontal TKE, its SE, realised horizontal TKE).
    tke: Option<(f64, f64, f64)>,
    /// (estimated along- and cross-wind variances, the realised ones,
    /// the heading-locked part taken out and the turbulence's share put
    /// back, the noise taken out), (m/s)^2.
    parts: Option<[f64; 7]>,
    /// (estimated EDR, its SE factor, the field's EDR).
    edr: Option<(f64, Option<f64>, f64)>,
    /// Why the point gave no EDR, or did not end.
    note: Option<String>,
    failed: bool,
    /// What the series' along-wind error goes with (`gust_regression`).
    gust: Option<Gust>,
    /// How long the point took, s.
    duration_s: Option<f64>,
}

/// The along-wind error of a point's series (estimate less truth, along
/// the mean wind), in one-second means, regressed on the true vertical
/// wind at the vehicle (up positive): its slope (m/s per m/s), their
/// correlation, and the correlation of the true vertical wind with the
/// rotors' mean speed (what on board would see it).
#[derive(Clone, Copy)]
struct Gust {
    slope: f64,
    corr: f64,
    rpm_corr: f64,
}

/// The simulator's state at each wind sample: the last one at or before
/// it (the truth runs at the physics step, in time order).
fn truth_at<'a>(wind: &[windhover::turbulence::WindAt], truth: &'a [TruthState]) -> Vec<&'a TruthState> {
    let mut j = 0;
    wind.iter()
        .filter_map(|w| {
            while j + 1 < truth.len() && truth[j + 1].t_s <= w.t_s {
                j += 1;
            }
            truth.get(j)
        })
        .collect()
}

/// One-second means of the series' along-wind error, the true updraft and
/// the rotors' mean speed, and their regression.
fn gust_regression(wind: &[windhover::turbulence::WindAt], truth: &[TruthState]) -> Option<Gust> {
    let mut rows: Vec<[f64; 5]> = Vec::with_capacity(wind.len());
    for (w, tr) in wind.iter().zip(truth_at(wind, truth)) {
        let rpm = tr.motor_rpm.iter().sum::<f64>() / tr.motor_rpm.len().max(1) as f64;
        rows.push([
            w.t_s,
            w.north_mps - tr.wind_n_mps,
            w.east_mps - tr.wind_e_mps,
            -tr.wind_d_mps,
            rpm,
        ]);
    }
    // The mean wind's direction, where the air goes, from the truth.
    let n = truth.len().max(1) as f64;
    let (mn, me) = truth.iter().fold((0.0, 0.0), |(a, b), t| {
        (a + t.wind_n_mps / n, b + t.wind_e_mps / n)
    });
    let speed = mn.hypot(me);
    if speed <= 0.0 || rows.len() < 50 {
        return None;
    }
    let (un, ue) = (mn / speed, me / speed);
    let span = rows[rows.len() - 1][0] - rows[0][0];
    let per = ((rows.len() - 1) as f64 / span).round().max(1.0) as usize;
    let means: Vec<[f64; 3]> = rows
        .chunks_exact(per)
        .map(|c| {
            let k = c.len() as f64;
            c.iter().fold([0.0; 3], |m, r| {
                [
                    m[0] + (r[1] * un + r[2] * ue) / k,
                    m[1] + r[3] / k,
                    m[2] + r[4] / k,
                ]
            })
        })
        .collect();
    let centred = |i: usize| -> Vec<f64> {
        let m = means.iter().map(|r| r[i]).sum::<f64>() / means.len() as f64;
        means.iter().map(|r| r[i] - m).collect()
    };
    let (e, w, r) = (centred(0), centred(1), centred(2));
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let (ww, ee, rr) = (dot(&w, &w), dot(&e, &e), dot(&r, &r));
    (ww > 0.0 && ee > 0.0 && rr > 0.0).then(|| Gust {
        slope: dot(&e, &w) / ww,
        corr: dot(&e, &w) / (ee * ww).sqrt(),
        rpm_corr: dot(&r, &w) / (rr * ww).sqrt(),
    })
}

fn fly(c: &Case) -> Outcome {
    fly_with(c, false)
}

/// Fly one case; with `dump`, print its wind series beside the truth.
fn fly_with(c: &Case, dump: bool) -> Outcome {
    let z = &ZOO[c.zoo];
    let cfg = DaemonConfig::from_text(
        Path::new("bench-config.toml"),
        &daemon_text(c.turn, c.turns, c.dwell_s, c.passes),
        Path::new("."),
        Some(z.calibrated),
    )
    .unwrap_or_else(|e| panic!("daemon config: {e}"));
    let mut s = Scenario::from_toml_str(z.scenario, z.name).expect("zoo scenario");
    s.wind.speed_mps = c.wind;
    s.wind.from_deg = 235.0;
    s.wind.turbulence_model = TurbulenceModel::VonKarman;
    s.wind.turbulence_sd_mps = c.sigma;
    s.wind.turbulence_length_m = c.length;
    if c.vertical != 1.0 {
        s.wind.turbulence_vertical_sd_mps = Some(c.vertical * c.sigma);
    }
    if let Some(sd) = c.accel_noise {
        s.sensors.accel_noise_mps2 = sd;
    }
    s.run.seed = c.seed;
    let failed = |why: String| Outcome {
        case: c.clone(),
        tke: None,
        parts: None,
        edr: None,
        note: Some(why),
        failed: true,
        gust: None,
        duration_s: None,
    };
    let mut sim = match Sim::new(s) {
        Ok(sim) => sim,
        Err(e) => return failed(e.to_string()),
    };
    let field = sim.turbulence_truth();
    let mut core = Core::new(&cfg, RunMode::MeasureOnce);
    let mut truth: Vec<TruthState> = Vec::new();
    let mut next_tick = 0.0;
    let (record, samples): (Record, _) = loop {
        sim.step(0.01);
        let t = sim.time_s();
        truth.push(sim.truth());
        zoo::exchange(&mut sim, &mut core, t, &mut next_tick);
        if let Some(r) = core.poll_record() {
            break r;
        }
        if t > POINT_LIMIT_S {
            return failed(format!("no record after {POINT_LIMIT_S} s"));
        }
    };
    if !record.status.is_ok() {
        return failed(record.status.to_string());
    }
    let Some(t) = record.turbulence.as_ref() else {
        return failed("no turbulence".into());
    };
    let (t1, t0) = (record.vehicle_time_s, record.vehicle_time_s - record.duration_s);
    if dump {
        println!("# truth window {t0:.2} .. {t1:.2} s");
        println!("t_s,north,east,heading,true_north,true_east,true_up,thrust_n,rpm,tilt_deg,vn,ve,vd");
        for (w, tr) in samples.wind.iter().zip(truth_at(&samples.wind, &truth)) {
            let rpm = tr.motor_rpm.iter().sum::<f64>() / tr.motor_rpm.len().max(1) as f64;
            println!(
                "{:.3},{:.4},{:.4},{:.1},{:.4},{:.4},{:.4},{:.3},{:.1},{:.3},{:.4},{:.4},{:.4}",
                w.t_s,
                w.north_mps,
                w.east_mps,
                w.heading_deg,
                tr.wind_n_mps,
                tr.wind_e_mps,
                -tr.wind_d_mps,
                tr.motor_thrust_n.iter().sum::<f64>(),
                rpm,
                tr.tilt_deg,
                tr.vn_mps,
                tr.ve_mps,
                tr.vd_mps
            );
        }
    }
    let Some(real) = realised_turbulence(&truth, t0, t1) else {
        return failed("no truth over the point".into());
    };
    Outcome {
        case: c.clone(),
        tke: Some((
            t.tke_horizontal.value,
            t.tke_horizontal.se,
            0.5 * (real.var_u_m2_s2 + real.var_v_m2_s2),
        )),
        parts: Some([
            t.var_along.value,
            t.var_cross.value,
            real.var_u_m2_s2,
            real.var_v_m2_s2,
            t.heading_part_var.unwrap_or(0.0),
            t.heading_part_turbulence.unwrap_or(0.0),
            t.noise_var,
        ]),
        edr: t.edr.zip(field).map(|(e, f)| (e, t.edr_se_factor, f.edr_m23_s)),
        note: t.edr_missing.clone(),
        failed: false,
        gust: gust_regression(&samples.wind, &truth),
        duration_s: Some(record.duration_s),
    }
}

/// One row: TKE's relative bias and RMSE, EDR's factor, coverage.
fn row(label: &str, outs: &[&Outcome]) -> String {
    let flown = outs.iter().filter(|o| !o.failed).count();
    let tke: Vec<(f64, f64, f64)> = outs.iter().filter_map(|o| o.tke).filter(|t| t.2 > 0.0).collect();
    let rel: Vec<f64> = tke.iter().map(|(e, _, t)| (e - t) / t).collect();
    let n = rel.len().max(1) as f64;
    let bias = rel.iter().sum::<f64>() / n;
    let rmse = (rel.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    // The same error in (m/s)^2: in light air a relative one is of a
    // truth of a few hundredths.
    let rmse_abs = (tke.iter().map(|(e, _, t)| (e - t).powi(2)).sum::<f64>() / n).sqrt();
    let within = |k: f64| {
        let c = tke.iter().filter(|(e, se, t)| (e - t).abs() <= k * se).count();
        100.0 * c as f64 / tke.len().max(1) as f64
    };
    let edr: Vec<(f64, Option<f64>, f64)> = outs.iter().filter_map(|o| o.edr).collect();
    let logs: Vec<f64> = edr.iter().map(|(e, _, t)| (e / t).ln()).collect();
    let m = logs.len().max(1) as f64;
    let factor_bias = (logs.iter().sum::<f64>() / m).exp();
    let factor_rms = (logs.iter().map(|l| l * l).sum::<f64>() / m).sqrt().exp();
    let in_15 = 100.0 * logs.iter().filter(|l| l.abs() <= 1.5f64.ln()).count() as f64 / m;
    let edr_within = |k: f64| {
        let c = edr
            .iter()
            .filter(|(e, se, t)| se.is_some_and(|f| (e / t).ln().abs() <= k * f.ln()))
            .count();
        100.0 * c as f64 / edr.len().max(1) as f64
    };
    format!(
        "| {label} | {} | {flown} | {} | {:+.1} % | {:.1} % | {:.3} | {:.0} % | {:.0} % | {} | {:.2} | {:.2} | {:.0} % | {:.0} % | {:.0} % |",
        outs.len(),
        tke.len(),
        100.0 * bias,
        100.0 * rmse,
        rmse_abs,
        within(1.0),
        within(2.0),
        edr.len(),
        factor_bias,
        factor_rms,
        in_15,
        edr_within(1.0),
        edr_within(2.0),
    )
}

/// The bands of the reported TKE the tables break the points into, (m/s)^2.
const REPORTED_TKE_BANDS: [(f64, f64); 4] = [(0.0, 0.05), (0.05, 0.2), (0.2, 1.0), (1.0, f64::INFINITY)];

const HEADER: &str = "| {} | points | flown | with TKE | TKE bias | TKE RMSE | TKE RMSE, (m/s)^2 | TKE within 1 se | within 2 se | with EDR | EDR factor (geo. mean) | EDR factor (RMS) | EDR within x1.5 | EDR within 1 se | within 2 se |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|";

fn main() {
    let args: Vec<String> = std::env::args().collect();
    // `--vertical SHARE`: the vertical sigma as a share of the horizontal
    // (the surface layer's is about half); isotropic without it.
    let vertical = flag(
        &args,
        "--vertical SHARE",
        "a share of the horizontal sigma, 0 or more",
        |v: &f64| v.is_finite() && *v >= 0.0,
    )
    .unwrap_or(1.0);
    // `--turns N`: a continuous point's turns.
    let turns = flag(
        &args,
        "--turns N",
        "a continuous point's full turns, 1 to 10",
        |n: &usize| (1..=10).contains(n),
    )
    .unwrap_or(CONTINUOUS_TURNS);
    // `--dwell S`: a stepped point's dwell at each step, s.
    let dwell_s = flag(
        &args,
        "--dwell S",
        "a stepped point's dwell at each step, 0.2 to 120 s",
        |d: &f64| (0.2..=120.0).contains(d),
    );
    // `--passes P`: a stepped point's passes round the compass.
    let passes = flag(
        &args,
        "--passes P",
        "a stepped point's passes round its 16 headings: 1, 2, 4 or 8",
        |p: &usize| windhover::manoeuvre::passes_fit(*p, 16),
    )
    .unwrap_or(1);
    // `--accel-noise SD`: the accelerometers' white noise, m/s^2 (an
    // airframe's vibration after the autopilot's filter).
    let accel_noise = flag(
        &args,
        "--accel-noise SD",
        "the accelerometers' white noise, 0 to 5 m/s^2",
        |n: &f64| (0.0..=5.0).contains(n),
    );
    if let Some(i) = args.iter().position(|a| a == "--dump") {
        // One case, `--dump AIRFRAME,TURN,SIGMA,LENGTH,WIND,SEED`: its
        // wind series beside the truth's, as CSV.
        let spec = args.get(i + 1).map(String::as_str).unwrap_or("");
        let f: Vec<&str> = spec.split(',').collect();
        let num = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok());
        let zoo = ZOO.iter().position(|z| Some(&z.name) == f.first());
        let turn = TURNS.iter().find(|t| f.get(1) == Some(*t));
        match (zoo, turn, num(2), num(3), num(4), num(5)) {
            (Some(zoo), Some(turn), Some(sigma), Some(length), Some(wind), Some(seed)) => {
                let o = fly_with(
                    &Case {
                        zoo,
                        turn,
                        sigma,
                        length,
                        wind,
                        seed: seed as u64,
                        vertical,
                        turns,
                        dwell_s,
                        passes,
                        accel_noise,
                    },
                    true,
                );
                println!("tke {:?} parts {:?} note {:?}", o.tke, o.parts, o.note);
            }
            _ => eprintln!("--dump AIRFRAME,TURN,SIGMA,LENGTH,WIND,SEED"),
        }
        return;
    }
    let quick = args.iter().any(|a| a == "--quick");
    let wall = Instant::now();
    let (sigmas, lengths, winds): (&[f64], &[f64], &[f64]) = if quick {
        (&[1.0], &[100.0], &[6.0])
    } else {
        (&SIGMAS, &LENGTHS, &WINDS)
    };
    let mut cases = Vec::new();
    let mut seed = 1;
    for zoo in 0..ZOO.len() {
        for turn in TURNS {
            for &sigma in sigmas {
                for &length in lengths {
                    for &wind in winds {
                        cases.push(Case {
                            zoo,
                            turn,
                            sigma,
                            length,
                            wind,
                            seed,
                            vertical,
                            turns,
                            dwell_s,
                            passes,
                            accel_noise,
                        });
                        seed += 1;
                    }
                }
            }
        }
    }
    let flags: String = [
        quick.then(|| " --quick".to_owned()),
        (vertical != 1.0).then(|| format!(" --vertical {vertical}")),
        (turns != CONTINUOUS_TURNS).then(|| format!(" --turns {turns}")),
        dwell_s.map(|d| format!(" --dwell {d}")),
        (passes != 1).then(|| format!(" --passes {passes}")),
        accel_noise.map(|n| format!(" --accel-noise {n}")),
    ]
    .into_iter()
    .flatten()
    .collect();
    println!(
        "# windhover turbulence bench: `cargo bench --bench turbulence{}`",
        if flags.is_empty() {
            String::new()
        } else {
            format!(" --{flags}")
        }
    );
    let field = if vertical == 1.0 {
        "isotropic sigma".to_owned()
    } else {
        format!("sigma_w {vertical} of the horizontal sigma")
    };
    println!(
        "Daemon core + simulator in memory, von Kármán field ({field}, length scale L, advected by the \
         mean wind from 235 deg). sigma {sigmas:?} m/s, L {lengths:?} m, mean wind {winds:?} m/s; 16-step ({}) and \
         continuous ({turns} turns) points; zoo airframes with their calibrations. TKE: the horizontal TKE against the \
         vehicle's true wind over the point; EDR: against the field's.",
        if passes == 1 {
            "one pass".to_owned()
        } else {
            format!("{passes} passes")
        }
    );
    println!();
    let outs = run_parallel(&cases, fly);
    if args.iter().any(|a| a == "--points") {
        // Every point, for a closer look: what the table rows sum up.
        println!("airframe,turn,sigma,length,wind,seed,tke,tke_se,tke_true,var_along,var_cross,true_along,true_cross,heading_part,put_back,noise,edr,edr_se_factor,edr_true");
        for o in &outs {
            let c = &o.case;
            let (Some((e, se, t)), Some(p)) = (o.tke, o.parts) else {
                continue;
            };
            // The EDR's columns are empty where the point gave none.
            let (edr, edr_se, edr_true) = match o.edr {
                Some((e, f, t)) => (
                    format!("{e:.5}"),
                    f.map_or(String::new(), |f| format!("{f:.4}")),
                    format!("{t:.5}"),
                ),
                None => Default::default(),
            };
            println!(
                "{},{},{},{},{},{},{e:.5},{se:.5},{t:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{edr},{edr_se},{edr_true}",
                ZOO[c.zoo].name,
                c.turn,
                c.sigma,
                c.length,
                c.wind,
                c.seed,
                p[0],
                p[1],
                p[2],
                p[3],
                p[4],
                p[5],
                p[6]
            );
        }
        println!();
    }
    println!("{}", HEADER.replace("{}", "airframe, turn"));
    for (zi, z) in ZOO.iter().enumerate() {
        for turn in TURNS {
            let sel: Vec<&Outcome> = outs
                .iter()
                .filter(|o| o.case.zoo == zi && o.case.turn == turn)
                .collect();
            println!("{}", row(&format!("{}, {turn}", z.name), &sel));
        }
    }
    println!("{}", row("all", &outs.iter().collect::<Vec<_>>()));
    println!();
    println!("{}", HEADER.replace("{}", "by sigma, L, wind"));
    for &s in sigmas {
        let sel: Vec<&Outcome> = outs.iter().filter(|o| o.case.sigma == s).collect();
        println!("{}", row(&format!("sigma {s} m/s"), &sel));
    }
    for &l in lengths {
        let sel: Vec<&Outcome> = outs.iter().filter(|o| o.case.length == l).collect();
        println!("{}", row(&format!("L {l} m"), &sel));
    }
    for &w in winds {
        let sel: Vec<&Outcome> = outs.iter().filter(|o| o.case.wind == w).collect();
        println!("{}", row(&format!("wind {w} m/s"), &sel));
    }
    println!();
    // The turns apart: a stepped point's passes and a continuous point's
    // turns change these rows alone.
    println!("{}", HEADER.replace("{}", "by turn, sigma, wind"));
    for turn in TURNS {
        let of_turn: Vec<&Outcome> = outs.iter().filter(|o| o.case.turn == turn).collect();
        let length: Vec<f64> = of_turn.iter().filter_map(|o| o.duration_s).collect();
        let mean_s = length.iter().sum::<f64>() / length.len().max(1) as f64;
        println!("{}", row(&format!("{turn} (a point {mean_s:.0} s)"), &of_turn));
        for &s in sigmas {
            let sel: Vec<&Outcome> = of_turn.iter().copied().filter(|o| o.case.sigma == s).collect();
            println!("{}", row(&format!("{turn}, sigma {s} m/s"), &sel));
        }
        for &w in winds {
            let sel: Vec<&Outcome> = of_turn.iter().copied().filter(|o| o.case.wind == w).collect();
            println!("{}", row(&format!("{turn}, wind {w} m/s"), &sel));
        }
    }
    println!();
    println!("{}", HEADER.replace("{}", "by the TKE read"));
    // What a TKE as read is worth: the points by the value they reported,
    // the one figure a user has.
    for (lo, hi) in REPORTED_TKE_BANDS {
        let sel: Vec<&Outcome> = outs
            .iter()
            .filter(|o| o.tke.is_some_and(|(e, _, _)| e >= lo && e < hi))
            .collect();
        let label = if hi.is_finite() {
            format!("read {lo}-{hi} (m/s)^2")
        } else {
            format!("read {lo} (m/s)^2 or more")
        };
        println!("{}", row(&label, &sel));
    }
    println!();
    let mut reasons: std::collections::BTreeMap<String, usize> = std::collections::BTreeMap::new();
    for o in &outs {
        if let Some(n) = &o.note {
            // The reason with its figures as "x".
            let (mut key, mut in_figure) = (String::new(), false);
            for c in n.chars() {
                let figure = c.is_ascii_digit() || c == '.';
                if !figure {
                    key.push(c);
                } else if !in_figure {
                    key.push('x');
                }
                in_figure = figure;
            }
            *reasons
                .entry(format!("{}: {key}", if o.failed { "failed" } else { "no EDR" }))
                .or_default() += 1;
        }
    }
    // What the along-wind error goes with: the vertical gusts, where the
    // turbulence is strong enough to tell them from the noise.
    println!(
        "The series' along-wind error (one-second means) against the true updraft at the vehicle, sigma 1 and 2 m/s: \
         its slope, m/s per m/s, their correlation, and the updraft's correlation with the rotors' mean speed (means over the points)"
    );
    println!();
    println!("| turn, wind | points | slope | correlation | updraft with rotor speed |");
    println!("|---|---:|---:|---:|---:|");
    for turn in TURNS {
        for &w in winds {
            let g: Vec<Gust> = outs
                .iter()
                .filter(|o| o.case.turn == turn && o.case.wind == w && o.case.sigma >= 1.0)
                .filter_map(|o| o.gust)
                .collect();
            // Without an updraft (`--vertical 0`) there is nothing to regress on.
            let m = |f: fn(&Gust) -> f64| {
                if g.is_empty() {
                    "-".to_owned()
                } else {
                    format!("{:+.2}", g.iter().map(f).sum::<f64>() / g.len() as f64)
                }
            };
            println!(
                "| {turn}, {w} m/s | {} | {} | {} | {} |",
                g.len(),
                m(|g| g.slope),
                m(|g| g.corr),
                m(|g| g.rpm_corr)
            );
        }
    }
    println!();
    // The floor: the same points in a steady wind.
    let calm: Vec<Case> = (0..ZOO.len())
        .flat_map(|zoo| {
            TURNS.iter().flat_map(move |&turn| {
                winds.iter().map(move |&wind| Case {
                    zoo,
                    turn,
                    sigma: 0.0,
                    length: 100.0,
                    wind,
                    seed: 1000 + zoo as u64,
                    vertical: 1.0,
                    turns,
                    dwell_s,
                    passes,
                    accel_noise,
                })
            })
        })
        .collect();
    let floor = run_parallel(&calm, fly);
    println!("No turbulence (the floor): the horizontal TKE each point reads in a steady wind, (m/s)^2, and its reported se");
    println!();
    let head: Vec<String> = winds.iter().map(|w| format!("{w} m/s")).collect();
    println!("| airframe, turn | {} |", head.join(" | "));
    println!("|---|{}", "---:|".repeat(winds.len()));
    for (zi, z) in ZOO.iter().enumerate() {
        for turn in TURNS {
            let cells: Vec<String> = floor
                .iter()
                .filter(|o| o.case.zoo == zi && o.case.turn == turn)
                .map(|o| match o.tke {
                    Some((e, se, _)) => format!("{e:.3} +- {se:.3}"),
                    None => format!("failed: {}", o.note.as_deref().unwrap_or("-")),
                })
                .collect();
            println!("| {}, {turn} | {} |", z.name, cells.join(" | "));
        }
    }
    println!();
    println!("Points without an EDR or a record, by reason:");
    for (k, v) in reasons {
        println!("- {v} x {k}");
    }
    println!(
        "- {} points, {:.0} s wall here",
        outs.len(),
        wall.elapsed().as_secs_f64()
    );
}
