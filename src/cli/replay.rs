//! `windhover replay`: find the hover-and-turn segments in a flight log and estimate each, or
//! replay the daemon's own tlog through its own core; JSON lines on stdout. It owns the
//! subcommand's options and the step CSVs it writes beside them.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;

use windhover::airframe::Airframe;
use windhover::config::DaemonConfig;
use windhover::samples;

use super::common::{options, DirectionArg, SpeedArg};

/// Find the hover-and-turn segments in a flight log (.tlog, ArduPilot
/// DataFlash .bin, PX4 .ulg: told apart by their first bytes) and
/// estimate each; JSON lines.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover replay --airframe quad.toml flight.BIN > turns.jsonl\n  \
     windhover replay --config /etc/windhover/windhover.toml /var/lib/windhover/link.tlog\n\n",
    "Exit codes: 0 replayed; 2 unreadable log, no turn found, or a bad argument."
))]
pub(super) struct ReplayArgs {
    /// Airframe TOML: find the turns in any tlog by their heading
    /// plateaus (or the daemon's markers) and estimate each.
    #[arg(long, required_unless_present = "config", conflicts_with = "config")]
    airframe: Option<PathBuf>,
    /// The daemon's config: replay the daemon's own tlog through its
    /// own core, giving the records it wrote (same samples, same code).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Also write each turn's step samples here (the `estimate` CSV format).
    #[arg(long)]
    samples_dir: Option<PathBuf>,
    /// Override the airframe's speed model.
    #[arg(long, value_enum)]
    speed_model: Option<SpeedArg>,
    /// Override the airframe's direction method.
    #[arg(long, value_enum)]
    direction: Option<DirectionArg>,
    /// The log: .tlog, ArduPilot DataFlash (.bin, or its text form), PX4 .ulg.
    #[arg(value_name = "LOG")]
    log: PathBuf,
}

/// Replays the log and prints one record per turn found.
pub(super) fn execute(args: ReplayArgs) -> anyhow::Result<ExitCode> {
    let ReplayArgs {
        airframe,
        config,
        samples_dir,
        speed_model,
        direction,
        log: tlog,
    } = args;
    let bytes = std::fs::read(&tlog).with_context(|| format!("reading {}", tlog.display()))?;
    let mut out = match (config, airframe) {
        (Some(cfg), _) => {
            if speed_model.is_some() || direction.is_some() {
                anyhow::bail!("--speed-model and --direction go with --airframe; with --config the daemon's own choices are replayed");
            }
            let cfg = DaemonConfig::load(&cfg)?;
            windhover::rerun::rerun(&bytes, &cfg)
        }
        (None, Some(airframe)) => {
            let af = Airframe::load(&airframe)?;
            let opts = options(&af, speed_model, direction);
            windhover::replay::replay(&bytes, &af, opts)
        }
        (None, None) => anyhow::bail!("replay needs --airframe or --config"),
    }
    .with_context(|| tlog.display().to_string())?;
    if out.bad_frames > 0 {
        tracing::warn!("{}: {} damaged stretches skipped", tlog.display(), out.bad_frames);
    }
    if let Some(dir) = &samples_dir {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    let stem = tlog
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("turn")
        .to_string();
    for (i, (rec, samples)) in out.records.iter_mut().zip(&out.samples).enumerate() {
        if let Some(dir) = &samples_dir {
            let p = dir.join(format!("{stem}-turn{i}.csv"));
            std::fs::write(&p, samples::to_csv(samples)).with_context(|| p.display().to_string())?;
            rec.samples_file = Some(p.display().to_string());
        }
        println!("{}", serde_json::to_string(rec)?);
    }
    Ok(ExitCode::SUCCESS)
}
