//! `windhover check-config`: load a daemon config (and the airframe it names), or an airframe
//! file alone, without flying, and print what it found. It owns the subcommand's options and
//! the refusal's form: every error, each `file:line:col: reason`, on stderr.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use windhover::airframe::Airframe;
use windhover::config::DaemonConfig;

use super::common::deprecated;

/// Check a daemon config (and the airframe it names), or an airframe
/// file alone, without flying.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover check-config --config /etc/windhover/windhover.toml\n  \
     windhover check-config --airframe /etc/windhover/airframes/quad-ardupilot.toml\n\n",
    "Exit codes: 0 the config loads (warnings, if any, are printed); 2 it does not (every error found is printed)."
))]
pub(super) struct CheckConfigArgs {
    /// Daemon config TOML (the same as --config).
    #[arg(value_name = "FILE", conflicts_with = "config")]
    file: Option<PathBuf>,
    /// Daemon config TOML.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Check this airframe file alone (given without a value, the
    /// older form: FILE is the airframe).
    #[arg(long, num_args = 0..=1)]
    airframe: Option<Option<PathBuf>>,
}

/// Checks the file; a file that does not load exits 2 with every error.
pub(super) fn execute(args: CheckConfigArgs) -> anyhow::Result<ExitCode> {
    let CheckConfigArgs {
        file,
        config,
        airframe,
    } = args;
    let (file, is_airframe) = match (file.or(config), airframe) {
        (_, Some(Some(a))) => (a, true),
        (Some(f), Some(None)) => {
            deprecated("check-config FILE --airframe", "check-config --airframe FILE");
            (f, true)
        }
        (Some(f), None) => (f, false),
        (None, _) => anyhow::bail!("check-config needs --config FILE (or --airframe FILE)"),
    };
    if is_airframe {
        let a = match Airframe::check_file(&file) {
            Ok((a, _)) => a,
            Err(errors) => return Ok(config_errors(&errors)),
        };
        println!(
            "{}: ok ({} motors, speed model {}, direction {})",
            file.display(),
            a.motors.len(),
            a.speed_model.as_str(),
            a.direction_method.as_str()
        );
        for line in a.summary() {
            println!("{line}");
        }
        if let Some(w) = a.calibration_warning() {
            println!("warning: {w}");
        }
    } else {
        let c = match DaemonConfig::check_all(&file) {
            Ok(c) => c,
            Err(errors) => return Ok(config_errors(&errors)),
        };
        println!(
            "{}: ok (link {}, {} motors, {} steps, results {})",
            file.display(),
            c.link.address,
            c.airframe.motors.len(),
            c.manoeuvre.steps,
            c.output.results.display()
        );
        for line in c.summary() {
            println!("{line}");
        }
        for w in c.warnings() {
            println!("warning: {w}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The refusal: every error found, each `file:line:col: reason`, on stderr.
fn config_errors(errors: &[windhover::toml_error::ConfigError]) -> ExitCode {
    for e in errors {
        eprintln!("{e}");
    }
    eprintln!(
        "{} error{}",
        errors.len(),
        if errors.len() == 1 { "" } else { "s" }
    );
    ExitCode::from(2)
}
