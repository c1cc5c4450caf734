//! `[trigger] mission`: a point at a mission's waypoint. When the autopilot
//! reports an item reached, the daemon downloads the mission up to the next
//! navigation item and measures only at a waypoint the mission goes on from.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavCmd;

use crate::daemon::Core;
use crate::manoeuvre::{Severity, Trigger};
use crate::outbound;
use crate::telemetry::FlightMode;

/// How long the autopilot has to answer each mission request.
const MISSION_QUERY_TIMEOUT: Duration = Duration::from_secs(2);

/// `[trigger] mission`: what the daemon asks the autopilot about the item
/// just reached before it takes control (MISSION_REQUEST_LIST, then
/// MISSION_REQUEST_INT for each item in order up to that one and on to the
/// next navigation item): is it a
/// place to measure (a waypoint, not a DO command, which ArduPilot also
/// reports reached), and does a navigation item follow (a finished mission
/// does not resume: ArduCopter starts it again from its first item when
/// AUTO is entered anew)?
#[derive(Debug, Clone, Copy)]
pub(in crate::daemon) struct MissionQuery {
    /// The item reached.
    seq: u16,
    /// The mission's length, once told.
    count: Option<u16>,
    /// The item asked about now.
    asking: u16,
    /// When the last request went out (link time).
    asked: Duration,
}

/// MAV_CMD ids the daemon measures at: NAV_WAYPOINT, NAV_LOITER_TIME,
/// NAV_TAKEOFF (the vehicle holds there, or has just stopped).
fn measurable(command: u32) -> bool {
    [
        MavCmd::MAV_CMD_NAV_WAYPOINT as u32,
        MavCmd::MAV_CMD_NAV_LOITER_TIME as u32,
        MavCmd::MAV_CMD_NAV_TAKEOFF as u32,
    ]
    .contains(&command)
}

/// A navigation command (MAV_CMD_NAV_WAYPOINT up to MAV_CMD_NAV_LAST), as
/// ArduPilot's AP_Mission::is_nav_cmd tells them from DO commands.
fn is_nav(command: u32) -> bool {
    ((MavCmd::MAV_CMD_NAV_WAYPOINT as u32)..=(MavCmd::MAV_CMD_NAV_LAST as u32)).contains(&command)
}

/// `[trigger] mission`: the download under way and the item last acted on.
#[derive(Debug, Default)]
pub(in crate::daemon) struct MissionState {
    /// The item just reached, waiting for the mission's length (link time
    /// asked).
    pub(in crate::daemon) query: Option<MissionQuery>,
    /// The last mission item acted on: PX4 repeats MISSION_ITEM_REACHED
    /// for a second or ten, and a repeat is not a new waypoint.
    pub(in crate::daemon) last: Option<u16>,
}

impl Core {
    /// Give up on a mission query the autopilot has not answered in time.
    pub(in crate::daemon) fn check_mission_query(&mut self, link_now: Duration) {
        if let Some(q) = self.mission.query {
            if link_now.saturating_sub(q.asked) > MISSION_QUERY_TIMEOUT {
                self.end_mission_query();
                self.status(
                    Severity::Warning,
                    &format!(
                        "windhover: no answer about the mission: no point at item {}",
                        q.seq
                    ),
                );
            }
        }
    }

    /// `[trigger] mission`: an item reached in the mission mode. The
    /// daemon first asks what it is and what follows ([`MissionQuery`]).
    pub(in crate::daemon) fn on_mission_reached(&mut self, link_now: Duration, seq: u16) {
        let Some(m) = &self.cfg.trigger.mission else {
            return;
        };
        let Some((t, flavour)) = self.target else { return };
        if m.items.as_ref().is_some_and(|items| !items.contains(&seq)) {
            return;
        }
        // Within a metre of the ground: the mission's landing item, done
        // on touch-down.
        let landed = self.manoeuvre.vehicle_height_m().is_some_and(|h| h < 1.0);
        if !self.manoeuvre.vehicle_armed() || landed {
            return;
        }
        if self.manoeuvre.vehicle_mode() != Some(FlightMode::mission(flavour)) {
            tracing::debug!("mission item {seq} reached outside the mission mode");
            return;
        }
        if !self.manoeuvre.is_idle() || self.mission.query.is_some() || self.mission.last == Some(seq) {
            return;
        }
        self.mission.last = Some(seq);
        tracing::info!("mission item {seq} reached: asking the autopilot about it");
        self.mission.query = Some(MissionQuery {
            seq,
            count: None,
            asking: seq,
            asked: link_now,
        });
        self.outbox.push_back(outbound::mission_request_list(t));
    }

    pub(in crate::daemon) fn on_mission_count(&mut self, link_now: Duration, count: u16) {
        let Some(q) = self.mission.query else {
            // A late answer: close the transfer it opened.
            self.end_mission_query();
            return;
        };
        if q.count.is_some() {
            return;
        }
        if q.seq.saturating_add(1) >= count {
            self.mission_ends_at(q.seq);
            return;
        }
        // PX4 sends a mission only in order from its first item
        // (mavlink_mission.cpp: any other request aborts the transfer).
        self.ask_mission_item(MissionQuery {
            count: Some(count),
            asking: 0,
            asked: link_now,
            ..q
        });
    }

    pub(in crate::daemon) fn on_mission_item(
        &mut self,
        link_now: Duration,
        now: u64,
        item: u16,
        command: u32,
    ) {
        let Some(q) = self
            .mission
            .query
            .filter(|q| q.count.is_some() && q.asking == item)
        else {
            return;
        };
        let count = q.count.unwrap_or(0);
        // Items before the one reached are only the way to it.
        if item == q.seq && !measurable(command) {
            tracing::info!(
                "mission item {item} is {}, not a waypoint: no point",
                outbound::command_name(command)
            );
            self.end_mission_query();
            return;
        }
        if item > q.seq && is_nav(command) {
            // A navigation item follows: the mission will go on after the point.
            self.end_mission_query();
            self.measure_at_mission_item(now, q.seq);
            return;
        }
        if item.saturating_add(1) >= count {
            self.mission_ends_at(q.seq);
            return;
        }
        self.ask_mission_item(MissionQuery {
            asking: item + 1,
            asked: link_now,
            ..q
        });
    }

    fn ask_mission_item(&mut self, q: MissionQuery) {
        let Some((t, _)) = self.target else {
            self.mission.query = None;
            return;
        };
        self.mission.query = Some(q);
        self.outbox.push_back(outbound::mission_request_int(t, q.asking));
    }

    /// No navigation item after `seq`: a point there would end the mission
    /// (ArduCopter would restart it when given AUTO back).
    fn mission_ends_at(&mut self, seq: u16) {
        self.end_mission_query();
        self.status(
            Severity::Warning,
            &format!("windhover: item {seq} ends the mission: no point"),
        );
    }

    /// Close the download the query opened.
    fn end_mission_query(&mut self) {
        self.mission.query = None;
        if let Some((t, _)) = self.target {
            self.outbox.push_back(outbound::mission_ack(t));
        }
    }

    fn measure_at_mission_item(&mut self, now: u64, seq: u16) {
        let Some((_, flavour)) = self.target else { return };
        // The pilot may have moved the vehicle out of the mission meanwhile.
        if self.manoeuvre.vehicle_mode() != Some(FlightMode::mission(flavour)) {
            return;
        }
        tracing::info!("mission item {seq}: measuring");
        match self.manoeuvre.handle_trigger(now, Trigger::Measure) {
            Ok(()) => self.finished = false,
            Err(r) => self.status(Severity::Warning, &format!("windhover: item {seq}: {r}")),
        }
    }
}
