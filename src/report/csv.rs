//! The report's files as text. Owns the records as a spreadsheet CSV, and
//! reading back the per-step sample CSVs the records name, for the polar
//! panels.

use std::borrow::Cow;
use std::path::Path;

use crate::point::Record;
use crate::samples::{parse_csv, StepSample};

/// The step samples of each record: `records[i].samples_file`, relative to
/// the folder of `results_path`, parsed with as many motors as the header
/// has `p<N>` columns. None where a record names no file or the file cannot
/// be read or parsed (logged as a warning): the report then shows no power
/// curves for that point.
pub fn load_samples(results_path: &Path, records: &[Record]) -> Vec<Option<Vec<StepSample>>> {
    let dir = results_path.parent().unwrap_or_else(|| Path::new("."));
    records
        .iter()
        .map(|r| {
            let path = dir.join(r.samples_file.as_deref()?);
            let text = std::fs::read_to_string(&path)
                .map_err(|e| tracing::warn!("report: {}: {e}", path.display()))
                .ok()?;
            parse_csv(&text, power_columns(&text))
                .map_err(|e| tracing::warn!("report: {}: {e}", path.display()))
                .ok()
        })
        .collect()
}

/// How many `p<N>` (per-motor power) columns the header of a samples CSV
/// has (its first line that is neither blank nor a `#` comment).
pub fn power_columns(csv: &str) -> usize {
    csv.lines()
        .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map_or(0, |header| {
            header
                .split(',')
                .map(str::trim)
                .filter(|c| {
                    c.strip_prefix('p')
                        .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
                })
                .count()
        })
}

/// The CSV header of [`to_csv`].
pub const CSV_HEADER: &str = "time_utc,lat_deg,lon_deg,alt_m_msl,alt_m_rel,speed_mps,from_deg,wind_n_mps,\
wind_e_mps,speed_sd_mps,from_sd_deg,speed_se_mps,from_se_deg,speed_model,direction_method,power_signal,\
paper_speed_mps,paper_from_deg,steps,duration_s,status";

/// The records as a spreadsheet CSV: [`CSV_HEADER`], then one line per
/// record ("\n" line ends). A missing or non-finite number is an empty
/// field; a field with a comma, quote or line break is quoted, its quotes
/// doubled (RFC 4180).
pub fn to_csv(records: &[Record]) -> String {
    let num = |v: f64| {
        if v.is_finite() {
            v.to_string()
        } else {
            String::new()
        }
    };
    let opt = |v: Option<f64>| v.map_or(String::new(), num);
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    for r in records {
        let fields: [String; 21] = [
            r.time_utc.clone(),
            num(r.lat_deg),
            num(r.lon_deg),
            num(r.alt_m_msl),
            num(r.alt_m_rel),
            opt(r.speed_mps),
            opt(r.from_deg),
            opt(r.wind_n_mps),
            opt(r.wind_e_mps),
            opt(r.speed_sd_mps),
            opt(r.from_sd_deg),
            opt(r.speed_se_mps),
            opt(r.from_se_deg),
            r.speed_model.as_str().to_string(),
            r.direction_method.as_str().to_string(),
            r.power_signal.as_str().to_string(),
            opt(r.paper.speed_mps),
            opt(r.paper.from_deg),
            r.steps.len().to_string(),
            num(r.duration_s),
            r.status.to_string(),
        ];
        let line: Vec<Cow<str>> = fields.iter().map(|f| csv_field(f)).collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    out
}

fn csv_field(s: &str) -> Cow<'_, str> {
    if s.contains([',', '"', '\n', '\r']) {
        Cow::Owned(format!("\"{}\"", s.replace('"', "\"\"")))
    } else {
        Cow::Borrowed(s)
    }
}
