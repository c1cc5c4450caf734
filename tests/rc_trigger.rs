//! `[trigger] rc_channel`: a pilot's RC switch measures on its
//! rising edge and calls the point off when moved back; a receiver without
//! signal never triggers. The daemon core and the simulator in memory,
//! both autopilot flavours.

mod common;

use common::*;
use windhover::daemon::RunMode;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

fn scenario(flavour: Flavour, faults: &str) -> Scenario {
    let fl = if flavour == Flavour::Px4 {
        "px4"
    } else {
        "ardupilot"
    };
    let text = format!("[autopilot]\nflavour = \"{fl}\"\n[run]\nseed = 41\n{faults}");
    Scenario::from_toml_str(&text, "rc test").unwrap_or_else(|e| panic!("{e}"))
}

fn switch(at_s: f64, value_us: u16) -> String {
    format!("[[fault]]\nat_s = {at_s}\nkind = \"rc_switch\"\nchannel = 7\nvalue_us = {value_us}\n")
}

fn pair(flavour: Flavour, faults: &str) -> Pair {
    let text = base_config(4) + "[trigger]\nrc_channel = 7\n";
    Pair::new(
        &daemon_config(&text, GUESS_AIRFRAME),
        RunMode::Daemon,
        scenario(flavour, faults),
    )
}

/// Up, down mid-turn, up again: a point, an abort that hands back, a point.
#[test]
fn up_down_up_measures_aborts_and_measures() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let faults = switch(5.0, 1900) + &switch(12.0, 1100) + &switch(20.0, 1900);
        let mut p = pair(flavour, &faults);
        assert!(
            p.run_until(120.0, |p| p.records.len() >= 2),
            "{flavour:?}: {:?}",
            p.status_texts()
        );
        let (first, second) = (&p.records[0].0, &p.records[1].0);
        assert!(
            first.status.to_string().contains("RC switch moved back"),
            "{flavour:?}: {}",
            first.status
        );
        assert!(
            first.vehicle_time_s < 12.0 + 1.0,
            "aborted at {}",
            first.vehicle_time_s
        );
        assert_eq!(second.status, windhover::point::Status::Ok, "{flavour:?}");
        assert_eq!(second.steps.len(), 4);
        // Nothing is measured without the switch.
        p.run_for(40.0);
        assert_eq!(p.records.len(), 2, "{flavour:?}");
    }
}

/// A receiver that lost its transmitter never triggers, not even when the
/// switch is found up once the signal is back; nor does a switch already
/// up when the daemon starts.
#[test]
fn no_signal_and_a_switch_already_up_never_trigger() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let lost = "[[fault]]\nat_s = 3.0\nkind = \"rc_lost\"\nduration_s = 10.0\n".to_string();
        let mut p = pair(flavour, &(lost + &switch(6.0, 1900)));
        p.run_for(40.0);
        assert!(p.records.is_empty(), "{flavour:?}: {:?}", p.status_texts());
        let mut q = pair(flavour, &switch(0.0, 1900));
        q.run_for(30.0);
        assert!(q.records.is_empty(), "{flavour:?}: {:?}", q.status_texts());
        // Down and up again is an edge.
        let mut r = pair(
            flavour,
            &(switch(0.0, 1900) + &switch(8.0, 1100) + &switch(10.0, 1900)),
        );
        assert!(r.run_until(90.0, |p| !p.records.is_empty()), "{flavour:?}");
        assert_eq!(r.records[0].0.status, windhover::point::Status::Ok);
    }
}

/// Over a real socket, the `windhover run` daemon: the switch up, down
/// mid-turn, up again, against both flavours.
#[test]
fn rc_switch_over_udp_with_the_daemon() {
    use std::time::Duration;
    for (flavour, name) in [(Flavour::Ardupilot, "rc-ap"), (Flavour::Px4, "rc-px4")] {
        let dir = temp_dir(name);
        let faults = switch(5.0, 1900) + &switch(12.0, 1100) + &switch(20.0, 1900);
        let mut sc = scenario(flavour, &faults);
        sc.run.speedup = 10.0;
        let sim = SimServer::start(sc, "udpin:127.0.0.1:0", &dir);
        let cfg = write_daemon_config(
            &dir,
            &format!("udpout:{}", sim.addr),
            4,
            "[trigger]\nrc_channel = 7\n",
        );
        let child = spawn_daemon(&cfg);
        let recs = wait_for_records(&dir.join("results.jsonl"), 2, Duration::from_secs(60));
        let status = terminate(child);
        assert!(status.success(), "{flavour:?}: exit after SIGTERM: {status:?}");
        assert_eq!(recs.len(), 2, "{flavour:?}: {recs:?}");
        assert!(
            recs[0].status.to_string().contains("RC switch moved back"),
            "{flavour:?}: {}",
            recs[0].status
        );
        assert_eq!(recs[1].status, windhover::point::Status::Ok, "{flavour:?}");
    }
}
