//! The scenario's `[link]`: loss (one message at a time or in bursts),
//! latency and jitter, and a downlink byte budget between the autopilot and
//! the companion, driven in memory on simulated time.

mod common;

use common::{cmd, drain, run, GCS};

use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkVersion};
use windhover_sitl::{Scenario, Sim, PHYSICS_HZ};

/// The default scenario (hovering at 20 m in GUIDED) with this `[link]` table.
fn sim_with(link: &str) -> Sim {
    let text = format!("[link]\n{link}");
    Sim::new(Scenario::from_toml_str(&text, "link.toml").unwrap()).unwrap()
}

/// Steps `seconds` in 0.1 s slices; every frame delivered meanwhile, with its header.
fn receive(sim: &mut Sim, seconds: f64) -> Vec<(MavHeader, MavMessage)> {
    let mut out = Vec::new();
    for _ in 0..(seconds * 10.0).round() as usize {
        sim.step(0.1);
        out.extend(std::iter::from_fn(|| sim.poll_outgoing()));
    }
    out
}

/// Frames missing between each two received ones, as the receiver reads
/// them from the sequence numbers.
fn seq_gaps(frames: &[(MavHeader, MavMessage)]) -> Vec<u64> {
    frames
        .windows(2)
        .map(|w| u64::from(w[1].0.sequence.wrapping_sub(w[0].0.sequence).wrapping_sub(1)))
        .collect()
}

/// ArduCopter's DO_SET_MODE to a custom mode.
fn set_mode(custom_mode: f32) -> MavMessage {
    cmd(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, custom_mode, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn acks(msgs: &[MavMessage]) -> usize {
    msgs.iter()
        .filter(|m| matches!(m, MavMessage::COMMAND_ACK(_)))
        .count()
}

/// What a frame costs the byte budget: payload as encoded plus 12 bytes of
/// MAVLink 2 framing (unsigned).
fn wire_bytes(m: &MavMessage) -> usize {
    let mut payload = [0u8; 255];
    12 + mavlink::Message::ser(m, MavlinkVersion::V2, &mut payload[..])
}

#[test]
fn downlink_loss_hits_its_share_and_shows_as_sequence_gaps() {
    let mut sim = sim_with("loss_down_pct = 30\n");
    let got = receive(&mut sim, 120.0);
    let st = sim.link_stats();
    assert_eq!((st.up_sent, st.up_lost), (0, 0));
    assert!(st.down_sent > 1000, "{st:?}");
    let share = st.down_lost as f64 / st.down_sent as f64;
    assert!(
        (0.25..=0.35).contains(&share),
        "lost {share:.3} of the downlink ({st:?})"
    );
    // Everything not lost arrives.
    assert_eq!(got.len() as u64, st.down_sent - st.down_lost);

    // The receiver sees the losses as gaps in the sequence numbers: the
    // first frame sent has sequence 0, so those before the first one
    // received count too; only losses after the last one received are
    // unseen (runs of 256, which would hide, do not happen at 30 %).
    let gaps = seq_gaps(&got);
    let before = u64::from(got[0].0.sequence);
    let seen: u64 = before + gaps.iter().sum::<u64>();
    assert!(seen <= st.down_lost, "{seen} gaps, {} lost", st.down_lost);
    assert!(seen + 10 >= st.down_lost, "{seen} gaps, {} lost", st.down_lost);
    let seen_share = seen as f64 / (seen + got.len() as u64) as f64;
    assert!(
        (0.25..=0.35).contains(&seen_share),
        "the receiver counts {seen_share:.3} lost"
    );
    // Independent losses: runs of 1 / (1 - 0.3) = 1.4 frames on average.
    let runs: Vec<u64> = gaps.into_iter().filter(|g| *g > 0).collect();
    let mean_run = runs.iter().sum::<u64>() as f64 / runs.len() as f64;
    assert!(mean_run < 2.0, "mean run of losses {mean_run:.2} frames");
}

#[test]
fn burst_losses_come_in_runs_of_about_burst_s() {
    let seconds = 300.0;
    let mut sim = sim_with("loss_down_pct = 30\nburst_s = 2\n");
    let got = receive(&mut sim, seconds);
    let st = sim.link_stats();
    // About 45 bad spells in 300 s: the realised share wanders more than
    // with independent losses.
    let share = st.down_lost as f64 / st.down_sent as f64;
    assert!((0.1..=0.5).contains(&share), "lost {share:.3} ({st:?})");
    assert_eq!(got.len() as u64, st.down_sent - st.down_lost);

    let runs: Vec<u64> = seq_gaps(&got).into_iter().filter(|g| *g > 0).collect();
    assert!(runs.len() >= 15, "{} runs of losses", runs.len());
    let mean_run = runs.iter().sum::<u64>() as f64 / runs.len() as f64;
    // Far longer than the 1.4 frames of independent losses...
    assert!(mean_run > 10.0, "mean run {mean_run:.1} frames");
    // ...and, at the link's mean frame rate, about burst_s long (2.2 s
    // expected: the streams look at the channel every 0.25 s).
    let frames_per_s = st.down_sent as f64 / seconds;
    let mean_run_s = mean_run / frames_per_s;
    assert!(
        (1.0..=4.0).contains(&mean_run_s),
        "mean burst {mean_run_s:.2} s ({mean_run:.1} frames at {frames_per_s:.1}/s)"
    );
}

#[test]
fn latency_delays_every_frame_by_its_amount() {
    let mut sim = sim_with("latency_ms = 200\n");
    sim.step(0.1);
    assert!(sim.link_stats().down_sent > 0, "the autopilot has sent");
    assert!(sim.poll_outgoing().is_none(), "a frame arrived before 200 ms");
    sim.step(0.15);
    assert!(!drain(&mut sim).is_empty(), "the first frames are due at 0.2 s");

    // Polled every physics step, each ATTITUDE arrives 200 ms after its
    // time stamp (to the millisecond it carries).
    let dt = 1.0 / PHYSICS_HZ;
    let mut n = 0;
    for _ in 0..(3.0 * PHYSICS_HZ) as usize {
        sim.step(dt);
        while let Some((_, m)) = sim.poll_outgoing() {
            if let MavMessage::ATTITUDE(a) = m {
                let delay = sim.time_s() - f64::from(a.time_boot_ms) / 1000.0;
                assert!(
                    (delay - 0.2).abs() < 0.0035,
                    "ATTITUDE {:.1} ms late",
                    delay * 1e3
                );
                n += 1;
            }
        }
    }
    assert!(n >= 10, "{n} ATTITUDE frames in 3 s");
}

#[test]
fn latency_holds_commands_back_and_their_acks_too() {
    let mut sim = sim_with("latency_ms = 200\n");
    run(&mut sim, 1.0);
    let t0 = sim.time_s();
    sim.handle_message(GCS, set_mode(5.0));
    assert_eq!(sim.truth().mode, "GUIDED", "acted on before it arrived");
    sim.step(0.15);
    assert_eq!(sim.truth().mode, "GUIDED");
    let early = drain(&mut sim);
    // At t0 + 0.25 the command has arrived (at t0 + 0.2)...
    sim.step(0.1);
    assert_eq!(sim.truth().mode, "LOITER");
    let mid = drain(&mut sim);
    // ...and its ACK, sent then, arrives at t0 + 0.4.
    sim.step(0.2);
    let late = drain(&mut sim);
    assert_eq!(acks(&early) + acks(&mid), 0, "ACK before the round trip");
    assert_eq!(acks(&late), 1);
    let ev = sim.take_truth_events();
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert!(
        (ev[0].t_s - (t0 + 0.2)).abs() < 0.003,
        "acted on at {} s, sent at {t0} s",
        ev[0].t_s
    );
}

#[test]
fn jitter_spreads_the_delay_but_keeps_the_order() {
    let mut sim = sim_with("latency_ms = 50\njitter_ms = 100\n");
    let dt = 1.0 / PHYSICS_HZ;
    let mut got = Vec::new();
    let mut delays = Vec::new();
    for _ in 0..(20.0 * PHYSICS_HZ) as usize {
        sim.step(dt);
        while let Some((h, m)) = sim.poll_outgoing() {
            if let MavMessage::ATTITUDE(a) = &m {
                delays.push(sim.time_s() - f64::from(a.time_boot_ms) / 1000.0);
            }
            got.push((h, m));
        }
    }
    // Nothing lost and nothing overtaken: the sequence runs without a gap.
    assert_eq!(got[0].0.sequence, 0);
    assert!(
        seq_gaps(&got).iter().all(|g| *g == 0),
        "a frame lost or reordered"
    );
    let lo = delays.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = delays.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(
        lo >= 0.05 - 0.001,
        "ATTITUDE {:.1} ms late, under the latency",
        lo * 1e3
    );
    assert!(
        hi <= 0.15 + dt + 0.001,
        "ATTITUDE {:.1} ms late, over latency + jitter",
        hi * 1e3
    );
    assert!(hi - lo > 0.05, "delays only {:.1}..{:.1} ms", lo * 1e3, hi * 1e3);
}

#[test]
fn a_dead_uplink_swallows_commands() {
    let mut sim = sim_with("loss_up_pct = 100\n");
    run(&mut sim, 1.0);
    sim.handle_message(GCS, set_mode(5.0));
    sim.handle_message(
        GCS,
        cmd(
            MavCmd::MAV_CMD_CONDITION_YAW,
            [90.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    let msgs = run(&mut sim, 5.0);
    assert_eq!(acks(&msgs), 0, "a lost command was answered");
    assert_eq!(sim.truth().mode, "GUIDED");
    let y = sim.truth().yaw_deg;
    assert!(!(5.0..355.0).contains(&y), "yaw moved to {y}");
    assert!(sim.take_truth_events().is_empty());
    let st = sim.link_stats();
    assert_eq!((st.up_sent, st.up_lost), (2, 2));
    // The downlink is untouched.
    assert!(st.down_sent > 50);
    assert_eq!(st.down_lost, 0);
}

#[test]
fn a_byte_budget_drops_what_does_not_fit() {
    let seconds = 20.0;
    let rate = 300.0;
    let mut sim = sim_with(&format!("bytes_per_s = {rate}\n"));
    let got = receive(&mut sim, seconds);
    let st = sim.link_stats();
    // The default streams want about twice this.
    assert!(st.down_lost > 0 && st.down_lost < st.down_sent, "{st:?}");
    assert_eq!(got.len() as u64, st.down_sent - st.down_lost);
    let bytes: usize = got.iter().map(|(_, m)| wire_bytes(m)).sum();
    // What got through is what the bucket could pay for: one second's
    // budget at the start and the refill since, and most of that was used.
    let bytes = bytes as f64;
    assert!(bytes <= rate * (seconds + 1.0), "{bytes} bytes through");
    assert!(bytes >= 0.6 * rate * seconds, "only {bytes} bytes through");
}

#[test]
fn an_impaired_link_leaves_the_physics_alone() {
    let mut plain = Sim::new(Scenario::default()).unwrap();
    let mut lossy =
        sim_with("loss_down_pct = 40\nburst_s = 1\nlatency_ms = 50\njitter_ms = 20\nbytes_per_s = 400\n");
    run(&mut plain, 10.0);
    run(&mut lossy, 10.0);
    assert_eq!(plain.truth(), lossy.truth(), "the link's draws moved the physics");
}

#[test]
fn a_perfect_link_table_changes_nothing() {
    let mut plain = Sim::new(Scenario::default()).unwrap();
    let mut zeros = sim_with(
        "loss_up_pct = 0\nloss_down_pct = 0\nburst_s = 3\nlatency_ms = 0\njitter_ms = 0\nbytes_per_s = 0\n",
    );
    for sim in [&mut plain, &mut zeros] {
        run(sim, 1.0);
        sim.handle_message(GCS, set_mode(5.0));
    }
    let a = receive(&mut plain, 5.0);
    let b = receive(&mut zeros, 5.0);
    assert_eq!(a, b);
    assert_eq!(plain.truth(), zeros.truth());
    let st = zeros.link_stats();
    assert_eq!((st.up_sent, st.up_lost, st.down_lost), (1, 0, 0));
}
