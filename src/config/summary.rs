//! What `check-config` says about a config that loads: the summary of what
//! it will do, in words a person reads (no Rust notation), who may command
//! the daemon, and the warnings that do not stop it.

use super::{DaemonConfig, MissionTrigger};
use crate::airframe::num;
use crate::manoeuvre::{passes_fit, TurnMode};

impl DaemonConfig {
    /// One sentence for `check-config`: who may command the daemon, and what
    /// a command can make it do.
    pub fn control_summary(&self) -> String {
        let senders = systems(&self.trigger.allowed_systems);
        let who = if self.is_signed() {
            let req = if self.link.require_signing {
                "unsigned frames are dropped"
            } else {
                "unsigned frames are read but their commands ignored"
            };
            format!("signed link ({req}); commands from {senders} and the autopilot")
        } else {
            format!("UNSIGNED link: anyone who can reach it can pose as {senders} or the autopilot")
        };
        let what = match (self.manoeuvre.take_control, self.is_signed()) {
            (true, true) => "a trigger may switch the mode itself (take_control)",
            (true, false) => {
                "a trigger may switch the mode itself (take_control, accepted unsigned by allow_unsigned_take_control)"
            }
            (false, _) => "a trigger only turns the vehicle in the mode the pilot chose (take_control off)",
        };
        format!("{who}; {what}")
    }

    /// What `check-config` says about a config that loads, a line each and
    /// in words (no Rust notation): the airframe as resolved, who may
    /// command, every trigger and whether it is on, the profile heights,
    /// the turn, the safety limits, the self-calibration pattern and the
    /// export ids.
    pub fn summary(&self) -> Vec<String> {
        let mut out = vec![match &self.airframe_file {
            Some(p) => format!("airframe file: {}", p.display()),
            None => "airframe file: none, the airframe is inline under [airframe]".to_string(),
        }];
        out.extend(self.airframe.summary());
        out.push(format!("control: {}", self.control_summary()));
        let t = &self.trigger;
        out.push(if t.mavlink_command {
            format!(
                "trigger: MAVLink command on: MAV_CMD_USER_1 from {} and the autopilot (param1 0 a \
                 point here, 1 the profile, 2 the self-calibration pattern)",
                systems(&t.allowed_systems)
            )
        } else {
            "trigger: MAVLink command off (mavlink_command = false)".to_string()
        });
        out.push(match &t.rc {
            Some(rc) => format!(
                "trigger: RC channel {}: at or above {} us measures a point, at or below {} us calls \
                 it off; a position counts after {} s",
                rc.channel,
                rc.high_us,
                rc.low_us,
                num(rc.debounce_s, 2)
            ),
            None => "trigger: RC switch off (no rc_channel)".to_string(),
        });
        out.push(match &t.mission {
            Some(MissionTrigger { items: None }) => {
                "trigger: mission: a point at every mission item reached".to_string()
            }
            Some(MissionTrigger { items: Some(items) }) => {
                format!("trigger: mission: a point at items {}", ints(items))
            }
            None => "trigger: mission off".to_string(),
        });
        out.push(match (t.on_start, t.profile_alts_m.is_empty()) {
            (false, _) => "trigger: on start off".to_string(),
            (true, true) => "trigger: on start: one point where the vehicle is, once".to_string(),
            (true, false) => "trigger: on start: the profile, once".to_string(),
        });
        out.push(if t.profile_alts_m.is_empty() {
            "profile: no heights (profile_alts_m is empty: a profile trigger is refused)".to_string()
        } else {
            format!(
                "profile: {} m above take-off, in this order",
                list(&t.profile_alts_m, 1)
            )
        });
        let m = &self.manoeuvre;
        out.push(match m.mode {
            TurnMode::Steps => format!(
                "turn: {} steps of {} deg from {} deg{}, settle {} s, dwell {} s",
                m.steps,
                num(360.0 / m.steps as f64, 1),
                num(m.first_heading_deg, 1),
                if m.passes > 1 {
                    format!(
                        " in {} passes of {} deg, every other one flown back",
                        m.passes,
                        num(360.0 * m.passes as f64 / m.steps as f64, 1)
                    )
                } else {
                    String::new()
                },
                num(m.settle_s, 2),
                num(m.dwell_s, 2)
            ),
            TurnMode::Continuous => format!(
                "turn: continuous, {} turns at {} deg/s{}{}, {} heading bins",
                m.turns,
                num(m.yaw_rate_dps, 1),
                if m.alternate {
                    ", alternating direction"
                } else {
                    ""
                },
                match m.target_speed_se_mps {
                    Some(v) => format!(
                        ", up to {} while the speed's standard error is above {} m/s",
                        m.max_turns,
                        num(v, 2)
                    ),
                    None => String::new(),
                },
                m.steps
            ),
        });
        let s = &m.safety;
        out.push(format!(
            "safety: heights {}..{} m above take-off, tilt at most {} deg, drift {} m (abort at {} m), \
             battery at least {} %",
            num(s.min_alt_m, 1),
            num(s.max_alt_m, 1),
            num(s.max_tilt_deg, 1),
            num(s.max_drift_m, 1),
            num(s.abort_drift_m, 1),
            num(s.min_battery_pct, 0)
        ));
        let p = &m.pattern;
        out.push(format!(
            "self-calibration: legs at {} m/s on {} axes within {} m of the start, at most {} s{}",
            list(&p.speeds_mps, 1),
            p.axes,
            num(p.max_radius_m, 0),
            num(p.max_duration_s, 0),
            match p.top_air_speed_mps {
                Some(v) => format!(", sped up in light wind up to {} m/s air speed", num(v, 1)),
                None => String::new(),
            }
        ));
        out.push(match &self.export {
            Some(ids) => format!(
                "export: operator_id {}, airframe_id {}, processing level {}",
                ids.operator_id, ids.airframe_id, ids.processing_level
            ),
            None => {
                "export: no [export] ids (windhover export then needs them on its command line)".to_string()
            }
        });
        out
    }

    /// What `check-config` warns about in a config that loads: airframe
    /// numbers not known to be this vehicle's, a turn whose step count
    /// samples the frame's arms at one phase, points too short for the
    /// EDR the WMO export was set up for, no trigger at all. None of
    /// these stops the daemon; each can make its results wrong or absent.
    pub fn warnings(&self) -> Vec<String> {
        let mut out: Vec<String> = self.airframe.calibration_warning().into_iter().collect();
        let (steps, arms) = (self.manoeuvre.steps, self.airframe.motors.len());
        if let Some(k) = crate::point::aliased_order(steps, arms) {
            out.push(format!(
                "turn: {steps} steps on a {arms}-arm frame sample its arms' windage at one phase \
                 (harmonic {k} lands in the mean); {} steps avoid it (a quad's short turn: steps = 5, \
                 dwell_s = 4.0)",
                steps + 1
            ));
        }
        // The WMO export carries an EDR only where every point of a flight
        // has one, and a point shorter than the EDR's minimum has none.
        let m = &self.manoeuvre;
        let point_s = m.nominal_turn_s();
        let edr_s = crate::turbulence::MIN_EDR_DURATION_S;
        if self.export.is_some() && point_s < edr_s {
            let longer = match m.mode {
                TurnMode::Continuous => "turns = 6 gives one, and the turbulence to go with it",
                TurnMode::Steps => "a longer dwell_s gives one",
            };
            out.push(format!(
                "export: a point here takes about {point_s:.0} s, under the {edr_s:.0} s an EDR needs, so \
                 the WMO export will carry no eddy_dissipation_rate ({longer}; docs/src/method.md)"
            ));
        }
        // A stepped turn in one pass turns what is fixed in the body once
        // over the point, as a slow eddy's trend does, and the TKE the
        // export carries reads low in a light wind.
        let passes = (2..=m.steps / 2).rev().find(|&p| passes_fit(p, m.steps));
        if let (true, TurnMode::Steps, 1, Some(p)) = (self.export.is_some(), m.mode, m.passes, passes) {
            out.push(format!(
                "export: a stepped turn in one pass reads the turbulent_kinetic_energy low in a light wind \
                 (-28 % at 2 m/s on the turbulence bench); passes = {p} keeps a slow eddy out of what \
                 turns with the vehicle (docs/src/method.md)"
            ));
        }
        let t = &self.trigger;
        if !t.on_start && !t.mavlink_command && t.rc.is_none() && t.mission.is_none() {
            out.push(
                "no trigger is on (mavlink_command = false, no rc_channel, no mission, on_start = \
                 false): the daemon will never measure"
                    .to_string(),
            );
        }
        out
    }
}

/// "systems 255" (or "systems 1, 255"), for who may send a command.
fn systems(ids: &[u8]) -> String {
    if ids.is_empty() {
        "no other system".to_string()
    } else {
        format!("systems {}", ints(ids))
    }
}

/// Whole numbers as a list a person reads: "2, 4".
fn ints<T: std::fmt::Display>(v: &[T]) -> String {
    v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", ")
}

/// Numbers as a list a person reads: "20, 40, 60".
fn list(v: &[f64], decimals: usize) -> String {
    v.iter().map(|x| num(*x, decimals)).collect::<Vec<_>>().join(", ")
}
