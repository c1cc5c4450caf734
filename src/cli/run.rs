//! `windhover run`: the daemon, from its config until SIGINT or SIGTERM. It owns the
//! subcommand's options and help; the daemon itself is the library's.

use std::process::ExitCode;

use clap::Args;

use windhover::daemon::RunMode;

use super::common::{runtime, shutdown_signal, DaemonArgs};

/// Run the daemon: wait for triggers, measure, publish, record.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover run --config /etc/windhover/windhover.toml\n  \
     windhover run --config windhover.toml --link udpin:0.0.0.0:14550\n\n",
    "Runs until SIGINT or SIGTERM (systemd: systemctl start windhover). ",
    "Exit codes: 0 stopped by a signal; 2 could not start (config, link)."
))]
pub(super) struct RunArgs {
    #[command(flatten)]
    daemon: DaemonArgs,
}

/// Runs the daemon until a signal stops it.
pub(super) fn execute(args: RunArgs) -> anyhow::Result<ExitCode> {
    let cfg = args.daemon.load()?;
    let rt = runtime()?;
    rt.block_on(windhover::daemon::run(&cfg, RunMode::Daemon, shutdown_signal()))?;
    tracing::info!("stopped");
    Ok(ExitCode::SUCCESS)
}
