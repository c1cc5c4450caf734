//! Subcommands. anyhow lives here and in `main` only.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand, ValueEnum};

use windhover::airframe::{Airframe, DirectionMethod, SpeedModel};
use windhover::config::DaemonConfig;
use windhover::daemon::{DaemonError, RunMode};
use windhover::estimator::{self, Options};
use windhover::samples;

fn load_config(path: &std::path::Path, link: Option<String>) -> anyhow::Result<DaemonConfig> {
    let mut cfg = DaemonConfig::load(path)?;
    if let Some(l) = link {
        mavlink::ConnectionAddress::parse_address(&l).with_context(|| format!("--link {l}"))?;
        cfg.link.address = l;
    }
    Ok(cfg)
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    // One worker: the daemon's work is light and a Pi's cores are better
    // left to the rest of the payload.
    Ok(tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?)
}

/// Resolves on SIGINT or SIGTERM (systemd stops services with SIGTERM).
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
    tracing::info!("signal received: handing back and stopping");
}

/// Turns a multicopter into a wind sensor.
#[derive(Debug, Parser)]
#[command(name = "windhover", version, about)]
pub struct Cli {
    /// More logging (-v debug, -vv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

impl Cli {
    /// The default tracing filter for the chosen verbosity.
    pub fn log_level(&self) -> &'static str {
        match self.verbose {
            0 => "info",
            1 => "debug",
            _ => "trace",
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SpeedArg {
    Paper,
    Drag,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum DirectionArg {
    Table,
    PowerVector,
    Tilt,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon: wait for triggers, measure, publish, record.
    Run {
        /// Daemon config TOML.
        #[arg(long)]
        config: PathBuf,
        /// Override [link] address.
        #[arg(long)]
        link: Option<String>,
    },
    /// Connect, measure once at the current point, print the result line.
    Measure {
        /// Daemon config TOML.
        #[arg(long)]
        config: PathBuf,
        /// Override [link] address.
        #[arg(long)]
        link: Option<String>,
    },
    /// Check a daemon config (and the airframe it names) without flying.
    CheckConfig {
        /// Daemon config TOML (or an airframe TOML with --airframe).
        file: PathBuf,
        /// The file is an airframe, not a daemon config.
        #[arg(long)]
        airframe: bool,
    },
    /// Estimate the wind from one turn's step samples (CSV); prints JSON.
    Estimate {
        /// Airframe TOML.
        #[arg(long)]
        airframe: PathBuf,
        /// Samples CSV: t_s,heading_deg,roll_deg,pitch_deg,p1..pN[,pressure_pa,temperature_c,vn_mps,ve_mps,alt_m_msl].
        samples: PathBuf,
        /// Override the airframe's speed model.
        #[arg(long, value_enum)]
        speed_model: Option<SpeedArg>,
        /// Override the airframe's direction method.
        #[arg(long, value_enum)]
        direction: Option<DirectionArg>,
    },
}

/// Run the chosen subcommand.
pub fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run { config, link } => {
            let cfg = load_config(&config, link)?;
            let rt = runtime()?;
            rt.block_on(windhover::daemon::run(&cfg, RunMode::Daemon, shutdown_signal()))?;
            tracing::info!("stopped");
            Ok(ExitCode::SUCCESS)
        }
        Command::Measure { config, link } => {
            let cfg = load_config(&config, link)?;
            let rt = runtime()?;
            match rt.block_on(windhover::daemon::run(
                &cfg,
                RunMode::MeasureOnce,
                shutdown_signal(),
            )) {
                Ok(records) => {
                    for r in records {
                        println!("{}", serde_json::to_string(&r)?);
                    }
                    Ok(ExitCode::SUCCESS)
                }
                Err(DaemonError::Aborted { reason, record }) => {
                    println!("{}", serde_json::to_string(&record)?);
                    eprintln!("windhover: measurement aborted: {reason}");
                    Ok(ExitCode::from(1))
                }
                Err(e) => Err(e.into()),
            }
        }
        Command::CheckConfig { file, airframe } => {
            if airframe {
                let a = Airframe::load(&file)?;
                println!(
                    "{}: ok ({} motors, speed model {}, direction {})",
                    file.display(),
                    a.motors.len(),
                    a.speed_model.as_str(),
                    a.direction_method.as_str()
                );
            } else {
                let c = DaemonConfig::load(&file)?;
                windhover::signing::check(&c.link).map_err(|e| anyhow::anyhow!(e))?;
                println!(
                    "{}: ok (link {}, {} motors, {} steps, results {})",
                    file.display(),
                    c.link.address,
                    c.airframe.motors.len(),
                    c.manoeuvre.steps,
                    c.output.results.display()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Estimate {
            airframe,
            samples: path,
            speed_model,
            direction,
        } => {
            let airframe = Airframe::load(&airframe)?;
            let text =
                std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            let steps = samples::parse_csv(&text, airframe.motors.len())
                .with_context(|| format!("{}", path.display()))?;
            let mut opts = Options::from_airframe(&airframe);
            if let Some(s) = speed_model {
                opts.speed_model = match s {
                    SpeedArg::Paper => SpeedModel::Paper,
                    SpeedArg::Drag => SpeedModel::Drag,
                };
            }
            if let Some(d) = direction {
                opts.direction_method = match d {
                    DirectionArg::Table => DirectionMethod::Table,
                    DirectionArg::PowerVector => DirectionMethod::PowerVector,
                    DirectionArg::Tilt => DirectionMethod::Tilt,
                };
            }
            let est = estimator::estimate(&airframe, &steps, opts)
                .with_context(|| format!("{}", path.display()))?;
            println!("{}", serde_json::to_string_pretty(&est)?);
            Ok(ExitCode::SUCCESS)
        }
    }
}
