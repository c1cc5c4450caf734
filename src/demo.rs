//! `windhover demo`: the daemon against the bundled simulator over a real
//! loopback UDP socket, one measurement, printed beside the simulator's
//! truth. Lives in the binary, not the library: the estimator never sees
//! the simulator.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, ValueEnum};

use windhover::config::DaemonConfig;
use windhover::daemon::{self, RunMode};
use windhover::logging::{bearing, quantity, wind};

const DEMO_CONFIG: &str = include_str!("../config/demo.toml");
const DEMO_AIRFRAME: &str = include_str!("../config/airframes/sitl-quad.toml");

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FlavourArg {
    Ardupilot,
    Px4,
}

/// Options of `windhover demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Yaw steps in the turn (16 as in the paper, or 4).
    #[arg(long, default_value_t = 16)]
    steps: usize,
    /// Which autopilot the simulator plays.
    #[arg(long, value_enum, default_value = "ardupilot")]
    flavour: FlavourArg,
    /// Wind speed, m/s.
    #[arg(long, default_value_t = 6.0)]
    wind_speed: f64,
    /// Where the wind comes from, degrees.
    #[arg(long, default_value_t = 240.0)]
    wind_from: f64,
    /// Turbulence standard deviation, m/s.
    #[arg(long, default_value_t = 0.3)]
    turbulence: f64,
    /// Simulated time runs this many times faster than the wall clock.
    #[arg(long, default_value_t = 25.0)]
    speedup: f64,
    /// Random seed of the simulation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Use this simulator scenario file instead of the options above.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Keep the results (JSON lines and step CSVs) here instead of a temporary folder.
    #[arg(long)]
    results: Option<PathBuf>,
    /// Write the simulator's truth (JSON lines) here.
    #[arg(long)]
    truth: Option<PathBuf>,
}

/// Run the demo.
pub fn run(args: DemoArgs) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(demo(args))
}

async fn demo(args: DemoArgs) -> anyhow::Result<ExitCode> {
    let mut scenario = match &args.scenario {
        Some(p) => windhover_sitl::Scenario::load(p)?,
        None => {
            let mut s = windhover_sitl::Scenario::default();
            s.wind.speed_mps = args.wind_speed;
            s.wind.from_deg = args.wind_from;
            s.wind.turbulence_sd_mps = args.turbulence;
            s.run.seed = args.seed;
            s.autopilot.flavour = match args.flavour {
                FlavourArg::Ardupilot => windhover_sitl::scenario::Flavour::Ardupilot,
                FlavourArg::Px4 => windhover_sitl::scenario::Flavour::Px4,
            };
            s
        }
    };
    scenario.run.speedup = args.speedup;
    scenario.run.duration_s = None;
    let scenario_flavour = scenario.autopilot.flavour;
    let tmp = std::env::temp_dir().join(format!("windhover-demo-{}", std::process::id()));
    let results_dir = args.results.clone().unwrap_or_else(|| tmp.clone());
    std::fs::create_dir_all(&results_dir).with_context(|| results_dir.display().to_string())?;
    let truth_path = args
        .truth
        .clone()
        .unwrap_or_else(|| results_dir.join("truth.jsonl"));

    let server = windhover_sitl::bind(scenario, "udpin:127.0.0.1:0").await?;
    let addr = server.local_addr();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let truth_for_sim = truth_path.clone();
    let sim = tokio::spawn(async move {
        server
            .run(Some(truth_for_sim), async {
                let _ = stop_rx.await;
            })
            .await
    });

    let mut cfg = DaemonConfig::from_text(
        Path::new("config/demo.toml"),
        DEMO_CONFIG,
        Path::new("."),
        Some(DEMO_AIRFRAME),
    )?;
    cfg.link.address = format!("udpout:{addr}");
    cfg.manoeuvre.steps = args.steps;
    cfg.output.results = results_dir.join("results.jsonl");
    // The scenario's autopilot, which a scenario file may have chosen.
    let autopilot = match scenario_flavour {
        windhover_sitl::scenario::Flavour::Ardupilot => "ArduPilot",
        windhover_sitl::scenario::Flavour::Px4 => "PX4",
    };
    eprintln!(
        "windhover demo: simulator on udp {addr} ({autopilot}), {} steps, {}x real time",
        args.steps, args.speedup
    );
    let wall = Instant::now();
    let outcome = daemon::run(&cfg, RunMode::MeasureOnce, async {
        let _ = tokio::signal::ctrl_c().await;
    })
    .await;
    let _ = stop_tx.send(());
    let _ = sim.await;
    let wall_s = wall.elapsed().as_secs_f64();

    let record = match outcome {
        Ok(mut r) if !r.is_empty() => r.remove(0),
        Ok(_) => anyhow::bail!("no measurement was made"),
        Err(daemon::DaemonError::Aborted { reason, record }) => {
            println!("{}", serde_json::to_string(&record)?);
            eprintln!("windhover demo: aborted: {reason}");
            return Ok(ExitCode::from(1));
        }
        Err(e) => return Err(e.into()),
    };
    let truth = mean_truth(
        &truth_path,
        record.vehicle_time_s - record.duration_s,
        record.vehicle_time_s,
    )?;
    println!("{}", serde_json::to_string(&record)?);
    eprintln!();
    eprintln!(
        "  {} of flight ({wall_s:.1} s here), {} steps, power signal {}",
        quantity(Some(record.duration_s), 1, "s"),
        record.steps.len(),
        record.power_signal
    );
    // The three winds in one column, to be read against each other.
    let ours = format!(
        "windhover ({} + {}):",
        record.speed_model, record.direction_method
    );
    eprintln!(
        "  {ours:<24} {}",
        wind(
            record.speed_mps,
            record.from_deg,
            record.speed_se_mps,
            record.from_se_deg
        )
    );
    let paper = "paper (eqs. 12, 14):";
    eprintln!(
        "  {paper:<24} {} (eq. 14 circular: {})",
        wind(record.paper.speed_mps, record.paper.from_deg, None, None),
        bearing(record.paper.from_deg_circular)
    );
    if let Some((ts, tf)) = truth {
        let simulated = "simulator truth:";
        eprintln!(
            "  {simulated:<24} {} (mean over the turn)",
            wind(Some(ts), Some(tf), None, None)
        );
        // A reference row for `windhover calibrate`, beside the step CSVs.
        if let Some(file) = record
            .samples_file
            .as_deref()
            .and_then(|f| Path::new(f).file_name())
        {
            let ref_path = results_dir.join("reference.csv");
            let mut text = std::fs::read_to_string(&ref_path).unwrap_or_default();
            if text.is_empty() {
                text.push_str("file,speed_mps,from_deg\n");
            }
            text.push_str(&format!("{},{ts:.4},{tf:.3}\n", file.to_string_lossy()));
            std::fs::write(&ref_path, text).with_context(|| ref_path.display().to_string())?;
        }
    }
    eprintln!("  results: {}", cfg.output.results.display());
    Ok(ExitCode::SUCCESS)
}

/// Mean true wind between simulated times `from_s` and `to_s` (the
/// simulator's clock is the vehicle's time since boot).
fn mean_truth(path: &Path, from_s: f64, to_s: f64) -> anyhow::Result<Option<(f64, f64)>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(_) => return Ok(None),
    };
    let states: Vec<(f64, f64, f64)> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| {
            Some((
                v.get("t_s")?.as_f64()?,
                v.get("wind_n_mps")?.as_f64()?,
                v.get("wind_e_mps")?.as_f64()?,
            ))
        })
        .collect();
    let sel: Vec<_> = states.iter().filter(|s| s.0 >= from_s && s.0 <= to_s).collect();
    if sel.is_empty() {
        return Ok(None);
    }
    let n = sel.len() as f64;
    let (wn, we) = (
        sel.iter().map(|s| s.1).sum::<f64>() / n,
        sel.iter().map(|s| s.2).sum::<f64>() / n,
    );
    Ok(Some((
        wn.hypot(we),
        windhover_core::estimator::from_of_vector(wn, we),
    )))
}
