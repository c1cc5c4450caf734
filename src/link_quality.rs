//! How well the link to the autopilot carries what the measurement needs:
//! the frames lost (from the gaps in the autopilot's MAVLink sequence
//! numbers), the rate each requested stream arrives at against the rate
//! asked, and which streams must be asked for again. Pure: the daemon
//! feeds it frames and link time, and reads its figures per point.

use std::collections::BTreeMap;
use std::time::Duration;

pub use crate::point::{LinkSummary, RadioSummary};

/// A stream is missing once it has been silent this many of its own
/// intervals (and at least [`MIN_SILENCE`]).
const SILENT_INTERVALS: f64 = 5.0;

/// The shortest silence that counts a stream as missing.
const MIN_SILENCE: Duration = Duration::from_secs(3);

/// A stream arriving at less than this share of the rate asked is asked
/// for again: at a lower share the request (or the autopilot's answer to
/// it) was lost, not merely some of the stream's messages.
const SHORT_RATE: f64 = 0.4;

/// The first wait before a stream is judged, and again after it arrived.
const FIRST_BACKOFF: Duration = Duration::from_secs(2);

/// The longest wait between two requests of a stream that does not come.
const MAX_BACKOFF: Duration = Duration::from_secs(30);

/// RADIO_STATUS reports kept for a stretch's lowest transmit buffer.
const TXBUF_LOG: usize = 3600;

/// A gap in the sequence this large is a restart of the sender's count
/// (or frames reordered), not that many frames lost.
const MAX_GAP: u8 = 128;

/// One requested stream: what was asked and what came.
#[derive(Debug, Clone)]
struct Stream {
    name: &'static str,
    hz: f32,
    received: u64,
    last_seen: Option<Duration>,
    /// The window it is judged over: since when, and what came in it.
    window_start: Option<Duration>,
    window_count: u64,
    /// How long a window is: doubles while the stream stays short.
    backoff: Duration,
}

/// Counters at one moment, to take the figures of a stretch of time.
#[derive(Debug, Clone, Default)]
pub struct Mark {
    at: Duration,
    received: u64,
    lost: u64,
    per_stream: Vec<u64>,
    radio_rx_errors: u64,
    radio_fixed: u64,
    /// RADIO_STATUS reports seen, to tell a stretch with none.
    radio_reports: u64,
}

impl Mark {
    /// When it was taken (link time).
    pub fn at(&self) -> Duration {
        self.at
    }
}

/// The link's counters.
#[derive(Debug, Clone, Default)]
pub struct LinkQuality {
    last_seq: Option<u8>,
    /// When the last frame came (link time).
    last_frame: Option<Duration>,
    /// Frames a second from the autopilot, smoothed: what a silence would
    /// have carried.
    rate: Option<f64>,
    /// The frames counted towards the rate since `rate_from`.
    rate_count: u64,
    rate_from: Option<Duration>,
    received: u64,
    lost: u64,
    streams: BTreeMap<u32, Stream>,
    radio: Option<Radio>,
    /// The autopilot's SYS_STATUS drop_rate_comm, percent, once it has
    /// reported one that is not zero (both autopilots leave it at zero
    /// unless they count).
    autopilot_drop_pct: Option<f64>,
}

/// What a telemetry radio has reported (RADIO_STATUS), its wrapping
/// counters unwrapped.
#[derive(Debug, Clone, Default)]
struct Radio {
    last_rx_errors: u16,
    last_fixed: u16,
    rx_errors: u64,
    fixed: u64,
    reports: u64,
    /// The lowest free transmit buffer since it was last taken, percent.
    txbuf_min: u8,
    /// The free transmit buffer of the latest reports, by report count
    /// (bounded: an hour at a radio's 1 Hz), for a stretch's lowest.
    txbuf_log: std::collections::VecDeque<(u64, u8)>,
    rssi: u8,
    remote_rssi: u8,
}

impl LinkQuality {
    /// Counters for the streams asked for: (message id, name, rate Hz).
    pub fn new(requested: &[(u32, &'static str, f32)]) -> LinkQuality {
        LinkQuality {
            streams: requested
                .iter()
                .map(|&(id, name, hz)| {
                    (
                        id,
                        Stream {
                            name,
                            hz,
                            received: 0,
                            last_seen: None,
                            window_start: None,
                            window_count: 0,
                            backoff: FIRST_BACKOFF,
                        },
                    )
                })
                .collect(),
            ..LinkQuality::default()
        }
    }

    /// A frame from the autopilot: its sequence number and message id.
    pub fn observe(&mut self, link_now: Duration, sequence: u8, message_id: u32) {
        if let Some(last) = self.last_seq {
            let gap = sequence.wrapping_sub(last).wrapping_sub(1);
            // What the silence since the last frame would have carried at
            // the link's rate: a burst longer than the 8-bit sequence's
            // wrap loses whole turns of it, which the gap alone cannot show.
            let expected = match (self.rate, self.last_frame) {
                (Some(r), Some(t)) => r * link_now.saturating_sub(t).as_secs_f64(),
                _ => 0.0,
            };
            let wraps = ((expected - f64::from(gap)) / 256.0).round().max(0.0);
            // No gap at all after a silence is the daemon's own pause (its
            // socket kept the frames in order), not the link's: a link that
            // lost frames shows a gap in all but one case in 256.
            if wraps >= 1.0 && gap > 0 {
                self.lost += u64::from(gap) + 256 * wraps as u64;
            } else if gap < MAX_GAP || expected >= f64::from(gap) / 2.0 {
                // A large gap after a short silence is a restarted count
                // (or frames reordered), not that many frames lost.
                self.lost += u64::from(gap);
            }
        }
        self.update_rate(link_now);
        self.last_frame = Some(link_now);
        self.last_seq = Some(sequence);
        self.received += 1;
        if let Some(s) = self.streams.get_mut(&message_id) {
            s.received += 1;
            s.window_count += 1;
            s.last_seen = Some(link_now);
        }
    }

    /// A RADIO_STATUS: a telemetry radio's error counters (16-bit,
    /// wrapping), its free transmit buffer (percent) and signal strengths.
    pub fn radio_status(&mut self, rx_errors: u16, fixed: u16, txbuf_pct: u8, rssi: u8, remote_rssi: u8) {
        let r = self.radio.get_or_insert_with(|| Radio {
            last_rx_errors: rx_errors,
            last_fixed: fixed,
            txbuf_min: 100,
            ..Radio::default()
        });
        r.rx_errors += u64::from(rx_errors.wrapping_sub(r.last_rx_errors));
        r.fixed += u64::from(fixed.wrapping_sub(r.last_fixed));
        r.last_rx_errors = rx_errors;
        r.last_fixed = fixed;
        r.reports += 1;
        r.txbuf_min = r.txbuf_min.min(txbuf_pct.min(100));
        if r.txbuf_log.len() >= TXBUF_LOG {
            r.txbuf_log.pop_front();
        }
        r.txbuf_log.push_back((r.reports, txbuf_pct.min(100)));
        r.rssi = rssi;
        r.remote_rssi = remote_rssi;
    }

    /// The lowest free transmit buffer a radio reported since the last
    /// call, percent (None without a radio), and start a new count.
    pub fn take_txbuf_min(&mut self) -> Option<u8> {
        let r = self.radio.as_mut()?;
        let m = r.txbuf_min;
        r.txbuf_min = 100;
        Some(m)
    }

    /// The autopilot's SYS_STATUS drop_rate_comm (centi-percent).
    pub fn autopilot_drops(&mut self, drop_rate_comm: u16) {
        if drop_rate_comm > 0 || self.autopilot_drop_pct.is_some() {
            self.autopilot_drop_pct = Some(f64::from(drop_rate_comm) / 100.0);
        }
    }

    /// A stream is asked for at a new rate: it is judged against that
    /// from now.
    pub fn set_rate(&mut self, link_now: Duration, id: u32, hz: f32) {
        if let Some(s) = self.streams.get_mut(&id) {
            s.hz = hz;
            s.window_start = Some(link_now);
            s.window_count = 0;
            s.backoff = FIRST_BACKOFF;
        }
    }

    /// The transport was opened afresh: the sequence starts over.
    pub fn restart(&mut self) {
        self.last_seq = None;
        self.last_frame = None;
    }

    /// The frame rate, smoothed over windows of a second or more (frames
    /// that arrived: on a lossy link this is less than was sent, so a long
    /// silence's losses are, if anything, counted short).
    fn update_rate(&mut self, link_now: Duration) {
        let from = *self.rate_from.get_or_insert(link_now);
        self.rate_count += 1;
        let dt = link_now.saturating_sub(from).as_secs_f64();
        // A window that holds a silence says nothing of the rate.
        let silent = self
            .last_frame
            .is_some_and(|t| link_now.saturating_sub(t) > Duration::from_millis(500));
        if silent {
            self.rate_from = Some(link_now);
            self.rate_count = 0;
        } else if dt >= 1.0 {
            let r = self.rate_count as f64 / dt;
            self.rate = Some(self.rate.map_or(r, |old| 0.7 * old + 0.3 * r));
            self.rate_from = Some(link_now);
            self.rate_count = 0;
        }
    }

    /// Frames lost, percent, since the start.
    pub fn loss_pct(&self) -> f64 {
        pct(self.lost, self.received)
    }

    /// The counters now, `at` on whichever clock the stretch is to be
    /// timed by (the vehicle's for a point's rates).
    pub fn mark(&self, at: Duration) -> Mark {
        Mark {
            at,
            received: self.received,
            lost: self.lost,
            per_stream: self.streams.values().map(|s| s.received).collect(),
            radio_rx_errors: self.radio.as_ref().map_or(0, |r| r.rx_errors),
            radio_fixed: self.radio.as_ref().map_or(0, |r| r.fixed),
            radio_reports: self.radio.as_ref().map_or(0, |r| r.reports),
        }
    }

    /// What came between `from` and `now` (on the clock `from` was
    /// taken on).
    pub fn since(&self, from: &Mark, now: Duration) -> LinkSummary {
        let secs = now.saturating_sub(from.at).as_secs_f64().max(1e-3);
        let received = self.received.saturating_sub(from.received);
        let lost = self.lost.saturating_sub(from.lost);
        LinkSummary {
            loss_pct: pct(lost, received),
            received,
            lost,
            streams_hz: self
                .streams
                .values()
                .enumerate()
                .map(|(i, s)| {
                    let before = from.per_stream.get(i).copied().unwrap_or(0);
                    (
                        s.name.to_string(),
                        s.received.saturating_sub(before) as f64 / secs,
                    )
                })
                .collect(),
            inferred_acks: 0,
            asked_hz: self
                .streams
                .values()
                .map(|s| (s.name.to_string(), f64::from(s.hz)))
                .collect(),
            thinned_steps: 0,
            radio: self
                .radio
                .as_ref()
                .filter(|r| r.reports > from.radio_reports)
                .map(|r| RadioSummary {
                    rx_errors: r.rx_errors.saturating_sub(from.radio_rx_errors),
                    fixed: r.fixed.saturating_sub(from.radio_fixed),
                    txbuf_min_pct: r
                        .txbuf_log
                        .iter()
                        .filter(|(k, _)| *k > from.radio_reports)
                        .map(|(_, b)| *b)
                        .min()
                        .unwrap_or(100),
                    rssi: r.rssi,
                    remote_rssi: r.remote_rssi,
                }),
            autopilot_drop_pct: self.autopilot_drop_pct,
        }
    }

    /// The streams to ask for again now: those asked for that arrived at
    /// less than `SHORT_RATE` of the rate asked over their last window
    /// (2 s, doubling to 30 s while a stream stays short, back to 2 s once
    /// it comes). A request or the autopilot's answer may be lost on a
    /// lossy link; asking once would leave the measurement without the
    /// stream, or waiting for it forever.
    pub fn due_requests(&mut self, link_now: Duration) -> Vec<(u32, f32)> {
        let mut out = Vec::new();
        for (&id, s) in &mut self.streams {
            let Some(start) = s.window_start else { continue };
            let elapsed = link_now.saturating_sub(start);
            if elapsed < s.backoff {
                continue;
            }
            let rate = s.window_count as f64 / elapsed.as_secs_f64();
            if rate < SHORT_RATE * f64::from(s.hz) {
                out.push((id, s.hz));
                s.backoff = (s.backoff * 2).min(MAX_BACKOFF);
            } else {
                s.backoff = FIRST_BACKOFF;
            }
            s.window_start = Some(link_now);
            s.window_count = 0;
        }
        out
    }

    /// Every stream was asked for now (the full request went out): each
    /// is judged afresh from here.
    pub fn asked_all(&mut self, link_now: Duration) {
        for s in self.streams.values_mut() {
            s.window_start = Some(link_now);
            s.window_count = 0;
            s.backoff = FIRST_BACKOFF;
        }
    }

    /// The streams asked for that have not arrived for their silence
    /// limit, by name.
    pub fn missing(&self, link_now: Duration) -> Vec<&'static str> {
        self.streams
            .values()
            .filter(|s| {
                let silence =
                    Duration::from_secs_f64(SILENT_INTERVALS / f64::from(s.hz.max(0.01))).max(MIN_SILENCE);
                s.last_seen.is_none_or(|t| link_now.saturating_sub(t) > silence)
            })
            .map(|s| s.name)
            .collect()
    }
}

fn pct(lost: u64, received: u64) -> f64 {
    let sent = lost + received;
    if sent == 0 {
        0.0
    } else {
        100.0 * lost as f64 / sent as f64
    }
}

#[cfg(test)]
mod tests {
    use mavlink::dialects::ardupilotmega as apm;
    use mavlink::MessageData;

    use super::*;

    const ATTITUDE: u32 = apm::ATTITUDE_DATA::ID;
    const GPS_RAW_INT: u32 = apm::GPS_RAW_INT_DATA::ID;
    const HEARTBEAT: u32 = apm::HEARTBEAT_DATA::ID;

    fn s(x: f64) -> Duration {
        Duration::from_secs_f64(x)
    }

    #[test]
    fn gaps_in_the_sequence_are_frames_lost_across_the_wrap() {
        let mut q = LinkQuality::new(&[(ATTITUDE, "ATTITUDE", 10.0)]);
        // 250..=255, then 0..10 with every third missing.
        let mut seq: u8 = 250;
        for i in 0..30u32 {
            if i % 3 != 2 {
                q.observe(s(f64::from(i) * 0.1), seq, ATTITUDE);
            }
            seq = seq.wrapping_add(1);
        }
        // The last frame lost shows only when a later one arrives.
        assert_eq!(q.received, 20);
        assert_eq!(q.lost, 9);
        let m = q.mark(s(0.0));
        let sum = q.since(
            &Mark {
                at: s(0.0),
                ..Mark::default()
            },
            s(3.0),
        );
        assert!(
            (sum.loss_pct - 100.0 * 9.0 / 29.0).abs() < 1e-9,
            "{}",
            sum.loss_pct
        );
        assert!((sum.streams_hz["ATTITUDE"] - 20.0 / 3.0).abs() < 1e-9);
        assert_eq!(q.since(&m, s(3.0)).received, 0);
    }

    #[test]
    fn a_silence_longer_than_the_sequence_s_wrap_counts_every_frame_it_lost() {
        let mut q = LinkQuality::new(&[]);
        // 100 frames a second for 3 s, then 2.5 s of nothing (250 frames
        // lost), then on.
        let mut seq: u8 = 0;
        let mut t = 0.0;
        let mut sent = 0u64;
        while t < 8.0 {
            let lost = (3.0..5.5).contains(&t);
            if !lost {
                q.observe(s(t), seq, HEARTBEAT);
            }
            sent += 1;
            seq = seq.wrapping_add(1);
            t += 0.01;
        }
        let lost = sent - q.received;
        assert!(lost > 240, "{lost} frames not received");
        assert!(
            (q.lost as f64 - lost as f64).abs() <= 3.0,
            "{} counted lost of {lost}",
            q.lost
        );
    }

    #[test]
    fn frames_kept_in_order_through_a_pause_of_the_reader_are_not_lost() {
        let mut q = LinkQuality::new(&[]);
        let mut seq: u8 = 0;
        for i in 0..300 {
            q.observe(s(f64::from(i) * 0.01), seq, HEARTBEAT);
            seq = seq.wrapping_add(1);
        }
        // The reader stalls 6 s; the frames sent meanwhile wait in the
        // socket and come at once, in order.
        for i in 0..600 {
            q.observe(s(9.0 + f64::from(i) * 1e-5), seq, HEARTBEAT);
            seq = seq.wrapping_add(1);
        }
        assert_eq!(q.lost, 0);
    }

    #[test]
    fn a_restarted_count_is_not_a_loss() {
        let mut q = LinkQuality::new(&[]);
        q.observe(s(0.0), 100, HEARTBEAT);
        q.observe(s(0.1), 10, HEARTBEAT);
        assert_eq!(q.lost, 0);
        q.restart();
        q.observe(s(0.2), 200, HEARTBEAT);
        assert_eq!(q.lost, 0);
    }

    /// GPS_RAW_INT at 2 Hz and ATTITUDE at `att_hz` from `from` to `to`.
    fn feed(q: &mut LinkQuality, from: f64, to: f64, att_hz: f64) {
        let mut k = 0u32;
        let mut t = from;
        while t < to - 1e-9 {
            if att_hz > 0.0 && (t - from) * att_hz >= f64::from(k) - 1e-9 {
                q.observe(s(t), k as u8, ATTITUDE);
                k += 1;
            }
            if ((t - from) * 2.0).fract() < 1e-6 || ((t - from) * 2.0).fract() > 1.0 - 1e-6 {
                q.observe(s(t), 0, GPS_RAW_INT);
            }
            t += 0.01;
        }
    }

    #[test]
    fn a_short_stream_is_asked_for_again_with_backoff_until_it_comes() {
        let mut q = LinkQuality::new(&[(ATTITUDE, "ATTITUDE", 25.0), (GPS_RAW_INT, "GPS_RAW_INT", 2.0)]);
        // Not judged before it is asked for.
        assert!(q.due_requests(s(5.0)).is_empty());
        q.asked_all(s(10.0));
        // ATTITUDE at 4 Hz, the autopilot's default, as if the request
        // had been lost; GPS_RAW_INT at its rate.
        feed(&mut q, 10.0, 11.9, 4.0);
        assert!(q.due_requests(s(11.9)).is_empty(), "judged only after its window");
        feed(&mut q, 11.9, 12.0, 4.0);
        assert_eq!(q.due_requests(s(12.0)), vec![(ATTITUDE, 25.0)]);
        // Still short: asked again 4 s later, then 8 s.
        feed(&mut q, 12.0, 15.9, 4.0);
        assert!(!q.due_requests(s(15.9)).contains(&(ATTITUDE, 25.0)));
        feed(&mut q, 15.9, 16.0, 4.0);
        assert!(q.due_requests(s(16.0)).contains(&(ATTITUDE, 25.0)));
        feed(&mut q, 16.0, 23.9, 4.0);
        assert!(!q.due_requests(s(23.9)).contains(&(ATTITUDE, 25.0)));
        feed(&mut q, 23.9, 24.0, 4.0);
        assert_eq!(q.due_requests(s(24.0)), vec![(ATTITUDE, 25.0)]);
        // ATTITUDE comes at the rate asked, 30 % of it lost, and GPS_RAW_INT
        // stops: no more requests for ATTITUDE, GPS_RAW_INT missing and
        // asked for.
        let mut t = 24.0;
        let mut k = 0u32;
        let mut asked = Vec::new();
        while t < 60.0 {
            if k % 10 >= 3 {
                q.observe(s(t), k as u8, ATTITUDE);
            }
            k += 1;
            t += 0.04;
            asked.extend(q.due_requests(s(t)));
        }
        assert!(asked.iter().all(|(id, _)| *id != ATTITUDE), "{asked:?}");
        assert!(asked.contains(&(GPS_RAW_INT, 2.0)), "{asked:?}");
        assert_eq!(q.missing(s(60.0)), vec!["GPS_RAW_INT"]);
    }
}
