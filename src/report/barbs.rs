//! The profile's wind barbs. Owns a barb's glyphs for a speed, their
//! geometry in pixels, and the panel that places one per point against
//! height, side by side where points are close.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::profile::{height_chart, XAxis};
use super::{plot_err, text_style, Numbered, ReportError, INK, LABEL};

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

pub(super) fn barb_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    ok: &[Numbered],
    (ylo, yhi): (f64, f64),
) -> Result<(), ReportError> {
    let chart = height_chart(
        area,
        "Wind barbs (north up)",
        "half barb 2.5, full 5, pennant 25 m/s",
        0.0..1.0,
        (ylo, yhi),
        XAxis::Bare,
    )?;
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
