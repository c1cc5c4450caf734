//! The command line: the top-level `Cli`, the `Command` enum that names every subcommand, and
//! `dispatch`, which hands each to its own module. A subcommand's options, help text and logic
//! live in its file, the helpers several of them share in `common`; anyhow lives in this module
//! tree and in `main` only.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod adopt;
mod calibrate;
mod check_config;
mod common;
mod estimate;
mod export;
mod generate_assets;
mod measure;
mod replay;
mod report;
mod run;
mod self_calibrate;

/// The version `--version` prints: the package's and the commit it was
/// built from (build.rs).
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (", env!("WINDHOVER_COMMIT"), ")");

/// The exit codes every subcommand shares, for the end of its --help.
const EXIT_CODES: &str =
    "Exit codes: 0 done; 1 the measurement or check ran and failed (an aborted point, a refused \
                          calibration); 2 it could not run (a bad config, file or argument).";

/// Turns a multicopter into a wind sensor.
#[derive(Debug, Parser)]
#[command(name = "windhover", version = VERSION, about, after_help = EXIT_CODES)]
pub struct Cli {
    /// More logging (-v debug, -vv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

impl Cli {
    /// The default tracing filter for the chosen verbosity.
    pub fn log_level(&self) -> &'static str {
        match self.verbose {
            0 => "info",
            1 => "debug",
            _ => "trace",
        }
    }
}

// The subcommands, in the order `--help` lists them. The variants carry no
// doc comments: each subcommand's about and help text sit on its `Args`
// struct, and a variant's doc would override them. `demo`'s sit here because
// its options live with the simulator glue in `crate::demo`.
#[derive(Debug, Subcommand)]
enum Command {
    Run(run::RunArgs),
    Measure(measure::MeasureArgs),
    SelfCalibrate(self_calibrate::SelfCalibrateArgs),
    Adopt(adopt::AdoptArgs),
    /// Fly one measurement against the bundled simulator and print the result.
    #[cfg(feature = "demo")]
    #[command(after_help = concat!(
        "Examples:\n  windhover demo\n  \
         windhover demo --flavour px4 --steps 5 --wind-speed 9 --turbulence 0.8\n\n",
        "Exit codes: 0 measured; 1 the point aborted; 2 the simulator or the daemon could not start."
    ))]
    Demo(crate::demo::DemoArgs),
    Calibrate(calibrate::CalibrateArgs),
    Replay(replay::ReplayArgs),
    Report(report::ReportArgs),
    Export(export::ExportArgs),
    CheckConfig(check_config::CheckConfigArgs),
    GenerateAssets(generate_assets::GenerateAssetsArgs),
    Estimate(estimate::EstimateArgs),
}

/// Run the chosen subcommand.
pub fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    // clap takes the older value spellings as aliases without saying which
    // was given; the raw arguments tell.
    for (old, new) in [("power-vector", "power_vector")] {
        if std::env::args().any(|a| a == old || a.ends_with(&format!("={old}"))) {
            common::deprecated(old, new);
        }
    }
    match cli.command {
        Command::Run(args) => run::execute(args),
        Command::Measure(args) => measure::execute(args),
        Command::SelfCalibrate(args) => self_calibrate::execute(args),
        Command::Adopt(args) => adopt::execute(args),
        #[cfg(feature = "demo")]
        Command::Demo(args) => crate::demo::run(args),
        Command::Calibrate(args) => calibrate::execute(args),
        Command::Replay(args) => replay::execute(args),
        Command::Report(args) => report::execute(args),
        Command::Export(args) => export::execute(args),
        Command::CheckConfig(args) => check_config::execute(args),
        Command::GenerateAssets(args) => generate_assets::execute(args),
        Command::Estimate(args) => estimate::execute(args),
    }
}
