//! The mission protocol and the flying of a mission, on the simulator:
//! upload, download, clear, set current, reached, resume (the types are in
//! `crate::mission`).

use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame};
use nalgebra::Vector3;

use crate::mission::*;
use crate::scenario::Flavour;
use crate::sim::Sim;
use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MavSeverity, MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
    MISSION_ITEM_REACHED_DATA, MISSION_REQUEST_INT_DATA,
};

impl Sim {
    /// The scenario's `[[mission]]`, stored as an upload would store it.
    pub(crate) fn load_scenario_mission(&mut self) {
        if self.scenario.mission.is_empty() {
            return;
        }
        let mut items: Vec<Item> = Vec::new();
        if self.flavour == Flavour::Ardupilot {
            items.push(home_item());
        }
        items.extend(self.scenario.mission.iter().map(item_from_scenario));
        self.mission.replace(items, self.flavour);
    }

    fn mission_ack(&mut self, to: (u8, u8), result: MavMissionResult) {
        self.send(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: to.0,
            target_component: to.1,
            mavtype: result,
            ..Default::default()
        }));
    }

    fn request_item(&mut self, seq: u16) {
        let now = self.time_s();
        let Some(up) = self.mission.upload.as_mut() else {
            return;
        };
        up.asked_at_s = now;
        up.attempts += 1;
        let to = up.from;
        self.send(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: to.0,
            target_component: to.1,
            ..Default::default()
        }));
    }

    /// MISSION_COUNT: a ground station starts an upload (0 clears).
    pub(crate) fn mission_count(&mut self, from: (u8, u8), count: u16) {
        if self.mission.upload.as_ref().is_some_and(|u| u.from != from) {
            // Both firmwares take one upload at a time.
            self.mission_ack(from, MavMissionResult::MAV_MISSION_DENIED);
            return;
        }
        if count == 0 {
            self.mission_clear(from);
            return;
        }
        self.mission.upload = Some(Upload {
            count,
            items: Vec::new(),
            from,
            asked_at_s: self.time_s(),
            attempts: 0,
        });
        self.request_item(0);
    }

    /// MISSION_CLEAR_ALL.
    pub(crate) fn mission_clear(&mut self, from: (u8, u8)) {
        self.mission.upload = None;
        let was_flying = self.mission.active().is_some();
        self.mission.replace(Vec::new(), self.flavour);
        if was_flying {
            // Nothing left to fly: hold where it is.
            self.guidance.target = self.est.pos;
        }
        self.mission_ack(from, MavMissionResult::MAV_MISSION_ACCEPTED);
    }

    /// MISSION_ITEM_INT (or MISSION_ITEM, converted) during an upload.
    // The *_INT frame names are deprecated synonyms ground stations still send.
    #[allow(deprecated)]
    pub(crate) fn mission_item(&mut self, from: (u8, u8), m: &MISSION_ITEM_INT_DATA) {
        let Some(up) = self.mission.upload.as_ref() else {
            return;
        };
        if up.from != from {
            return;
        }
        let expected = up.items.len() as u16;
        if m.seq != expected {
            // Out of order: ask again for the one we need.
            self.request_item(expected);
            return;
        }
        let kind = ItemKind::of(m.command);
        if self.flavour == Flavour::Px4
            && matches!(kind, ItemKind::Other(_))
            && m.command != MavCmd::MAV_CMD_DO_CHANGE_SPEED
        {
            // PX4 checks each item as it arrives; ArduCopter stores it and
            // skips it when the mission gets there.
            self.mission.upload = None;
            self.mission_ack(from, MavMissionResult::MAV_MISSION_UNSUPPORTED);
            return;
        }
        let home_msl = self.scenario.start.alt_m_msl;
        let down = match m.frame {
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT => {
                -f64::from(m.z)
            }
            MavFrame::MAV_FRAME_GLOBAL_INT | MavFrame::MAV_FRAME_GLOBAL => -(f64::from(m.z) - home_msl),
            // ArduPilot's home item and do-commands come in MISSION frame.
            MavFrame::MAV_FRAME_MISSION => 0.0,
            _ => {
                self.mission.upload = None;
                self.mission_ack(from, MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME);
                return;
            }
        };
        let target = if m.frame == MavFrame::MAV_FRAME_MISSION || !m.z.is_finite() {
            None
        } else {
            let (n, e) = if m.x == 0 && m.y == 0 {
                // Latitude and longitude zero: where the vehicle is then.
                (f64::NAN, f64::NAN)
            } else {
                self.geo_to_ne(f64::from(m.x) * 1e-7, f64::from(m.y) * 1e-7)
            };
            Some(Vector3::new(n, e, down))
        };
        let hold = f64::from(m.param1);
        let item = Item {
            command: m.command,
            kind,
            target,
            hold_s: if hold.is_finite() {
                hold.clamp(0.0, 3600.0)
            } else {
                0.0
            },
            raw: RawItem {
                params: [m.param1, m.param2, m.param3, m.param4],
                x: m.x,
                y: m.y,
                z: m.z,
                frame: m.frame,
            },
        };
        let Some(up) = self.mission.upload.as_mut() else {
            return;
        };
        up.items.push(item);
        up.attempts = 0;
        if up.items.len() < usize::from(up.count) {
            let next = up.items.len() as u16;
            self.request_item(next);
            return;
        }
        let Some(up) = self.mission.upload.take() else {
            return;
        };
        let mut items = up.items;
        if self.flavour == Flavour::Ardupilot {
            // Slot 0 is home, whatever was sent there.
            items[0] = home_item();
        }
        let flying = self.mode.behaviour == crate::modes::Behaviour::Mission;
        self.mission.replace(items, self.flavour);
        if flying {
            self.mission.on_enter(self.flavour);
            self.activate_item();
        }
        self.mission_ack(from, MavMissionResult::MAV_MISSION_ACCEPTED);
    }

    /// MISSION_REQUEST_LIST: the count, for a download.
    pub(crate) fn mission_request_list(&mut self, from: (u8, u8)) {
        let count = u16::try_from(self.mission.items.len()).unwrap_or(u16::MAX);
        self.mission.download = Some((from, 0));
        self.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: from.0,
            target_component: from.1,
            ..Default::default()
        }));
    }

    /// MISSION_ACK from whoever downloads: the download is over.
    pub(crate) fn mission_download_ack(&mut self, from: (u8, u8)) {
        if self.mission.download.is_some_and(|(who, _)| who == from) {
            self.mission.download = None;
        }
    }

    /// MISSION_REQUEST_INT (or, with `float`, the old MISSION_REQUEST)
    /// during a download: the item as stored. PX4 sends only in order,
    /// from item 0, each item once more at most (mavlink_mission.cpp:
    /// another number aborts the transfer with MISSION_ERROR); ArduPilot
    /// answers any number.
    pub(crate) fn mission_request(&mut self, from: (u8, u8), seq: u16, float: bool) {
        if self.flavour == Flavour::Px4 {
            match self.mission.download {
                Some((who, next)) if who == from && (seq == next || seq + 1 == next) => {
                    self.mission.download = Some((who, next.max(seq + 1)));
                }
                Some(_) => {
                    self.mission.download = None;
                    self.mission_ack(from, MavMissionResult::MAV_MISSION_ERROR);
                    return;
                }
                // No transfer: PX4 ignores the request.
                None => return,
            }
        }
        let Some(item) = self.mission.items.get(usize::from(seq)).cloned() else {
            self.mission_ack(from, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
            return;
        };
        let r = item.raw;
        let m = MISSION_ITEM_INT_DATA {
            param1: r.params[0],
            param2: r.params[1],
            param3: r.params[2],
            param4: r.params[3],
            x: r.x,
            y: r.y,
            z: r.z,
            seq,
            command: item.command,
            target_system: from.0,
            target_component: from.1,
            frame: r.frame,
            current: u8::from(usize::from(seq) == self.mission.current),
            autocontinue: 1,
            ..Default::default()
        };
        if float {
            // The old float form, degrees, as ArduPilot answers MISSION_REQUEST.
            #[allow(deprecated)]
            let f = mavlink::dialects::ardupilotmega::MISSION_ITEM_DATA {
                param1: m.param1,
                param2: m.param2,
                param3: m.param3,
                param4: m.param4,
                x: (f64::from(m.x) * 1e-7) as f32,
                y: (f64::from(m.y) * 1e-7) as f32,
                z: m.z,
                seq: m.seq,
                command: m.command,
                target_system: m.target_system,
                target_component: m.target_component,
                frame: m.frame,
                current: m.current,
                autocontinue: m.autocontinue,
                ..Default::default()
            };
            #[allow(deprecated)]
            self.send(MavMessage::MISSION_ITEM(f));
        } else {
            self.send(MavMessage::MISSION_ITEM_INT(m));
        }
    }

    /// MISSION_SET_CURRENT: fly item `seq` next (at once, in the mission mode).
    pub(crate) fn mission_set_current(&mut self, seq: u16) -> bool {
        let seq = usize::from(seq);
        if seq < Mission::first(self.flavour) || seq >= self.mission.items.len() {
            return false;
        }
        self.mission.current = seq;
        if self.mission.state == State::Complete {
            self.mission.state = State::Stopped;
        }
        if self.mode.behaviour == crate::modes::Behaviour::Mission {
            self.mission.state = State::Running;
            self.activate_item();
        }
        true
    }

    /// Timers: PX4's repeated MISSION_ITEM_REACHED; an upload's re-requests.
    pub(crate) fn mission_tick(&mut self, t: f64) {
        if let Some((seq, left, next)) = self.mission.resend {
            if t >= next {
                self.send(MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA {
                    seq,
                }));
                self.mission.resend = (left > 1).then_some((seq, left - 1, next + 1.0));
            }
        }
        let Some(up) = self.mission.upload.as_ref() else {
            return;
        };
        if t - up.asked_at_s < UPLOAD_RETRY_S {
            return;
        }
        if up.attempts >= UPLOAD_ATTEMPTS {
            let from = up.from;
            self.mission.upload = None;
            self.mission_ack(from, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED);
            return;
        }
        let next = up.items.len() as u16;
        self.request_item(next);
    }

    /// The current item starts: steer to it.
    pub(crate) fn activate_item(&mut self) {
        let Some(item) = self.mission.active().cloned() else {
            return;
        };
        self.guidance.rtl_climbed = false;
        if let (ItemKind::Waypoint | ItemKind::Takeoff, Some(t)) = (item.kind, item.target) {
            let here = self.est.pos;
            let (n, e) = if item.kind == ItemKind::Takeoff || !t.x.is_finite() {
                (here.x, here.y)
            } else {
                (t.x, t.y)
            };
            self.guidance.target = Vector3::new(n, e, t.z);
        }
    }

    /// What the mission mode steers to.
    pub(crate) fn mission_steer(&self) -> Steer {
        match self.mission.active().map(|i| i.kind) {
            Some(ItemKind::ReturnToLaunch) => Steer::ReturnToLaunch,
            Some(ItemKind::Land) => Steer::Land,
            _ => Steer::Target,
        }
    }

    /// Progress through the mission, in the mission mode.
    pub(crate) fn mission_progress(&mut self, t: f64) {
        if self.mission.state == State::Complete {
            if self.flavour == Flavour::Px4 && !self.body.on_ground {
                // Commander: a finished mission hands over to AUTO.LOITER.
                if let Some(hold) = crate::modes::Mode::from_name(self.flavour, "HOLD") {
                    let _ = self.set_mode(hold);
                }
            }
            return;
        }
        let Some(item) = self.mission.active().cloned() else {
            return;
        };
        match item.kind {
            ItemKind::Waypoint | ItemKind::Takeoff => {
                let g = self.guidance.target;
                let p = self.est.pos;
                let inside = (p.x - g.x).hypot(p.y - g.y) <= ACCEPT_XY_M && (p.z - g.z).abs() <= ACCEPT_Z_M;
                if !inside {
                    return;
                }
                let since = *self.mission.arrived_s.get_or_insert(t);
                let hold = if item.kind == ItemKind::Waypoint {
                    item.hold_s
                } else {
                    0.0
                };
                if t - since >= hold {
                    self.finish_item();
                }
            }
            ItemKind::ReturnToLaunch | ItemKind::Land => {
                if self.body.on_ground {
                    // Landed: the item, and with it the flight, is done.
                    self.finish_item();
                    self.disarm("Disarming: landed");
                }
            }
            ItemKind::Other(id) => {
                // DO_CHANGE_SPEED is run at once; anything else ArduCopter
                // does not know it skips, saying so.
                if id != MavCmd::MAV_CMD_DO_CHANGE_SPEED as u32 {
                    self.queue_statustext(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        &format!("Skipping invalid cmd #{id}"),
                    );
                }
                self.finish_item();
            }
        }
    }

    fn finish_item(&mut self) {
        let (seq, complete) = self.mission.advance();
        let seq16 = u16::try_from(seq).unwrap_or(u16::MAX);
        self.send(MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA {
            seq: seq16,
        }));
        if self.flavour == Flavour::Px4 {
            self.mission.resend = Some((seq16, 10, self.time_s() + 1.0));
        }
        if self.flavour == Flavour::Ardupilot {
            self.queue_statustext(MavSeverity::MAV_SEVERITY_INFO, &format!("Reached command #{seq}"));
        }
        if complete {
            let text = match self.flavour {
                Flavour::Ardupilot => "Mission: complete",
                Flavour::Px4 => "Mission finished, loitering",
            };
            self.queue_statustext(MavSeverity::MAV_SEVERITY_INFO, text);
            // ArduCopter's exit_mission loiters where it is.
            self.guidance.target = self.est.pos;
        } else {
            self.activate_item();
        }
    }
}
