//! Subcommands. anyhow lives here and in `main` only.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand, ValueEnum};

use windhover::airframe::{Airframe, DirectionMethod, SpeedModel};
use windhover::estimator::{self, Options};
use windhover::samples;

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
