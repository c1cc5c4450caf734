//! windhover: the command line. Parses arguments, installs logging and
//! hands over to the library; nothing else lives here.

mod cli;
#[cfg(feature = "demo")]
mod demo;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    windhover::logging::init(args.log_level());
    match cli::dispatch(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("windhover: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
