//! A dual-antenna GNSS heading as the heading reference, on the simulator
//! (both flavours, in memory and over sockets): the compass is wrong, the
//! GNSS heading right; the direction follows the GNSS heading, the record
//! says how far off the compass was, and a point whose GNSS heading drops
//! out falls back to the autopilot's, labelled.

mod common;

use common::*;
use windhover::airframe::HeadingSource;
use windhover::daemon::RunMode;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

const CALIBRATED: &str = include_str!("../config/airframes/sitl-quad.toml");

/// The compass `compass_deg` off, a GNSS heading on a 1 m baseline.
fn scenario(flavour: Flavour, speed: f64, from: f64, seed: u64, compass_deg: f64) -> Scenario {
    let mut s = light_wind(flavour, speed, from, seed);
    s.sensors.heading_error_deg = compass_deg;
    s.sensors.gnss_heading = true;
    s.sensors.gnss_baseline_m = 1.0;
    s
}

fn measure_with(s: Scenario, airframe: &str) -> Pair {
    let mut p = Pair::new(
        &daemon_config(&base_config(16), airframe),
        RunMode::MeasureOnce,
        s,
    );
    assert!(p.run_until(600.0, |p| !p.records.is_empty()));
    p
}

/// The airframe with `[direction] heading_source` set.
fn with_source(source: &str) -> String {
    assert!(
        !CALIBRATED.contains("[direction]"),
        "the airframe has a [direction] table already"
    );
    format!("{CALIBRATED}\n[direction]\nheading_source = \"{source}\"\n")
}

/// The true wind over a record's point: speed, from.
fn truth(p: &Pair, r: &windhover::point::Record) -> (f64, f64) {
    let (n, e) = p.mean_true_wind(r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
    speed_from(n, e)
}

#[test]
fn with_the_compass_8_deg_off_the_direction_follows_the_gnss_heading_inside_its_se() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let mut inside = 0;
        let mut n = 0;
        for (i, from) in [20.0, 110.0, 200.0, 290.0, 340.0].into_iter().enumerate() {
            let p = measure_with(scenario(flavour, 6.0, from, 40 + i as u64, 8.0), CALIBRATED);
            let r = &p.records[0].0;
            assert_eq!(
                r.status,
                windhover::point::Status::Ok,
                "{flavour:?} {from}: {}",
                r.status
            );
            assert_eq!(r.heading_source, HeadingSource::Gnss, "{:?}", r.heading_fallback);
            assert_eq!(
                r.heading_sd_source.map(|s| s.to_string()).as_deref(),
                Some("gnss")
            );
            let c = r.compass_error_deg.unwrap();
            assert!(
                (c - 8.0).abs() < 1.5,
                "{flavour:?} {from}: compass error {c:+.1} deg"
            );
            assert!(r.compass_off, "{flavour:?} {from}");
            assert!(
                p.status_texts()
                    .iter()
                    .any(|t| t.contains("off the GNSS heading")),
                "{:?}",
                p.status_texts()
            );
            let (_, tf) = truth(&p, r);
            let err = angle_diff(r.from_deg.unwrap(), tf);
            let se = r.from_se_deg.unwrap();
            n += 1;
            if err.abs() <= 1.96 * se {
                inside += 1;
            }
            assert!(
                err.abs() < 3.0,
                "{flavour:?} {from}: {err:+.1} deg off (se {se:.1})"
            );
        }
        // 95 % inside 1.96 se: with five points, at most one outside.
        assert!(inside >= n - 1, "{flavour:?}: {inside} of {n} inside 1.96 se");
    }
}

#[test]
fn the_autopilot_heading_source_keeps_the_compass_error_and_says_it() {
    let s = scenario(Flavour::Ardupilot, 6.0, 200.0, 51, 8.0);
    let p = measure_with(s, &with_source("autopilot"));
    let r = &p.records[0].0;
    assert_eq!(r.heading_source, HeadingSource::Autopilot);
    let (_, tf) = truth(&p, r);
    let err = angle_diff(r.from_deg.unwrap(), tf);
    assert!((err - 8.0).abs() < 2.5, "{err:+.1} deg");
    // The comparison is made whatever the source.
    assert!(r.compass_off);
    assert_eq!(r.gnss_heading_offsets_deg.len(), 16);
}

#[test]
fn a_gnss_heading_that_drops_out_falls_back_to_the_autopilot_s_labelled() {
    // No heading for the first 60 s (RTK not fixed): most of the turn.
    let mut s = scenario(Flavour::Px4, 6.0, 200.0, 52, 8.0);
    s.sensors.gnss_rtk_fixed_after_s = 60.0;
    let p = measure_with(s, CALIBRATED);
    let r = &p.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok, "{}", r.status);
    assert_eq!(r.heading_source, HeadingSource::Autopilot);
    let why = r.heading_fallback.as_deref().unwrap_or("");
    assert!(why.contains("GNSS heading on"), "{why:?}");
    assert_ne!(
        r.heading_sd_source.map(|s| s.to_string()).as_deref(),
        Some("gnss")
    );

    // Never fixed, with the GNSS source required: "no GNSS heading".
    let mut s = scenario(Flavour::Ardupilot, 6.0, 200.0, 53, 8.0);
    s.sensors.gnss_rtk_fixed_after_s = 1.0e6;
    let p = measure_with(s, &with_source("gnss"));
    let r = &p.records[0].0;
    assert_eq!(r.heading_source, HeadingSource::Autopilot);
    assert_eq!(r.heading_fallback.as_deref(), Some("no GNSS heading"));
    assert!(r.gnss_heading_offsets_deg.is_empty());
}

#[test]
fn an_antenna_baseline_mounted_at_90_deg_gives_the_same_direction() {
    for mount in [0.0, 90.0] {
        let mut s = scenario(Flavour::Ardupilot, 6.0, 250.0, 54, 8.0);
        s.sensors.gnss_heading_mount_deg = mount;
        let p = measure_with(s, CALIBRATED);
        let r = &p.records[0].0;
        assert_eq!(r.heading_source, HeadingSource::Gnss);
        let (_, tf) = truth(&p, r);
        let err = angle_diff(r.from_deg.unwrap(), tf);
        assert!(err.abs() < 3.0, "mount {mount}: {err:+.1} deg");
        assert!((r.compass_error_deg.unwrap() - 8.0).abs() < 1.5, "mount {mount}");
    }
}

#[test]
fn without_a_gnss_heading_nothing_changes() {
    let mut s = scenario(Flavour::Ardupilot, 6.0, 200.0, 55, 0.5);
    s.sensors.gnss_heading = false;
    let p = measure_with(s, CALIBRATED);
    let r = &p.records[0].0;
    assert_eq!(r.heading_source, HeadingSource::Autopilot);
    assert_eq!(r.heading_fallback, None);
    assert_eq!(r.compass_error_deg, None);
    assert!(r.gnss_heading_offsets_deg.is_empty());
    assert!(!r.compass_off);
}

#[test]
fn over_sockets_both_flavours_take_the_gnss_heading() {
    for (flavour, listen) in [
        (Flavour::Ardupilot, "udpin:127.0.0.1:0"),
        (Flavour::Px4, "tcpin:127.0.0.1:0"),
    ] {
        let dir = temp_dir(&format!("gnss-{flavour:?}"));
        let mut s = scenario(flavour, 6.0, 150.0, 56, 8.0);
        s.run.speedup = 15.0;
        let sim = SimServer::start(s, listen, &dir);
        let link = match flavour {
            Flavour::Ardupilot => format!("udpout:{}", sim.addr),
            Flavour::Px4 => format!("tcpout:{}", sim.addr),
        };
        let cfg = write_daemon_config(&dir, &link, 16, "");
        let text = std::fs::read_to_string(&cfg).unwrap();
        std::fs::write(
            &cfg,
            text.replace("[output]\n", "[output]\ntlog = \"link.tlog\"\n"),
        )
        .unwrap();
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_windhover"));
        cmd.args(["measure", "--config"]).arg(&cfg);
        let (code, out, err) = run_with_limit(cmd, std::time::Duration::from_secs(120));
        assert_eq!(code, Some(0), "{flavour:?}: {err}");
        let r: windhover::point::Record = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(
            r.heading_source,
            HeadingSource::Gnss,
            "{flavour:?}: {:?}",
            r.heading_fallback
        );
        let (_, tf) = sim.mean_truth(r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
        let e = angle_diff(r.from_deg.unwrap(), tf);
        assert!(e.abs() < 3.0, "{flavour:?}: {e:+.1} deg");
        assert!(r.compass_off, "{flavour:?}");
        assert!(
            err.contains("off the GNSS heading"),
            "{flavour:?}: no warning:\n{err}"
        );

        // The replay of the link's log makes the same choice.
        let bytes = std::fs::read(dir.join("link.tlog")).unwrap();
        let af = windhover::airframe::Airframe::load(&dir.join("airframe.toml")).unwrap();
        let rep = windhover::replay::replay(&bytes, &af, windhover::estimator::Options::from_airframe(&af))
            .unwrap_or_else(|e| panic!("{flavour:?}: {e}"));
        let rr = &rep.records[0];
        assert_eq!(
            rr.heading_source,
            HeadingSource::Gnss,
            "{flavour:?}: {:?}",
            rr.heading_fallback
        );
        let (c, cr) = (r.compass_error_deg.unwrap(), rr.compass_error_deg.unwrap());
        assert!(
            (c - cr).abs() < 1.0,
            "{flavour:?}: compass error {c:+.1} live, {cr:+.1} replayed"
        );
        let d = angle_diff(rr.from_deg.unwrap(), r.from_deg.unwrap());
        assert!(
            d.abs() < 1.0,
            "{flavour:?}: replay {d:+.1} deg from the live point"
        );
    }
}
