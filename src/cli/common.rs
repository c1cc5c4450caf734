//! What several subcommands share: the daemon's `--config`/`--link` options and loading them,
//! the tokio runtime and the shutdown signal of the flying subcommands, the estimator overrides,
//! the deprecation warning and the self-calibration printout. Nothing here is a subcommand.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Args, ValueEnum};

use windhover::airframe::{Airframe, DirectionMethod, SpeedModel};
use windhover::config::DaemonConfig;
use windhover::estimator::Options;

// The options of the subcommands that fly with a daemon config. No doc
// comment: clap applies a flattened struct's doc as the about of the
// subcommand it is flattened into, unless that subcommand's own doc follows.
#[derive(Debug, Args)]
pub(super) struct DaemonArgs {
    /// Daemon config TOML.
    #[arg(long)]
    pub(super) config: PathBuf,
    /// Override [link] address.
    #[arg(long)]
    pub(super) link: Option<String>,
}

impl DaemonArgs {
    /// The config with the `--link` override applied.
    pub(super) fn load(&self) -> anyhow::Result<DaemonConfig> {
        load_config(&self.config, self.link.clone())
    }
}

/// The daemon config at `path`, its `[link] address` replaced by `link` if given.
pub(super) fn load_config(path: &std::path::Path, link: Option<String>) -> anyhow::Result<DaemonConfig> {
    let mut cfg = DaemonConfig::load(path)?;
    if let Some(l) = link {
        windhover::config::check_address(&l).map_err(|e| anyhow::anyhow!("--link: {e}"))?;
        mavlink::ConnectionAddress::parse_address(&l).with_context(|| format!("--link {l}"))?;
        cfg.link.address = l;
    }
    Ok(cfg)
}

pub(super) fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    // The main loop runs on this thread (block_on) and the link's reader
    // on one worker, so the socket keeps being drained while the loop is
    // busy: a self-calibration fit took 1.4 s in a debug build (0.1 s
    // optimised here, a few times that on a Pi), and on one thread the
    // autopilot's frames meanwhile overflowed the socket buffer and were
    // lost (a 4.3 s hole in PX4 SIH's attitude at 4x real time). One
    // worker only: a Pi's other cores are better left to the payload.
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?)
}

/// Resolves on SIGINT or SIGTERM (systemd stops services with SIGTERM).
pub(super) async fn shutdown_signal() {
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

/// The speed models, spelt as the airframe file's `speed.model`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum SpeedArg {
    Paper,
    Drag,
}

/// The direction methods, spelt as the airframe file's `direction.method`
/// (`power-vector`, the older spelling, is still read, with a warning).
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum DirectionArg {
    Table,
    #[value(name = "power_vector", alias = "power-vector")]
    PowerVector,
    Tilt,
}

/// The airframe's estimator options with the command line's overrides.
pub(super) fn options(af: &Airframe, speed: Option<SpeedArg>, direction: Option<DirectionArg>) -> Options {
    let mut opts = Options::from_airframe(af);
    if let Some(s) = speed {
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
    opts
}

/// An older spelling was used: it works for this release, with a warning.
pub(super) fn deprecated(old: &str, new: &str) {
    eprintln!("windhover: warning: `{old}` is deprecated and will be removed; use `{new}`");
}

/// What a self-calibration found, on stderr: the wind, the parameters with
/// their standard errors, the residuals and the leave-one-out figure.
pub(super) fn print_selfcal(cal: &windhover::selfcal::SelfCalibration) {
    use windhover::selfcal::rms;
    eprintln!(
        "wind during the pattern: {:.2} m/s from {:.1} deg (speed +- {:.2} with the drag free; north {:+.2} +- {:.2}, east {:+.2} +- {:.2} m/s with it held, where the air goes)",
        cal.wind_speed_mps, cal.wind_from_deg, cal.wind_speed_se_mps, cal.wind_n.value, cal.wind_n.se, cal.wind_e.value, cal.wind_e.se
    );
    eprintln!(
        "cd_area_m2 {:.5} +- {:.5}, linear_coeff {:.4} +- {:.4}{}",
        cal.cd_area.value,
        cal.cd_area.se,
        cal.linear.value,
        cal.linear.se,
        cal.heading_bias_deg.map_or(String::new(), |b| format!(
            ", heading bias (true - reported) {:+.2} +- {:.2} deg",
            b.value, b.se
        ))
    );
    eprintln!("segment   air speed (wind)  from tilt   loo from tilt");
    for (i, (r, l)) in cal
        .residuals
        .iter()
        .zip(cal.leave_one_out.iter().map(Some).chain(std::iter::repeat(None)))
        .enumerate()
    {
        eprintln!(
            "{i:>7} {:>12.2} {:>12.2} {:>12}",
            r.0,
            r.1,
            l.map_or("-".into(), |l| format!("{:.2}", l.1))
        );
    }
    eprintln!(
        "{} segments; speed RMS {:.3} m/s on the fit, {:.3} m/s leave-one-out; normalised residual RMS {:.2}",
        cal.segments,
        rms(&cal.residuals),
        rms(&cal.leave_one_out),
        cal.normalised_rms
    );
}

/// The results file's records; a line that does not read (a torn last
/// line) is skipped and counted on stderr, for every command that reads them.
pub(super) fn read_results(results: &std::path::Path) -> anyhow::Result<Vec<windhover::point::Record>> {
    let text = std::fs::read_to_string(results).with_context(|| format!("reading {}", results.display()))?;
    let (records, torn) = windhover::results::read_records(&text);
    if torn > 0 {
        eprintln!("{}: {torn} unreadable lines skipped", results.display());
    }
    Ok(records)
}
