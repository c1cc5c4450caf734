//! Missions: the upload protocol ground stations use (MISSION_COUNT,
//! MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ACK) and flying one in
//! AUTO (ArduCopter) / AUTO.MISSION (PX4).
//!
//! What each firmware does, from its source (ArduCopter mode_auto.cpp and
//! AP_Mission.cpp; PX4 navigator mission_base.cpp), written anew here:
//! - a waypoint is reached inside its acceptance radius; the vehicle holds
//!   there for param1 seconds, and only then does MISSION_ITEM_REACHED go
//!   out and the mission move on to the next item;
//! - numbering: ArduPilot's item 0 is home (an uploaded item 0 is replaced
//!   by it), so the first real item is 1; PX4 numbers from 0;
//! - leaving the mission mode stops the mission where it is; coming back
//!   resumes the item it was flying (the one after the last reached), from
//!   where the vehicle is now;
//! - a finished mission: ArduCopter loiters in AUTO, and AUTO entered again
//!   starts the mission from its first item (`AP_Mission::resume` on a
//!   complete mission calls `start`); PX4 switches to HOLD, and
//!   AUTO.MISSION entered again flies nothing more until the mission is
//!   reset or uploaded anew.

use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame};
use nalgebra::Vector3;

use crate::modes::Flavour;

/// Horizontal acceptance radius, m (ArduCopter WPNAV_RADIUS 2 m; PX4 NAV_ACC_RAD 2 m).
pub const ACCEPT_XY_M: f64 = 2.0;
/// Vertical acceptance, m (PX4 NAV_MC_ALT_RAD 0.8 m).
pub const ACCEPT_Z_M: f64 = 0.8;

pub use crate::scenario::MissionItemConfig;

/// What a mission item does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ItemKind {
    /// Fly to `target` and hold `hold_s` there.
    Waypoint,
    /// Climb to `target`'s height where the vehicle is.
    Takeoff,
    /// Return home and land.
    ReturnToLaunch,
    /// Land where the vehicle is.
    Land,
    /// Anything else: ArduCopter skips it at run time.
    Other(u32),
}

/// One stored item.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// The MAV_CMD as uploaded.
    pub command: MavCmd,
    /// What it does here.
    pub kind: ItemKind,
    /// Target, NED from home, m; None where the item gave no position.
    pub target: Option<Vector3<f64>>,
    /// Hold at a waypoint, s.
    pub hold_s: f64,
    /// The item as uploaded, for download: params 1-4, x, y, z and frame.
    pub raw: RawItem,
}

/// An item's fields as a ground station sent them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawItem {
    /// param1..param4.
    pub params: [f32; 4],
    /// Latitude degE7.
    pub x: i32,
    /// Longitude degE7.
    pub y: i32,
    /// Altitude, m (in `frame`).
    pub z: f32,
    /// The frame.
    pub frame: MavFrame,
}

impl ItemKind {
    /// The kind of a MAV_CMD.
    pub fn of(cmd: MavCmd) -> ItemKind {
        match cmd {
            MavCmd::MAV_CMD_NAV_WAYPOINT => ItemKind::Waypoint,
            MavCmd::MAV_CMD_NAV_TAKEOFF => ItemKind::Takeoff,
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => ItemKind::ReturnToLaunch,
            MavCmd::MAV_CMD_NAV_LAND => ItemKind::Land,
            other => ItemKind::Other(other as u32),
        }
    }
}

/// Where the mission stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Not flying it (another mode, or never started).
    Stopped,
    /// Flying item `current`.
    Running,
    /// The last item is done.
    Complete,
}

/// A transfer in progress from a ground station.
#[derive(Debug, Clone)]
pub struct Upload {
    /// Items announced.
    pub count: u16,
    /// Items received so far.
    pub items: Vec<Item>,
    /// Who sends them (system, component).
    pub from: (u8, u8),
    /// When the last request went out, s.
    pub asked_at_s: f64,
    /// Requests of the current item sent.
    pub attempts: u32,
}

/// The autopilot's stored mission and its progress.
#[derive(Debug, Clone)]
pub struct Mission {
    /// Every item by sequence number (ArduPilot: item 0 is home).
    pub items: Vec<Item>,
    /// Sequence number of the item being flown (or to be flown next).
    pub current: usize,
    /// Progress.
    pub state: State,
    /// When the vehicle entered the current waypoint's acceptance, s.
    pub arrived_s: Option<f64>,
    /// A ground station's upload in progress.
    pub upload: Option<Upload>,
    /// A download in progress: (to whom, the next item PX4 will send).
    pub download: Option<((u8, u8), u16)>,
    /// PX4 sends MISSION_ITEM_REACHED again at 1 Hz, 10 more times, until
    /// the mission mode is left (mavlink_mission.cpp): (seq, left, next s).
    pub resend: Option<(u16, u32, f64)>,
}

/// A home item for ArduPilot's slot 0.
pub fn home_item() -> Item {
    Item {
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        kind: ItemKind::Other(0),
        target: None,
        hold_s: 0.0,
        raw: RawItem {
            params: [0.0; 4],
            x: 0,
            y: 0,
            z: 0.0,
            frame: MavFrame::MAV_FRAME_GLOBAL,
        },
    }
}

impl Mission {
    /// An empty mission.
    pub fn new() -> Mission {
        Mission {
            items: Vec::new(),
            current: 0,
            state: State::Stopped,
            arrived_s: None,
            upload: None,
            download: None,
            resend: None,
        }
    }

    /// The first real item: ArduPilot's 0 is home.
    pub fn first(flavour: Flavour) -> usize {
        match flavour {
            Flavour::Ardupilot => 1,
            Flavour::Px4 => 0,
        }
    }

    /// Has anything to fly.
    pub fn has_items(&self, flavour: Flavour) -> bool {
        self.items.len() > Self::first(flavour)
    }

    /// Replace the whole mission (an upload finished, or a scenario's).
    pub fn replace(&mut self, items: Vec<Item>, flavour: Flavour) {
        self.items = items;
        self.current = Self::first(flavour);
        self.state = State::Stopped;
        self.arrived_s = None;
    }

    /// The mission mode was entered: what it flies, per firmware.
    pub fn on_enter(&mut self, flavour: Flavour) {
        self.arrived_s = None;
        match (flavour, self.state) {
            // AP_Mission::resume: a complete mission starts again.
            (Flavour::Ardupilot, State::Complete) => {
                self.current = Self::first(flavour);
                self.state = State::Running;
            }
            // PX4 keeps a finished mission finished.
            (Flavour::Px4, State::Complete) => {}
            _ => self.state = State::Running,
        }
    }

    /// The mission mode was left.
    pub fn on_leave(&mut self) {
        if self.state == State::Running {
            self.state = State::Stopped;
        }
        self.arrived_s = None;
        // PX4's on_inactivation sets seq_reached to -1.
        self.resend = None;
    }

    /// The item being flown, if the mission is running.
    pub fn active(&self) -> Option<&Item> {
        (self.state == State::Running)
            .then(|| self.items.get(self.current))
            .flatten()
    }

    /// The current item is done: move on. Returns the sequence number of
    /// the item finished, and whether that finished the mission.
    pub fn advance(&mut self) -> (usize, bool) {
        let done = self.current;
        self.arrived_s = None;
        self.current += 1;
        // No navigation item left: the mission is over, and DO items after
        // the last one never run (AP_Mission::advance_current_nav_cmd finds
        // no next navigation command and completes).
        let nav_left = self.items[self.current.min(self.items.len())..]
            .iter()
            .any(|i| !matches!(i.kind, ItemKind::Other(_)));
        if self.current >= self.items.len() || !nav_left {
            self.state = State::Complete;
            // ArduPilot and PX4 both leave the index on the last item.
            self.current = self.items.len().saturating_sub(1);
            (done, true)
        } else {
            (done, false)
        }
    }
}

impl Default for Mission {
    fn default() -> Self {
        Self::new()
    }
}

/// What the mission mode steers to now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Steer {
    /// Hold the guidance target (a waypoint, a take-off height, or where a
    /// finished mission left the vehicle).
    Target,
    /// Return home and land.
    ReturnToLaunch,
    /// Land where it is.
    Land,
}

/// Seconds between re-requests of a missing item during an upload.
pub(crate) const UPLOAD_RETRY_S: f64 = 1.0;
/// Re-requests before an upload is given up.
pub(crate) const UPLOAD_ATTEMPTS: u32 = 5;

pub(crate) fn item_from_scenario(c: &MissionItemConfig) -> Item {
    let command = match c.command.as_str() {
        "takeoff" => MavCmd::MAV_CMD_NAV_TAKEOFF,
        "rtl" => MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        "land" => MavCmd::MAV_CMD_NAV_LAND,
        "do_change_speed" => MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        _ => MavCmd::MAV_CMD_NAV_WAYPOINT,
    };
    Item {
        command,
        kind: ItemKind::of(command),
        target: Some(Vector3::new(c.north_m, c.east_m, -c.alt_m)),
        hold_s: c.hold_s,
        raw: RawItem {
            params: [c.hold_s as f32, 0.0, 0.0, 0.0],
            x: 0,
            y: 0,
            z: c.alt_m as f32,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        },
    }
}
