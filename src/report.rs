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

use std::borrow::Cow;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::estimator::circular::wrap_180;
use crate::point::Record;
use crate::samples::{parse_csv, StepSample};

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

/// The legend box every profile panel uses: upper left, on a near-white ground.
fn draw_legend<'a, DB, CT>(chart: &mut ChartContext<'a, DB, CT>) -> Result<(), ReportError>
where
    DB: DrawingBackend + 'a,
    CT: plotters::coord::CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font((FONT, LABEL))
        .background_style(WHITE.mix(0.9))
        .border_style(RIM)
        .draw()
        .map_err(plot_err)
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
        let panels = profile.split_evenly((1, 3));
        let heights = height_range(&ok);
        speed_panel(&panels[0], &ok, heights)?;
        direction_panel(&panels[1], &ok, heights)?;
        barb_panel(&panels[2], &ok, heights)?;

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

/// The height axis shared by the profile panels: from take-off (or below,
/// if a point is lower) to a little above the highest point.
fn height_range(ok: &[Numbered]) -> (f64, f64) {
    let lo = ok.iter().map(|(_, r)| r.alt_m_rel).fold(f64::INFINITY, f64::min);
    let hi = ok
        .iter()
        .map(|(_, r)| r.alt_m_rel)
        .fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 10.0);
    }
    let base = lo.min(0.0);
    let span = (hi - base).max(5.0);
    let bottom = if lo < 0.0 { lo - 0.05 * span } else { 0.0 };
    (bottom, hi + 0.16 * span)
}

/// An error bar along x at height y, with caps, as one path.
fn hbar(x: f64, e: f64, y: f64, cap: f64) -> Vec<(f64, f64)> {
    vec![
        (x - e, y - cap),
        (x - e, y + cap),
        (x - e, y),
        (x + e, y),
        (x + e, y + cap),
        (x + e, y - cap),
    ]
}

fn speed_err(r: &Record) -> Option<f64> {
    r.speed_se_mps
        .filter(|e| e.is_finite())
        .or(r.speed_sd_mps.filter(|e| e.is_finite()))
}

fn speed_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    ok: &[Numbered],
    (ylo, yhi): (f64, f64),
) -> Result<(), ReportError> {
    let mut xmax: f64 = 1.0;
    for (_, r) in ok {
        let s = r.speed_mps.unwrap_or(0.0);
        xmax = xmax.max(s + speed_err(r).unwrap_or(0.0));
        if let Some(p) = r.paper.speed_mps.filter(|p| p.is_finite()) {
            xmax = xmax.max(p);
        }
    }
    let xmax = xmax * 1.15;
    let mut chart = ChartBuilder::on(area)
        .caption("Wind speed", (FONT, CAPTION))
        .margin(14)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..xmax, ylo..yhi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("wind speed (m/s)")
        .y_desc("height above take-off (m)")
        .y_label_formatter(&fmt_height)
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, DESC))
        .light_line_style(WHITE)
        .bold_line_style(GRID)
        .draw()
        .map_err(plot_err)?;
    let cap = 0.012 * (yhi - ylo);
    let mut line: Vec<(f64, f64)> = ok
        .iter()
        .map(|(_, r)| (r.speed_mps.unwrap_or(0.0), r.alt_m_rel))
        .collect();
    line.sort_by(|a, b| a.1.total_cmp(&b.1));
    chart
        .draw_series(LineSeries::new(line, SPEED.mix(0.5).stroke_width(1)))
        .map_err(plot_err)?;
    chart
        .draw_series(ok.iter().filter_map(|(_, r)| {
            let e = speed_err(r)?;
            Some(PathElement::new(
                hbar(r.speed_mps.unwrap_or(0.0), e, r.alt_m_rel, cap),
                SPEED_BAR.stroke_width(2),
            ))
        }))
        .map_err(plot_err)?;
    chart
        .draw_series(
            ok.iter()
                .map(|(_, r)| Circle::new((r.speed_mps.unwrap_or(0.0), r.alt_m_rel), 5, SPEED.filled())),
        )
        .map_err(plot_err)?
        .label("windhover, bar = ±1 SE")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, SPEED.filled()));
    chart
        .draw_series(ok.iter().filter_map(|(_, r)| {
            let p = r.paper.speed_mps.filter(|p| p.is_finite())?;
            Some(Cross::new((p, r.alt_m_rel), 6, PAPER.stroke_width(2)))
        }))
        .map_err(plot_err)?
        .label("paper, eq. 12")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, PAPER.stroke_width(2)));
    draw_legend(&mut chart)
}

/// Circular mean of directions, degrees (None for an empty set or a null
/// resultant).
fn circular_mean(dirs: impl Iterator<Item = f64>) -> Option<f64> {
    dirs.collect::<windhover_core::estimator::circular::AngleSum>()
        .mean_if_defined()
}

/// The direction axis: directions are unwrapped around their circular mean
/// so a profile that crosses north stays continuous; tick labels are taken
/// mod 360. Returns (centre, lo, hi).
fn direction_range(ok: &[Numbered]) -> (f64, f64, f64) {
    let centre = circular_mean(ok.iter().filter_map(|(_, r)| r.from_deg)).unwrap_or(180.0);
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, r) in ok {
        if let Some(d) = r.from_deg {
            let u = centre + wrap_180(d - centre);
            let e = r.from_se_deg.filter(|e| e.is_finite()).unwrap_or(0.0);
            lo = lo.min(u - e);
            hi = hi.max(u + e);
        }
        if let Some(p) = r.paper.from_deg.filter(|p| p.is_finite()) {
            let u = centre + wrap_180(p - centre);
            lo = lo.min(u);
            hi = hi.max(u);
        }
    }
    if !lo.is_finite() {
        return (180.0, 0.0, 360.0);
    }
    let mid = (lo + hi) / 2.0;
    let half = ((hi - lo) / 2.0 * 1.15).max(20.0);
    let (lo, hi) = (
        ((mid - half) / 5.0).floor() * 5.0,
        ((mid + half) / 5.0).ceil() * 5.0,
    );
    if hi - lo >= 360.0 {
        (centre, centre - 180.0, centre + 180.0)
    } else {
        (centre, lo, hi)
    }
}

/// Tick positions for the (unwrapped) direction axis, at a step that
/// divides 360 so the labels stay round after wrapping.
fn direction_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let step = [5.0, 10.0, 15.0, 30.0, 45.0, 90.0]
        .into_iter()
        .find(|s| (hi - lo) / s <= 8.0)
        .unwrap_or(90.0);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn direction_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    ok: &[Numbered],
    (ylo, yhi): (f64, f64),
) -> Result<(), ReportError> {
    let (centre, xlo, xhi) = direction_range(ok);
    let unwrap = |d: f64| centre + wrap_180(d - centre);
    let mut chart = ChartBuilder::on(area)
        .caption("Wind direction (from)", (FONT, CAPTION))
        .margin(14)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d(xlo..xhi, ylo..yhi)
        .map_err(plot_err)?;
    // plotters would put ticks at 50s and 100s, which read badly mod 360:
    // these ticks are drawn here, at a step that divides 360.
    chart
        .configure_mesh()
        .x_labels(0)
        .x_desc("wind from (deg, clockwise from north)")
        .y_desc("height above take-off (m)")
        .y_label_formatter(&fmt_height)
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, DESC))
        .light_line_style(WHITE)
        .bold_line_style(GRID)
        .draw()
        .map_err(plot_err)?;
    let base = area.get_base_pixel();
    for t in direction_ticks(xlo, xhi) {
        chart
            .draw_series(std::iter::once(PathElement::new(vec![(t, ylo), (t, yhi)], GRID)))
            .map_err(plot_err)?;
        let (x, y) = chart.backend_coord(&(t, ylo));
        let (x, y) = (x - base.0, y - base.1);
        area.draw(&PathElement::new(vec![(x, y), (x, y + 5)], INK))
            .map_err(plot_err)?;
        area.draw(&Text::new(
            format!("{:.0}", t.rem_euclid(360.0)),
            (x, y + 8),
            text_style(LABEL, HPos::Center, VPos::Top),
        ))
        .map_err(plot_err)?;
    }
    let cap = 0.012 * (yhi - ylo);
    let pts: Vec<(f64, f64, Option<f64>)> = ok
        .iter()
        .filter_map(|(_, r)| {
            Some((
                unwrap(r.from_deg?),
                r.alt_m_rel,
                r.from_se_deg.filter(|e| e.is_finite()),
            ))
        })
        .collect();
    let mut line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
    line.sort_by(|a, b| a.1.total_cmp(&b.1));
    chart
        .draw_series(LineSeries::new(line, DIRECTION.mix(0.5).stroke_width(1)))
        .map_err(plot_err)?;
    chart
        .draw_series(pts.iter().filter_map(|&(d, h, e)| {
            Some(PathElement::new(
                hbar(d, e?, h, cap),
                DIRECTION_BAR.stroke_width(2),
            ))
        }))
        .map_err(plot_err)?;
    chart
        .draw_series(
            pts.iter()
                .map(|&(d, h, _)| Circle::new((d, h), 5, DIRECTION.filled())),
        )
        .map_err(plot_err)?
        .label("windhover, bar = ±1 SE")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, DIRECTION.filled()));
    chart
        .draw_series(ok.iter().filter_map(|(_, r)| {
            let p = r.paper.from_deg.filter(|p| p.is_finite())?;
            Some(Cross::new((unwrap(p), r.alt_m_rel), 6, PAPER.stroke_width(2)))
        }))
        .map_err(plot_err)?
        .label("paper, eq. 14 as written")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, PAPER.stroke_width(2)));
    draw_legend(&mut chart)
}

/// A wind barb's glyphs for a speed in m/s, rounded to the nearest 2.5 m/s:
/// (pennants of 25 m/s, full barbs of 5 m/s, half barbs of 2.5 m/s). A
/// speed that rounds to zero (below 1.25 m/s) is calm: (0, 0, 0).
pub fn barb_parts(speed_mps: f64) -> (u32, u32, u32) {
    if !speed_mps.is_finite() || speed_mps <= 0.0 {
        return (0, 0, 0);
    }
    // Saturating float-to-int cast; a speed this large is nonsense anyway.
    let units = (speed_mps / 2.5).round().min(10_000.0) as u32;
    (units / 10, (units % 10) / 2, units % 2)
}

/// The glyph of one wind barb in pixel offsets from the station (screen
/// y grows downwards). The staff points to where the wind comes from
/// (north up); barbs and pennants sit at its far end on the clockwise side
/// (Northern Hemisphere convention: low pressure on that side).
struct BarbGlyph {
    /// Staff and barbs, each a polyline.
    lines: Vec<Vec<(i32, i32)>>,
    /// Pennants, each a filled triangle.
    pennants: Vec<Vec<(i32, i32)>>,
    /// Calm: no staff, a ring around the station.
    calm: bool,
}

fn barb_glyph(speed_mps: f64, from_deg: f64) -> BarbGlyph {
    const STAFF: f64 = 46.0;
    const BARB: f64 = 20.0;
    const STEP: f64 = 8.0;
    const PENNANT: f64 = 10.0;
    let (pennants, full, half) = barb_parts(speed_mps);
    if pennants + full + half == 0 {
        return BarbGlyph {
            lines: Vec::new(),
            pennants: Vec::new(),
            calm: true,
        };
    }
    let t = from_deg.to_radians();
    let u = (t.sin(), -t.cos()); // along the staff, towards the wind's source
    let v = (t.cos(), t.sin()); // clockwise of it
    let needed = pennants as f64 * (PENNANT + 2.0) + (full + half) as f64 * STEP + 12.0;
    let staff = STAFF.max(needed + 10.0);
    let px = |along: f64, out: f64| -> (i32, i32) {
        (
            (along * u.0 + out * v.0).round() as i32,
            (along * u.1 + out * v.1).round() as i32,
        )
    };
    // A barb leans towards the staff's far end by 20 degrees off the normal.
    let (lean_out, lean_along) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
    let mut lines = vec![vec![(0, 0), px(staff, 0.0)]];
    let mut tri = Vec::new();
    let mut s = staff; // position along the staff, from the station
    for _ in 0..pennants {
        tri.push(vec![
            px(s, 0.0),
            px(s + BARB * lean_along, BARB * lean_out),
            px(s - PENNANT, 0.0),
        ]);
        s -= PENNANT + 2.0;
    }
    for _ in 0..full {
        lines.push(vec![px(s, 0.0), px(s + BARB * lean_along, BARB * lean_out)]);
        s -= STEP;
    }
    if half > 0 {
        if pennants + full == 0 {
            // A lone half barb stands off the end, so it is not read as a full one.
            s -= STEP;
        }
        let b = BARB / 2.0;
        lines.push(vec![px(s, 0.0), px(s + b * lean_along, b * lean_out)]);
    }
    BarbGlyph {
        lines,
        pennants: tri,
        calm: false,
    }
}

fn barb_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    ok: &[Numbered],
    (ylo, yhi): (f64, f64),
) -> Result<(), ReportError> {
    let mut chart = ChartBuilder::on(area)
        .caption("Wind barbs (north up)", (FONT, CAPTION))
        .margin(14)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, ylo..yhi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .x_desc("half barb 2.5, full 5, pennant 25 m/s")
        .y_desc("height above take-off (m)")
        .y_label_formatter(&fmt_height)
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, DESC))
        .light_line_style(WHITE)
        .bold_line_style(GRID)
        .draw()
        .map_err(plot_err)?;
    // Points closer than the glyph size in height go side by side.
    let px_per_m =
        (chart.backend_coord(&(0.5, ylo)).1 - chart.backend_coord(&(0.5, yhi)).1).abs() as f64 / (yhi - ylo);
    let mut order: Vec<&Numbered> = ok.iter().collect();
    order.sort_by(|a, b| a.1.alt_m_rel.total_cmp(&b.1.alt_m_rel));
    let columns = [0.5, 0.25, 0.75, 0.12, 0.38, 0.62, 0.88];
    let mut placed: Vec<(usize, f64)> = Vec::new(); // (column, height)
    let area = chart.plotting_area();
    for (n, r) in order {
        let h = r.alt_m_rel;
        let col = (0..columns.len())
            .find(|c| {
                placed
                    .iter()
                    .all(|(pc, ph)| pc != c || (ph - h).abs() * px_per_m > 60.0)
            })
            .unwrap_or(0);
        placed.push((col, h));
        let at = (columns[col], h);
        let glyph = barb_glyph(r.speed_mps.unwrap_or(0.0), r.from_deg.unwrap_or(0.0));
        let style = INK.stroke_width(2);
        for l in glyph.lines {
            area.draw(&(EmptyElement::at(at) + PathElement::new(l, style)))
                .map_err(plot_err)?;
        }
        for p in glyph.pennants {
            area.draw(&(EmptyElement::at(at) + Polygon::new(p, INK.filled())))
                .map_err(plot_err)?;
        }
        if glyph.calm {
            area.draw(&(EmptyElement::at(at) + Circle::new((0, 0), 8, INK.stroke_width(2))))
                .map_err(plot_err)?;
        }
        area.draw(&(EmptyElement::at(at) + Circle::new((0, 0), 3, INK.filled())))
            .map_err(plot_err)?;
        // The number goes level with the station, on the side the staff
        // does not lean to (barbs are at the staff's far end, clear of it).
        let east = r.from_deg.unwrap_or(0.0).to_radians().sin() > 0.2;
        let (dx, anchor) = if east {
            (-10, HPos::Right)
        } else {
            (10, HPos::Left)
        };
        area.draw(
            &(EmptyElement::at(at)
                + Text::new(format!("#{n}"), (dx, 0), text_style(LABEL, anchor, VPos::Center))),
        )
        .map_err(plot_err)?;
    }
    Ok(())
}

fn polar_header(area: &DrawingArea<SVGBackend, Shift>, motors: usize) -> Result<(), ReportError> {
    area.draw(&Text::new(
        "Steps against heading: thrust tilt and each motor's power, as % above or below \
         its own mean over the turn",
        (20, 12),
        text_style(CAPTION, HPos::Left, VPos::Top),
    ))
    .map_err(plot_err)?;
    let y = 56;
    let mut x = 20;
    area.draw(&PathElement::new(vec![(x, y), (x + 30, y)], INK.stroke_width(3)))
        .map_err(plot_err)?;
    area.draw(&Text::new(
        "tilt",
        (x + 36, y),
        text_style(LABEL, HPos::Left, VPos::Center),
    ))
    .map_err(plot_err)?;
    x += 100;
    for m in 0..motors {
        let c = MOTOR_COLOURS[m % MOTOR_COLOURS.len()];
        area.draw(&PathElement::new(vec![(x, y), (x + 30, y)], c.stroke_width(2)))
            .map_err(plot_err)?;
        area.draw(&Text::new(
            format!("motor {}", m + 1),
            (x + 36, y),
            text_style(LABEL, HPos::Left, VPos::Center),
        ))
        .map_err(plot_err)?;
        x += 120;
    }
    area.draw(&Polygon::new(
        vec![(x, y - 7), (x + 12, y - 7), (x + 6, y + 5)],
        INK.filled(),
    ))
    .map_err(plot_err)?;
    area.draw(&Text::new(
        "where the wind comes from;  angle = heading (deg, north up);  thick ring = 0 %",
        (x + 20, y),
        text_style(LABEL, HPos::Left, VPos::Center),
    ))
    .map_err(plot_err)?;
    Ok(())
}

/// A round number >= x from 1, 2, 5 x 10^k (x > 0).
fn nice_ceil(x: f64) -> f64 {
    let k = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * k)
        .find(|v| *v >= x * (1.0 - 1e-12))
        .unwrap_or(10.0 * k)
}

/// (heading, value / mean - 1 in %) of the finite pairs; None when fewer
/// than two or the mean is not positive.
fn normalised(pairs: impl Iterator<Item = (f64, f64)>) -> Option<Vec<(f64, f64)>> {
    let mut v: Vec<(f64, f64)> = pairs.filter(|(h, x)| h.is_finite() && x.is_finite()).collect();
    if v.len() < 2 {
        return None;
    }
    let mean = v.iter().map(|p| p.1).sum::<f64>() / v.len() as f64;
    if mean.is_nan() || mean <= 0.0 {
        return None;
    }
    for p in &mut v {
        p.1 = (p.1 / mean - 1.0) * 100.0;
    }
    v.sort_by(|a, b| a.0.rem_euclid(360.0).total_cmp(&b.0.rem_euclid(360.0)));
    Some(v)
}

fn power_unit(signal: &str) -> &'static str {
    match signal {
        "esc_power" => " W",
        "esc_rpm" => " rpm",
        "servo_pwm" => " us PWM",
        _ => "",
    }
}

fn polar_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    n: usize,
    r: &Record,
    samples: Option<&[StepSample]>,
) -> Result<(), ReportError> {
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let head = match (r.speed_mps, r.from_deg) {
        (Some(s), Some(d)) => format!("#{n}  {:.1} m:  {s:.1} m/s from {d:.0} deg", r.alt_m_rel),
        _ => format!("#{n}  {:.1} m:  no estimate", r.alt_m_rel),
    };
    area.draw(&Text::new(
        head,
        (w / 2, 6),
        text_style(DESC, HPos::Center, VPos::Top),
    ))
    .map_err(plot_err)?;

    let tilt_src: Vec<(f64, f64)> = if r.steps.is_empty() {
        samples
            .unwrap_or_default()
            .iter()
            .map(|s| {
                let c = s.roll_deg.to_radians().cos() * s.pitch_deg.to_radians().cos();
                (s.heading_deg, c.clamp(-1.0, 1.0).acos().to_degrees())
            })
            .collect()
    } else {
        r.steps.iter().map(|s| (s.heading_deg, s.tilt_deg)).collect()
    };
    let mean_tilt = tilt_src.iter().map(|p| p.1).sum::<f64>() / tilt_src.len().max(1) as f64;
    let tilt = normalised(tilt_src.iter().copied());
    let motors = samples.map_or(0, |s| s.iter().map(|st| st.power.len()).max().unwrap_or(0));
    let mut power: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
    let mut mean_power = Vec::new();
    for m in 0..motors {
        let pairs = samples
            .unwrap_or_default()
            .iter()
            .map(|s| (s.heading_deg, s.power.get(m).copied().unwrap_or(f64::NAN)));
        let raw: Vec<f64> = pairs.clone().map(|p| p.1).filter(|x| x.is_finite()).collect();
        if let Some(v) = normalised(pairs) {
            mean_power.push(raw.iter().sum::<f64>() / raw.len() as f64);
            power.push((m, v));
        }
    }
    let sub = if tilt.is_none() && power.is_empty() {
        let kind = if r.status.is_ok() { "ok" } else { "aborted" };
        format!("no steps to show: {kind} (see the note above)")
    } else if mean_power.is_empty() {
        format!("mean tilt {mean_tilt:.1} deg; no per-motor power")
    } else {
        let mp = mean_power.iter().sum::<f64>() / mean_power.len() as f64;
        format!(
            "mean tilt {mean_tilt:.1} deg, mean power {mp:.0}{}",
            power_unit(r.power_signal.as_str())
        )
    };
    area.draw(&Text::new(
        sub,
        (w / 2, 32),
        text_style(LABEL, HPos::Center, VPos::Top),
    ))
    .map_err(plot_err)?;

    let (top, bottom) = (56, 40); // title lines; the scale line and a gap
    let radius = ((w / 2 - 46).min((h - top - bottom) / 2 - 26)).max(20);
    let (cx, cy) = (w / 2, top + (h - top - bottom) / 2);
    let scale = tilt
        .iter()
        .chain(power.iter().map(|(_, v)| v))
        .flat_map(|v| v.iter().map(|p| p.1.abs()))
        .fold(0.5, f64::max);
    let scale = nice_ceil(scale);
    // -scale at the centre, 0 on the middle ring, +scale on the rim.
    let rad = |dev: f64| radius as f64 * (0.5 + 0.5 * (dev / scale).clamp(-1.0, 1.0));
    let at = |heading: f64, rr: f64| -> (i32, i32) {
        let t = heading.to_radians();
        (
            cx + (rr * t.sin()).round() as i32,
            cy - (rr * t.cos()).round() as i32,
        )
    };

    for k in 1..=3 {
        let rr = radius * k / 4;
        let style = if k == 2 {
            RIM.stroke_width(2)
        } else {
            GRID.stroke_width(1)
        };
        area.draw(&Circle::new((cx, cy), rr, style)).map_err(plot_err)?;
    }
    area.draw(&Circle::new((cx, cy), radius, POLAR_RIM.stroke_width(1)))
        .map_err(plot_err)?;
    for k in 0..8 {
        let hd = 45.0 * k as f64;
        area.draw(&PathElement::new(
            vec![(cx, cy), at(hd, radius as f64)],
            GRID.stroke_width(1),
        ))
        .map_err(plot_err)?;
    }
    for (hd, label, hp, vp) in [
        (0.0, "0", HPos::Center, VPos::Bottom),
        (90.0, "90", HPos::Left, VPos::Center),
        (180.0, "180", HPos::Center, VPos::Top),
        (270.0, "270", HPos::Right, VPos::Center),
    ] {
        area.draw(&Text::new(
            label,
            at(hd, radius as f64 + 6.0),
            text_style(LABEL, hp, vp),
        ))
        .map_err(plot_err)?;
    }
    if tilt.is_some() || !power.is_empty() {
        let pct = fmt_pct(scale);
        area.draw(&Text::new(
            format!("centre -{pct} %, thick ring 0 %, rim +{pct} %"),
            (w / 2, h - 20),
            text_style(LABEL, HPos::Center, VPos::Bottom),
        ))
        .map_err(plot_err)?;
    }

    if let (Some(_), Some(d)) = (r.speed_mps, r.from_deg) {
        let tip = at(d, radius as f64 - 2.0);
        let l = at(d - 5.0, radius as f64 + 14.0);
        let rt = at(d + 5.0, radius as f64 + 14.0);
        area.draw(&Polygon::new(vec![tip, l, rt], INK.filled()))
            .map_err(plot_err)?;
    }

    let draw_curve = |v: &[(f64, f64)], colour: RGBColor, width: u32| -> Result<(), ReportError> {
        let mut pts: Vec<(i32, i32)> = v.iter().map(|&(hd, dev)| at(hd, rad(dev))).collect();
        if let Some(first) = pts.first().copied() {
            pts.push(first);
        }
        area.draw(&PathElement::new(pts, colour.stroke_width(width)))
            .map_err(plot_err)?;
        for &(hd, dev) in v {
            area.draw(&Circle::new(at(hd, rad(dev)), 3, colour.filled()))
                .map_err(plot_err)?;
        }
        Ok(())
    };
    for (m, v) in &power {
        draw_curve(v, MOTOR_COLOURS[m % MOTOR_COLOURS.len()], 2)?;
    }
    if let Some(v) = &tilt {
        draw_curve(v, INK, 3)?;
    }
    Ok(())
}

fn fmt_height(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

/// The polar panels' scale, %: at least 0.5 and 1, 2 or 5 times a power of
/// ten, so a whole number or 0.5; one decimal keeps a float's last-digit
/// noise out of the label whatever the arithmetic gave.
fn fmt_pct(x: f64) -> String {
    if (x - x.round()).abs() < 1e-9 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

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
