//! The dual-antenna (moving-baseline) GNSS heading of `[sensors]`: the
//! `yaw` and `hdg_acc` of GPS_RAW_INT and GPS2_RAW and their RTK fix type,
//! driven in memory on simulated time.

mod common;

use std::collections::BTreeMap;

use common::{ack_of, cmd, drain, heartbeat, run, GCS};

use mavlink::dialects::ardupilotmega::*;
use windhover_sitl::{Scenario, Sim};

/// Hovering at 20 m, pointing away from north so that no heading wraps.
const START: &str = "[start]\nairborne_alt_m = 20\nheading_deg = 120\n";

/// The model's 1 sigma at a baseline, deg: 0.4 deg at 1 m.
fn sigma_deg(baseline_m: f64) -> f64 {
    0.4 / baseline_m
}

/// The default baseline's sigma in degE5, as `hdg_acc` carries it.
fn hdg_acc_of(baseline_m: f64) -> u32 {
    (sigma_deg(baseline_m) * 1e5).round() as u32
}

/// The default scenario (a 2 kg quad hovering in 6 m/s of wind) for
/// `flavour`, with these `[sensors]` keys and any further tables.
fn sim_with(flavour: &str, sensors: &str, tables: &str) -> Sim {
    let text = format!("[autopilot]\nflavour = \"{flavour}\"\n\n[sensors]\n{sensors}\n{tables}");
    let mut sim = Sim::new(Scenario::from_toml_str(&text, "gnss.toml").unwrap()).unwrap();
    // PX4 streams nothing until it has heard from the other side.
    sim.handle_message(GCS, heartbeat());
    sim
}

/// Asks for message `id` every `interval_us`.
fn set_interval(sim: &mut Sim, id: u32, interval_us: f32) -> MavResult {
    ack_of(
        sim,
        cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    )
}

/// One GNSS report.
#[derive(Debug, Clone, Copy)]
struct Fix {
    time_usec: u64,
    fix_type: GpsFixType,
    yaw: u16,
    hdg_acc: u32,
    /// The true heading at the end of the 0.1 s slice the report came in, deg.
    true_yaw_deg: f64,
}

impl Fix {
    fn t_s(&self) -> f64 {
        self.time_usec as f64 * 1e-6
    }

    /// The published heading minus the true one, deg in -180..180.
    fn error_deg(&self) -> f64 {
        wrap180(f64::from(self.yaw) / 100.0 - self.true_yaw_deg)
    }

    fn has_heading(&self) -> bool {
        self.fix_type == GpsFixType::GPS_FIX_TYPE_RTK_FIXED
    }
}

/// What a flight sent: the GPS_RAW_INT and GPS2_RAW reports, and ATTITUDE's
/// yaw minus the true heading, deg.
#[derive(Debug, Default)]
struct Flight {
    gps1: Vec<Fix>,
    gps2: Vec<Fix>,
    attitude_error_deg: Vec<f64>,
}

fn wrap180(deg: f64) -> f64 {
    (deg + 180.0).rem_euclid(360.0) - 180.0
}

/// Steps `seconds` in 0.1 s slices and sorts what was sent.
fn fly(sim: &mut Sim, seconds: f64) -> Flight {
    let mut f = Flight::default();
    for _ in 0..(seconds * 10.0).round() as usize {
        sim.step(0.1);
        let true_yaw_deg = sim.truth().yaw_deg;
        for m in drain(sim) {
            match m {
                MavMessage::GPS_RAW_INT(g) => f.gps1.push(Fix {
                    time_usec: g.time_usec,
                    fix_type: g.fix_type,
                    yaw: g.yaw,
                    hdg_acc: g.hdg_acc,
                    true_yaw_deg,
                }),
                MavMessage::GPS2_RAW(g) => f.gps2.push(Fix {
                    time_usec: g.time_usec,
                    fix_type: g.fix_type,
                    yaw: g.yaw,
                    hdg_acc: g.hdg_acc,
                    true_yaw_deg,
                }),
                MavMessage::ATTITUDE(a) => f
                    .attitude_error_deg
                    .push(wrap180(f64::from(a.yaw).to_degrees() - true_yaw_deg)),
                _ => {}
            }
        }
    }
    f
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Every report has the heading, with `hdg_acc` the model's sigma, and the
/// headings scatter round the truth as white noise of that sigma.
fn assert_true_heading(fixes: &[Fix], sd_deg: f64, what: &str) {
    assert!(fixes.len() >= 50, "{what}: only {} reports", fixes.len());
    for f in fixes {
        assert_eq!(f.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FIXED, "{what}: {f:?}");
        assert!((1..=36000).contains(&f.yaw), "{what}: {f:?}");
        assert_eq!(f.hdg_acc, (sd_deg * 1e5).round() as u32, "{what}: {f:?}");
    }
    let errs: Vec<f64> = fixes.iter().map(Fix::error_deg).collect();
    let n = errs.len() as f64;
    let m = mean(&errs);
    let sd = (errs.iter().map(|e| (e - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    // Each report within 5 sigma (with over a hundred of them, one in 370
    // would cross 3 sigma by chance)...
    let worst = errs.iter().fold(0.0f64, |w, e| w.max(e.abs()));
    assert!(
        worst < 5.0 * sd_deg,
        "{what}: a report {worst:.2} deg off the truth"
    );
    // ...their mean within 3 sigma of the mean's own sigma of the truth...
    assert!(
        m.abs() < 3.0 * sd_deg / n.sqrt(),
        "{what}: mean {m:.3} deg off the truth over {n} reports"
    );
    // ...and their scatter the model's sigma.
    assert!(
        (0.75 * sd_deg..=1.25 * sd_deg).contains(&sd),
        "{what}: scatter {sd:.3} deg, the model's sigma {sd_deg:.3}"
    );
}

#[test]
fn gnss_yaw_is_the_true_heading_not_the_compass() {
    for flavour in ["ardupilot", "px4"] {
        let mut sim = sim_with(flavour, "gnss_heading = true\nheading_error_deg = 10\n", START);
        // The yaw loop holds the compass's heading: let it settle first.
        fly(&mut sim, 15.0);
        let f = fly(&mut sim, 120.0);
        let sd = sigma_deg(0.5);
        assert_true_heading(&f.gps1, sd, &format!("{flavour} GPS_RAW_INT"));
        assert_true_heading(&f.gps2, sd, &format!("{flavour} GPS2_RAW"));
        assert_eq!(f.gps1[0].hdg_acc, 80_000, "0.8 deg at the default 0.5 m");
        // The attitude carries the compass's 10 deg, the GNSS heading not.
        let att = mean(&f.attitude_error_deg);
        assert!(
            (att - 10.0).abs() < 0.5,
            "{flavour}: ATTITUDE {att:.2} deg off the truth"
        );
        // Both receivers give the one heading of their baseline.
        let mut pairs = 0;
        for a in &f.gps1 {
            if let Some(b) = f.gps2.iter().find(|b| b.time_usec == a.time_usec) {
                assert_eq!((a.fix_type, a.yaw, a.hdg_acc), (b.fix_type, b.yaw, b.hdg_acc));
                pairs += 1;
            }
        }
        assert!(
            pairs >= 100,
            "{flavour}: {pairs} reports of both receivers at once"
        );
    }
}

#[test]
fn a_longer_baseline_is_a_steadier_heading() {
    let mut sim = sim_with("ardupilot", "gnss_heading = true\ngnss_baseline_m = 2\n", START);
    fly(&mut sim, 15.0);
    let f = fly(&mut sim, 120.0);
    assert_true_heading(&f.gps1, sigma_deg(2.0), "2 m baseline");
    assert_eq!(f.gps1[0].hdg_acc, hdg_acc_of(2.0));
    assert_eq!(hdg_acc_of(2.0), 20_000);
}

#[test]
fn a_mounted_baseline_still_publishes_the_vehicle_heading() {
    let sensors = |mount: f64| format!("gnss_heading = true\ngnss_heading_mount_deg = {mount}\n");
    let mut along_x = sim_with("ardupilot", &sensors(0.0), START);
    fly(&mut along_x, 15.0);
    let reference = fly(&mut along_x, 90.0);
    for mount in [90.0, -135.0] {
        let mut sim = sim_with("ardupilot", &sensors(mount), START);
        fly(&mut sim, 15.0);
        let f = fly(&mut sim, 90.0);
        assert_true_heading(&f.gps1, sigma_deg(0.5), &format!("mount {mount}"));
        // The same noise draws: the heading of an unturned baseline, to
        // the centidegree.
        assert_eq!(f.gps1.len(), reference.gps1.len());
        for (a, b) in f.gps1.iter().zip(&reference.gps1) {
            assert_eq!(a.time_usec, b.time_usec);
            let d = (i32::from(a.yaw) - i32::from(b.yaw)).rem_euclid(36000);
            assert!(d <= 1 || d >= 35999, "mount {mount}: {} against {}", a.yaw, b.yaw);
        }
    }
}

#[test]
fn no_heading_and_rtk_float_until_the_rtk_fix() {
    for flavour in ["ardupilot", "px4"] {
        let mut sim = sim_with(
            flavour,
            "gnss_heading = true\ngnss_rtk_fixed_after_s = 30\n",
            START,
        );
        let f = fly(&mut sim, 45.0);
        let (mut before, mut after) = (0, 0);
        for r in f.gps1.iter().chain(&f.gps2) {
            // Reports at the very instant may fall either side.
            if r.t_s() < 29.99 {
                before += 1;
                assert_eq!(r.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FLOAT, "{flavour}: {r:?}");
                assert_eq!((r.yaw, r.hdg_acc), (0, 0), "{flavour}: {r:?}");
            } else if r.t_s() > 30.01 {
                after += 1;
                assert_eq!(r.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FIXED, "{flavour}: {r:?}");
                assert_ne!(r.yaw, 0, "{flavour}: {r:?}");
                assert_eq!(r.hdg_acc, hdg_acc_of(0.5), "{flavour}: {r:?}");
                assert!(r.error_deg().abs() < 5.0 * sigma_deg(0.5), "{flavour}: {r:?}");
            }
        }
        assert!(
            before >= 50 && after >= 20,
            "{flavour}: {before} before, {after} after"
        );
    }
}

#[test]
fn dropouts_take_whole_seconds_at_their_rate() {
    let mut sim = sim_with(
        "ardupilot",
        "gnss_heading = true\ngnss_heading_dropout_pct = 30\n",
        START,
    );
    // Five reports a second, so that each second is seen whole.
    assert_eq!(
        set_interval(&mut sim, 24, 200_000.0),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let f = fly(&mut sim, 300.0);
    let mut seconds: BTreeMap<u64, Vec<bool>> = BTreeMap::new();
    // The last instant, 300 s, opens a second the flight does not see.
    for r in f.gps1.iter().filter(|r| r.time_usec < 300_000_000) {
        if r.has_heading() {
            assert_ne!(r.yaw, 0, "{r:?}");
            assert_eq!(r.hdg_acc, hdg_acc_of(0.5), "{r:?}");
        } else {
            assert_eq!(r.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FLOAT, "{r:?}");
            assert_eq!((r.yaw, r.hdg_acc), (0, 0), "{r:?}");
        }
        seconds
            .entry(r.time_usec / 1_000_000)
            .or_default()
            .push(r.has_heading());
    }
    assert_eq!(seconds.len(), 300, "every second reported");
    for (s, reports) in &seconds {
        assert!(reports.len() >= 4, "second {s}: {} reports", reports.len());
        assert!(
            reports.iter().all(|h| *h == reports[0]),
            "second {s} is lost only in part: {reports:?}"
        );
    }
    let lost = seconds.values().filter(|r| !r[0]).count();
    let share = lost as f64 / seconds.len() as f64;
    assert!(
        (0.2..=0.4).contains(&share),
        "{lost} of {} seconds lost",
        seconds.len()
    );
}

#[test]
fn the_heading_and_its_dropouts_leave_the_physics_alone() {
    let mut plain = sim_with("ardupilot", "", START);
    let mut heading = sim_with("ardupilot", "gnss_heading = true\n", START);
    let mut dropouts = sim_with(
        "ardupilot",
        "gnss_heading = true\ngnss_heading_dropout_pct = 30\n",
        START,
    );
    let mut lost = 0;
    for _ in 0..60 {
        run(&mut plain, 1.0);
        run(&mut heading, 1.0);
        lost += run(&mut dropouts, 1.0)
            .iter()
            .filter(|m| matches!(m, MavMessage::GPS_RAW_INT(g) if g.yaw == 0))
            .count();
        let t = heading.truth();
        assert_eq!(t, dropouts.truth(), "the dropouts' draws moved the physics");
        assert_eq!(t, plain.truth(), "the heading's draws moved the physics");
    }
    // The dropouts did happen.
    assert!(lost >= 5, "{lost} reports without a heading");
}

#[test]
fn a_gnss_heading_lost_fault_takes_the_heading_while_it_lasts() {
    let fault = "[[fault]]\nat_s = 20\nkind = \"gnss_heading_lost\"\nduration_s = 10\n";
    for flavour in ["ardupilot", "px4"] {
        let mut sim = sim_with(flavour, "gnss_heading = true\n", &format!("{START}\n{fault}"));
        let f = fly(&mut sim, 40.0);
        let (mut during, mut outside) = (0, 0);
        for r in f.gps1.iter().chain(&f.gps2) {
            let t = r.t_s();
            if t > 20.01 && t < 29.99 {
                during += 1;
                assert_eq!(r.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FLOAT, "{flavour}: {r:?}");
                assert_eq!((r.yaw, r.hdg_acc), (0, 0), "{flavour}: {r:?}");
            } else if !(19.99..=30.01).contains(&t) {
                outside += 1;
                assert!(r.has_heading(), "{flavour}: {r:?}");
                assert_ne!(r.yaw, 0, "{flavour}: {r:?}");
            }
        }
        assert!(
            during >= 15 && outside >= 50,
            "{flavour}: {during} during, {outside} outside"
        );
    }
}

#[test]
fn gps2_raw_streams_at_the_rate_asked_for() {
    let mut sim = sim_with("px4", "gnss_heading = true\n", START);
    assert_eq!(
        set_interval(&mut sim, 124, 200_000.0),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let f = fly(&mut sim, 10.0);
    assert!(
        (48..=52).contains(&f.gps2.len()),
        "{} GPS2_RAW in 10 s at 5 Hz",
        f.gps2.len()
    );
    assert!((sim.message_interval_s(124).unwrap() - 0.2).abs() < 1e-9);
}

#[test]
fn without_gnss_heading_there_is_no_yaw_and_no_second_receiver() {
    for flavour in ["ardupilot", "px4"] {
        let mut sim = sim_with(flavour, "heading_error_deg = 10\n", START);
        // Asking for it does not make a second receiver (the stream
        // exists, so the request itself is accepted).
        assert_eq!(
            set_interval(&mut sim, 124, 200_000.0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let f = fly(&mut sim, 30.0);
        assert!(f.gps1.len() >= 28, "{flavour}: {} GPS_RAW_INT", f.gps1.len());
        for r in &f.gps1 {
            assert_eq!(r.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX, "{flavour}: {r:?}");
            assert_eq!((r.yaw, r.hdg_acc), (0, 0), "{flavour}: {r:?}");
        }
        assert!(f.gps2.is_empty(), "{flavour}: {} GPS2_RAW", f.gps2.len());
        // Nor does asking for one report.
        let asked = ack_of(
            &mut sim,
            cmd(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [124.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(asked, MavResult::MAV_RESULT_FAILED, "{flavour}");
    }
}
