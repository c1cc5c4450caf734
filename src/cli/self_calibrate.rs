//! `windhover self-calibrate`: fly the self-calibration pattern, fit the airframe and the wind
//! together, write the calibrated airframe and say how to adopt it. It owns the subcommand's
//! options and its report on stderr; the flying and the fit are the daemon's.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use super::common::{print_selfcal, runtime, shutdown_signal, DaemonArgs};

/// Fly the self-calibration pattern around the current position, fit
/// the airframe and the wind together, write the calibrated airframe.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover self-calibrate --config /etc/windhover/windhover.toml\n  \
     windhover self-calibrate --config windhover.toml -o /var/lib/windhover/airframes/selfcal.toml\n\n",
    "It ends with where it wrote the airframe and the command that adopts it. ",
    "Exit codes: 0 fitted; 1 the pattern aborted or the fit was refused (the reason is printed); ",
    "2 could not start."
))]
pub(super) struct SelfCalibrateArgs {
    #[command(flatten)]
    daemon: DaemonArgs,
    /// Write the calibrated airframe here (default: [calibration]
    /// output, else beside the results); the autopilots' parameters go
    /// beside it as .parm.
    #[arg(short, long)]
    output: Option<PathBuf>,
}

/// Flies the pattern and fits; a refused fit exits 1 with its reason.
pub(super) fn execute(args: SelfCalibrateArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = args.daemon.load()?;
    if args.output.is_some() {
        cfg.calibration_output = args.output;
    }
    let config = &args.daemon.config;
    let rt = runtime()?;
    let c = rt.block_on(windhover::daemon::self_calibrate(&cfg, shutdown_signal()))?;
    eprintln!(
        "pattern: {} of {} legs at {} m/s, {:.0} s (the legs {:.0} s, the return {:.0} s), farthest {:.1} m from the start, tilt up to {:.1} deg (max_tilt_deg {:.0})",
        c.pattern.segments.len(),
        c.pattern.legs_planned,
        windhover::pattern::speeds_text(&c.pattern.speeds_mps),
        c.pattern.ended_ms.saturating_sub(c.pattern.started_ms) as f64 / 1000.0,
        c.pattern.legs_ended_ms.saturating_sub(c.pattern.started_ms) as f64 / 1000.0,
        c.pattern.ended_ms.saturating_sub(c.pattern.legs_ended_ms) as f64 / 1000.0,
        c.pattern.max_radius_m,
        c.pattern.max_tilt_deg,
        cfg.manoeuvre.safety.max_tilt_deg
    );
    if let Some(p) = &c.samples_file {
        eprintln!(
            "segments: {} (redo offline: windhover calibrate --self)",
            p.display()
        );
    }
    match &c.fit {
        Ok(cal) => {
            for line in &c.selection {
                eprintln!("{line}");
            }
            print_selfcal(cal);
            for (what, p) in [
                ("airframe", &c.airframe_file),
                ("autopilot parameters", &c.params_file),
            ] {
                if let Some(p) = p {
                    eprintln!("{what}: {}", p.display());
                }
            }
            match &c.airframe_file {
                Some(p) => eprintln!(
                    "adopt it{}: windhover adopt --config {} {}",
                    if config.starts_with("/etc") {
                        " (as root)"
                    } else {
                        ""
                    },
                    config.display(),
                    p.display()
                ),
                // Not written: the text goes to stdout rather than nowhere.
                None => print!("{}", c.airframe_toml.as_deref().unwrap_or_default()),
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(why) => {
            eprintln!("windhover: self-calibration failed: {why}");
            Ok(ExitCode::from(1))
        }
    }
}
