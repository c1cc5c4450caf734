//! The whole simulated vehicle: physics, air, sensors, the flight modes and
//! the autopilot's MAVLink face, stepped on a simulated clock.
//!
//! Sans-IO: MAVLink messages go in through [`Sim::handle_message`] and come
//! out of [`Sim::poll_outgoing`]; time only moves in [`Sim::step`]. Nothing
//! here reads the wall clock or touches a socket, so a run is a pure function
//! of the scenario, its seed and the inputs. Between the two ends sits the
//! scenario's `[link]` (`link.rs`): loss, latency and a byte budget, a
//! perfect link by default.

mod commands;
mod link;
mod mission;
mod telemetry;

pub use self::link::LinkImpairmentStats;

use std::collections::VecDeque;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use nalgebra::Vector3;

use self::link::LinkImpairment;
use crate::atmosphere::{self, AirState, Turbulence, WindProfile};
use crate::modes::{Behaviour, Mode};
use crate::physics::airframe::Airframe;
use crate::physics::control::{Controller, Estimate, Horizontal, Setpoint, Vertical, YawTuning};
use crate::physics::power::{Battery, PowerModel};
use crate::physics::Body;
use crate::scenario::{Fault, FaultKind, Flavour, Scenario, ScenarioError};
use crate::sensors::{AccelNoise, GnssHeading, ReportNoise, Sensors};
use crate::telemetry::Streams;
use crate::truth::{TruthEvent, TruthState, TurbulenceTruth};

/// Physics rate, Hz.
pub use crate::physics::PHYSICS_HZ;
/// Earth radius for the local flat-earth conversion, m (WGS-84 equatorial).
const EARTH_RADIUS_M: f64 = 6_378_137.0;
/// Outgoing messages kept when nobody drains the queue.
const MAX_QUEUED: usize = 20_000;
/// Default yaw slew rate when a command gives none, deg/s (ArduCopter
/// ATC_SLEW_YAW 6000 cdeg/s; PX4 MPC_YAWRAUTO_MAX 45 deg/s is close enough).
const DEFAULT_YAW_RATE_DPS: f64 = 60.0;
/// Disarm this long after arming on the ground without taking off (DISARM_DELAY / COM_DISARM_PRFLT).
const AUTO_DISARM_S: f64 = 10.0;
/// Horizontal speed between mission waypoints, m/s (PX4 MPC_XY_CRUISE 5
/// m/s; ArduCopter's WPNAV_SPEED default is 10, ground stations often plan 5).
const MISSION_SPEED_MPS: f64 = 5.0;
/// ArduCopter RTL_ALT, m.
const RTL_ALT_M: f64 = 15.0;
/// PX4 MIS_TAKEOFF_ALT, m.
pub(crate) const PX4_TAKEOFF_ALT_M: f64 = 2.5;
/// PX4 counts the offboard signal as present while setpoints come faster
/// than 2 Hz (commander: offboard_control_mode older than 0.5 s is lost)...
pub(crate) const PX4_OFFBOARD_FRESH_S: f64 = 0.5;
/// ...and leaves OFFBOARD when it has been lost for COM_OF_LOSS_T (1 s by
/// default), into its offboard-loss action (Hold without RC).
pub(crate) const PX4_OFFBOARD_LOSS_S: f64 = 1.0;

/// Yaw acceleration limit of the heading setpoint, deg/s^2 (well inside
/// what the rotors' reaction torque can give a 2 kg quad; ArduCopter shapes
/// its yaw the same way with ATC_ACCEL_Y_MAX).
const YAW_ACCEL_DPS2: f64 = 90.0;

/// A heading slew in progress: the heading setpoint moves towards its goal
/// at a limited rate and acceleration, in the commanded direction, as
/// ArduCopter's auto-yaw does; the vehicle's attitude loop follows it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct YawSlew {
    /// Current heading setpoint, rad.
    pub sp_rad: f64,
    /// What is left to turn, rad (signed, may exceed pi for a forced direction).
    pub remaining_rad: f64,
    /// Rate limit of this turn, rad/s.
    pub rate_rad_s: f64,
    /// Current rate of the setpoint, rad/s.
    pub rate_now: f64,
    /// Continuous yaw rate demand (rad/s) from a rate setpoint, with its expiry time.
    pub rate_cmd: Option<(f64, f64)>,
}

impl YawSlew {
    fn new(yaw_rad: f64) -> Self {
        Self {
            sp_rad: yaw_rad,
            remaining_rad: 0.0,
            rate_rad_s: DEFAULT_YAW_RATE_DPS.to_radians(),
            rate_now: 0.0,
            rate_cmd: None,
        }
    }

    /// Advances the setpoint; returns its rate (rad/s) and acceleration
    /// (rad/s^2), the feed-forwards of the attitude loop.
    fn step(&mut self, dt: f64, t_s: f64) -> (f64, f64) {
        let accel = YAW_ACCEL_DPS2.to_radians();
        let dv = accel * dt;
        let before = self.rate_now;
        if let Some((rate, until)) = self.rate_cmd {
            if t_s < until {
                self.rate_now += (rate - self.rate_now).clamp(-dv, dv);
                self.sp_rad = wrap_pi(self.sp_rad + self.rate_now * dt);
                return (self.rate_now, (self.rate_now - before) / dt);
            }
            self.rate_cmd = None;
            self.remaining_rad = 0.0;
        }
        let d = self.remaining_rad;
        // Square-root profile: the fastest rate from which the setpoint can
        // still stop at the goal within the acceleration limit.
        let want = d.signum() * self.rate_rad_s.min((2.0 * accel * d.abs()).sqrt());
        self.rate_now += (want - self.rate_now).clamp(-dv, dv);
        let mut step = self.rate_now * dt;
        if (d >= 0.0 && step > d) || (d <= 0.0 && step < d) {
            step = d;
        }
        self.remaining_rad -= step;
        self.sp_rad = wrap_pi(self.sp_rad + step);
        if self.remaining_rad.abs() < 1e-9 && self.rate_now.abs() <= dv {
            self.remaining_rad = 0.0;
            self.rate_now = 0.0;
        }
        let rate = step / dt;
        (rate, (rate - before) / dt)
    }

    /// Turns by `offset_rad` (signed) at `rate_dps` (0 = default); replaces
    /// any turn in progress, keeping the current rate so the motion is smooth.
    pub fn turn_by(&mut self, offset_rad: f64, rate_dps: f64) {
        self.rate_cmd = None;
        self.remaining_rad = offset_rad;
        self.rate_rad_s = if rate_dps > 0.0 && rate_dps.is_finite() {
            rate_dps.to_radians()
        } else {
            DEFAULT_YAW_RATE_DPS.to_radians()
        };
    }

    /// Turns to `heading_rad` the shortest way.
    pub fn turn_to(&mut self, heading_rad: f64, rate_dps: f64) {
        self.turn_by(wrap_pi(heading_rad - self.sp_rad), rate_dps);
    }

    /// Holds the given heading from now on.
    pub fn hold(&mut self, heading_rad: f64) {
        *self = Self::new(wrap_pi(heading_rad));
    }
}

/// Wraps an angle to (-pi, pi].
pub(crate) fn wrap_pi(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + 2.0 * std::f64::consts::PI
    } else {
        w
    }
}

/// Where the flight modes are steering.
#[derive(Debug, Clone)]
pub(crate) struct Guidance {
    /// Position target, NED from home, m.
    pub target: Vector3<f64>,
    /// Guided velocity demand (NED) and when it expires.
    pub velocity: Option<(Vector3<f64>, f64)>,
    /// RTL: has the climb finished.
    pub rtl_climbed: bool,
    /// When the last SET_POSITION_TARGET_* arrived (PX4's offboard signal), s.
    pub last_setpoint_s: Option<f64>,
    /// A hold entered at speed, braking to a stop.
    pub brake: Option<Brake>,
}

/// A hold entered at speed: the held point runs on from where the mode was
/// entered, slowing at a fixed rate, and the vehicle follows it (PX4's HOLD
/// brakes along a trajectory limited by MPC_ACC_HOR, 3 m/s^2 by default;
/// ArduCopter's LOITER at LOIT_BRK_ACCEL, 2.5). It holds where it stopped.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Brake {
    /// When the mode was entered, s.
    pub t0: f64,
    /// Where (north, east from home), m.
    pub from: Vector3<f64>,
    /// Horizontal velocity then (north, east), m/s.
    pub v0: Vector3<f64>,
    /// Deceleration, m/s^2.
    pub decel: f64,
}

impl Brake {
    /// The held point and its velocity at `t`, or None once stopped.
    fn at(&self, t: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let s0 = self.v0.norm();
        let tau = t - self.t0;
        if s0 <= 0.0 || tau * self.decel >= s0 {
            return None;
        }
        let dir = self.v0 / s0;
        let along = s0 * tau - 0.5 * self.decel * tau * tau;
        Some((self.from + dir * along, dir * (s0 - self.decel * tau)))
    }

    /// Where it stops.
    fn stop(&self) -> Vector3<f64> {
        let s0 = self.v0.norm();
        if s0 <= 0.0 {
            return self.from;
        }
        self.from + self.v0 / s0 * (s0 * s0 / (2.0 * self.decel))
    }
}

/// A scripted fault and whether it has started.
#[derive(Debug, Clone)]
pub(crate) struct ScriptedFault {
    pub cfg: Fault,
    pub started: bool,
    pub ended: bool,
}

impl ScriptedFault {
    fn active(&self, t_s: f64) -> bool {
        t_s >= self.cfg.at_s && self.cfg.duration_s.is_none_or(|d| t_s < self.cfg.at_s + d)
    }
}

/// The simulated vehicle and autopilot.
pub struct Sim {
    pub(crate) scenario: Scenario,
    pub(crate) flavour: Flavour,
    pub(crate) af: Airframe,
    pub(crate) power: PowerModel,
    pub(crate) battery: Battery,
    pub(crate) body: Body,
    profile: WindProfile,
    turbulence: Turbulence,
    pub(crate) sensors: Sensors,
    pub(crate) est: Estimate,
    ctrl: Controller,
    pub(crate) report_noise: ReportNoise,
    /// The accelerometers' errors (SCALED_IMU), on stream 9.
    pub(crate) accel_noise: AccelNoise,
    /// The dual-antenna GNSS heading (inert without `sensors.gnss_heading`).
    pub(crate) gnss_heading: GnssHeading,
    /// The RC receiver's channels, microseconds (the transmitter's sticks
    /// centred, switches down).
    pub(crate) rc_us: [u16; 18],
    /// An rc_switch fault's channel and the value to put back at its end.
    rc_restore: Vec<(usize, u8, u16)>,

    steps: u64,
    dt: f64,
    pending_s: f64,

    pub(crate) wind_ned: Vector3<f64>,
    pub(crate) wind_mean_ned: Vector3<f64>,
    pub(crate) air: AirState,
    motor_cmd: Vec<f64>,
    pub(crate) motor_power_w: Vec<f64>,
    pub(crate) motor_rpm: Vec<f64>,

    pub(crate) mode: Mode,
    pub(crate) armed: bool,
    armed_at_s: f64,
    /// Set by a take-off command until the vehicle leaves the ground.
    pub(crate) takeoff_pending: bool,
    pub(crate) guidance: Guidance,
    pub(crate) yaw: YawSlew,
    /// The stored mission and its progress.
    pub(crate) mission: crate::mission::Mission,

    pub(crate) streams: Streams,
    /// Messages sent and not yet polled, with when each arrives (due
    /// times in order; a perfect link makes them the send times).
    out: VecDeque<(f64, MavHeader, MavMessage)>,
    seq: u8,
    /// `[link] radio_status`: the radio's own sequence and its next report.
    radio_seq: u8,
    next_radio_s: f64,
    /// The scenario's `[link]`: what happens to messages between the ends.
    link: LinkImpairment,
    pub(crate) heard_heartbeat: bool,
    pub(crate) faults: Vec<ScriptedFault>,
    pub(crate) events: Vec<TruthEvent>,
    pub(crate) statustext_boot_sent: bool,
}

impl Sim {
    /// Builds the simulation in its starting state.
    pub fn new(scenario: Scenario) -> Result<Sim, ScenarioError> {
        let invalid = |reason: String| ScenarioError::Invalid {
            origin: "scenario".to_owned(),
            reason,
        };
        scenario.validate().map_err(invalid)?;
        let af = Airframe::new(&scenario.vehicle).map_err(invalid)?;
        let flavour = scenario.autopilot.flavour;
        let seed = scenario.run.seed;
        let airborne = scenario.start.airborne_alt_m;
        let yaw = scenario.start.heading_deg.to_radians();
        let pos = Vector3::new(0.0, 0.0, -airborne.unwrap_or(0.0));
        let hover = af.hover_thrust_each_n();
        let body = Body::new(pos, yaw, &af, if airborne.is_some() { hover } else { 0.0 });
        let mode = match &scenario.start.mode {
            Some(name) => Mode::from_name(flavour, name)
                .ok_or_else(|| invalid(format!("start.mode: unknown mode {name:?}")))?,
            None => {
                let name = match (flavour, airborne.is_some()) {
                    (Flavour::Ardupilot, true) => "GUIDED",
                    (Flavour::Ardupilot, false) => "LOITER",
                    (Flavour::Px4, _) => "HOLD",
                };
                // The names above are in the mode tables (modes.rs).
                Mode::from_name(flavour, name).ok_or_else(|| invalid(format!("no mode {name}")))?
            }
        };
        let profile = WindProfile::new(&scenario.wind);
        let wind_mean_ned = profile.mean_at(-pos.z);
        let mut sensors = Sensors::new(&scenario.sensors, sub_seed(seed, 2));
        let est = sensors.estimate(0.0, &body);
        let air = atmosphere::isa(&scenario.atmosphere, scenario.start.alt_m_msl - pos.z);
        let power = PowerModel::new(&scenario.vehicle);
        let n = af.motors.len();
        let mut sim = Sim {
            flavour,
            power,
            battery: Battery::new(&scenario.vehicle),
            // Dryden draws from process 1, the von Kármán field from process
            // 8; only the chosen model is built, so neither shifts the other.
            turbulence: Turbulence::new(&scenario.wind, sub_seed(seed, 1), sub_seed(seed, 8)),
            report_noise: ReportNoise::new(sub_seed(seed, 3)),
            accel_noise: AccelNoise::new(&scenario.sensors, sub_seed(seed, 9)),
            // Streams of their own (processes 6 and 7: noise, dropouts), so
            // the GNSS heading never shifts the physics' draws.
            gnss_heading: {
                let mut g = GnssHeading::new(&scenario.sensors, sub_seed(seed, 6), sub_seed(seed, 7));
                // A first epoch at boot, so a message asked for before the
                // first step already has the heading.
                g.step(0.0, yaw);
                g
            },
            rc_us: {
                let mut rc = [1500; 18];
                // Throttle low, the aux switches (5..) down.
                rc[2] = 1000;
                for c in rc.iter_mut().skip(4) {
                    *c = 1000;
                }
                rc
            },
            rc_restore: Vec::new(),
            sensors,
            est,
            ctrl: Controller::new(match flavour {
                Flavour::Ardupilot => YawTuning::ARDUPILOT,
                Flavour::Px4 => YawTuning::PX4,
            }),
            steps: 0,
            dt: 1.0 / PHYSICS_HZ,
            pending_s: 0.0,
            wind_ned: wind_mean_ned,
            wind_mean_ned,
            air,
            motor_cmd: vec![if airborne.is_some() { hover } else { 0.0 }; n],
            motor_power_w: vec![0.0; n],
            motor_rpm: vec![0.0; n],
            mode,
            armed: airborne.is_some(),
            armed_at_s: 0.0,
            takeoff_pending: false,
            guidance: Guidance {
                target: pos,
                velocity: None,
                rtl_climbed: false,
                last_setpoint_s: None,
                brake: None,
            },
            yaw: YawSlew::new(yaw),
            mission: crate::mission::Mission::new(),
            streams: Streams::new(flavour),
            out: VecDeque::new(),
            seq: 0,
            radio_seq: 0,
            next_radio_s: 1.0,
            // Streams of their own (processes 4 and 5), so the link's draws
            // never shift the physics'.
            link: LinkImpairment::new(
                &scenario.link,
                scenario.autopilot.signing_key_hex.is_some(),
                sub_seed(seed, 4),
                sub_seed(seed, 5),
            ),
            heard_heartbeat: false,
            faults: scenario
                .faults
                .iter()
                .map(|f| ScriptedFault {
                    cfg: f.clone(),
                    started: false,
                    ended: false,
                })
                .collect(),
            events: Vec::new(),
            statustext_boot_sent: false,
            profile,
            body,
            af,
            scenario,
        };
        sim.update_power(0.0);
        sim.load_scenario_mission();
        if sim.mode.behaviour == Behaviour::Mission {
            if !sim.mission.has_items(flavour) {
                return Err(invalid(
                    "start.mode: the mission mode needs [[mission]] items".into(),
                ));
            }
            sim.mission.on_enter(flavour);
            sim.activate_item();
        }
        Ok(sim)
    }

    /// The scenario this sim runs.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Simulated seconds since start.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Advances simulated time by `dt_s` in fixed physics steps; a remainder
    /// shorter than one step is carried to the next call.
    pub fn step(&mut self, dt_s: f64) {
        if !dt_s.is_finite() || dt_s <= 0.0 {
            return;
        }
        self.pending_s += dt_s;
        // Half a nanosecond of slack so that stepping by exact multiples of
        // the physics period never loses a step to rounding.
        while self.pending_s >= self.dt - 5e-10 {
            self.pending_s -= self.dt;
            self.physics_step();
        }
    }

    fn physics_step(&mut self) {
        let dt = self.dt;
        self.steps += 1;
        let t = self.time_s();
        self.run_faults(t);
        // Messages from the companion that the link's latency held back
        // and that have arrived by now, oldest first.
        while let Some((header, msg)) = self.link.arrived(t) {
            self.apply_message(header, msg);
        }

        // Air at the vehicle.
        let alt_rel = -self.body.pos.z;
        self.wind_mean_ned = self.profile.mean_at(alt_rel);
        let turb = self
            .turbulence
            .step(dt, &self.wind_mean_ned, &self.body.pos, &self.body.vel);
        // Turbulence dies out towards the ground, where the vehicle sits still.
        let ground_factor = (alt_rel / 2.0).clamp(0.0, 1.0);
        self.wind_ned =
            self.wind_mean_ned + turb * ground_factor + self.profile.gust_at(t, &self.wind_mean_ned);
        self.air = atmosphere::isa(&self.scenario.atmosphere, self.scenario.start.alt_m_msl + alt_rel);

        // What the autopilot believes, then what it commands.
        self.est = self.sensors.estimate(dt, &self.body);
        self.update_mode_logic(t);
        self.command_motors(dt, t);

        let rho = self.air.density_kg_m3;
        let wind = self.wind_ned;
        self.body.step(&self.af, dt, &self.motor_cmd, rho, &wind);
        self.update_power(dt);
        if self.gnss_heading.enabled() {
            // The receiver sees the true heading, not the EKF's.
            let (_, _, yaw) = self.body.euler();
            self.gnss_heading.step(t, yaw);
        }

        self.run_streams(t);
    }

    fn update_power(&mut self, dt: f64) {
        let mut total = 0.0;
        for i in 0..self.motor_power_w.len() {
            let p = self.power.electrical_w(self.body.shaft_w[i]);
            self.motor_power_w[i] = p;
            self.motor_rpm[i] = self.body.omega[i] * 60.0 / std::f64::consts::TAU;
            total += p;
        }
        if dt > 0.0 {
            self.battery.step(total, dt);
        }
    }

    /// Per-mode guidance, arming timeouts and landing detection.
    fn update_mode_logic(&mut self, t: f64) {
        if self.mode.behaviour == Behaviour::Mission && self.armed {
            self.mission_progress(t);
        }
        if self.armed
            && self.body.on_ground
            && !self.takeoff_pending
            && self.mode.behaviour != Behaviour::Takeoff
        {
            let idle_too_long = t - self.armed_at_s > AUTO_DISARM_S;
            let landing = matches!(self.mode.behaviour, Behaviour::Land | Behaviour::ReturnToLaunch)
                && t - self.armed_at_s > 1.0;
            if idle_too_long || landing {
                self.disarm("Disarming: landed");
            }
        }
        if !self.body.on_ground {
            self.takeoff_pending = false;
        }
        self.mission_tick(t);
        if self.flavour == Flavour::Px4
            && self.mode.behaviour == Behaviour::Guided
            && self
                .guidance
                .last_setpoint_s
                .is_none_or(|ts| t - ts > PX4_OFFBOARD_FRESH_S + PX4_OFFBOARD_LOSS_S)
        {
            if let Some(hold) = Mode::from_name(self.flavour, "HOLD") {
                let _ = self.set_mode(hold);
                self.queue_statustext(
                    mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_WARNING,
                    "Failsafe activated: no offboard",
                );
            }
        }
        if let Some((_, until)) = self.guidance.velocity {
            if t >= until {
                self.guidance.velocity = None;
                self.guidance.target = self.est.pos;
            }
        }
    }

    fn command_motors(&mut self, dt: f64, t: f64) {
        if !self.armed {
            self.motor_cmd.iter_mut().for_each(|c| *c = 0.0);
            self.ctrl.reset();
            return;
        }
        let climbing = self.takeoff_pending || self.mode.behaviour == Behaviour::Takeoff;
        if self.body.on_ground && !climbing {
            // Armed on the ground: props at idle, loops held in reset.
            let idle = 0.03 * self.af.max_thrust_n;
            self.motor_cmd.iter_mut().for_each(|c| *c = idle);
            self.ctrl.reset();
            let (_, _, yaw) = self.est.att.euler_angles();
            self.yaw.hold(yaw);
            self.guidance.target = Vector3::new(self.est.pos.x, self.est.pos.y, 0.0);
            return;
        }
        let (yaw_ff, yaw_accel_ff) = self.yaw.step(dt, t);
        let steer = self.mission_steer();
        let g = &mut self.guidance;
        let pos = self.est.pos;
        // A hold entered at speed follows its braking trajectory, then holds
        // where that stopped.
        if let Some(b) = g.brake.filter(|b| b.at(t).is_none()) {
            let stop = b.stop();
            (g.target.x, g.target.y) = (stop.x, stop.y);
            g.brake = None;
        }
        let braking = g.brake.and_then(|b| b.at(t));
        let (horizontal, vertical, max_speed) = match self.mode.behaviour {
            Behaviour::Level => (Horizontal::Level, Vertical::Position(g.target.z), 5.0),
            Behaviour::PositionHold => match braking {
                Some((p, v)) => (
                    Horizontal::Track(p.x, p.y, v.x, v.y),
                    Vertical::Position(g.target.z),
                    10.0,
                ),
                None => (
                    Horizontal::Position(g.target.x, g.target.y),
                    Vertical::Position(g.target.z),
                    5.0,
                ),
            },
            Behaviour::Takeoff => (
                Horizontal::Position(g.target.x, g.target.y),
                Vertical::Position(g.target.z),
                5.0,
            ),
            Behaviour::Guided => match g.velocity {
                Some((v, _)) => (Horizontal::Velocity(v.x, v.y), Vertical::Velocity(v.z), 10.0),
                None => (
                    Horizontal::Position(g.target.x, g.target.y),
                    Vertical::Position(g.target.z),
                    5.0,
                ),
            },
            Behaviour::ReturnToLaunch => rtl_setpoint(g, &pos),
            Behaviour::Land => land_setpoint(g, &pos),
            Behaviour::Mission => match steer {
                crate::mission::Steer::Target => (
                    Horizontal::Position(g.target.x, g.target.y),
                    Vertical::Position(g.target.z),
                    MISSION_SPEED_MPS,
                ),
                crate::mission::Steer::ReturnToLaunch => rtl_setpoint(g, &pos),
                crate::mission::Steer::Land => land_setpoint(g, &pos),
            },
        };
        if self.mode.behaviour == Behaviour::Takeoff && pos.z <= g.target.z + 0.3 {
            // PX4 switches to HOLD once the take-off altitude is reached.
            if let Some(hold) = Mode::from_name(self.flavour, "HOLD") {
                self.mode = hold;
            }
        }
        let sp = Setpoint {
            horizontal,
            vertical,
            yaw_rad: self.yaw.sp_rad,
            yaw_rate_ff: yaw_ff,
            yaw_accel_ff,
            max_speed_xy: max_speed,
        };
        self.ctrl
            .update(dt, &self.est, &sp, &self.af, &mut self.motor_cmd);
    }

    /// Switches mode with the side effects a real autopilot has; `Err` says why not.
    pub(crate) fn set_mode(&mut self, mode: Mode) -> Result<(), &'static str> {
        let needs_position = !matches!(mode.behaviour, Behaviour::Level | Behaviour::Land);
        if needs_position && !self.position_ready() {
            return Err("requires position");
        }
        if mode.behaviour == Behaviour::Takeoff && !self.armed {
            return Err("not armed");
        }
        if self.flavour == Flavour::Px4
            && mode.behaviour == Behaviour::Guided
            && mode != self.mode
            && self
                .guidance
                .last_setpoint_s
                .is_none_or(|t| self.time_s() - t > PX4_OFFBOARD_FRESH_S)
        {
            // PX4 engages OFFBOARD only with setpoints already streaming.
            return Err("offboard signal not present");
        }
        if mode.behaviour == Behaviour::Mission && !self.mission.has_items(self.flavour) {
            return Err("no mission");
        }
        let (_, _, yaw) = self.est.att.euler_angles();
        if mode != self.mode && self.mode.behaviour == Behaviour::Mission {
            self.mission.on_leave();
        }
        if mode != self.mode {
            // Entering a mode: hold where we are, keep the heading.
            self.guidance.target = if self.body.on_ground {
                Vector3::new(self.est.pos.x, self.est.pos.y, 0.0)
            } else {
                self.est.pos
            };
            self.guidance.velocity = None;
            self.guidance.rtl_climbed = false;
            self.guidance.brake = mode.braking_mps2.and_then(|decel| {
                let v0 = Vector3::new(self.est.vel.x, self.est.vel.y, 0.0);
                (!self.body.on_ground && v0.norm() > 0.5).then_some(Brake {
                    t0: self.time_s(),
                    from: self.est.pos,
                    v0,
                    decel,
                })
            });
            self.yaw.hold(yaw);
        }
        if mode.behaviour == Behaviour::Takeoff {
            self.guidance.target.z = -PX4_TAKEOFF_ALT_M;
        }
        let entering_mission = mode != self.mode && mode.behaviour == Behaviour::Mission;
        self.mode = mode;
        if entering_mission {
            self.mission.on_enter(self.flavour);
            self.activate_item();
        }
        Ok(())
    }

    pub(crate) fn position_ready(&self) -> bool {
        self.scenario.start.airborne_alt_m.is_some()
            || self.time_s() >= self.scenario.autopilot.position_ready_s
    }

    pub(crate) fn arm(&mut self) -> Result<(), &'static str> {
        if self.armed {
            return Ok(());
        }
        if !self.position_ready() {
            return Err("Need Position Estimate");
        }
        if matches!(self.mode.behaviour, Behaviour::Land | Behaviour::ReturnToLaunch) {
            return Err("Mode not armable");
        }
        self.armed = true;
        self.armed_at_s = self.time_s();
        let (_, _, yaw) = self.est.att.euler_angles();
        self.yaw.hold(yaw);
        self.guidance.target = Vector3::new(self.est.pos.x, self.est.pos.y, 0.0);
        Ok(())
    }

    pub(crate) fn disarm(&mut self, why: &str) {
        if self.armed {
            self.armed = false;
            self.takeoff_pending = false;
            self.queue_statustext(
                mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_INFO,
                why,
            );
        }
    }

    /// Starts a climb to `height_m` above home (already checked: armed, right mode).
    pub(crate) fn start_takeoff(&mut self, height_m: f64) {
        self.takeoff_pending = true;
        self.guidance.target = Vector3::new(self.est.pos.x, self.est.pos.y, -height_m);
        self.guidance.velocity = None;
    }

    fn run_faults(&mut self, t: f64) {
        for i in 0..self.faults.len() {
            let (started, ended, active) = {
                let f = &self.faults[i];
                (f.started, f.ended, f.active(t))
            };
            if !started && t >= self.faults[i].cfg.at_s {
                self.faults[i].started = true;
                let cfg = self.faults[i].cfg.clone();
                self.start_fault(i, &cfg);
            } else if started && !ended && !active {
                self.faults[i].ended = true;
                if self.faults[i].cfg.kind == FaultKind::GpsGlitch {
                    self.sensors.glitch = Vector3::zeros();
                }
                if let Some(k) = self.rc_restore.iter().position(|r| r.0 == i) {
                    let (_, ch, v) = self.rc_restore.remove(k);
                    self.rc_us[usize::from(ch) - 1] = v;
                }
            }
        }
    }

    fn start_fault(&mut self, index: usize, f: &Fault) {
        match f.kind {
            FaultKind::ModeChange => {
                let mode = f.mode.as_deref().and_then(|m| Mode::from_name(self.flavour, m));
                if let Some(mode) = mode {
                    // A pilot's switch bypasses nothing: the same checks apply.
                    let _ = self.set_mode(mode);
                }
            }
            FaultKind::GpsGlitch => {
                self.sensors.glitch = Vector3::new(f.north_m.unwrap_or(15.0), f.east_m.unwrap_or(0.0), 0.0);
                if f.duration_s.is_none() {
                    // A glitch without a stated length lasts 5 s.
                    self.faults[index].cfg.duration_s = Some(5.0);
                }
            }
            FaultKind::RcSwitch => {
                if let (Some(ch), Some(v)) = (f.channel, f.value_us) {
                    let slot = usize::from(ch.clamp(1, 18)) - 1;
                    if f.duration_s.is_some() {
                        self.rc_restore.push((index, ch.clamp(1, 18), self.rc_us[slot]));
                    }
                    self.rc_us[slot] = v;
                }
            }
            FaultKind::LinkDrop
            | FaultKind::RcLost
            | FaultKind::DenyCommand
            | FaultKind::EscTelemetryOff
            | FaultKind::GnssHeadingLost
            | FaultKind::CorruptBytes => {}
        }
    }

    fn fault_active(&self, kind: FaultKind) -> Option<&Fault> {
        let t = self.time_s();
        self.faults
            .iter()
            .find(|f| f.cfg.kind == kind && f.active(t))
            .map(|f| &f.cfg)
    }

    /// True while an `rc_lost` fault has the receiver without signal.
    pub(crate) fn rc_lost(&self) -> bool {
        self.fault_active(FaultKind::RcLost).is_some()
    }

    /// True while a `link_drop` fault is cutting the link.
    pub fn link_down(&self) -> bool {
        self.fault_active(FaultKind::LinkDrop).is_some()
    }

    /// Probability that each outgoing byte is damaged now (`corrupt_bytes`), for the transport.
    pub fn corrupt_rate(&self) -> f64 {
        self.fault_active(FaultKind::CorruptBytes)
            .and_then(|f| f.rate)
            .unwrap_or(0.0)
    }

    pub(crate) fn esc_telemetry_off(&self) -> bool {
        self.fault_active(FaultKind::EscTelemetryOff).is_some()
    }

    /// True while a `gnss_heading_lost` fault takes the GNSS heading away.
    pub(crate) fn gnss_heading_lost(&self) -> bool {
        self.fault_active(FaultKind::GnssHeadingLost).is_some()
    }

    pub(crate) fn gps_glitching(&self) -> bool {
        self.sensors.glitch != Vector3::zeros()
    }

    /// Is `command` (name or number) denied by a `deny_command` fault now?
    pub(crate) fn command_denied(&self, name: &str, id: u32) -> bool {
        let t = self.time_s();
        self.faults
            .iter()
            .filter(|f| f.cfg.kind == FaultKind::DenyCommand && f.active(t))
            .any(|f| {
                let want = f.cfg.command.as_deref().unwrap_or("").trim().to_ascii_uppercase();
                want == name
                    || name.strip_prefix("MAV_CMD_") == Some(want.as_str())
                    || want.parse::<u32>().ok() == Some(id)
            })
    }

    /// Queues a message from us (the autopilot), unless the link is down
    /// or loses it.
    pub(crate) fn send(&mut self, msg: MavMessage) {
        let header = MavHeader {
            system_id: u32::from(self.scenario.autopilot.system_id),
            component_id: self.scenario.autopilot.component_id,
            sequence: self.seq,
        };
        // The sequence advances even for frames the dead or lossy link
        // swallows, so the receiver sees the gap as a real one would.
        self.seq = self.seq.wrapping_add(1);
        if self.link_down() {
            return;
        }
        let now = self.time_s();
        let Some(due) = self.link.downlink(now, &msg) else {
            return;
        };
        if self.out.len() >= MAX_QUEUED {
            self.out.pop_front();
        }
        self.out.push_back((due, header, msg));
    }

    /// `[link] radio_status`: a SiK radio's RADIO_STATUS once a second,
    /// from its own system and component. It reports from the companion's
    /// side, so the lossy link does not carry it.
    pub(crate) fn send_radio_status(&mut self, t: f64) {
        if !self.scenario.link.radio_status || t + 1e-9 < self.next_radio_s || self.link_down() {
            return;
        }
        self.next_radio_s = t + 1.0;
        let header = MavHeader {
            system_id: 51,
            component_id: 68,
            sequence: self.radio_seq,
        };
        self.radio_seq = self.radio_seq.wrapping_add(1);
        let msg = MavMessage::RADIO_STATUS(mavlink::dialects::ardupilotmega::RADIO_STATUS_DATA {
            // The radio's 16-bit counter wraps, as the real one does.
            rxerrors: (self.link.stats().up_lost % 65_536) as u16,
            fixed: 0,
            rssi: 200,
            remrssi: 190,
            txbuf: self.link.txbuf_free_pct(t),
            noise: 40,
            remnoise: 45,
        });
        if self.out.len() >= MAX_QUEUED {
            self.out.pop_front();
        }
        self.out.push_back((t, header, msg));
    }

    /// Next message the autopilot emits, oldest first; with a `[link]`
    /// latency only those that have arrived by now.
    pub fn poll_outgoing(&mut self) -> Option<(MavHeader, MavMessage)> {
        let now = self.time_s();
        link::pop_due(&mut self.out, now)
    }

    /// What the scenario's `[link]` has carried and lost so far (messages
    /// a `link_drop` fault cut are not counted).
    pub fn link_stats(&self) -> LinkImpairmentStats {
        self.link.stats()
    }

    /// Commands and setpoints received since the last call.
    pub fn take_truth_events(&mut self) -> Vec<TruthEvent> {
        std::mem::take(&mut self.events)
    }

    /// The true state now.
    pub fn truth(&self) -> TruthState {
        let (roll, pitch, yaw) = self.body.euler();
        let (from, speed) = atmosphere::wind_from_deg(&self.wind_ned);
        let (mean_from, mean_speed) = atmosphere::wind_from_deg(&self.wind_mean_ned);
        let (lat, lon) = self.ned_to_geo(&self.body.pos);
        TruthState {
            t_s: self.time_s(),
            lat_deg: lat,
            lon_deg: lon,
            alt_m_msl: self.scenario.start.alt_m_msl - self.body.pos.z,
            alt_m_rel: -self.body.pos.z,
            north_m: self.body.pos.x,
            east_m: self.body.pos.y,
            vn_mps: self.body.vel.x,
            ve_mps: self.body.vel.y,
            vd_mps: self.body.vel.z,
            wind_n_mps: self.wind_ned.x,
            wind_e_mps: self.wind_ned.y,
            wind_d_mps: self.wind_ned.z,
            wind_speed_mps: speed,
            wind_from_deg: from,
            mean_wind_speed_mps: mean_speed,
            mean_wind_from_deg: mean_from,
            roll_deg: roll.to_degrees(),
            pitch_deg: pitch.to_degrees(),
            yaw_deg: yaw.to_degrees().rem_euclid(360.0) % 360.0,
            tilt_deg: self.body.tilt_rad().to_degrees(),
            thrust_tilt_deg: self.body.rotor_force_tilt_rad().to_degrees(),
            motor_power_w: self.motor_power_w.clone(),
            motor_thrust_n: self.body.thrust_n.clone(),
            motor_rpm: self.motor_rpm.clone(),
            mode: self.mode.name.to_owned(),
            armed: self.armed,
            on_ground: self.body.on_ground,
            air_density_kg_m3: self.air.density_kg_m3,
            battery_v: self.battery.voltage_v,
            battery_a: self.battery.current_a,
        }
    }

    /// The turbulence model's parameters and derived truths (sigmas, TKE,
    /// epsilon, EDR); None for the Dryden model. Over a window, what the
    /// vehicle actually met is [`crate::truth::realised_turbulence`].
    pub fn turbulence_truth(&self) -> Option<TurbulenceTruth> {
        self.turbulence.truth()
    }

    /// The turbulence generator (for tests and analysis: a von Kármán
    /// field can be sampled anywhere, and says where it last was).
    pub fn turbulence(&self) -> &Turbulence {
        &self.turbulence
    }

    /// Local NED position to latitude and longitude (flat earth round home).
    pub(crate) fn ned_to_geo(&self, p: &Vector3<f64>) -> (f64, f64) {
        let lat0 = self.scenario.start.lat_deg;
        let lon0 = self.scenario.start.lon_deg;
        let lat = lat0 + (p.x / EARTH_RADIUS_M).to_degrees();
        let lon = lon0 + (p.y / (EARTH_RADIUS_M * lat0.to_radians().cos())).to_degrees();
        (lat, lon)
    }

    /// Latitude and longitude to local north and east, m.
    pub(crate) fn geo_to_ne(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let lat0 = self.scenario.start.lat_deg;
        let lon0 = self.scenario.start.lon_deg;
        let n = (lat_deg - lat0).to_radians() * EARTH_RADIUS_M;
        let e = (lon_deg - lon0).to_radians() * EARTH_RADIUS_M * lat0.to_radians().cos();
        (n, e)
    }

    /// Current interval of a streamed message, s (None = off or not streamable).
    pub fn message_interval_s(&self, msg_id: u32) -> Option<f64> {
        self.streams.interval_s(msg_id)
    }

    /// The airframe (for tests and analysis).
    pub fn airframe(&self) -> &Airframe {
        &self.af
    }

    /// Aerodynamic loads on the vehicle now (for tests and analysis).
    pub fn aero_loads(&self) -> crate::physics::Loads {
        self.body
            .aero_loads(&self.af, self.air.density_kg_m3, &self.wind_ned)
    }
}

/// A distinct seed per random process, derived from the scenario's one seed,
/// so that one process drawing more numbers never shifts another.
fn sub_seed(seed: u64, process: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(process)
}

/// ArduCopter lands at LAND_SPEED_HIGH (1.5 m/s) above 10 m, LAND_SPEED (0.5 m/s) below.
/// RTL: climb to at least RTL_ALT, fly home at that height, land.
fn rtl_setpoint(g: &mut Guidance, pos: &Vector3<f64>) -> (Horizontal, Vertical, f64) {
    let z_rtl = g.target.z.min(-RTL_ALT_M);
    if !g.rtl_climbed && pos.z <= z_rtl + 0.5 {
        g.rtl_climbed = true;
    }
    if !g.rtl_climbed {
        (
            Horizontal::Position(g.target.x, g.target.y),
            Vertical::Position(z_rtl),
            5.0,
        )
    } else if pos.x.hypot(pos.y) > 1.0 {
        (Horizontal::Position(0.0, 0.0), Vertical::Position(z_rtl), 5.0)
    } else {
        (
            Horizontal::Position(0.0, 0.0),
            Vertical::Velocity(land_speed(pos.z)),
            5.0,
        )
    }
}

/// LAND: straight down where the mode began.
fn land_setpoint(g: &Guidance, pos: &Vector3<f64>) -> (Horizontal, Vertical, f64) {
    (
        Horizontal::Position(g.target.x, g.target.y),
        Vertical::Velocity(land_speed(pos.z)),
        5.0,
    )
}

fn land_speed(down_m: f64) -> f64 {
    if -down_m > 10.0 {
        1.5
    } else {
        0.5
    }
}
