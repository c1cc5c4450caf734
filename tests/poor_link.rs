//! Points over a lossy link: the simulator's `[link]` block loses
//! messages each way (independently or in bursts). A command the vehicle
//! obeys counts as accepted whatever happened to its ACK, streams that do
//! not come are asked for again, and the record says how lossy the link
//! was. The pilot still wins at once.

mod common;

use common::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use windhover::daemon::RunMode;
use windhover_sitl::scenario::Flavour;
use windhover_sitl::Scenario;

const CALIBRATED: &str = include_str!("../config/airframes/sitl-quad.toml");

fn lossy(flavour: Flavour, loss_pct: f64, burst_s: f64, seed: u64) -> Scenario {
    let mut s = light_wind(flavour, 6.0, 200.0, seed);
    s.link.loss_up_pct = loss_pct;
    s.link.loss_down_pct = loss_pct;
    s.link.burst_s = burst_s;
    s
}

fn measure(s: Scenario, steps: usize) -> Pair {
    let mut p = Pair::new(
        &daemon_config(&base_config(steps), CALIBRATED),
        RunMode::MeasureOnce,
        s,
    );
    p.run_until(600.0, |p| !p.records.is_empty());
    p
}

#[test]
fn at_30_pct_loss_each_way_a_16_step_point_ends_ok_and_says_how_lossy_the_link_was() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let clean = measure(lossy(flavour, 0.0, 0.0, 7), 16);
        let clean_s = clean.records[0].0.duration_s;
        let p = measure(lossy(flavour, 30.0, 0.0, 7), 16);
        let r = &p
            .records
            .first()
            .unwrap_or_else(|| panic!("{flavour:?}: no record"))
            .0;
        assert_eq!(
            r.status,
            windhover::point::Status::Ok,
            "{flavour:?}: {}",
            r.status
        );
        let link = r.link.as_ref().expect("the link's figures");
        assert!(
            (22.0..38.0).contains(&link.loss_pct),
            "{flavour:?}: {:.1} % lost",
            link.loss_pct
        );
        assert!(link.streams_hz["ATTITUDE"] > 5.0, "{:?}", link.streams_hz);
        // ACKs lost on the way back while the commands arrived.
        assert!(link.inferred_acks > 0, "{flavour:?}: {link:?}");
        let (from_s, to_s) = (r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
        let (n, e) = p.mean_true_wind(from_s, to_s);
        let (ts, tf) = speed_from(n, e);
        let (s, f) = (r.speed_mps.unwrap(), r.from_deg.unwrap());
        assert!((s - ts).abs() < 0.3, "{flavour:?}: {s:.2} against {ts:.2} m/s");
        assert!(
            angle_diff(f, tf).abs() < 5.0,
            "{flavour:?}: {f:.1} against {tf:.1} deg"
        );
        assert!(
            r.duration_s <= 1.5 * clean_s,
            "{flavour:?}: {:.0} s against {clean_s:.0} s on a clean link",
            r.duration_s
        );
        let clean_link = clean.records[0].0.link.as_ref().unwrap();
        assert!(clean_link.loss_pct < 0.5, "{clean_link:?}");
    }
}

#[test]
fn no_point_is_aborted_for_a_missing_ack_while_the_vehicle_obeys() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        for (loss, seed) in [(10.0, 11), (30.0, 12), (50.0, 13)] {
            let p = measure(lossy(flavour, loss, 2.0, seed), 16);
            let r = &p
                .records
                .first()
                .unwrap_or_else(|| panic!("{flavour:?} {loss} %: no record"))
                .0;
            let status = r.status.to_string();
            assert!(
                !status.contains("no answer"),
                "{flavour:?} {loss} % in 2 s bursts: {status}"
            );
            // In bursts a yaw can be lost on every send until its step
            // times out: the vehicle did not obey, and the reason says so.
            if loss < 20.0 {
                assert_eq!(
                    r.status,
                    windhover::point::Status::Ok,
                    "{flavour:?} {loss} % in 2 s bursts"
                );
            } else if !r.status.is_ok() {
                assert!(
                    status.contains("not reached") || status.contains("link to the autopilot lost"),
                    "{flavour:?} {loss} % in 2 s bursts: {status}"
                );
            }
            let st = p.sim.link_stats();
            let realised = 100.0 * st.down_lost as f64 / st.down_sent.max(1) as f64;
            assert!(
                (realised - loss).abs() < 15.0,
                "{flavour:?}: {realised:.0} % of {loss}"
            );
        }
    }
}

#[test]
fn streams_whose_request_was_lost_are_asked_for_again() {
    // Everything the daemon sends in its first 3 s is lost: the stream
    // requests with it. ArduPilot streams no ESC telemetry until asked.
    let mut p = Pair::new(
        &daemon_config(&base_config(4), CALIBRATED),
        RunMode::MeasureOnce,
        light_wind(Flavour::Ardupilot, 5.0, 90.0, 3),
    );
    p.drop_uplink = Box::new(|t| t < 3.0);
    assert!(p.run_until(300.0, |p| !p.records.is_empty()));
    let r = &p.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok, "{}", r.status);
    let link = r.link.as_ref().unwrap();
    assert!(
        link.streams_hz["ESC_TELEMETRY_1_TO_4"] > 5.0,
        "{:?}",
        link.streams_hz
    );
    assert_eq!(
        r.power_signal,
        windhover::point::PowerSignal::EscPower,
        "{:?}",
        r.power_fallback
    );
    let esc_requests = p
        .sent
        .iter()
        .filter(|(_, m)| {
            matches!(m, MavMessage::COMMAND_LONG(c)
                if c.command == mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                    && c.param1 as u32 == 11030)
        })
        .count();
    assert!(esc_requests >= 2, "asked {esc_requests} times");
}

#[test]
fn at_30_pct_loss_the_pilot_taking_over_mid_turn_gets_no_further_command() {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let mut s = lossy(flavour, 30.0, 0.0, 21);
        let mode = if flavour == Flavour::Px4 {
            "POSCTL"
        } else {
            "LOITER"
        };
        let name = if flavour == Flavour::Px4 {
            "px4"
        } else {
            "ardupilot"
        };
        let fault = format!(
            "[autopilot]\nflavour = \"{name}\"\n[[fault]]\nat_s = 25.0\nkind = \"mode_change\"\nmode = \"{mode}\"\n"
        );
        s.faults = Scenario::from_toml_str(&fault, "fault").unwrap().faults;
        let mut p = Pair::new(
            &daemon_config(&base_config(16), CALIBRATED),
            RunMode::MeasureOnce,
            s,
        );
        assert!(p.run_until(120.0, |p| !p.records.is_empty()));
        let r = &p.records[0].0;
        assert!(r.status.to_string().contains(mode), "{flavour:?}: {}", r.status);
        let i = abort_index(&p);
        p.run_for(30.0);
        let after = commands_after(&p, i);
        assert!(
            after.is_empty(),
            "{flavour:?}: commands after the pilot took over: {after:?}"
        );
        assert_eq!(p.sim.truth().mode, mode);
    }
}

/// Bytes per second of SET_MESSAGE_INTERVAL rates asked last, per message.
fn asked_rates(p: &Pair) -> std::collections::BTreeMap<u32, f32> {
    let mut m = std::collections::BTreeMap::new();
    for (_, msg) in &p.sent {
        if let MavMessage::COMMAND_LONG(c) = msg {
            if c.command == mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
                m.insert(c.param1 as u32, 1.0e6 / c.param2);
            }
        }
    }
    m
}

#[test]
fn on_a_slow_serial_link_the_streams_fit_its_baud_rate_and_the_point_loses_little() {
    // A 38400-baud wire carries 3840 bytes a second; the simulator's
    // downlink drops what does not fit 2400 of them (the wire's share left
    // to the autopilot's messages to us). Asked at full rate the streams
    // do not fit; fitted to half the wire they do.
    let run = |address: &str| {
        let mut s = light_wind(Flavour::Ardupilot, 6.0, 200.0, 31);
        s.link.bytes_per_s = 2400.0;
        let text = base_config(16).replace("udpout:127.0.0.1:14550", address);
        let mut p = Pair::new(&daemon_config(&text, CALIBRATED), RunMode::MeasureOnce, s);
        assert!(p.run_until(600.0, |p| !p.records.is_empty()));
        p
    };
    let serial = run("serial:/dev/ttyAMA0:38400");
    let r = &serial.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok, "{}", r.status);
    let rates: Vec<(u32, f32)> = asked_rates(&serial).into_iter().collect();
    let bytes = windhover::stream_budget::bytes_per_s(&rates, false);
    assert!(
        bytes <= windhover::stream_budget::serial_budget(38_400),
        "{bytes:.0} B/s asked: {rates:?}"
    );
    let link = r.link.as_ref().unwrap();
    assert_eq!(link.asked_hz["ATTITUDE"], 25.0, "{:?}", link.asked_hz);
    assert!(link.asked_hz["SERVO_OUTPUT_RAW"] < 10.0, "{:?}", link.asked_hz);
    assert!(
        link.loss_pct < 3.0,
        "{:.1} % lost on the fitted serial link",
        link.loss_pct
    );
    assert!(
        serial
            .status_texts()
            .iter()
            .any(|t| t.contains("streams lowered for 38400 baud")),
        "{:?}",
        serial.status_texts()
    );
    // The same wire reached as a network address: nothing is known of its
    // capacity, the streams go out at full rate and the wire drops frames.
    let udp = run("udpout:127.0.0.1:14550");
    let lost = udp.records[0].0.link.as_ref().unwrap().loss_pct;
    assert!(lost > 3.0 * link.loss_pct.max(1.0), "{lost:.1} % lost unfitted");
}

#[test]
fn a_radio_whose_buffer_fills_gets_fewer_streams_and_its_counters_reach_the_record() {
    // A telemetry radio that can send 1600 bytes a second and says so in
    // RADIO_STATUS (its transmit buffer fills). Without its reports the
    // daemon cuts only the context streams (for the loss); with them it
    // lowers the budget until the buffer drains.
    let run = |radio: bool| {
        let mut s = lossy(Flavour::Ardupilot, 5.0, 0.0, 41);
        s.link.bytes_per_s = 1600.0;
        s.link.radio_status = radio;
        let mut p = Pair::new(
            &daemon_config(&base_config(16), CALIBRATED),
            RunMode::MeasureOnce,
            s,
        );
        assert!(p.run_until(600.0, |p| !p.records.is_empty()));
        p
    };
    let with = run(true);
    let r = &with.records[0].0;
    assert_eq!(r.status, windhover::point::Status::Ok, "{}", r.status);
    let link = r.link.as_ref().unwrap();
    let radio = link.radio.as_ref().expect("the radio's counters");
    // The uplink's losses, counted by the radio (5 % of what we sent).
    assert!(radio.rx_errors > 0, "{radio:?}");
    assert!(radio.txbuf_min_pct < 40, "{radio:?}");
    assert!(
        link.asked_hz["ESC_TELEMETRY_1_TO_4"] < 10.0,
        "{:?}",
        link.asked_hz
    );
    let without = run(false);
    let w = without.records[0].0.link.as_ref().unwrap();
    assert!(w.radio.is_none());
    assert!(
        link.loss_pct < w.loss_pct,
        "{:.1} % lost with the radio's reports, {:.1} % without",
        link.loss_pct,
        w.loss_pct
    );
}

#[test]
fn an_ack_addressed_to_another_system_is_not_taken_for_ours() {
    // Every COMMAND_ACK readdressed to system 77 (a ground station sharing
    // the link): none answers the daemon, which goes by what the vehicle
    // does instead; the point still ends ok.
    let run = |to: Option<u8>| {
        let mut p = Pair::new(
            &daemon_config(&base_config(4), CALIBRATED),
            RunMode::MeasureOnce,
            light_wind(Flavour::Ardupilot, 5.0, 90.0, 61),
        );
        p.downlink = Box::new(move |_, m| {
            if let (MavMessage::COMMAND_ACK(a), Some(to)) = (m, to) {
                a.target_system = to;
            }
            false
        });
        assert!(p.run_until(300.0, |p| !p.records.is_empty()));
        p
    };
    let ours = run(None);
    let theirs = run(Some(77));
    let acks = |p: &Pair| {
        let r = &p.records[0].0;
        assert_eq!(r.status, windhover::point::Status::Ok, "{}", r.status);
        r.link.as_ref().unwrap().inferred_acks
    };
    // Four yaws and the stream requests' answers are ignored: at least the
    // four yaws are inferred.
    assert!(
        acks(&theirs) >= acks(&ours) + 3,
        "{} against {}",
        acks(&theirs),
        acks(&ours)
    );
}
