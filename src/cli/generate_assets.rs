//! `windhover generate-assets` (hidden): the man pages, one per visible subcommand, and the bash,
//! zsh and fish completions, written from the clap definitions. They are for packaging:
//! `.ci/deb-check` installs them from the folder given.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, CommandFactory};

use super::Cli;

/// Write the man pages (one per subcommand) and the bash, zsh and fish
/// completions into DIR/man and DIR/completions, for packaging.
#[derive(Debug, Args)]
#[command(hide = true)]
pub(super) struct GenerateAssetsArgs {
    /// The folder.
    dir: PathBuf,
}

/// Writes DIR/man/*.1 and DIR/completions/*.
pub(super) fn execute(args: GenerateAssetsArgs) -> anyhow::Result<ExitCode> {
    let dir = args.dir.as_path();
    let man = dir.join("man");
    let completions = dir.join("completions");
    for d in [&man, &completions] {
        std::fs::create_dir_all(d).with_context(|| d.display().to_string())?;
    }
    let cmd = Cli::command();
    let write_man = |name: &str, c: clap::Command| -> anyhow::Result<()> {
        let mut out = Vec::new();
        clap_mangen::Man::new(c.name(name.to_string())).render(&mut out)?;
        let p = man.join(format!("{name}.1"));
        std::fs::write(&p, out).with_context(|| p.display().to_string())?;
        Ok(())
    };
    write_man("windhover", cmd.clone())?;
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        write_man(&format!("windhover-{}", sub.get_name()), sub.clone())?;
    }
    for (shell, file) in [
        (clap_complete::Shell::Bash, "windhover"),
        (clap_complete::Shell::Zsh, "_windhover"),
        (clap_complete::Shell::Fish, "windhover.fish"),
    ] {
        let mut out = Vec::new();
        clap_complete::generate(shell, &mut Cli::command(), "windhover", &mut out);
        let p = completions.join(file);
        std::fs::write(&p, out).with_context(|| p.display().to_string())?;
    }
    Ok(ExitCode::SUCCESS)
}
