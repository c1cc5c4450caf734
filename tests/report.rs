//! `windhover::report`: the SVG profile and polar panels, the barb
//! decomposition, the spreadsheet CSV and the loading of step samples.

use windhover::estimator::StepResult;
use windhover::point::{PaperSummary, Record};
use windhover::report::{
    barb_parts, load_samples, marks, power_columns, render_svg, render_svg_with_samples, to_csv, ReportError,
    CSV_HEADER,
};
use windhover::samples::StepSample;

/// A 16-step record at `alt` with wind `speed` from `from`: tilt and the
/// four motors' power change with heading as windage would make them.
fn record(index: usize, alt: f64, speed: f64, from: f64) -> Record {
    let steps = (0..16)
        .map(|i| {
            let h = 22.5 * i as f64;
            let rel = (from - h).to_radians();
            StepResult {
                heading_deg: h,
                tilt_deg: 0.25 * speed * speed * (1.0 + 0.08 * (2.0 * rel).cos()),
                beta_deg: Some(225.0),
                theta_deg: Some((225.0 + h) % 360.0),
                power_from_deg: Some(from + 3.0),
                tilt_from_deg: from - 2.0,
                speed_mps: speed * (1.0 + 0.05 * rel.sin()),
                density_kg_m3: 1.2,
            }
        })
        .collect();
    Record {
        time_utc: format!("2026-12-13T05:{:02}:00.000Z", 10 + index),
        lat_deg: 56.47,
        lon_deg: 84.948,
        alt_m_msl: 120.0 + alt,
        pressure_pa: None,
        alt_m_rel: alt,
        speed_mps: Some(speed),
        from_deg: Some(from),
        wind_n_mps: Some(-speed * from.to_radians().cos()),
        wind_e_mps: Some(-speed * from.to_radians().sin()),
        speed_sd_mps: Some(0.4),
        from_sd_deg: Some(5.0),
        speed_se_mps: Some(0.1 + 0.02 * alt / 10.0),
        from_se_deg: Some(1.5),
        speed_model: windhover::airframe::SpeedModel::Drag,
        direction_method: windhover::airframe::DirectionMethod::Tilt,
        direction_fallback: None,
        power_signal: windhover::point::PowerSignal::EscPower,
        power_fallback: None,
        steps,
        heading_offsets_deg: Vec::new(),
        steps_planned: 16,
        duration_s: 60.0,
        vehicle_time_s: 300.0 + 70.0 * index as f64,
        paper: PaperSummary {
            speed_mps: Some(speed * 0.93),
            from_deg: Some(from - 8.0),
            from_deg_circular: Some(from - 6.0),
        },
        by_method: None,
        rejected_messages: 0,
        status: windhover::point::Status::Ok,
        point_index: index,
        samples_file: None,
        wind_file: None,
        var_horiz: Some(0.02),
        heading_sd_deg: None,
        heading_sd_source: None,
        heading_correction_deg: None,
        heading_drift_deg: None,
        autopilot_wind_speed_mps: None,
        autopilot_wind_from_deg: None,
        heading_test_ratio: None,
        aliased_order: None,
        turn_mode: windhover::manoeuvre::TurnMode::Steps,
        turbulence: None,
        link: None,
        heading_source: windhover::airframe::HeadingSource::Autopilot,
        heading_fallback: None,
        gnss_heading_offsets_deg: Vec::new(),
        compass_error_deg: None,
        compass_error_se_deg: None,
        compass_off: false,
    }
}

fn aborted(index: usize, alt: f64, status: &str) -> Record {
    let mut r = record(index, alt, 0.0, 0.0);
    r.speed_mps = None;
    r.from_deg = None;
    r.wind_n_mps = None;
    r.wind_e_mps = None;
    r.speed_sd_mps = None;
    r.from_sd_deg = None;
    r.speed_se_mps = None;
    r.from_se_deg = None;
    r.paper = PaperSummary {
        speed_mps: None,
        from_deg: None,
        from_deg_circular: None,
    };
    r.steps.clear();
    r.var_horiz = None;
    r.status = status.parse().unwrap();
    r
}

/// A profile veering through north, with one aborted point.
fn profile() -> Vec<Record> {
    vec![
        record(0, 10.0, 3.2, 320.0),
        record(1, 20.0, 5.1, 335.0),
        record(2, 30.0, 7.6, 350.0),
        aborted(3, 40.0, "aborted: link lost, heartbeat timeout"),
        record(4, 50.0, 11.0, 8.0),
        record(5, 60.0, 26.0, 15.0),
    ]
}

/// Step samples for a record: four motors whose power changes with heading.
fn samples_for(r: &Record) -> Vec<StepSample> {
    let from = r.from_deg.unwrap_or(0.0);
    r.steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let rel = (from - s.heading_deg).to_radians();
            StepSample {
                t_s: 4.0 * i as f64,
                heading_deg: s.heading_deg,
                roll_deg: 3.0,
                pitch_deg: -4.0,
                power: (0..4)
                    .map(|m| {
                        let arm = (45.0 + 90.0 * m as f64).to_radians();
                        50.0 * (1.0 + 0.06 * (rel + arm).cos() + 0.02 * (2.0 * rel).sin())
                    })
                    .collect(),
                pressure_pa: Some(99_650.0),
                temperature_c: Some(15.0),
                vn_mps: Some(0.0),
                ve_mps: Some(0.0),
                alt_m_msl: Some(r.alt_m_msl),
            }
        })
        .collect()
}

fn count(hay: &str, needle: &str) -> usize {
    hay.matches(needle).count()
}

#[test]
fn svg_has_the_panels_labels_and_one_polar_per_point() {
    let records = profile();
    let samples: Vec<_> = records
        .iter()
        .map(|r| (!r.steps.is_empty()).then(|| samples_for(r)))
        .collect();
    let svg = render_svg_with_samples(&records, &samples).expect("renders");
    if let Some(out) = std::env::var_os("WINDHOVER_REPORT_SVG") {
        std::fs::write(out, &svg).expect("writes the picture");
    }
    assert!(
        svg.trim_start().starts_with("<svg"),
        "{}",
        &svg[..80.min(svg.len())]
    );
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_eq!(count(&svg, "<svg"), 1);
    assert_eq!(count(&svg, "<text"), count(&svg, "</text>"));
    for label in [
        "Wind speed",
        "wind speed (m/s)",
        "height above take-off (m)",
        "Wind direction (from)",
        "wind from (deg, clockwise from north)",
        "Wind barbs (north up)",
        "half barb 2.5, full 5, pennant 25 m/s",
        "paper, eq. 12",
        "motor 4",
        "aborted: link lost, heartbeat timeout",
    ] {
        assert!(svg.contains(label), "missing {label:?}");
    }
    assert_eq!(
        count(&svg, &format!("stroke=\"{}\"", marks::POLAR_RIM)),
        records.len()
    );
    // Every text is at least 12 px.
    for size in svg.split("font-size=\"").skip(1) {
        let px: f64 = size
            .split('"')
            .next()
            .and_then(|s| s.parse().ok())
            .expect("a font size");
        assert!(px >= 12.0, "font-size {px}");
    }
}

#[test]
fn one_error_bar_per_estimated_point() {
    let records = profile();
    let ok = records.iter().filter(|r| r.speed_mps.is_some()).count();
    assert_eq!(ok, 5);
    let svg = render_svg(&records).expect("renders");
    assert_eq!(count(&svg, &format!("stroke=\"{}\"", marks::SPEED_ERROR_BAR)), ok);
    assert_eq!(
        count(&svg, &format!("stroke=\"{}\"", marks::DIRECTION_ERROR_BAR)),
        ok
    );
    // Without samples the polar panels show tilt only, still one per point.
    assert_eq!(
        count(&svg, &format!("stroke=\"{}\"", marks::POLAR_RIM)),
        records.len()
    );
    assert!(!svg.contains("motor 1"));
}

#[test]
fn speed_error_bar_falls_back_to_the_spread() {
    let mut r = record(0, 15.0, 6.0, 240.0);
    r.speed_se_mps = None;
    let svg = render_svg(&[r.clone()]).expect("renders");
    assert_eq!(count(&svg, &format!("stroke=\"{}\"", marks::SPEED_ERROR_BAR)), 1);
    r.speed_sd_mps = None;
    let svg = render_svg(&[r]).expect("renders");
    assert_eq!(count(&svg, &format!("stroke=\"{}\"", marks::SPEED_ERROR_BAR)), 0);
}

#[test]
fn all_aborted_still_renders_and_lists_them() {
    let svg = render_svg(&[aborted(0, 20.0, "aborted: operator, pilot took over")]).expect("renders");
    assert!(svg.contains("aborted: operator, pilot took over"));
    assert_eq!(count(&svg, &format!("stroke=\"{}\"", marks::SPEED_ERROR_BAR)), 0);
    assert_eq!(count(&svg, &format!("stroke=\"{}\"", marks::POLAR_RIM)), 1);
}

#[test]
fn no_records_is_an_error() {
    assert!(matches!(render_svg(&[]), Err(ReportError::NoRecords)));
}

#[test]
fn barb_decomposition() {
    assert_eq!(barb_parts(0.0), (0, 0, 0));
    assert_eq!(barb_parts(1.2), (0, 0, 0), "calm");
    assert_eq!(barb_parts(f64::NAN), (0, 0, 0));
    assert_eq!(barb_parts(2.5), (0, 0, 1));
    assert_eq!(barb_parts(3.6), (0, 0, 1));
    assert_eq!(barb_parts(5.0), (0, 1, 0));
    assert_eq!(barb_parts(7.5), (0, 1, 1));
    assert_eq!(barb_parts(10.0), (0, 2, 0));
    assert_eq!(barb_parts(22.6), (0, 4, 1));
    assert_eq!(barb_parts(25.0), (1, 0, 0));
    assert_eq!(barb_parts(27.5), (1, 0, 1));
    assert_eq!(barb_parts(63.0), (2, 2, 1));
}

#[test]
fn barb_pennant_drawn_for_a_strong_wind() {
    // 26 m/s: one pennant, no other filled polygon in the barbs panel but
    // the wind markers of the polar panel (one per point with a direction).
    let strong = render_svg(&[record(0, 20.0, 26.0, 90.0)]).expect("renders");
    let light = render_svg(&[record(0, 20.0, 6.0, 90.0)]).expect("renders");
    assert_eq!(count(&strong, "<polygon"), count(&light, "<polygon") + 1);
}

/// RFC 4180 fields of one line (enough for the test).
fn parse_csv_line(line: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                out.last_mut().unwrap().push('"');
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(String::new()),
            (c, _) => out.last_mut().unwrap().push(c),
        }
    }
    out
}

#[test]
fn csv_round_trips_quotes_and_leaves_missing_values_empty() {
    let mut records = profile();
    records[3].status = "aborted: wind too strong, \"gusts\" 14 m/s".parse().unwrap();
    let csv = to_csv(&records);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], CSV_HEADER);
    assert_eq!(lines.len(), records.len() + 1);
    let header: Vec<&str> = CSV_HEADER.split(',').collect();
    assert_eq!(header.len(), 21);
    assert_eq!(header[0], "time_utc");
    assert_eq!(header[20], "status");
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    for (line, r) in lines[1..].iter().zip(&records) {
        let f = parse_csv_line(line);
        assert_eq!(f.len(), 21, "{line}");
        assert_eq!(f[col("status")], r.status.to_string());
        assert_eq!(f[col("time_utc")], r.time_utc);
        assert_eq!(f[col("steps")], r.steps.len().to_string());
        match r.speed_mps {
            Some(s) => assert_eq!(f[col("speed_mps")].parse::<f64>().unwrap(), s),
            None => assert_eq!(f[col("speed_mps")], ""),
        }
    }
    let bad = parse_csv_line(lines[4]);
    for name in [
        "speed_mps",
        "from_deg",
        "wind_n_mps",
        "wind_e_mps",
        "speed_sd_mps",
        "from_sd_deg",
        "speed_se_mps",
        "from_se_deg",
        "paper_speed_mps",
        "paper_from_deg",
    ] {
        assert_eq!(bad[col(name)], "", "{name}");
    }
    assert!(
        lines[4].ends_with(",\"aborted: wind too strong, \"\"gusts\"\" 14 m/s\""),
        "{}",
        lines[4]
    );
    let good = parse_csv_line(lines[1]);
    assert_eq!(good[col("paper_from_deg")].parse::<f64>().unwrap(), 312.0);
    assert_eq!(good[col("alt_m_rel")], "10");
}

#[test]
fn samples_are_loaded_beside_the_results() {
    let dir = std::env::temp_dir().join(format!("windhover-report-test-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("results-points")).unwrap();
    let mut a = record(0, 20.0, 6.0, 240.0);
    let b = record(1, 30.0, 7.0, 250.0);
    let mut c = record(2, 40.0, 8.0, 260.0);
    a.samples_file = Some("results-points/a.csv".into());
    c.samples_file = Some("results-points/missing.csv".into());
    std::fs::write(
        dir.join("results-points/a.csv"),
        windhover::samples::to_csv(&samples_for(&a)),
    )
    .unwrap();
    let records = vec![a, b, c];
    let loaded = load_samples(&dir.join("results.jsonl"), &records);
    assert_eq!(loaded.len(), 3);
    let first = loaded[0].as_ref().expect("a.csv loads");
    assert_eq!(first.len(), 16);
    assert_eq!(first[0].power.len(), 4);
    assert!(loaded[1].is_none() && loaded[2].is_none());
    let svg = render_svg_with_samples(&records, &loaded).expect("renders");
    assert!(svg.contains("motor 4") && svg.contains("mean power 50 W"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn power_columns_counts_p_columns() {
    assert_eq!(
        power_columns("t_s,heading_deg,roll_deg,pitch_deg,p1,p2,p3,p4,pressure_pa\n1,2,3,4,5,6,7,8,9\n"),
        4
    );
    assert_eq!(
        power_columns("# comment\n\nt_s,heading_deg,p1,p2,p3,p4,p5,p6,pitch_deg,roll_deg\n"),
        6
    );
    assert_eq!(power_columns("t_s,pressure_pa,p,px1\n"), 0);
    assert_eq!(power_columns(""), 0);
}

/// Points with a turbulence get a fourth panel: the horizontal TKE with
/// its bar, and the EDR beside each point that has one.
#[test]
fn a_turbulence_panel_beside_the_wind_where_points_have_one() {
    use windhover::turbulence::{Turbulence, WithSe};
    let plain = render_svg(&profile()).expect("renders");
    assert_eq!(
        count(&plain, "\nTurbulence\n"),
        0,
        "no panel without a turbulence"
    );
    let mut recs = profile();
    for (k, r) in recs.iter_mut().enumerate() {
        let v = 0.2 + 0.1 * k as f64;
        r.turbulence = Some(Turbulence {
            var_along: WithSe { value: v, se: 0.05 },
            var_cross: WithSe { value: v, se: 0.05 },
            tke_horizontal: WithSe { value: v, se: 0.04 },
            tke: WithSe {
                value: 1.5 * v,
                se: 0.06,
            },
            intensity: Some(0.1),
            edr: (k % 2 == 0).then_some(0.15 + 0.01 * k as f64),
            edr_se_factor: Some(1.1),
            edr_missing: None,
            band_hz: [0.01, 1.25],
            drag_from: None,
            edr_range_m: Some([2.0, 20.0]),
            noise_var: 0.0,
            heading_part_var: None,
            heading_part_turbulence: None,
            duration_s: 86.0,
        });
    }
    let svg = render_svg(&recs).expect("renders");
    assert_eq!(count(&svg, "\nTurbulence\n"), 1, "the panel's caption");
    assert!(svg.contains("horizontal TKE"));
    let with_edr = recs
        .iter()
        .filter(|r| r.turbulence.as_ref().unwrap().edr.is_some())
        .count();
    assert_eq!(
        count(&svg, "EDR 0."),
        with_edr,
        "one EDR label per point that has one"
    );
}
