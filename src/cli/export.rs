//! `windhover export`: the results for a weather service, one netCDF file per flight in the WMO
//! UAS Demonstration Campaign convention, or the spreadsheet CSV. It owns the campaign ids'
//! options and where they come from (the command line over the config's `[export]`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, ValueEnum};

use super::common::{deprecated, load_config, read_results};

/// Export the results for a weather service: one netCDF file per flight
/// in the WMO UAS Demonstration Campaign convention (`--format uasdc`).
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover export --config /etc/windhover/windhover.toml -o out/ /var/lib/windhover/results.jsonl\n  \
     windhover export --operator-id 001 --airframe-id WH1 -o out/ results.jsonl\n  \
     windhover export --format csv results.jsonl > results.csv\n\n",
    "Exit codes: 0 written (the files are listed on stdout); 2 no ids, nothing to export, or unwritable output."
))]
pub(super) struct ExportArgs {
    /// Output convention.
    #[arg(long, value_enum, default_value = "uasdc")]
    format: ExportFormat,
    /// Daemon config whose `[export]` gives operator_id and airframe_id.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The campaign's operator id (3 digits); overrides the config.
    #[arg(long)]
    operator_id: Option<String>,
    /// The campaign's airframe id (1-5 letters or digits); overrides the config.
    #[arg(long)]
    airframe_id: Option<String>,
    /// Deprecated spelling of --operator-id.
    #[arg(long, hide = true, conflicts_with = "operator_id")]
    operator: Option<String>,
    /// Deprecated spelling of --airframe-id.
    #[arg(long, hide = true, conflicts_with = "airframe_id")]
    airframe: Option<String>,
    /// The folder for the files (uasdc, required), or the file (csv; default stdout).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Results file (JSON lines).
    results: PathBuf,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ExportFormat {
    /// WMO UAS Demonstration Campaign netCDF, a file per flight into the folder -o.
    Uasdc,
    /// The spreadsheet CSV (as `report --csv`), into the file -o or stdout.
    Csv,
}

/// Writes the results in the chosen convention and lists what it wrote.
pub(super) fn execute(args: ExportArgs) -> anyhow::Result<ExitCode> {
    let format = args.format;
    match format {
        ExportFormat::Csv => write_csv(&args.results, args.output),
        ExportFormat::Uasdc => write_uasdc(args),
    }
}

/// `--format csv`: the spreadsheet CSV into the file given, else stdout.
fn write_csv(results: &Path, output: Option<PathBuf>) -> anyhow::Result<ExitCode> {
    let records = read_results(results)?;
    let csv = windhover::report::to_csv(&records);
    match output {
        Some(output) => {
            std::fs::write(&output, csv).with_context(|| format!("writing {}", output.display()))?;
            println!("{}", output.display());
        }
        None => print!("{csv}"),
    }
    Ok(ExitCode::SUCCESS)
}

/// `--format uasdc`: one netCDF file per flight into the folder `-o`.
fn write_uasdc(args: ExportArgs) -> anyhow::Result<ExitCode> {
    let ExportArgs {
        format: _,
        config,
        operator_id,
        airframe_id,
        operator,
        airframe,
        output,
        results,
    } = args;
    for (old, new, used) in [
        ("--operator", "--operator-id", operator.is_some()),
        ("--airframe", "--airframe-id", airframe.is_some()),
    ] {
        if used {
            deprecated(old, new);
        }
    }
    let operator = operator_id.or(operator);
    let airframe = airframe_id.or(airframe);
    let Some(output) = output else {
        anyhow::bail!("export --format uasdc writes one file per flight: give the folder with -o DIR");
    };
    let from_config = match &config {
        Some(c) => load_config(c, None)?.export,
        None => None,
    };
    let operator = operator.or_else(|| from_config.as_ref().map(|i| i.operator_id.clone()));
    let airframe = airframe.or_else(|| from_config.as_ref().map(|i| i.airframe_id.clone()));
    let (Some(operator), Some(airframe)) = (operator, airframe) else {
        anyhow::bail!(
            "export needs the campaign's operator and airframe ids: [export] operator_id and \
             airframe_id in --config, or --operator-id and --airframe-id"
        );
    };
    let level = from_config.as_ref().map_or("c1", |i| i.processing_level.as_str());
    let ids = windhover::export::UasdcIds::new(&operator, &airframe)?.with_level(level)?;
    let records = read_results(&results)?;
    let files = windhover::export::export_uasdc(&records, &ids, &output)?;
    if files.is_empty() {
        anyhow::bail!("{}: no point with a wind to export", results.display());
    }
    for f in &files {
        println!("{}", f.path.display());
        for note in &f.left_out {
            eprintln!("{}: {note}", f.path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
