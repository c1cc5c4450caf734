//! The polar panels, one per record. Each shows its steps' tilt and each
//! motor's power against heading, as a deviation from their mean over the
//! turn; the header above them keys their colours.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::{
    plot_err, text_style, ReportError, CAPTION, DESC, GRID, INK, LABEL, MOTOR_COLOURS, POLAR_RIM, RIM,
};
use crate::point::Record;
use crate::samples::StepSample;

pub(super) fn polar_header(area: &DrawingArea<SVGBackend, Shift>, motors: usize) -> Result<(), ReportError> {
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

pub(super) fn polar_panel(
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
