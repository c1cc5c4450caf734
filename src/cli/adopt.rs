//! `windhover adopt`: make a calibrated airframe the one a daemon config flies with. It owns
//! the swap: the airframe must load, the config's `[airframe] file` is replaced (the old file
//! kept beside it) and put back if the config no longer loads.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;

use windhover::airframe::Airframe;
use windhover::config::DaemonConfig;

/// Make a calibrated airframe (what `self-calibrate` or `calibrate`
/// wrote) the one a daemon config flies with: it replaces the file the
/// config's `[airframe] file` names, the old one kept beside it.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  sudo windhover adopt --config /etc/windhover/windhover.toml /var/lib/windhover/airframe-selfcal-20261223T101500Z.toml\n  \
     windhover adopt --config windhover.toml calibrated.toml\n\n",
    "Then restart the daemon (systemctl restart windhover). ",
    "Exit codes: 0 adopted; 2 the airframe or the config does not load (nothing is changed)."
))]
pub(super) struct AdoptArgs {
    /// Daemon config TOML whose airframe is replaced.
    #[arg(long)]
    config: PathBuf,
    /// The calibrated airframe TOML.
    airframe: PathBuf,
}

/// The airframe must load, the config's `[airframe] file` is replaced by
/// it (the old file kept as `<name>.before-<time>`), and the config must
/// still load; else the old file is put back.
pub(super) fn execute(args: AdoptArgs) -> anyhow::Result<ExitCode> {
    let (config, airframe) = (args.config.as_path(), args.airframe.as_path());
    let text =
        std::fs::read_to_string(airframe).with_context(|| format!("reading {}", airframe.display()))?;
    let af = Airframe::from_str(airframe, &text)?;
    DaemonConfig::load(config)?;
    let cfg_text =
        std::fs::read_to_string(config).with_context(|| format!("reading {}", config.display()))?;
    let raw: toml::Table = toml::from_str(&cfg_text).with_context(|| config.display().to_string())?;
    let Some(file) = raw
        .get("airframe")
        .and_then(|a| a.get("file"))
        .and_then(|f| f.as_str())
    else {
        anyhow::bail!(
            "{}: its airframe is written inline under [airframe]; adopt needs `[airframe] file = \"...\"`",
            config.display()
        );
    };
    let target = config.parent().unwrap_or(Path::new(".")).join(file);
    if std::fs::canonicalize(&target).ok() == std::fs::canonicalize(airframe).ok() {
        println!("{}: already the config's airframe", target.display());
        return Ok(ExitCode::SUCCESS);
    }
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let backup = target.with_file_name(format!(
        "{}.before-{stamp}",
        target
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("airframe.toml")
    ));
    let had_old = target.exists();
    if had_old {
        std::fs::copy(&target, &backup)
            .with_context(|| format!("keeping {} as {}", target.display(), backup.display()))?;
    }
    std::fs::write(&target, &text).with_context(|| format!("writing {}", target.display()))?;
    if let Err(e) = DaemonConfig::load(config) {
        if had_old {
            std::fs::copy(&backup, &target).with_context(|| format!("restoring {}", target.display()))?;
        }
        anyhow::bail!(
            "{}: does not load with the adopted airframe, left as it was: {e}",
            config.display()
        );
    }
    println!(
        "adopted {} as {} ({}{}); restart the daemon to fly with it (systemctl restart windhover)",
        airframe.display(),
        target.display(),
        af.name,
        if had_old {
            format!("; the old one kept as {}", backup.display())
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}
