//! `windhover measure`: connect, measure once at the current point and print the record as a
//! JSON line. It owns the subcommand's options, help and exit code; the measurement is the
//! daemon's.

use std::process::ExitCode;

use clap::Args;

use windhover::daemon::{DaemonError, RunMode};

use super::common::{runtime, shutdown_signal, DaemonArgs};

/// Connect, measure once at the current point, print the result line.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover measure --config /etc/windhover/windhover.toml\n  \
     windhover measure --config windhover.toml --link tcpout:127.0.0.1:5763 > point.json\n\n",
    "Exit codes: 0 measured; 1 aborted (the record, with its reason, is printed all the same); ",
    "2 could not start."
))]
pub(super) struct MeasureArgs {
    #[command(flatten)]
    daemon: DaemonArgs,
}

/// Measures once; an aborted point prints its record and exits 1.
pub(super) fn execute(args: MeasureArgs) -> anyhow::Result<ExitCode> {
    let cfg = args.daemon.load()?;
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
