//! What the daemon asks of the link: the streams it requests, at rates fitted
//! to a serial link's baud rate and cut back while a radio is congested or the
//! link loses much of what it carries. Also the loss check that says so.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use mavlink::{Message, MessageData};

use super::Core;
use crate::manoeuvre::Severity;
use crate::outbound;
use crate::stream_budget;
use crate::telemetry::Flavour;

/// Each level of a radio's congestion budgets the streams at this share
/// of the level before.
const CONGESTION_STEP: f64 = 0.7;

/// The most congestion levels (0.7^4: a quarter of the bytes).
const MAX_CONGESTION: i32 = 4;

/// A radio reporting less free transmit buffer than this (percent) over a
/// window is congested; more than [`TXBUF_CLEAR_PCT`] over a whole window,
/// it has room again. ArduPilot slows its own streams on similar marks.
const TXBUF_FULL_PCT: u8 = 40;
const TXBUF_CLEAR_PCT: u8 = 80;

/// How often the link's loss is judged for a warning.
const LOSS_WINDOW: Duration = Duration::from_secs(10);

/// Over this share of the autopilot's frames lost in a window, a
/// STATUSTEXT says so; under half of it, the link counts as good again.
pub(super) const LOSS_WARN_PCT: f64 = 20.0;

/// A MAVLink message's name by id ("unknown" for one the dialect lacks).
fn message_name(id: u32) -> &'static str {
    MavMessage::default_message_from_id(id).map_or("unknown", |m| m.message_name())
}

/// The streams' state against the link.
#[derive(Default)]
pub(super) struct StreamState {
    /// The counters at the start of the loss check's window, and whether
    /// a warning about the link is out.
    loss_window: (crate::link_quality::Mark, bool),
    /// The rates the streams were last asked for.
    asked: Vec<(u32, f32)>,
    /// The link is losing much of what it carries: the streams the
    /// measurement does not need are at their floors.
    loss_cut: bool,
    /// A telemetry radio's transmit buffer is filling: each level takes
    /// [`CONGESTION_STEP`] off the streams' bytes.
    congestion: i32,
}

impl Core {
    /// The streams the daemon asks for, with their rates.
    fn streams(&self, flavour: Flavour) -> Vec<(u32, f32)> {
        let mut v = outbound::stream_requests(flavour);
        if self.cfg.airframe.motors.len() <= 4 {
            // ESCs 5 to 8: none on a quad, and the link's budget is not
            // spent on a request the autopilot will not answer.
            v.retain(|&(id, _)| id != apm::ESC_TELEMETRY_5_TO_8_DATA::ID);
        }
        if self.cfg.trigger.rc.is_some() {
            // RC_CHANNELS, for the switch.
            v.push((apm::RC_CHANNELS_DATA::ID, 10.0));
        }
        v
    }

    /// The same with each message's name, for the link's counters: those
    /// every vehicle sends. A second GNSS receiver's GPS2_RAW is asked for
    /// with the rest, but most vehicles have none, so it is neither asked
    /// for again nor named missing.
    pub(super) fn named_streams(&self, flavour: Flavour) -> Vec<(u32, &'static str, f32)> {
        self.streams(flavour)
            .into_iter()
            .filter(|&(id, _)| id != apm::GPS2_RAW_DATA::ID)
            .map(|(id, hz)| (id, message_name(id), hz))
            .collect()
    }

    /// The streams fitted to the link: a serial link's share of its baud
    /// rate, less for each level of a radio's congestion; with much loss,
    /// what the measurement does not need at its floor.
    fn stream_plan(&self, flavour: Flavour) -> stream_budget::Plan {
        let wanted = self.streams(flavour);
        let signed = self.cfg.link.signing_key_file.is_some();
        let serial = self.cfg.link.serial_baud().map(stream_budget::serial_budget);
        let congested = (self.stream_state.congestion > 0).then(|| {
            stream_budget::bytes_per_s(&wanted, signed) * CONGESTION_STEP.powi(self.stream_state.congestion)
        });
        let budget = match (serial, congested) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let cut = self.stream_state.loss_cut.then_some(stream_budget::Need::Measure);
        stream_budget::fit(&wanted, budget, cut, signed)
    }

    /// Ask for every stream at its planned rate.
    pub(super) fn request_streams(&mut self, link_now: Duration) {
        let Some((t, flavour)) = self.target else { return };
        let plan = self.stream_plan(flavour);
        for &(id, hz) in &plan.streams {
            self.outbox.push_back(outbound::set_message_interval(t, id, hz));
        }
        self.link_quality.asked_all(link_now);
        if plan.streams != self.stream_state.asked {
            self.adopt_plan(link_now, &plan);
        }
    }

    /// Ask again for the streams whose planned rate changed, and say why.
    fn replan(&mut self, link_now: Duration, why: &str) {
        let Some((t, flavour)) = self.target else { return };
        let plan = self.stream_plan(flavour);
        if plan.streams == self.stream_state.asked {
            return;
        }
        for &(id, hz) in &plan.streams {
            if !self.stream_state.asked.contains(&(id, hz)) {
                self.outbox.push_back(outbound::set_message_interval(t, id, hz));
            }
        }
        tracing::info!("{why}");
        self.adopt_plan(link_now, &plan);
        let text = if plan.lowered.is_empty() {
            "windhover: streams back at their rates".to_string()
        } else {
            format!("windhover: {} streams lowered for the link", plan.lowered.len())
        };
        self.status(Severity::Info, &text);
    }

    /// The plan's rates are what was asked: the link's counters judge
    /// them, the dwell expects them, and what was lowered is said.
    fn adopt_plan(&mut self, link_now: Duration, plan: &stream_budget::Plan) {
        for &(id, hz) in &plan.streams {
            self.link_quality.set_rate(link_now, id, hz);
            if id == apm::ATTITUDE_DATA::ID {
                self.manoeuvre.set_attitude_rate(f64::from(hz));
            }
        }
        let lowered: Vec<String> = plan
            .lowered
            .iter()
            .map(|&(id, want, got)| format!("{} {want} -> {got} Hz", message_name(id)))
            .collect();
        if !lowered.is_empty() {
            tracing::info!(
                "streams lowered to fit the link ({:.0} B/s): {}",
                plan.bytes_per_s,
                lowered.join(", ")
            );
        }
        if plan.over_budget {
            tracing::warn!(
                "the streams the measurement needs ({:.0} B/s at their floors) exceed the link's budget: expect loss",
                plan.bytes_per_s
            );
        }
        if self.stream_state.asked.is_empty() {
            if let Some(baud) = self.cfg.link.serial_baud() {
                if !plan.lowered.is_empty() {
                    self.status(
                        Severity::Info,
                        &format!(
                            "windhover: {} streams lowered for {baud} baud",
                            plan.lowered.len()
                        ),
                    );
                }
            }
        }
        self.stream_state.asked = plan.streams.clone();
    }

    /// Ask again for the streams that have not come (a request, or the
    /// stream's first messages, lost on the way), and say when the link
    /// loses much of what the autopilot sends.
    pub(super) fn check_link(&mut self, link_now: Duration) {
        let Some((t, _)) = self.target else { return };
        if self.link_lost {
            return;
        }
        for (id, hz) in self.link_quality.due_requests(link_now) {
            tracing::debug!("stream {id} not arriving: asking again");
            self.outbox.push_back(outbound::set_message_interval(t, id, hz));
        }
        // The window is timed by the vehicle's clock, as the point is: a
        // simulator running faster than real time loses as much per second
        // of its own.
        let vehicle_now = self.vehicle_now();
        let (from, warned) = &self.stream_state.loss_window;
        if vehicle_now.saturating_sub(from.at()) >= LOSS_WINDOW {
            let w = self.link_quality.since(from, vehicle_now);
            let warned = *warned;
            if w.loss_pct > LOSS_WARN_PCT && !warned {
                self.status(
                    Severity::Warning,
                    &format!("windhover: link losing {:.0}% of the frames", w.loss_pct),
                );
                self.stream_state.loss_window.1 = true;
            } else if w.loss_pct < 0.5 * LOSS_WARN_PCT && warned {
                self.status(
                    Severity::Info,
                    &format!("windhover: link recovered ({:.0}% lost)", w.loss_pct),
                );
                self.stream_state.loss_window.1 = false;
            }
            // Loss alone does not say the link is full (a radio's noise
            // drops frames however few are sent): only what the
            // measurement does not need is lowered for it. A radio's
            // filling transmit buffer does say so: the budget shrinks a
            // level each window until it drains, and grows back once it
            // stays clear.
            if w.loss_pct > LOSS_WARN_PCT && !self.stream_state.loss_cut {
                self.stream_state.loss_cut = true;
                self.replan(
                    link_now,
                    &format!("link losing {:.0}%: context streams lowered", w.loss_pct),
                );
            } else if w.loss_pct < 0.5 * LOSS_WARN_PCT && self.stream_state.loss_cut {
                self.stream_state.loss_cut = false;
                self.replan(link_now, "link recovered: context streams back at their rates");
            }
            match self.link_quality.take_txbuf_min() {
                Some(b) if b < TXBUF_FULL_PCT && self.stream_state.congestion < MAX_CONGESTION => {
                    self.stream_state.congestion += 1;
                    self.replan(
                        link_now,
                        &format!("the radio's transmit buffer is {}% free: streams lowered", b),
                    );
                }
                Some(b) if b > TXBUF_CLEAR_PCT && self.stream_state.congestion > 0 => {
                    self.stream_state.congestion -= 1;
                    self.replan(
                        link_now,
                        &format!("the radio's transmit buffer is {b}% free: streams raised"),
                    );
                }
                _ => {}
            }
            self.stream_state.loss_window.0 = self.link_quality.mark(vehicle_now);
        }
    }
}
