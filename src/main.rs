//! windhover: the command line. Parses arguments, installs logging and
//! hands over to the library; nothing else lives here.

mod cli;
#[cfg(feature = "demo")]
mod demo;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // journald (systemd's stderr) wants plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(args.log_level())),
        )
        .init();
    match cli::dispatch(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("windhover: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
