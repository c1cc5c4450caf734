//! The manoeuvre state machine against a scripted vehicle: no sockets, no
//! sleeps, vehicle time only. The physics-level tests against the real
//! simulator are in tests/sitl_*.rs; these pin the safety rules.

use windhover::manoeuvre::{
    AbortReason, Command, Event, Manoeuvre, ManoeuvreConfig, Rejection, Status, Trigger,
};
use windhover::telemetry::{
    AckResult, AckedCommand, Attitude, EscReading, Flavour, FlightMode, Heartbeat, Position, Telemetry,
};

const GUIDED: u32 = 4;
const LOITER: u32 = 5;

/// A well-behaved vehicle: turns toward commanded headings at 30 deg/s,
/// answers every command, changes mode when asked.
struct Fake {
    t: u64,
    yaw: f64,
    target_yaw: f64,
    mode: u32,
    armed: bool,
    battery: f64,
    alt: f64,
    /// Answer for yaw commands.
    yaw_answer: Option<AckResult>,
    /// Obey yaw commands but lose their ACK on the way back (a lossy link).
    yaw_ack_lost: bool,
    /// Change mode when asked (else ACK and stay).
    obey_mode: bool,
    /// Roll reported, degrees.
    roll: f64,
    /// When set, the attitude reported leans the thrust this way instead
    /// (a tilt vector north, east: `tilt_vector_ne`), whatever the heading.
    lean_ne: Option<[f64; 2]>,
    /// The heading held is the target plus this (an autopilot's steady offset).
    yaw_offset: f64,
    /// A wobble of this amplitude (deg, 2 s period) on top: never steady.
    yaw_wobble: f64,
    /// ATTITUDE arrives every this many ms (40: the 25 Hz asked).
    attitude_every_ms: u64,
    /// Reported position this far north of the start, m.
    north_m: f64,
    /// ... and this far east, m.
    east_m: f64,
    /// Ground velocity north, east, m/s (follows a velocity command at 3 m/s^2).
    vel: [f64; 2],
    /// The velocity command being flown (None: hold, brake at 3 m/s^2).
    cmd_vel: Option<[f64; 2]>,
    /// Flies this times the commanded velocity (a badly tuned autopilot).
    vel_gain: f64,
    /// Climbs at this rate whatever it is told, m/s.
    climb_mps: f64,
    /// Every command with the vehicle time it was sent at.
    sent_at: Vec<(u64, Command)>,
    /// Farthest distance from the start reached, m.
    max_dist_m: f64,
    sent: Vec<Command>,
    events: Vec<Event>,
}

impl Fake {
    fn new(mode: u32) -> Fake {
        Fake {
            t: 10_000,
            yaw: 0.0,
            target_yaw: 0.0,
            mode,
            armed: true,
            battery: 80.0,
            alt: 20.0,
            yaw_answer: Some(AckResult::Accepted),
            yaw_ack_lost: false,
            obey_mode: true,
            roll: 2.0,
            lean_ne: None,
            yaw_offset: 0.0,
            yaw_wobble: 0.0,
            attitude_every_ms: 40,
            north_m: 0.0,
            east_m: 0.0,
            vel: [0.0; 2],
            cmd_vel: None,
            vel_gain: 1.0,
            climb_mps: 0.0,
            sent_at: Vec::new(),
            max_dist_m: 0.0,
            sent: Vec::new(),
            events: Vec::new(),
        }
    }

    fn feed(&mut self, m: &mut Manoeuvre, t: Telemetry) {
        m.handle_telemetry(self.t, &t);
        self.drain(m);
    }

    fn drain(&mut self, m: &mut Manoeuvre) {
        while let Some(c) = m.poll_command() {
            self.sent.push(c.clone());
            self.sent_at.push((self.t, c.clone()));
            match c {
                Command::Yaw { heading_deg, .. } => {
                    if self.yaw_ack_lost {
                        self.target_yaw = heading_deg;
                    } else if let Some(a) = self.yaw_answer {
                        if a == AckResult::Accepted {
                            self.target_yaw = heading_deg;
                        }
                        m.handle_telemetry(
                            self.t,
                            &Telemetry::Ack {
                                command: AckedCommand::ConditionYaw,
                                result: a,
                            },
                        );
                    }
                }
                Command::SetMode(FlightMode(n)) => {
                    if self.obey_mode {
                        self.mode = n;
                    }
                    m.handle_telemetry(
                        self.t,
                        &Telemetry::Ack {
                            command: AckedCommand::SetMode,
                            result: AckResult::Accepted,
                        },
                    );
                }
                Command::GoTo { alt_rel_m, .. } => self.alt = alt_rel_m,
                Command::Velocity {
                    vn_mps,
                    ve_mps,
                    heading_deg,
                    ..
                } => {
                    // Followed in GUIDED only, as ArduCopter does.
                    if self.mode == GUIDED {
                        self.cmd_vel = Some([vn_mps * self.vel_gain, ve_mps * self.vel_gain]);
                        self.target_yaw = heading_deg;
                    }
                }
            }
        }
        while let Some(e) = m.poll_event() {
            self.events.push(e);
        }
    }

    fn heartbeat(&self) -> Telemetry {
        Telemetry::Heartbeat(Heartbeat {
            flavour: Flavour::ArduPilot,
            mode: FlightMode(self.mode),
            armed: self.armed,
        })
    }

    /// Advance `ms` of vehicle time in 20 ms ticks.
    fn run(&mut self, m: &mut Manoeuvre, ms: u64) {
        let end = self.t + ms;
        while self.t < end {
            self.t += 20;
            let err = windhover::estimator::circular::wrap_180(self.target_yaw - self.yaw);
            let stepmax = 30.0 * 0.02;
            let rate = if err.abs() > stepmax {
                30.0 * err.signum()
            } else {
                0.0
            };
            self.yaw = if err.abs() > stepmax {
                self.yaw + stepmax * err.signum()
            } else {
                self.target_yaw
            };
            self.yaw = self.yaw.rem_euclid(360.0);
            if self.mode != GUIDED {
                // Any other mode holds: a velocity target is dropped.
                self.cmd_vel = None;
            }
            let want = self.cmd_vel.unwrap_or([0.0, 0.0]);
            for (v, w) in self.vel.iter_mut().zip(want) {
                *v += (w - *v).clamp(-3.0 * 0.02, 3.0 * 0.02);
            }
            self.north_m += self.vel[0] * 0.02;
            self.east_m += self.vel[1] * 0.02;
            self.alt += self.climb_mps * 0.02;
            self.max_dist_m = self.max_dist_m.max(self.north_m.hypot(self.east_m));
            if self.t % 1000 == 0 {
                let hb = self.heartbeat();
                self.feed(m, hb);
                self.feed(
                    m,
                    Telemetry::Battery {
                        remaining_pct: self.battery,
                    },
                );
            }
            if self.t % self.attitude_every_ms == 0 {
                let w = 2.0 * std::f64::consts::PI * self.t as f64 / 2000.0;
                let yaw = self.yaw + self.yaw_offset + self.yaw_wobble * w.sin();
                let (roll_deg, pitch_deg) = match self.lean_ne {
                    Some([n, e]) => windhover::estimator::direction::attitude_of_tilt(n, e, yaw),
                    None => (self.roll, -3.0),
                };
                self.feed(
                    m,
                    Telemetry::Attitude(Attitude {
                        roll_deg,
                        pitch_deg,
                        yaw_deg: yaw.rem_euclid(360.0),
                        rates_dps: [0.0, 0.0, rate],
                    }),
                );
            }
            if self.t % 100 == 0 {
                self.feed(
                    m,
                    Telemetry::Position(Position {
                        lat_deg: 56.0 + self.north_m / 111_195.0,
                        lon_deg: 85.0 + self.east_m / (111_195.0 * 56.0_f64.to_radians().cos()),
                        alt_msl_m: 150.0 + self.alt,
                        alt_rel_m: self.alt,
                        vel_ned_mps: [self.vel[0], self.vel[1], -self.climb_mps],
                    }),
                );
                let readings = (0..4)
                    .map(|i| EscReading {
                        index: i,
                        voltage_v: 16.0,
                        current_a: 10.0 + i as f64,
                        rpm: 5000.0,
                    })
                    .collect();
                self.feed(m, Telemetry::Esc(readings));
            }
        }
    }

    fn points(&self) -> Vec<&windhover::manoeuvre::PointData> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Point(p) => Some(p.as_ref()),
                _ => None,
            })
            .collect()
    }
}

fn cfg(steps: usize, take_control: bool) -> ManoeuvreConfig {
    ManoeuvreConfig {
        steps,
        take_control,
        ..ManoeuvreConfig::default()
    }
}

fn ready(mode: u32, c: ManoeuvreConfig) -> (Fake, Manoeuvre) {
    let mut f = Fake::new(mode);
    let mut m = Manoeuvre::new(c);
    f.run(&mut m, 2000);
    (f, m)
}

#[test]
fn a_four_step_point_in_guided() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 60_000);
    let yaws: Vec<f64> = f
        .sent
        .iter()
        .filter_map(|c| match c {
            Command::Yaw { heading_deg, .. } => Some(*heading_deg),
            _ => None,
        })
        .collect();
    assert_eq!(yaws, vec![0.0, 90.0, 180.0, 270.0]);
    assert!(
        !f.sent.iter().any(|c| matches!(c, Command::SetMode(_))),
        "{:?}",
        f.sent
    );
    let p = f.points();
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].status, Status::Ok);
    assert_eq!(p[0].steps.len(), 4);
    for (s, h) in p[0].steps.iter().zip([0.0, 90.0, 180.0, 270.0]) {
        assert!(windhover::estimator::circular::wrap_180(s.sample.heading_deg - h).abs() < 2.0);
        assert!((s.sample.roll_deg - 2.0).abs() < 1e-9);
        assert!((s.esc_power_w[3] - 16.0 * 13.0).abs() < 1e-9);
        // The whole dwell at 25 Hz.
        let want = (m.config().dwell_s * 25.0 * 0.95) as u32;
        assert!(s.attitude_count >= want, "{} < {want}", s.attitude_count);
    }
    assert!(m.is_idle());
}

/// Eight steps in two passes: every other heading clockwise on the
/// first, the ones between them back the other way on the second, each
/// once; the steps carry the headings they stopped at, in the order flown.
#[test]
fn an_eight_step_point_in_two_passes_stops_at_every_other_heading_then_back_between() {
    let c = ManoeuvreConfig {
        passes: 2,
        ..cfg(8, false)
    };
    let order = [0.0, 90.0, 180.0, 270.0, 315.0, 225.0, 135.0, 45.0];
    for (k, h) in order.iter().enumerate() {
        assert_eq!(c.step_heading_deg(k), *h, "step {k}");
    }
    // Clockwise to each heading of the first pass and on to the second's
    // first; back, 90 deg at a time, over the second.
    let turns: Vec<f64> = (1..8).map(|k| c.step_yaw_deg(k)).collect();
    assert_eq!(turns, [90.0, 90.0, 90.0, 45.0, -90.0, -90.0, -90.0]);
    // Sixteen in four passes, from 10 deg: every fourth heading, then
    // the ones after them, every other pass reversed.
    let sixteen = ManoeuvreConfig {
        passes: 4,
        first_heading_deg: 10.0,
        ..cfg(16, false)
    };
    let got: Vec<f64> = (0..16).map(|k| sixteen.step_heading_deg(k)).collect();
    let want: Vec<f64> = [0, 4, 8, 12, 13, 9, 5, 1, 2, 6, 10, 14, 15, 11, 7, 3]
        .iter()
        .map(|&i| 10.0 + 22.5 * i as f64)
        .collect();
    assert_eq!(got, want);
    // Sixteen in eight: two headings a pass, half a turn apart; the half
    // turns go clockwise, as does each step between passes.
    let eight = ManoeuvreConfig {
        passes: 8,
        ..cfg(16, false)
    };
    let got: Vec<f64> = (0..16).map(|k| eight.step_heading_deg(k)).collect();
    let want: Vec<f64> = [0, 8, 9, 1, 2, 10, 11, 3, 4, 12, 13, 5, 6, 14, 15, 7]
        .iter()
        .map(|&i| 22.5 * i as f64)
        .collect();
    assert_eq!(got, want);
    for k in 1..16 {
        let want = if k % 2 == 1 { 180.0 } else { 22.5 };
        assert!(
            (eight.step_yaw_deg(k) - want).abs() < 1e-9,
            "step {k}: {}",
            eight.step_yaw_deg(k)
        );
    }
    // The nominal length: the same stops and the yaw flown (a step's 45
    // deg to the first heading, then 3 x 90, 45 and 3 x 90 deg: 630 deg
    // against one pass's 360).
    let one = cfg(8, false);
    let yaw_extra_s = (45.0 + 6.0 * 90.0 + 45.0 - 360.0) / c.yaw_rate_dps;
    assert!((c.nominal_turn_s() - one.nominal_turn_s() - yaw_extra_s).abs() < 1e-9);
    let (mut f, mut m) = ready(GUIDED, c);
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 90_000);
    let yaws: Vec<(f64, bool)> = f
        .sent
        .iter()
        .filter_map(|c| match c {
            Command::Yaw {
                heading_deg,
                clockwise,
                ..
            } => Some((*heading_deg, *clockwise)),
            _ => None,
        })
        .collect();
    // Clockwise where the step turns clockwise; the short way (back) over
    // the reversed pass, and to the first heading.
    let want: Vec<(f64, bool)> = order
        .iter()
        .enumerate()
        .map(|(k, h)| (*h, (1..=4).contains(&k)))
        .collect();
    assert_eq!(yaws, want);
    let p = f.points();
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].status, Status::Ok);
    assert_eq!(p[0].steps.len(), 8);
    for (s, h) in p[0].steps.iter().zip(order) {
        assert!(
            windhover::estimator::circular::wrap_180(s.sample.heading_deg - h).abs() < 2.0,
            "{} against {h}",
            s.sample.heading_deg
        );
    }
}

#[test]
fn a_dwell_thinned_by_the_link_goes_on_to_collect_its_samples_and_is_counted() {
    // ATTITUDE at 10 Hz where 25 were asked (60 % of it lost).
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    f.attitude_every_ms = 100;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 90_000);
    let p = f.points();
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].status, Status::Ok);
    let dwell = m.config().dwell_s;
    for s in &p[0].steps {
        // More than the nominal dwell brings at 10 Hz: it went on until it
        // had half of what the 25 Hz asked for would bring.
        assert!(
            f64::from(s.attitude_count) >= 0.5 * 25.0 * dwell
                && f64::from(s.attitude_count) > 10.0 * dwell + 2.0,
            "{} samples over a {dwell} s dwell",
            s.attitude_count
        );
    }
    assert_eq!(m.thinned_steps(), 4);

    // Told the link carries ATTITUDE at 10 Hz (a budget lowered it), the
    // same dwell is full and nothing is thinned.
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    f.attitude_every_ms = 100;
    m.set_attitude_rate(10.0);
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 90_000);
    assert_eq!(f.points()[0].status, Status::Ok);
    assert_eq!(m.thinned_steps(), 0);
    for s in &f.points()[0].steps {
        assert!(
            f64::from(s.attitude_count) < 10.0 * 1.2 * dwell,
            "{}",
            s.attitude_count
        );
    }
}

#[test]
fn without_take_control_a_wrong_mode_is_denied() {
    let (f, mut m) = ready(LOITER, cfg(4, false));
    let e = m.handle_trigger(f.t, Trigger::Measure).unwrap_err();
    assert!(matches!(e, Rejection::Denied(_)), "{e:?}");
    assert!(m.poll_command().is_none());
}

#[test]
fn never_arms_a_disarmed_vehicle() {
    let mut f = Fake::new(GUIDED);
    f.armed = false;
    let mut m = Manoeuvre::new(cfg(4, true));
    f.run(&mut m, 2000);
    let e = m.handle_trigger(f.t, Trigger::Measure).unwrap_err();
    assert!(e.to_string().contains("not armed"), "{e}");
    f.run(&mut m, 5000);
    assert!(f.sent.is_empty(), "{:?}", f.sent);
}

#[test]
fn take_control_then_restore_the_previous_mode() {
    let (mut f, mut m) = ready(LOITER, cfg(4, true));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 60_000);
    assert_eq!(f.sent.first(), Some(&Command::SetMode(FlightMode(GUIDED))));
    assert_eq!(f.sent.last(), Some(&Command::SetMode(FlightMode(LOITER))));
    assert_eq!(f.mode, LOITER);
    assert_eq!(f.points()[0].status, Status::Ok);
}

#[test]
fn a_pilot_mode_change_stops_all_commanding_at_once() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 12_000);
    let before = f.sent.len();
    assert!(before >= 2);
    // The pilot flips to LOITER.
    f.mode = LOITER;
    let hb = f.heartbeat();
    f.feed(&mut m, hb);
    let after_change = f.sent.len();
    f.run(&mut m, 60_000);
    assert_eq!(
        f.sent.len(),
        after_change,
        "commands after the pilot took over: {:?}",
        &f.sent[after_change..]
    );
    assert_eq!(after_change, before, "nothing sent in answer to the mode change");
    let p = f.points();
    assert_eq!(p.len(), 1);
    match &p[0].status {
        Status::Aborted(AbortReason::PilotTookOver(m)) => assert_eq!(m, "LOITER"),
        s => panic!("{s:?}"),
    }
    assert!(!p[0].steps.is_empty(), "partial samples kept");
    assert!(m.is_idle());
    // Back in GUIDED, the daemon still does nothing without a new trigger.
    f.mode = GUIDED;
    f.run(&mut m, 10_000);
    assert_eq!(f.sent.len(), after_change);
}

#[test]
fn a_denied_yaw_is_retried_then_aborted_with_the_reason() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    f.yaw_answer = Some(AckResult::Refused("denied"));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 20_000);
    let yaws = f.sent.iter().filter(|c| matches!(c, Command::Yaw { .. })).count();
    assert_eq!(yaws, 3);
    match &f.points()[0].status {
        Status::Aborted(AbortReason::Refused { why, attempts, .. }) => {
            assert_eq!((why.as_str(), *attempts), ("denied", 3))
        }
        s => panic!("{s:?}"),
    }
}

#[test]
fn an_unanswered_yaw_the_vehicle_ignores_is_resent_with_backoff_until_the_step_times_out() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    f.yaw_answer = None;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 30_000);
    // The first heading is where the vehicle already is: no command is
    // needed there. The second is never reached.
    let to_90: Vec<u64> = f
        .sent_at
        .iter()
        .filter(|(_, c)| matches!(c, Command::Yaw { heading_deg, .. } if *heading_deg == 90.0))
        .map(|(t, _)| *t)
        .collect();
    assert!(to_90.len() >= 5, "{to_90:?}");
    let gaps: Vec<u64> = to_90.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(gaps.windows(2).all(|g| g[1] >= g[0]), "backing off: {gaps:?}");
    assert!(gaps[0] >= 1_500 && *gaps.last().unwrap() <= 3_100, "{gaps:?}");
    match &f.points()[0].status {
        Status::Aborted(AbortReason::HeadingNotReached { .. }) => {}
        s => panic!("{s:?}"),
    }
    assert_eq!(m.inferred_acks(), 1, "the first heading, already held");
}

/// ArduCopter in wind holds a step a few degrees off its target, towards
/// the next one: that is not the next command obeyed, and a lost one is
/// resent.
#[test]
fn a_heading_held_off_towards_the_next_step_is_not_taken_for_obeying() {
    let (mut f, mut m) = ready(GUIDED, cfg(16, false));
    f.yaw_offset = 4.0;
    f.yaw_answer = None;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 30_000);
    // Step 0 is held at +4 deg; the yaw to 22.5 is never answered nor
    // obeyed, so it is resent, and the step times out.
    let to_22: usize = f
        .sent
        .iter()
        .filter(|c| matches!(c, Command::Yaw { heading_deg, .. } if *heading_deg == 22.5))
        .count();
    assert!(to_22 >= 4, "{:?}", f.sent);
    match &f.points()[0].status {
        Status::Aborted(AbortReason::HeadingNotReached { target_deg, .. }) => assert_eq!(*target_deg, 22.5),
        s => panic!("{s:?}"),
    }
}

#[test]
fn a_yaw_the_vehicle_obeys_counts_as_accepted_though_its_ack_is_lost() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    f.yaw_ack_lost = true;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 60_000);
    let p = f.points();
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].status, Status::Ok, "{:?}", p[0].status);
    let yaws = f.sent.iter().filter(|c| matches!(c, Command::Yaw { .. })).count();
    assert_eq!(yaws, 4, "one each, none resent: {:?}", f.sent);
    assert_eq!(m.inferred_acks(), 4);
}

#[test]
fn link_loss_stops_commanding_and_keeps_partial_data() {
    let (mut f, mut m) = ready(GUIDED, cfg(16, false));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 15_000);
    m.handle_link_lost(f.t);
    f.drain(&mut m);
    let n = f.sent.len();
    f.run(&mut m, 20_000);
    assert_eq!(f.sent.len(), n);
    let p = f.points();
    assert!(matches!(&p[0].status, Status::Aborted(AbortReason::LinkLost)));
    assert!(!p[0].steps.is_empty());
}

#[test]
fn low_battery_aborts_and_hands_back() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 10_000);
    f.battery = 10.0;
    f.run(&mut m, 3_000);
    assert!(matches!(
        &f.points()[0].status,
        Status::Aborted(AbortReason::Battery(_))
    ));
    assert_eq!(f.sent.last(), Some(&Command::SetMode(FlightMode(LOITER))));
}

#[test]
fn a_profile_climbs_to_each_height() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    m.handle_trigger(f.t, Trigger::Profile(vec![10.0, 30.0, 50.0]))
        .unwrap();
    f.drain(&mut m);
    f.run(&mut m, 200_000);
    let p = f.points();
    assert_eq!(p.len(), 3);
    for (pt, alt) in p.iter().zip([10.0, 30.0, 50.0]) {
        assert_eq!(pt.status, Status::Ok);
        assert!((pt.alt_rel_m - alt).abs() < 0.1, "{} vs {alt}", pt.alt_rel_m);
    }
    let gotos = f
        .sent
        .iter()
        .filter(|c| matches!(c, Command::GoTo { .. }))
        .count();
    assert_eq!(gotos, 3);
}

#[test]
fn busy_is_temporarily_rejected() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    let e = m.handle_trigger(f.t, Trigger::Measure).unwrap_err();
    assert!(matches!(e, Rejection::Temporarily(_)));
}

#[test]
fn a_pilot_acting_during_take_control_is_not_overridden() {
    let (mut f, mut m) = ready(LOITER, cfg(4, true));
    f.obey_mode = false;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    assert_eq!(f.sent, vec![Command::SetMode(FlightMode(GUIDED))]);
    // Before GUIDED lands, the pilot picks POSHOLD (16).
    f.mode = 16;
    let hb = f.heartbeat();
    f.feed(&mut m, hb);
    f.run(&mut m, 20_000);
    assert_eq!(f.sent.len(), 1, "nothing after the pilot's choice: {:?}", f.sent);
    assert!(
        matches!(&f.points()[0].status, Status::Aborted(AbortReason::PilotTookOver(m)) if m == "POSHOLD")
    );
}

#[test]
fn tilt_beyond_the_limit_aborts_and_hands_back() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 8_000);
    f.roll = 35.0;
    f.run(&mut m, 2_000);
    assert!(
        matches!(&f.points()[0].status, Status::Aborted(AbortReason::Tilt(_))),
        "{:?}",
        f.points()
    );
    assert_eq!(f.sent.last(), Some(&Command::SetMode(FlightMode(LOITER))));
}

#[test]
fn height_outside_the_limits_aborts_and_hands_back() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 8_000);
    f.alt = 1.0; // below min_alt_m (3 m) less its 1 m margin
    f.run(&mut m, 2_000);
    assert!(
        matches!(
            &f.points()[0].status,
            Status::Aborted(AbortReason::HeightOutside(_))
        ),
        "{:?}",
        f.points()
    );
    assert_eq!(f.sent.last(), Some(&Command::SetMode(FlightMode(LOITER))));
}

fn status_texts(f: &Fake) -> Vec<&str> {
    f.events
        .iter()
        .filter_map(|e| match e {
            Event::Status(_, t) => Some(t.as_str()),
            _ => None,
        })
        .collect()
}

/// An autopilot that holds its heading 5 deg off the target (ArduCopter
/// does, in strong wind) still gives a complete point; the offset is kept
/// per step.
#[test]
fn a_steady_heading_offset_is_accepted_and_recorded() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    f.yaw_offset = 5.0;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 60_000);
    let p = f.points();
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].status, Status::Ok);
    for s in &p[0].steps {
        assert!(
            (s.heading_offset_deg - 5.0).abs() < 1e-6,
            "{}",
            s.heading_offset_deg
        );
    }
}

/// Far off (beyond heading_bound_deg, 15): aborted at the step timeout.
#[test]
fn a_heading_far_off_aborts_at_the_step_timeout() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    f.yaw_offset = 20.0;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 14_000);
    assert!(f.points().is_empty(), "aborted before the step timeout");
    f.run(&mut m, 2_000);
    let p = f.points();
    assert!(
        matches!(&p[0].status, Status::Aborted(AbortReason::HeadingNotReached { off_deg, .. }) if (off_deg - 20.0).abs() < 0.05),
        "{:?}",
        p[0].status
    );
}

/// A heading that keeps moving (6 deg wobble, rate reported as zero) never
/// settles: aborted at the step timeout though it is near the target.
#[test]
fn a_heading_that_never_stops_aborts_at_the_step_timeout() {
    // A 1 s settle: a 0.5 s one sees the wobble's crest as stopped (it is
    // then averaged over the dwell, which is fine, but not this test).
    let (mut f, mut m) = ready(
        GUIDED,
        ManoeuvreConfig {
            settle_s: 1.0,
            ..cfg(4, false)
        },
    );
    f.yaw_wobble = 3.0;
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 17_000);
    let p = f.points();
    assert!(
        matches!(
            &p[0].status,
            Status::Aborted(AbortReason::HeadingNeverSteady { .. })
        ),
        "{:?}",
        p[0].status
    );
    assert!(p[0].steps.is_empty());
}

/// A gust carries the vehicle 10 m off (beyond max_drift_m 8, within
/// abort_drift_m 16) for 3 s: the step pauses, its samples from out there
/// are dropped, and the point completes once the vehicle is back.
#[test]
fn drift_pauses_the_step_until_the_vehicle_is_back() {
    let (mut f, mut m) = ready(GUIDED, cfg(4, false));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 6_000);
    f.north_m = 10.0;
    f.run(&mut m, 3_000);
    assert!(f.points().is_empty(), "aborted on a gust");
    f.north_m = 0.0;
    f.run(&mut m, 60_000);
    let p = f.points();
    assert_eq!(p[0].status, Status::Ok);
    assert_eq!(p[0].steps.len(), 4);
    assert!(p[0].steps.iter().all(|s| s.max_drift_m < 8.0));
    let t = status_texts(&f);
    assert!(
        t.iter().any(|t| t.contains("drifted 10.0 m > 8 m, pausing")),
        "{t:?}"
    );
    assert!(t.iter().any(|t| t.contains("resuming")), "{t:?}");
}

/// Out beyond max_drift_m for the step timeout: aborted, mode handed back.
#[test]
fn drift_that_stays_out_aborts_and_hands_back() {
    let (mut f, mut m) = ready(LOITER, cfg(4, true));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 6_000);
    f.north_m = 10.0;
    f.run(&mut m, 14_000);
    assert!(f.points().is_empty(), "aborted before the step timeout");
    f.run(&mut m, 2_000);
    let p = f.points();
    assert!(
        matches!(&p[0].status, Status::Aborted(AbortReason::DriftedTooLong { secs, .. }) if *secs == 15.0),
        "{:?}",
        p[0].status
    );
    assert_eq!(f.sent.last(), Some(&Command::SetMode(FlightMode(LOITER))));
}

/// Beyond abort_drift_m (16): aborted at once.
#[test]
fn drift_beyond_abort_drift_m_aborts_at_once() {
    let (mut f, mut m) = ready(LOITER, cfg(4, true));
    m.handle_trigger(f.t, Trigger::Measure).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 6_000);
    f.north_m = 20.0;
    f.run(&mut m, 200);
    let p = f.points();
    assert!(
        matches!(&p[0].status, Status::Aborted(AbortReason::Drifted(_))),
        "{:?}",
        p[0].status
    );
    assert_eq!(f.sent.last(), Some(&Command::SetMode(FlightMode(LOITER))));
}

// ---- The self-calibration pattern: its limits, each by test.

fn patterns(f: &Fake) -> Vec<&windhover::pattern::PatternData> {
    f.events
        .iter()
        .filter_map(|e| match e {
            Event::Pattern(p) => Some(p.as_ref()),
            _ => None,
        })
        .collect()
}

fn aborted_because(f: &Fake, why: impl Fn(&AbortReason) -> bool) {
    let p = patterns(f);
    assert_eq!(p.len(), 1, "{:?}", status_texts(f));
    assert!(
        matches!(&p[0].status, Status::Aborted(r) if why(r)),
        "{:?}",
        p[0].status
    );
}

/// Commands sent after the first `n`.
fn sent_since(f: &Fake, n: usize) -> Vec<&Command> {
    f.sent_at[n..].iter().map(|(_, c)| c).collect()
}

#[test]
fn a_self_calibration_aborted_before_its_first_leg_ends_as_a_pattern_with_its_reason() {
    // Taking control from LOITER: the mode change is never obeyed, and the
    // battery falls below its limit meanwhile.
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    f.obey_mode = false;
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 500);
    f.battery = 5.0;
    f.run(&mut m, 3_000);
    let p = patterns(&f);
    assert_eq!(p.len(), 1, "{:?}", status_texts(&f));
    match &p[0].status {
        Status::Aborted(AbortReason::Battery(_)) => {}
        other => panic!("{other:?}"),
    }
    assert!(p[0].segments.is_empty());
    assert!(
        f.points().is_empty(),
        "a self-calibration is no measurement point"
    );
}

#[test]
fn the_pattern_is_flown_within_its_limits_and_hands_back() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 200_000);
    let p = patterns(&f);
    assert_eq!(p.len(), 1, "{:?}", status_texts(&f));
    assert_eq!(p[0].status, Status::Ok, "{:?}", status_texts(&f));
    assert_eq!(p[0].segments.len(), 14);
    // Every leg's mean ground velocity is the one planned.
    for (seg, leg) in p[0]
        .segments
        .iter()
        .zip(windhover::pattern::plan(&m.config().pattern))
    {
        let (vn, ve) = (seg.vn_mps.unwrap(), seg.ve_mps.unwrap());
        assert!(
            (vn - leg.vn_mps).hypot(ve - leg.ve_mps) < 0.2,
            "{vn} {ve} vs {leg:?}"
        );
    }
    let limit = m.config().pattern.max_radius_m;
    assert!(
        f.max_dist_m < limit && p[0].max_radius_m < limit,
        "{}",
        f.max_dist_m
    );
    // Back where it started, stopped, in the mode it was found in.
    assert!(f.north_m.hypot(f.east_m) < 1.6, "{} {}", f.north_m, f.east_m);
    assert_eq!(f.mode, LOITER);
    assert!(m.is_idle());
    // Setpoints were never more than a period apart while flying legs.
    let times: Vec<u64> = f
        .sent_at
        .iter()
        .filter(|(_, c)| matches!(c, Command::Velocity { .. }))
        .map(|(t, _)| *t)
        .collect();
    let gap = times.windows(2).map(|w| w[1] - w[0]).max().unwrap();
    assert!(gap <= 220, "setpoint gap {gap} ms");
    // The nose is asked to turn at the spin's rate all through the legs
    // (PatternConfig::spin, the default): one turn in each leg's averaged part.
    let spin = m.config().pattern.spin_dps();
    assert!((spin - 360.0 / 7.0).abs() < 1e-9);
    let headings: Vec<(u64, f64)> = f
        .sent_at
        .iter()
        .filter_map(|(t, c)| match c {
            Command::Velocity { heading_deg, .. } => Some((*t, *heading_deg)),
            _ => None,
        })
        .collect();
    let at_rate = headings
        .windows(2)
        .filter(|w| {
            let turned = windhover::estimator::circular::wrap_180(w[1].1 - w[0].1);
            (turned - spin * (w[1].0 - w[0].0) as f64 / 1000.0).abs() < 0.5
        })
        .count();
    assert!(
        at_rate as f64 > 0.95 * headings.len() as f64,
        "{at_rate} of {}",
        headings.len()
    );
}

/// The first hover's lean reads the wind with the drag known before the
/// pattern (`PatternConfig::hover_drag`): in light wind the legs are sped
/// up, their ratio kept, within every limit (`pattern::adapted_speeds`),
/// and flown at the new speeds; in strong wind they stay as configured.
#[test]
fn the_first_hover_s_wind_sets_how_fast_the_legs_go() {
    let drag = windhover::pattern::HoverDrag {
        weight_n: 2.0 * windhover::estimator::speed::G,
        cd_area_m2: 0.046,
        linear_coeff: 0.18,
    };
    let fly = |lean: f64| {
        let mut c = cfg(16, true);
        c.pattern.max_radius_m = 200.0;
        c.pattern.max_ground_speed_mps = 10.0;
        c.pattern.top_air_speed_mps = Some(windhover::pattern::TOP_AIR_SPEED_MPS);
        c.pattern.hover_drag = Some(drag);
        let (mut f, mut m) = ready(LOITER, c);
        f.lean_ne = Some([lean, 0.0]);
        m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
        f.drain(&mut m);
        f.run(&mut m, 220_000);
        (f, m)
    };
    // A light wind: 0.06 of lean is 4 m/s by this drag.
    let (f, m) = fly(0.06);
    assert!((drag.air_speed(0.06) - 4.0).abs() < 0.1);
    let p = patterns(&f);
    assert_eq!(p.len(), 1, "{:?}", status_texts(&f));
    assert_eq!(p[0].status, Status::Ok, "{:?}", status_texts(&f));
    // The wind as the first hover's averaged lean gives it, the speeds
    // from it, and those flown.
    let hover = &p[0].segments[0];
    let [tn, te] = windhover::estimator::direction::tilt_vector_ne(hover.roll_deg, hover.pitch_deg, 0.0);
    let wind = drag.air_speed(tn.hypot(te));
    assert!((wind - 4.0).abs() < 0.5, "{wind}");
    let want = windhover::pattern::adapted_speeds(&m.config().pattern, wind, m.config().safety.max_tilt_deg);
    // 9 m/s of ground speed would bring the air to 13 m/s; the plan's time
    // (180 s less what taking control and the return add) holds it lower.
    assert!(want[1] > 8.0 && want[1] < 9.0, "{want:?}");
    let pc = &m.config().pattern;
    let planned = windhover::pattern::duration_s(&windhover::pattern::PatternConfig {
        speeds_mps: want.clone(),
        ..pc.clone()
    });
    assert!(
        planned <= pc.max_duration_s - windhover::pattern::ADAPT_OVERHEAD_S + 1e-6,
        "{planned}"
    );
    assert_eq!(p[0].speeds_mps, want);
    assert!(
        status_texts(&f).iter().any(|t| t.contains("legs at")),
        "{:?}",
        status_texts(&f)
    );
    let flown = windhover::pattern::plan(&windhover::pattern::PatternConfig {
        speeds_mps: want.clone(),
        ..m.config().pattern.clone()
    });
    for (seg, leg) in p[0].segments.iter().zip(flown) {
        let (vn, ve) = (seg.vn_mps.unwrap(), seg.ve_mps.unwrap());
        assert!(
            (vn - leg.vn_mps).hypot(ve - leg.ve_mps) < 0.2,
            "{vn} {ve} vs {leg:?}"
        );
    }
    assert!(
        f.max_dist_m < 200.0 - windhover::pattern::ADAPT_RADIUS_MARGIN_M + 5.0,
        "{}",
        f.max_dist_m
    );
    assert_eq!(f.mode, LOITER);
    // A strong wind: 0.3 of lean is over 11 m/s; the speeds stay.
    let (f, m) = fly(0.3);
    let p = patterns(&f);
    assert_eq!(p.len(), 1, "{:?}", status_texts(&f));
    assert_eq!(p[0].speeds_mps, m.config().pattern.speeds_mps);
    assert!(!status_texts(&f).iter().any(|t| t.contains("legs at")));
}

#[test]
fn a_pattern_that_cannot_keep_max_radius_is_refused() {
    let mut c = cfg(16, true);
    c.pattern.max_radius_m = 40.0;
    let (f, mut m) = ready(LOITER, c);
    let e = m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap_err();
    assert!(
        matches!(&e, Rejection::Denied(w) if w.contains("max_radius_m")),
        "{e:?}"
    );
    assert!(f.sent.is_empty());
}

/// An autopilot that flies faster than asked carries the vehicle out:
/// the pattern stops while the stop still lands inside max_radius_m.
#[test]
fn the_vehicle_never_leaves_max_radius() {
    // At 80 m (the default leaves more room): the legs reach 75 m, so 1.3 x
    // their speed must be stopped.
    let mut c = cfg(16, true);
    c.pattern.max_radius_m = 80.0;
    let (mut f, mut m) = ready(LOITER, c);
    f.vel_gain = 1.3;
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 200_000);
    aborted_because(&f, |r| {
        matches!(
            r,
            AbortReason::BeyondRadius(_) | AbortReason::WouldStopBeyondRadius(_)
        )
    });
    assert!(f.max_dist_m < m.config().pattern.max_radius_m, "{}", f.max_dist_m);
    assert_eq!(f.mode, LOITER);
}

#[test]
fn too_fast_over_the_ground_aborts() {
    // 6 m/s allowed: the 5 m/s legs flown at twice that pass it by 4.
    let mut c = cfg(16, true);
    c.pattern.max_ground_speed_mps = 6.0;
    let (mut f, mut m) = ready(LOITER, c);
    f.vel_gain = 2.0;
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 200_000);
    aborted_because(&f, |r| matches!(r, AbortReason::GroundSpeed(_)));
    assert_eq!(f.mode, LOITER);
}

#[test]
fn height_not_held_aborts() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    f.climb_mps = 0.4;
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 30_000);
    aborted_because(&f, |r| matches!(r, AbortReason::HeightError(_)));
    // Stopped first, then handed back.
    let n = f.sent.len();
    assert!(matches!(
        f.sent[n - 2],
        Command::Velocity { vn_mps, ve_mps, .. } if vn_mps == 0.0 && ve_mps == 0.0
    ));
    assert_eq!(f.sent[n - 1], Command::SetMode(FlightMode(LOITER)));
}

#[test]
fn tilt_aborts_the_pattern() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 20_000);
    f.roll = 40.0;
    f.run(&mut m, 500);
    aborted_because(&f, |r| matches!(r, AbortReason::Tilt(_)));
}

/// The velocity setpoints sent after the first `n` commands.
fn velocities_since(f: &Fake, n: usize) -> Vec<(f64, f64)> {
    sent_since(f, n)
        .into_iter()
        .filter_map(|c| match c {
            Command::Velocity { vn_mps, ve_mps, .. } => Some((*vn_mps, *ve_mps)),
            _ => None,
        })
        .collect()
}

/// Leaning within `pattern::RAMP_TILT_MARGIN_DEG` of max_tilt_deg, the
/// setpoint ramp speeds up at `pattern::RAMP_NEAR_LIMIT_MPS2` where that
/// leans the vehicle further; once the lean is gone it goes at the full
/// rate again, and the pattern ends as planned.
#[test]
fn the_ramp_slows_near_the_tilt_limit() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    // Until the first leg's ramp north has begun.
    while velocities_since(&f, 0).last().is_none_or(|v| v.0 < 0.5) {
        f.run(&mut m, 100);
        assert!(f.t < 60_000, "no leg north");
    }
    // 25 deg toward the north (the limit is 30): a gust from the north.
    let n = f.sent_at.len();
    let lean = 25.0_f64.to_radians().tan();
    f.lean_ne = Some([lean, 0.0]);
    f.run(&mut m, 2_000);
    let slow = velocities_since(&f, n);
    assert!(slow.len() >= 8, "{slow:?}");
    // 0.5 m/s^2 at 5 Hz: 0.1 m/s a setpoint (2.5 m/s^2 would be 0.5).
    let fastest = slow.windows(2).map(|w| w[1].0 - w[0].0).fold(f64::MIN, f64::max);
    assert!(
        fastest > 0.05 && fastest < 0.11,
        "steps north up to {fastest} m/s"
    );
    // The gust gone, the ramp goes on at its full rate to the leg's speed.
    f.lean_ne = None;
    let n = f.sent_at.len();
    f.run(&mut m, 2_000);
    let after = velocities_since(&f, n);
    let fastest = after.windows(2).map(|w| w[1].0 - w[0].0).fold(f64::MIN, f64::max);
    assert!(fastest > 0.45, "{after:?}");
    let speed = m.config().pattern.speeds_mps[0];
    assert!(after.iter().any(|v| (v.0 - speed).abs() < 1e-9), "{after:?}");
    f.run(&mut m, 200_000);
    let p = patterns(&f);
    assert_eq!(p.len(), 1, "{:?}", status_texts(&f));
    assert_eq!(p[0].status, Status::Ok, "{:?}", status_texts(&f));
    assert!(p[0].max_tilt_deg > 24.0, "{}", p[0].max_tilt_deg);
    assert_eq!(f.mode, LOITER);
}

/// A lean that stays, whatever the vehicle does (worse than any wind: a
/// real lean eases once the speed-up ends): every leg toward it ramps
/// slowly and falls short, so the pattern drifts away from it leg after
/// leg, and `max_radius_m` stops it inside the limit.
#[test]
fn a_lean_that_stays_is_still_bounded_by_max_radius() {
    // 100 m: the drift reaches it within the pattern's time.
    let mut c = cfg(16, true);
    c.pattern.max_radius_m = 100.0;
    let (mut f, mut m) = ready(LOITER, c);
    let lean = 25.0_f64.to_radians().tan();
    f.lean_ne = Some([lean, 0.0]);
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 250_000);
    aborted_because(&f, |r| {
        matches!(
            r,
            AbortReason::BeyondRadius(_) | AbortReason::WouldStopBeyondRadius(_)
        )
    });
    assert!(f.max_dist_m < m.config().pattern.max_radius_m, "{}", f.max_dist_m);
    assert_eq!(f.mode, LOITER);
}

/// The pilot switches mode mid-pattern: nothing more is sent, not even a stop.
#[test]
fn the_pilot_wins_during_the_pattern() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 40_000);
    f.mode = LOITER;
    let n = f.sent_at.len();
    // The HEARTBEAT that shows it.
    let hb = f.heartbeat();
    f.feed(&mut m, hb);
    f.run(&mut m, 30_000);
    aborted_because(&f, |r| matches!(r, AbortReason::PilotTookOver(_)));
    assert!(sent_since(&f, n).is_empty(), "{:?}", sent_since(&f, n));
}

/// Link lost: stop commanding at once; the segments flown are kept.
#[test]
fn link_loss_stops_commanding_and_keeps_the_legs() {
    let (mut f, mut m) = ready(LOITER, cfg(16, true));
    m.handle_trigger(f.t, Trigger::SelfCalibrate).unwrap();
    f.drain(&mut m);
    f.run(&mut m, 40_000);
    let n = f.sent_at.len();
    m.handle_link_lost(f.t);
    f.drain(&mut m);
    // Telemetry still trickles in (a one-way link): no command goes out.
    f.run(&mut m, 5_000);
    aborted_because(&f, |r| matches!(r, AbortReason::LinkLost));
    assert!(patterns(&f)[0].segments.len() >= 3);
    assert!(sent_since(&f, n).is_empty(), "{:?}", sent_since(&f, n));
}

/// PX4 engages OFFBOARD only with setpoints already streaming: the
/// daemon streams for half a second before it asks.
#[test]
fn px4_streams_setpoints_before_asking_for_offboard() {
    let mut m = Manoeuvre::new(cfg(16, true));
    let hold = windhover::telemetry::px4_custom_mode(4, 3);
    let t0 = 10_000;
    let feed = |m: &mut Manoeuvre, t: u64| {
        m.handle_telemetry(
            t,
            &Telemetry::Heartbeat(Heartbeat {
                flavour: Flavour::Px4,
                mode: FlightMode(hold),
                armed: true,
            }),
        );
        m.handle_telemetry(
            t,
            &Telemetry::Attitude(Attitude {
                roll_deg: 0.0,
                pitch_deg: 0.0,
                yaw_deg: 30.0,
                rates_dps: [0.0; 3],
            }),
        );
        m.handle_telemetry(
            t,
            &Telemetry::Position(Position {
                lat_deg: 56.0,
                lon_deg: 85.0,
                alt_msl_m: 170.0,
                alt_rel_m: 20.0,
                vel_ned_mps: [0.0; 3],
            }),
        );
    };
    feed(&mut m, t0);
    m.handle_trigger(t0, Trigger::SelfCalibrate).unwrap();
    let mut sent = Vec::new();
    for k in 0..50 {
        let t = t0 + k * 20;
        feed(&mut m, t);
        while let Some(c) = m.poll_command() {
            sent.push((t, c));
        }
    }
    let first_mode = sent
        .iter()
        .position(|(_, c)| matches!(c, Command::SetMode(_)))
        .expect("asks for OFFBOARD");
    assert_eq!(
        sent[first_mode].1,
        Command::SetMode(FlightMode(windhover::telemetry::px4_custom_mode(6, 0)))
    );
    assert!(sent[first_mode].0 >= t0 + 500);
    assert!(first_mode >= 3, "setpoints first: {sent:?}");
    assert!(sent[..first_mode]
        .iter()
        .all(|(_, c)| matches!(c, Command::Velocity { vn_mps, .. } if *vn_mps == 0.0)));
}

#[test]
fn a_configuration_that_cannot_be_flown_is_refused_at_the_trigger() {
    let (f, mut m) = ready(GUIDED, cfg(0, false));
    let e = m.handle_trigger(f.t, Trigger::Measure).unwrap_err();
    assert!(
        matches!(&e, Rejection::Denied(r) if r.contains("steps = 0 is fewer than 2")),
        "{e:?}"
    );
    let bad = ManoeuvreConfig {
        dwell_s: f64::NAN,
        ..cfg(4, false)
    };
    assert!(matches!(
        bad.check(),
        Err(windhover::manoeuvre::ConfigProblem::NotPositive { key: "dwell_s", .. })
    ));
    assert_eq!(cfg(4, false).check(), Ok(()));
    // Passes must share the headings out evenly, two or more a pass.
    for (steps, passes, ok) in [
        (16, 4, true),
        (16, 8, true),
        (16, 3, false),
        (16, 16, false),
        (5, 1, true),
        (4, 0, false),
    ] {
        let c = ManoeuvreConfig {
            passes,
            ..cfg(steps, false)
        };
        assert_eq!(
            c.check().is_ok(),
            ok,
            "{steps} steps in {passes} passes: {:?}",
            c.check()
        );
    }
}

/// The timers list says when each deadline falls due, and the manoeuvre
/// acts on it then and not a millisecond before.
#[test]
fn taking_control_gives_up_exactly_when_its_timer_is_due() {
    use windhover::manoeuvre::Timer;
    let (mut f, mut m) = ready(LOITER, cfg(4, true));
    f.obey_mode = false;
    let t0 = f.t;
    m.handle_trigger(t0, Trigger::Measure).unwrap();
    f.drain(&mut m);
    // The mode change was acknowledged (the vehicle just does not obey):
    // no resend is due, only the hand-over's own deadline.
    let timers = m.timers();
    assert_eq!(timers.len(), 1, "{timers:?}");
    let (timer, due) = timers[0];
    assert_eq!(timer, Timer::TakingControl);
    assert_eq!(due, t0 + 15_001, "the step timeout (15 s) bounds taking control");
    assert_eq!(m.poll_timeout(), Some(due));
    m.tick(due - 1);
    f.drain(&mut m);
    assert!(f.points().is_empty(), "not given up before its deadline");
    assert!(m.poll_timeout().is_some_and(|at| at > due - 1));
    m.tick(due);
    f.drain(&mut m);
    let p = f.points();
    assert!(
        matches!(&p[0].status, Status::Aborted(AbortReason::ModeNotSeen)),
        "{:?}",
        p[0].status
    );
    assert!(m.is_idle());
    let left = m.timers();
    assert!(
        left.iter().all(|(t, _)| *t == Timer::Resend),
        "only the mode restore's resend is left: {left:?}"
    );
}
