//! windhover-sitl: run a scenario behind a real MAVLink link.
//!
//! Prints `LISTENING <addr>` on stdout once bound (so tests that ask for
//! port 0 can find the port), logs to stderr, stops on SIGINT/SIGTERM or
//! after `--duration` simulated seconds.

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use windhover_sitl::{bind, Scenario};

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Scripted fake autopilot (ArduPilot / PX4 over MAVLink) with honest multicopter physics"
)]
struct Args {
    /// Scenario TOML file (omit for the built-in default scenario).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Listen for the companion: udpin:HOST:PORT or tcpin:HOST:PORT (PORT 0 = any).
    #[arg(long, conflicts_with = "connect")]
    listen: Option<String>,
    /// Send to the companion: udpout:HOST:PORT.
    #[arg(long)]
    connect: Option<String>,
    /// Write ground truth as JSON lines to this file.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Simulated seconds per wall-clock second (overrides run.speedup).
    #[arg(long)]
    speedup: Option<f64>,
    /// Random seed (overrides run.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Stop after this many simulated seconds (overrides run.duration_s).
    #[arg(long)]
    duration: Option<f64>,
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let args = Args::parse();
    let mut scenario = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default(),
    };
    if let Some(s) = args.speedup {
        scenario.run.speedup = s;
    }
    if let Some(s) = args.seed {
        scenario.run.seed = s;
    }
    if let Some(d) = args.duration {
        scenario.run.duration_s = Some(d);
    }
    scenario
        .validate()
        .map_err(|reason| anyhow::anyhow!("scenario (after command-line overrides): {reason}"))?;
    let link = args
        .listen
        .or(args.connect)
        .unwrap_or_else(|| "udpin:127.0.0.1:14550".to_owned());
    let server = bind(scenario, &link)
        .await
        .with_context(|| format!("binding {link}"))?;
    let shutdown = shutdown_signal()?;
    println!("LISTENING {}", server.local_addr());
    use std::io::Write;
    std::io::stdout().flush().context("flushing stdout")?;
    tracing::info!("windhover-sitl on {link} ({})", server.local_addr());
    let summary = server
        .run(args.truth, shutdown)
        .await
        .context("running the simulation")?;
    tracing::info!(
        "stopped ({:?}) at t = {:.1} s: {} frames sent, {} messages received, {} undecodable",
        summary.reason,
        summary.sim_time_s,
        summary.frames_sent,
        summary.messages_received,
        summary.decode_errors
    );
    Ok(())
}

/// A future that completes on SIGINT or SIGTERM (systemd stops services
/// with SIGTERM). The handlers are installed here, before it is polled, so
/// a signal that arrives right after `LISTENING` is printed is not lost.
fn shutdown_signal() -> anyhow::Result<impl std::future::Future<Output = ()>> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
        let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
        Ok(async move {
            tokio::select! {
                _ = term.recv() => {}
                _ = int.recv() => {}
            }
        })
    }
    #[cfg(not(unix))]
    {
        Ok(async {
            let _ = tokio::signal::ctrl_c().await;
        })
    }
}
