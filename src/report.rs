//! `windhover report`: the results file as a picture and as a spreadsheet.
//!
//! Owns the rendering of results records ([`Record`]) into one SVG document
//! and into CSV. The SVG holds the vertical profile (wind speed, direction
//! and wind barbs against height above take-off) and, per point, a polar
//! plot of its steps (tilt and each motor's power against heading) that
//! shows how the windage changes with heading. Everything here is pure
//! except [`load_samples`], which reads the per-step CSVs the records name;
//! no clock reads, no network. Text is written as SVG `<text>` elements, so
//! no fonts are loaded; every text is 12 px or larger.
//!
//! This module lays out the page (title, notes, the grid of panels); its
//! children draw the profile panels, the barbs and the polar panels, and
//! write the CSV.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::point::Record;
use crate::samples::StepSample;

mod barbs;
mod csv;
mod polar;
mod profile;

use barbs::barb_panel;
use polar::{polar_header, polar_panel};
use profile::{direction_panel, height_range, speed_panel, turbulence_panel};

pub use self::csv::{load_samples, power_columns, to_csv, CSV_HEADER};
pub use barbs::barb_parts;

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The results held no records: there is nothing to draw.
    #[error("no records to report")]
    NoRecords,
    /// The plotting library failed; its own message.
    #[error("plotting failed: {0}")]
    Plot(String),
}

fn plot_err<E: std::fmt::Display>(e: E) -> ReportError {
    ReportError::Plot(e.to_string())
}

/// Stroke colours that identify elements in the SVG, for tools and tests
/// that inspect it (each is used for nothing else).
pub mod marks {
    /// The speed panel's error bars (one `<polyline>` per bar).
    pub const SPEED_ERROR_BAR: &str = "#14508C";
    /// The direction panel's error bars (one `<polyline>` per bar).
    pub const DIRECTION_ERROR_BAR: &str = "#196E19";
    /// The outer ring of a polar panel (one `<circle>` per panel).
    pub const POLAR_RIM: &str = "#606060";
}

// Colours; SPEED_BAR, DIRECTION_BAR and POLAR_RIM must match `marks`.
const SPEED: RGBColor = RGBColor(31, 119, 180);
const SPEED_BAR: RGBColor = RGBColor(0x14, 0x50, 0x8C);
const DIRECTION: RGBColor = RGBColor(44, 160, 44);
const DIRECTION_BAR: RGBColor = RGBColor(0x19, 0x6E, 0x19);
const PAPER: RGBColor = RGBColor(230, 110, 0);
const TURBULENCE: RGBColor = RGBColor(148, 103, 189);
const TURBULENCE_BAR: RGBColor = RGBColor(0x5E, 0x3C, 0x85);
const RIM: RGBColor = RGBColor(0x50, 0x50, 0x50);
const POLAR_RIM: RGBColor = RGBColor(0x60, 0x60, 0x60);
const GRID: RGBColor = RGBColor(215, 215, 215);
const INK: RGBColor = RGBColor(20, 20, 20);
const MOTOR_COLOURS: [RGBColor; 8] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

const FONT: &str = "sans-serif";
// plotters' SVG backend writes font-size = size / 1.24: 16 -> 12.9 px.
const TITLE: u32 = 28;
const CAPTION: u32 = 22;
const DESC: u32 = 18;
const LABEL: u32 = 16;

const WIDTH: u32 = 1500;
const TITLE_H: u32 = 50;
const PROFILE_H: u32 = 580;
const NOTE_LINE_H: u32 = 24;
const POLAR_HEAD_H: u32 = 80;
const POLAR_COLS: usize = 4;
const POLAR_H: u32 = 420;
const MAX_NOTE_LINES: usize = 8;

/// A record's number in the report (its 1-based position in the file),
/// used to tie the barbs to the polar panels.
type Numbered<'a> = (usize, &'a Record);

/// The SVG document of `records` without per-motor power (the polar
/// panels then show tilt only). See [`render_svg_with_samples`].
pub fn render_svg(records: &[Record]) -> Result<String, ReportError> {
    render_svg_with_samples(records, &vec![None; records.len()])
}

/// The SVG document: title; speed, direction and barbs against height
/// above take-off for the records with an estimate; a note listing the
/// records without one; one polar panel per record. `samples[i]` are the
/// step samples of `records[i]` (see [`load_samples`]); missing entries
/// mean no power curves for that point.
pub fn render_svg_with_samples(
    records: &[Record],
    samples: &[Option<Vec<StepSample>>],
) -> Result<String, ReportError> {
    if records.is_empty() {
        return Err(ReportError::NoRecords);
    }
    let numbered: Vec<Numbered> = records.iter().enumerate().map(|(i, r)| (i + 1, r)).collect();
    let ok: Vec<Numbered> = numbered
        .iter()
        .copied()
        .filter(|(_, r)| r.speed_mps.is_some_and(f64::is_finite) && r.alt_m_rel.is_finite())
        .collect();
    let notes = note_lines(&numbered, &ok);
    let rows = records.len().div_ceil(POLAR_COLS);
    let note_h = NOTE_LINE_H * notes.len() as u32 + 16;
    let height = TITLE_H + PROFILE_H + note_h + POLAR_HEAD_H + POLAR_H * rows as u32;

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (title, rest) = root.split_vertically(TITLE_H);
        title
            .draw(&Text::new(
                title_text(records, ok.len()),
                (WIDTH as i32 / 2, TITLE_H as i32 / 2),
                text_style(TITLE, HPos::Center, VPos::Center),
            ))
            .map_err(plot_err)?;

        let (profile, rest) = rest.split_vertically(PROFILE_H);
        // The turbulence's panel where a point has one.
        let turbulent = ok.iter().any(|(_, r)| r.turbulence.is_some());
        let panels = profile.split_evenly((1, if turbulent { 4 } else { 3 }));
        let heights = height_range(&ok);
        speed_panel(&panels[0], &ok, heights)?;
        direction_panel(&panels[1], &ok, heights)?;
        if turbulent {
            turbulence_panel(&panels[2], &ok, heights)?;
        }
        barb_panel(&panels[panels.len() - 1], &ok, heights)?;

        let (note, rest) = rest.split_vertically(note_h);
        for (i, line) in notes.iter().enumerate() {
            note.draw(&Text::new(
                line.as_str(),
                (20, 8 + NOTE_LINE_H as i32 * i as i32),
                text_style(LABEL, HPos::Left, VPos::Top),
            ))
            .map_err(plot_err)?;
        }

        let (head, grid) = rest.split_vertically(POLAR_HEAD_H);
        let motors = samples
            .iter()
            .flatten()
            .flat_map(|s| s.iter().map(|st| st.power.len()))
            .max()
            .unwrap_or(0);
        polar_header(&head, motors)?;
        let cells = grid.split_evenly((rows, POLAR_COLS));
        for ((n, r), cell) in numbered.iter().zip(&cells) {
            let s = samples.get(n - 1).and_then(|s| s.as_deref());
            polar_panel(cell, *n, r, s)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

fn text_style(size: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font())
        .color(&INK)
        .pos(Pos::new(h, v))
}

fn title_text(records: &[Record], ok: usize) -> String {
    let first = records.first().map_or("", |r| r.time_utc.as_str());
    let last = records.last().map_or("", |r| r.time_utc.as_str());
    let when = if first == last {
        first.to_string()
    } else {
        format!("{first} to {last}")
    };
    format!(
        "Wind profile: {} points ({} with an estimate), {}",
        records.len(),
        ok,
        when
    )
}

fn note_lines(all: &[Numbered], ok: &[Numbered]) -> Vec<String> {
    let mut lines = vec![
        "Height is above take-off. Numbers #k are the records' order in the results file; \
         each has a polar panel below."
            .to_string(),
    ];
    let skipped: Vec<&Numbered> = all
        .iter()
        .filter(|(n, _)| !ok.iter().any(|(m, _)| m == n))
        .collect();
    if skipped.is_empty() {
        lines.push(format!("All {} points have an estimate.", all.len()));
    } else {
        lines.push(format!(
            "Not in the profile ({} without an estimate):",
            skipped.len()
        ));
        for (i, (n, r)) in skipped.iter().enumerate() {
            if i + 3 > MAX_NOTE_LINES {
                lines.push(format!("... and {} more", skipped.len() - i));
                break;
            }
            let mut status = r.status.to_string();
            if status.chars().count() > 140 {
                status = status.chars().take(137).collect::<String>() + "...";
            }
            lines.push(format!(
                "  #{n} at {:.1} m, {}: {status}",
                r.alt_m_rel, r.time_utc
            ));
        }
    }
    lines
}

fn fmt_height(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}
