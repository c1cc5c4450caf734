//! The radio link between the autopilot and the companion, made worse on
//! purpose (the scenario's `[link]` table): loss in each direction, each
//! message on its own or in bursts (a two-state Gilbert-Elliott channel),
//! a latency plus uniform jitter that never reorders, and a byte budget on
//! the downlink that drops what a slow serial link cannot carry.
//!
//! Each direction draws from a random stream of its own, derived from
//! `run.seed`, so adding a `[link]` table leaves the physics' random numbers
//! alone; with the defaults (a perfect link) nothing is drawn at all and
//! every message is delivered at once.

use std::collections::VecDeque;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::scenario::LinkConfig;

/// Slack when comparing a due time with the clock, s: the clock is a step
/// count times the step, a due time a sum, and the two may differ in the
/// last bit for the same instant.
pub(crate) const DUE_SLACK_S: f64 = 1e-9;
/// Messages from the companion held in flight at most; beyond that the
/// oldest is lost (only an absurd latency gets there).
const MAX_IN_FLIGHT: usize = 20_000;
/// MAVLink 2 framing around the payload: the 10-byte header and the 2-byte CRC.
const FRAME_OVERHEAD_BYTES: usize = 12;
/// What a signature adds to a MAVLink 2 frame: link id, 6-byte timestamp, 6-byte signature.
const SIGNATURE_BYTES: usize = 13;
/// The largest MAVLink payload.
const MAX_PAYLOAD_BYTES: usize = 255;

/// What the link has carried, for tests: counts of the messages that
/// entered the link while no `link_drop` fault was cutting it, and of
/// those, the ones it lost.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkImpairmentStats {
    /// Messages from the companion (into [`crate::Sim::handle_message`]).
    pub up_sent: u64,
    /// Of those, lost on the way (never acted on).
    pub up_lost: u64,
    /// Messages the autopilot sent.
    pub down_sent: u64,
    /// Of those, lost on the way: by the loss process or for want of the
    /// byte budget (they never come out of [`crate::Sim::poll_outgoing`]).
    pub down_lost: u64,
}

/// One direction of the link: its loss process and its delay.
#[derive(Debug, Clone)]
struct Direction {
    /// Long-run share of messages lost, 0..=1.
    p: f64,
    /// Mean length of a bad spell, s; 0 = independent losses.
    burst_s: f64,
    /// Gilbert-Elliott state: in a bad spell (every message lost).
    bad: bool,
    /// When the state was last drawn, s (-inf before the first message).
    state_s: f64,
    /// Fixed delay, s.
    latency_s: f64,
    /// Width of the uniform extra delay, s.
    jitter_s: f64,
    /// Due time of the last message delivered this way, s.
    last_due_s: f64,
    rng: StdRng,
}

impl Direction {
    fn new(loss_pct: f64, cfg: &LinkConfig, seed: u64) -> Self {
        Self {
            p: (loss_pct / 100.0).clamp(0.0, 1.0),
            burst_s: cfg.burst_s.max(0.0),
            bad: false,
            state_s: f64::NEG_INFINITY,
            latency_s: cfg.latency_ms.max(0.0) / 1000.0,
            jitter_s: cfg.jitter_ms.max(0.0) / 1000.0,
            last_due_s: f64::NEG_INFINITY,
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// Is a message sent at `t_s` lost? Draws only when the answer is not
    /// certain (a share of 0 or 100 % draws nothing).
    fn lost(&mut self, t_s: f64) -> bool {
        if self.p <= 0.0 {
            return false;
        }
        if self.p >= 1.0 {
            return true;
        }
        if self.burst_s <= 0.0 {
            return self.rng.gen::<f64>() < self.p;
        }
        // A two-state Markov chain in continuous time: it leaves the bad
        // state at rate b = 1 / burst_s and enters it at the rate
        // a = b p / (1 - p) that makes its long-run bad share p. Over dt the
        // chance of being bad relaxes towards p at the rate a + b =
        // b / (1 - p); the state is looked at when a message passes (once
        // for messages sent at the same instant, which share its fate).
        let relax_per_s = 1.0 / (self.burst_s * (1.0 - self.p));
        let dt = (t_s - self.state_s).max(0.0);
        let memory = (-relax_per_s * dt).exp();
        let p_bad = if self.bad {
            self.p + (1.0 - self.p) * memory
        } else {
            self.p * (1.0 - memory)
        };
        self.state_s = t_s;
        self.bad = self.rng.gen::<f64>() < p_bad;
        self.bad
    }

    /// When a message sent at `t_s` arrives: latency plus uniform jitter,
    /// but never before the one sent before it.
    fn due(&mut self, t_s: f64) -> f64 {
        let mut delay_s = self.latency_s;
        if self.jitter_s > 0.0 {
            delay_s += self.jitter_s * self.rng.gen::<f64>();
        }
        let due = (t_s + delay_s).max(self.last_due_s);
        self.last_due_s = due;
        due
    }
}

/// A token bucket of bytes: refilled at `rate` per second, holding one
/// second's worth, full at the start.
#[derive(Debug, Clone)]
struct ByteBudget {
    /// Bytes per second, also the capacity.
    rate: f64,
    /// Bytes that may be sent now.
    tokens: f64,
    /// When it was last refilled, s.
    refilled_s: f64,
}

impl ByteBudget {
    fn new(rate: f64) -> Self {
        Self {
            rate,
            tokens: rate,
            refilled_s: 0.0,
        }
    }

    /// Pays for `bytes` at `t_s` if the bucket holds them.
    fn take(&mut self, t_s: f64, bytes: f64) -> bool {
        let dt = (t_s - self.refilled_s).max(0.0);
        self.tokens = (self.tokens + self.rate * dt).min(self.rate);
        self.refilled_s = self.refilled_s.max(t_s);
        if self.tokens >= bytes {
            self.tokens -= bytes;
            true
        } else {
            false
        }
    }
}

/// Bytes `msg` takes on the wire as MAVLink 2: its payload as the encoder
/// writes it (trailing zeros cut) plus 12 bytes of framing, plus 13 for a
/// signature.
pub(crate) fn wire_bytes(msg: &MavMessage, signed: bool) -> usize {
    let mut payload = [0u8; MAX_PAYLOAD_BYTES];
    let len = msg.ser(MavlinkVersion::V2, &mut payload[..]);
    FRAME_OVERHEAD_BYTES + len + if signed { SIGNATURE_BYTES } else { 0 }
}

/// The impaired link: both directions, the downlink's byte budget, the
/// companion's messages still in flight, and the counts.
#[derive(Debug, Clone)]
pub(crate) struct LinkImpairment {
    /// Nothing to impair: every message passes at once and nothing is drawn.
    perfect: bool,
    up: Direction,
    down: Direction,
    budget: Option<ByteBudget>,
    /// Outgoing frames are signed (13 bytes more each).
    signed: bool,
    /// Messages from the companion not yet arrived: (due, header, message),
    /// due times in order.
    in_flight: VecDeque<(f64, MavHeader, MavMessage)>,
    stats: LinkImpairmentStats,
}

impl LinkImpairment {
    /// The link `cfg` describes; `signed` when outgoing frames carry a
    /// signature; one seed per direction.
    pub fn new(cfg: &LinkConfig, signed: bool, up_seed: u64, down_seed: u64) -> Self {
        let perfect = cfg.loss_up_pct <= 0.0
            && cfg.loss_down_pct <= 0.0
            && cfg.latency_ms <= 0.0
            && cfg.jitter_ms <= 0.0
            && cfg.bytes_per_s <= 0.0;
        Self {
            perfect,
            up: Direction::new(cfg.loss_up_pct, cfg, up_seed),
            down: Direction::new(cfg.loss_down_pct, cfg, down_seed),
            budget: (cfg.bytes_per_s > 0.0).then(|| ByteBudget::new(cfg.bytes_per_s)),
            signed,
            in_flight: VecDeque::new(),
            stats: LinkImpairmentStats::default(),
        }
    }

    /// A message from the companion enters the link at `t_s`. Returns it
    /// when it is to be acted on now; otherwise the link has lost it or
    /// holds it until [`Self::arrived`] gives it back.
    pub fn uplink(
        &mut self,
        t_s: f64,
        header: MavHeader,
        msg: MavMessage,
    ) -> Option<(MavHeader, MavMessage)> {
        self.stats.up_sent += 1;
        if self.perfect {
            return Some((header, msg));
        }
        if self.up.lost(t_s) {
            self.stats.up_lost += 1;
            return None;
        }
        let due = self.up.due(t_s);
        if due <= t_s && self.in_flight.is_empty() {
            return Some((header, msg));
        }
        if self.in_flight.len() >= MAX_IN_FLIGHT {
            self.in_flight.pop_front();
            self.stats.up_lost += 1;
        }
        self.in_flight.push_back((due, header, msg));
        None
    }

    /// The oldest message from the companion that has arrived by `t_s`.
    pub fn arrived(&mut self, t_s: f64) -> Option<(MavHeader, MavMessage)> {
        pop_due(&mut self.in_flight, t_s)
    }

    /// The autopilot sends `msg` at `t_s`: when it arrives, or None if the
    /// link loses it (the byte budget first, then the loss process: a frame
    /// spends its bytes whether or not it gets through).
    pub fn downlink(&mut self, t_s: f64, msg: &MavMessage) -> Option<f64> {
        self.stats.down_sent += 1;
        if self.perfect {
            return Some(t_s);
        }
        if let Some(budget) = self.budget.as_mut() {
            // usize to f64: a frame is at most 293 bytes, exact.
            if !budget.take(t_s, wire_bytes(msg, self.signed) as f64) {
                self.stats.down_lost += 1;
                return None;
            }
        }
        if self.down.lost(t_s) {
            self.stats.down_lost += 1;
            return None;
        }
        Some(self.down.due(t_s))
    }

    /// The free share of the downlink's byte budget now, percent (100
    /// without a budget): what a radio reports as its free transmit buffer.
    pub fn txbuf_free_pct(&mut self, t_s: f64) -> u8 {
        match self.budget.as_mut() {
            None => 100,
            Some(b) => {
                // Refill to now without paying for anything.
                b.take(t_s, 0.0);
                (100.0 * b.tokens / b.rate).round().clamp(0.0, 100.0) as u8
            }
        }
    }

    /// The counts so far.
    pub fn stats(&self) -> LinkImpairmentStats {
        self.stats
    }
}

/// The oldest message of `queue` (due times in order) that is due by
/// `t_s`: both directions' delivery.
pub(crate) fn pop_due(
    queue: &mut std::collections::VecDeque<(f64, MavHeader, MavMessage)>,
    t_s: f64,
) -> Option<(MavHeader, MavMessage)> {
    let due = queue.front().is_some_and(|(due, _, _)| *due <= t_s + DUE_SLACK_S);
    if due {
        queue.pop_front().map(|(_, h, m)| (h, m))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(loss_pct: f64, burst_s: f64) -> LinkConfig {
        LinkConfig {
            loss_down_pct: loss_pct,
            burst_s,
            ..LinkConfig::default()
        }
    }

    /// Loss of messages sent at `hz` for `seconds`.
    fn pattern(d: &mut Direction, hz: f64, seconds: f64) -> Vec<bool> {
        let n = (hz * seconds).round() as usize;
        (0..n).map(|k| d.lost(k as f64 / hz)).collect()
    }

    /// Lengths of the runs of consecutive losses.
    fn runs(lost: &[bool]) -> Vec<usize> {
        let mut out = Vec::new();
        let mut n = 0;
        for &l in lost {
            if l {
                n += 1;
            } else if n > 0 {
                out.push(n);
                n = 0;
            }
        }
        if n > 0 {
            out.push(n);
        }
        out
    }

    fn share(lost: &[bool]) -> f64 {
        lost.iter().filter(|l| **l).count() as f64 / lost.len() as f64
    }

    fn mean(x: &[usize]) -> f64 {
        x.iter().sum::<usize>() as f64 / x.len() as f64
    }

    #[test]
    fn independent_losses_hit_their_share_one_at_a_time() {
        let mut d = Direction::new(30.0, &cfg(30.0, 0.0), 7);
        let lost = pattern(&mut d, 50.0, 2000.0);
        let s = share(&lost);
        assert!((s - 0.3).abs() < 0.01, "share {s}");
        // Geometric runs: mean 1 / (1 - p) = 1.43 messages.
        let m = mean(&runs(&lost));
        assert!((m - 1.0 / 0.7).abs() < 0.05, "mean run {m}");
    }

    #[test]
    fn bursts_last_burst_s_and_keep_the_share() {
        let hz = 50.0;
        let mut d = Direction::new(30.0, &cfg(30.0, 2.0), 7);
        let lost = pattern(&mut d, hz, 20_000.0);
        let s = share(&lost);
        assert!((s - 0.3).abs() < 0.02, "share {s}");
        // About 3000 bad spells of mean 2 s (exponential): the mean is good
        // to about 0.04 s. Seen at 50 Hz a spell is a whole number of
        // messages, 2.01 s on average.
        let r = runs(&lost);
        assert!(r.len() > 2000, "{} runs", r.len());
        let mean_s = mean(&r) / hz;
        assert!((mean_s - 2.0).abs() < 0.2, "mean burst {mean_s} s");
        // And the good spells between: burst_s (1 - p) / p = 4.67 s.
        let good_s = (lost.len() as f64 - r.iter().sum::<usize>() as f64) / r.len() as f64 / hz;
        assert!(
            (good_s - 2.0 * 0.7 / 0.3).abs() < 0.5,
            "mean good spell {good_s} s"
        );
    }

    #[test]
    fn none_and_all_are_certain() {
        for burst_s in [0.0, 1.0] {
            let mut d = Direction::new(0.0, &cfg(0.0, burst_s), 3);
            assert!(pattern(&mut d, 10.0, 100.0).iter().all(|l| !l));
            let mut d = Direction::new(100.0, &cfg(100.0, burst_s), 3);
            assert!(pattern(&mut d, 10.0, 100.0).iter().all(|l| *l));
        }
    }

    #[test]
    fn jitter_never_reorders() {
        let c = LinkConfig {
            latency_ms: 100.0,
            jitter_ms: 300.0,
            ..LinkConfig::default()
        };
        let mut d = Direction::new(0.0, &c, 5);
        let mut last = f64::NEG_INFINITY;
        let mut longest: f64 = 0.0;
        for k in 0..10_000_u32 {
            let t = f64::from(k) * 0.01;
            let due = d.due(t);
            assert!(
                due >= last,
                "message {k} due {due} before the previous one {last}"
            );
            let delay = due - t;
            assert!((0.1 - 1e-12..=0.4 + 1e-12).contains(&delay), "delay {delay}");
            longest = longest.max(delay);
            last = due;
        }
        // The jitter is used (holding the order only ever lengthens a delay).
        assert!(longest > 0.39, "longest delay {longest}");
    }

    #[test]
    fn the_byte_budget_holds_one_second_and_refills() {
        let mut b = ByteBudget::new(100.0);
        assert!(b.take(0.0, 60.0));
        assert!(!b.take(0.0, 60.0), "40 bytes left");
        assert!(b.take(0.2, 60.0), "40 + 20 refilled");
        assert!(!b.take(0.2, 1.0));
        // Idle for long, it holds one second's budget, no more.
        assert!(b.take(100.0, 100.0));
        assert!(!b.take(100.0, 1.0));
    }

    #[test]
    fn a_perfect_link_passes_everything_at_once() {
        let mut l = LinkImpairment::new(&LinkConfig::default(), false, 1, 2);
        let hb = MavMessage::HEARTBEAT(Default::default());
        let header = MavHeader::default();
        assert!(l.uplink(3.0, header, hb.clone()).is_some());
        assert_eq!(l.downlink(3.0, &hb), Some(3.0));
        assert!(l.arrived(1e9).is_none());
        let s = l.stats();
        assert_eq!((s.up_sent, s.up_lost, s.down_sent, s.down_lost), (1, 0, 1, 0));
    }

    #[test]
    fn wire_bytes_are_payload_and_framing() {
        use mavlink::dialects::ardupilotmega::HEARTBEAT_DATA;
        // HEARTBEAT's payload is 9 bytes, the last one the MAVLink version.
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavlink_version: 3,
            ..Default::default()
        });
        assert_eq!(wire_bytes(&hb, false), 12 + 9);
        assert_eq!(wire_bytes(&hb, true), 12 + 9 + 13);
        // MAVLink 2 cuts trailing zeros from the payload (down to one byte).
        let zeros = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavlink_version: 0,
            ..Default::default()
        });
        assert!(wire_bytes(&zeros, false) < 12 + 9);
        let att = MavMessage::ATTITUDE(mavlink::dialects::ardupilotmega::ATTITUDE_DATA {
            time_boot_ms: 1,
            roll: 0.1,
            pitch: 0.1,
            yaw: 0.1,
            rollspeed: 0.1,
            pitchspeed: 0.1,
            yawspeed: 0.1,
        });
        assert_eq!(wire_bytes(&att, false), 12 + 28);
    }
}
