//! `windhover report`: the vertical profile as an SVG picture, or the results as CSV for
//! spreadsheets. It owns the subcommand's options and where the output goes; the rendering is
//! the library's `report`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;

/// The vertical profile as a picture (SVG), or the results as CSV for spreadsheets.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover report /var/lib/windhover/results.jsonl -o profile.svg\n  \
     windhover report --csv results.jsonl > results.csv\n\n",
    "Exit codes: 0 written; 2 unreadable results or output."
))]
pub(super) struct ReportArgs {
    /// Results file (JSON lines).
    results: PathBuf,
    /// Output file (SVG; CSV with --csv); default stdout.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Write CSV instead of SVG.
    #[arg(long)]
    csv: bool,
}

/// Writes the picture or the CSV to the file given, else stdout.
pub(super) fn execute(args: ReportArgs) -> anyhow::Result<ExitCode> {
    let ReportArgs { results, output, csv } = args;
    let records = super::common::read_results(&results)?;
    let body = if csv {
        windhover::report::to_csv(&records)
    } else {
        let samples = windhover::report::load_samples(&results, &records);
        windhover::report::render_svg_with_samples(&records, &samples)?
    };
    match output {
        Some(p) => std::fs::write(&p, body).with_context(|| p.display().to_string())?,
        None => print!("{body}"),
    }
    Ok(ExitCode::SUCCESS)
}
