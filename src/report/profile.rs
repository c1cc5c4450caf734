//! The vertical profile's panels: wind speed, wind direction and the
//! turbulence against height above take-off, each point with its error bar
//! and the paper's estimate beside it. Owns the shared height axis and the direction axis
//! unwrapped around the circular mean.

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::{
    fmt_height, plot_err, text_style, Numbered, ReportError, CAPTION, DESC, DIRECTION, DIRECTION_BAR, FONT,
    GRID, INK, LABEL, PAPER, RIM, SPEED, SPEED_BAR, TURBULENCE, TURBULENCE_BAR,
};
use crate::estimator::circular::wrap_180;
use crate::point::Record;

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

/// How a profile panel's x axis is drawn.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum XAxis {
    /// Ticks and grid lines as plotters spaces them.
    Plain,
    /// No tick labels: the panel draws its own.
    OwnTicks,
    /// Neither tick labels nor vertical grid lines.
    Bare,
}

/// The chart every profile panel draws on: `caption` above, `x` along,
/// the height above take-off up, and the mesh and label styles they share.
pub(super) fn height_chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    caption: &str,
    x_desc: &str,
    x: std::ops::Range<f64>,
    (ylo, yhi): (f64, f64),
    axis: XAxis,
) -> Result<ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>, ReportError> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION))
        .margin(14)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d(x, ylo..yhi)
        .map_err(plot_err)?;
    let mut mesh = chart.configure_mesh();
    if axis == XAxis::Bare {
        mesh.disable_x_mesh();
    }
    if axis != XAxis::Plain {
        mesh.x_labels(0);
    }
    mesh.x_desc(x_desc)
        .y_desc("height above take-off (m)")
        .y_label_formatter(&fmt_height)
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, DESC))
        .light_line_style(WHITE)
        .bold_line_style(GRID)
        .draw()
        .map_err(plot_err)?;
    Ok(chart)
}

/// The height axis shared by the profile panels: from take-off (or below,
/// if a point is lower) to a little above the highest point.
pub(super) fn height_range(ok: &[Numbered]) -> (f64, f64) {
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

pub(super) fn speed_panel(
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
    let mut chart = height_chart(
        area,
        "Wind speed",
        "wind speed (m/s)",
        0.0..xmax,
        (ylo, yhi),
        XAxis::Plain,
    )?;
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

pub(super) fn direction_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    ok: &[Numbered],
    (ylo, yhi): (f64, f64),
) -> Result<(), ReportError> {
    let (centre, xlo, xhi) = direction_range(ok);
    let unwrap = |d: f64| centre + wrap_180(d - centre);
    // plotters would put ticks at 50s and 100s, which read badly mod 360:
    // these ticks are drawn here, at a step that divides 360.
    let mut chart = height_chart(
        area,
        "Wind direction (from)",
        "wind from (deg, clockwise from north)",
        xlo..xhi,
        (ylo, yhi),
        XAxis::OwnTicks,
    )?;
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

/// The turbulence against height: each point's horizontal TKE with its
/// standard error as a bar, and its EDR written beside it where it has one.
pub(super) fn turbulence_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    ok: &[Numbered],
    (ylo, yhi): (f64, f64),
) -> Result<(), ReportError> {
    let tke = |r: &Record| r.turbulence.as_ref().map(|t| t.tke_horizontal);
    let xmax = ok
        .iter()
        .filter_map(|(_, r)| tke(r))
        .map(|t| t.value + t.se)
        .filter(|x| x.is_finite())
        .fold(0.1, f64::max)
        * 1.3;
    let mut chart = height_chart(
        area,
        "Turbulence",
        "horizontal TKE (m²/s²)",
        0.0..xmax,
        (ylo, yhi),
        XAxis::Plain,
    )?;
    let cap = 0.012 * (yhi - ylo);
    chart
        .draw_series(ok.iter().filter_map(|(_, r)| {
            let t = tke(r)?;
            Some(PathElement::new(
                hbar(t.value, t.se, r.alt_m_rel, cap),
                TURBULENCE_BAR.stroke_width(2),
            ))
        }))
        .map_err(plot_err)?;
    chart
        .draw_series(ok.iter().filter_map(|(_, r)| {
            let t = tke(r)?;
            Some(Circle::new((t.value, r.alt_m_rel), 5, TURBULENCE.filled()))
        }))
        .map_err(plot_err)?
        .label("horizontal TKE, bar = ±1 SE")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, TURBULENCE.filled()));
    chart
        .draw_series(ok.iter().filter_map(|(_, r)| {
            let t = r.turbulence.as_ref()?;
            let edr = t.edr?;
            Some(Text::new(
                format!("EDR {edr:.2}"),
                (t.tke_horizontal.value + t.tke_horizontal.se, r.alt_m_rel),
                text_style(LABEL, HPos::Left, VPos::Center),
            ))
        }))
        .map_err(plot_err)?;
    draw_legend(&mut chart)
}
