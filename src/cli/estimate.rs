//! `windhover estimate`: the wind from one turn's step samples (the CSV the daemon and `replay`
//! write), printed as JSON. It owns the subcommand's options; the estimate is the core's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;

use windhover::airframe::Airframe;
use windhover::estimator;
use windhover::samples;

use super::common::{options, DirectionArg, SpeedArg};

/// Estimate the wind from one turn's step samples (CSV); prints JSON.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover estimate --airframe quad.toml point-0.csv\n  \
     windhover estimate --airframe quad.toml --speed-model paper --direction table point-0.csv\n\n",
    "Exit codes: 0 estimated; 2 unreadable samples or airframe, or too few usable steps."
))]
pub(super) struct EstimateArgs {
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
}

/// Estimates the turn and prints the estimate as pretty JSON.
pub(super) fn execute(args: EstimateArgs) -> anyhow::Result<ExitCode> {
    let EstimateArgs {
        airframe,
        samples: path,
        speed_model,
        direction,
    } = args;
    let airframe = Airframe::load(&airframe)?;
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let steps =
        samples::parse_csv(&text, airframe.motors.len()).with_context(|| format!("{}", path.display()))?;
    let opts = options(&airframe, speed_model, direction);
    let est = estimator::estimate(&airframe, &steps, opts).with_context(|| format!("{}", path.display()))?;
    println!("{}", serde_json::to_string_pretty(&est)?);
    Ok(ExitCode::SUCCESS)
}
