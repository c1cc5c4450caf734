//! How a measurement is flown: the turn, its timing, the command retries and
//! the safety limits. `ManoeuvreConfig::check` judges a configuration's
//! values when a job starts, so a manoeuvre never runs on values it cannot
//! fly, however it was built; a config file's values are judged before that
//! by its parser's ranges (`src/config/manoeuvre.rs`), which share this
//! file's rule for the passes (`passes_fit`).

use crate::pattern::PatternConfig;

/// Safety limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Safety {
    /// Abort when roll or pitch exceeds this, degrees.
    pub max_tilt_deg: f64,
    /// Samples are taken only within this of the point, m: beyond it the
    /// step pauses until the vehicle is back (and settles again).
    pub max_drift_m: f64,
    /// Abort at once beyond this, m (a glitch or a vehicle that cannot
    /// hold its point); staying beyond `max_drift_m` for the step timeout
    /// aborts too.
    pub abort_drift_m: f64,
    /// Abort below this battery charge, percent.
    pub min_battery_pct: f64,
    /// Lowest height above take-off to measure at, m.
    pub min_alt_m: f64,
    /// Highest height above take-off to measure at, m.
    pub max_alt_m: f64,
}

impl Default for Safety {
    fn default() -> Self {
        Safety {
            max_tilt_deg: 30.0,
            max_drift_m: 8.0,
            abort_drift_m: 16.0,
            min_battery_pct: 25.0,
            min_alt_m: 3.0,
            max_alt_m: 120.0,
        }
    }
}

/// How to fly one measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct ManoeuvreConfig {
    /// Yaw steps in a full turn (16, 4, or any N >= 2).
    pub steps: usize,
    /// Heading of the first step, degrees.
    pub first_heading_deg: f64,
    /// Stepped: how many times the turn goes round the compass. One pass
    /// stops at the headings in order (the paper's turn); P passes stop at
    /// every P-th heading on each, the next pass at the ones after them,
    /// every other pass the other way round (16 steps in 4 passes: 0, 90,
    /// 180, 270 deg clockwise, 292.5, 202.5, 112.5, 22.5 back, then 45,
    /// 135, ...). The headings are the same; what goes round with the
    /// vehicle, a force fixed in its body, then turns P times over the
    /// point, where a slow eddy of the point's own length does not
    /// (`step_heading_deg`).
    pub passes: usize,
    /// Yaw rate to ask for, deg/s.
    pub yaw_rate_dps: f64,
    /// A heading counts as stopped when it stays within this of where it
    /// was when the settle began, over the whole settle time, degrees.
    pub heading_tolerance_deg: f64,
    /// A stopped heading must be within this of the target, degrees. The
    /// autopilots hold a steady offset that grows with the wind (ArduCopter
    /// about 2.4 deg at 9 m/s, 4 deg at 12 m/s); the estimator uses the
    /// measured heading, so a steady offset costs nothing.
    pub heading_bound_deg: f64,
    /// The heading's 1-sigma to assume when the autopilot reports none
    /// (ArduPilot sends only a test ratio), degrees.
    pub heading_prior_sd_deg: f64,
    /// Wait after reaching a heading before sampling, s.
    pub settle_s: f64,
    /// Sampling time per step, s.
    pub dwell_s: f64,
    /// Give up on a heading after this, s.
    pub step_timeout_s: f64,
    /// May the daemon switch the vehicle to GUIDED / HOLD itself.
    pub take_control: bool,
    /// Put the previous mode back afterwards.
    pub restore_mode: bool,
    /// Number of motors (ESC indices 0..n are sampled).
    pub motor_count: usize,
    /// Safety limits.
    pub safety: Safety,
    /// Wait this long for a COMMAND_ACK before resending, s.
    pub ack_timeout_s: f64,
    /// Sends of one command before giving up.
    pub max_attempts: u32,
    /// Give up climbing to a profile height after this, s.
    pub climb_timeout_s: f64,
    /// ESC data older than this at the end of a dwell counts as stale, s.
    pub esc_stale_s: f64,
    /// The self-calibration pattern and its limits.
    pub pattern: PatternConfig,
    /// Stepped (the paper's) or continuous rotation.
    pub mode: TurnMode,
    /// Continuous: full turns per point.
    pub turns: usize,
    /// Continuous: reverse the direction from turn to turn, so the
    /// attitude loop's lag (the tilt trailing the heading) cancels.
    pub alternate: bool,
    /// Continuous: after `turns`, keep turning until the speed's standard
    /// error is below this, m/s (needs a precision check from the daemon).
    pub target_speed_se_mps: Option<f64>,
    /// Continuous: never more turns than this.
    pub max_turns: usize,
}

/// How the vehicle turns through a point ("steps" or "continuous" in
/// configs and results).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TurnMode {
    /// Stop at each of `steps` headings and sample (the paper's method).
    Steps,
    /// Yaw at `yaw_rate_dps` through `turns` full turns, sampling all the
    /// way; samples are binned into `steps` heading bins.
    Continuous,
}

impl TurnMode {
    /// The name in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            TurnMode::Steps => "steps",
            TurnMode::Continuous => "continuous",
        }
    }
}

impl Default for ManoeuvreConfig {
    fn default() -> Self {
        ManoeuvreConfig {
            steps: 16,
            first_heading_deg: 0.0,
            passes: 1,
            // A 16-step point in under a minute of flight (the accuracy bench).
            yaw_rate_dps: 45.0,
            heading_tolerance_deg: 2.0,
            heading_bound_deg: 15.0,
            // A calibrated compass on a multicopter: a few degrees.
            heading_prior_sd_deg: 3.0,
            // From the accuracy bench's trade-off table
            // (docs/src/validation.md, "Time per point"): against 1.0 s and
            // 1.5 s a 16-step point takes 43 s instead of 55, about as
            // accurate (0.060 m/s and 1.75 deg against 0.053 and 1.57).
            settle_s: 0.5,
            dwell_s: 1.25,
            step_timeout_s: 15.0,
            take_control: false,
            restore_mode: true,
            motor_count: 4,
            safety: Safety::default(),
            ack_timeout_s: 1.5,
            max_attempts: 3,
            climb_timeout_s: 90.0,
            esc_stale_s: 1.0,
            pattern: PatternConfig::default(),
            mode: TurnMode::Steps,
            turns: 2,
            alternate: true,
            target_speed_se_mps: None,
            max_turns: 6,
        }
    }
}
/// A manoeuvre configuration that cannot be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigProblem {
    /// Fewer than two steps make no turn.
    #[error("steps = {0} is fewer than 2")]
    TooFewSteps(usize),
    /// A continuous turn needs at least one full turn.
    #[error("turns = {0} is fewer than 1")]
    NoTurns(usize),
    /// A duration, rate or angle that must be positive and finite is not.
    #[error("{key} = {value} must be a positive number")]
    NotPositive {
        /// The key's name.
        key: &'static str,
        /// Its value.
        value: f64,
    },
    /// A wait that must be zero or more and finite is not.
    #[error("{key} = {value} must be zero or a positive number")]
    Negative {
        /// The key's name.
        key: &'static str,
        /// Its value.
        value: f64,
    },
    /// No send of a command at all.
    #[error("max_attempts = 0: a command must be sent at least once")]
    NoAttempts,
    /// Passes that do not share a stepped turn's headings out evenly, two
    /// or more to a pass.
    #[error("passes = {passes} does not divide steps = {steps} into passes of 2 headings or more")]
    Passes {
        /// The passes asked for.
        passes: usize,
        /// The turn's steps.
        steps: usize,
    },
}

impl ManoeuvreConfig {
    /// How long a point's turn takes at the least, s, from the values
    /// alone: a continuous point's turns at the yaw rate; a stepped one's
    /// settle, dwell and yaw between steps (the autopilot's own
    /// acceleration and settling add to either).
    pub fn nominal_turn_s(&self) -> f64 {
        match self.mode {
            TurnMode::Continuous => self.turns as f64 * 360.0 / self.yaw_rate_dps,
            TurnMode::Steps => {
                // A step's worth of yaw to the first heading, then each
                // step's turn to the next.
                let n = self.steps.max(1);
                let yaw_deg = 360.0 / n as f64 + (1..n).map(|k| self.step_yaw_deg(k).abs()).sum::<f64>();
                n as f64 * (self.settle_s + self.dwell_s) + yaw_deg / self.yaw_rate_dps
            }
        }
    }

    /// A stepped turn's heading at `step` (0-based, in the order flown),
    /// degrees: in `passes` passes, pass p stops at headings p, p + P, p +
    /// 2P, ... of the turn's `steps` (P the passes), every other pass in
    /// the reverse order. Over one pass a force fixed in the body turns
    /// once in the point's whole length, as a slow eddy's trend does, and
    /// the body-fixed fit of the turbulence series takes much of the one
    /// for the other (a linear trend has 61 % of its variance in one
    /// turn's first harmonic); over 4 passes the force turns four times and
    /// a trend shares 0.2 % with it, 4 % if every pass went clockwise (the
    /// turbulence bench, docs/src/validation.md). The reversed passes start
    /// one step on from where the pass before ended: a pass's last heading
    /// to the next pass's first is one step of the turn, where every pass
    /// flown the same way round would yaw a pass's step and one more (in 8
    /// passes of 16 steps, 22.5 deg against 202.5, a point's yaw 1,598 deg
    /// against 2,858). Passes that do not divide the steps fall back to
    /// one.
    pub fn step_heading_deg(&self, step: usize) -> f64 {
        let n = self.steps.max(1);
        let p = self.passes.max(1);
        let k = if n % p == 0 {
            let per = n / p;
            let (pass, at) = (step / per, step % per);
            let at = if pass % 2 == 1 { per - 1 - at } else { at };
            at * p + pass
        } else {
            step
        };
        (self.first_heading_deg + k as f64 * 360.0 / n as f64).rem_euclid(360.0)
    }

    /// The yaw from step `step - 1`'s heading to step `step`'s, degrees,
    /// clockwise positive: the short way round, clockwise where both ways
    /// are a half turn (two headings to a pass). One pass, or a pass flown
    /// clockwise, turns clockwise at every step, as the paper's turn does;
    /// a reversed pass turns back. Zero for the first step, whose yaw
    /// depends on where the vehicle points.
    pub fn step_yaw_deg(&self, step: usize) -> f64 {
        if step == 0 {
            return 0.0;
        }
        let d = (self.step_heading_deg(step) - self.step_heading_deg(step - 1)).rem_euclid(360.0);
        // Headings are sums of a step in floating point: a half turn may
        // come out a hair over 180.
        if d <= 180.0 + 1e-6 {
            d
        } else {
            d - 360.0
        }
    }

    /// Whether these values can be flown: every count and duration the
    /// state machine divides by or waits on is positive and finite.
    pub fn check(&self) -> Result<(), ConfigProblem> {
        if self.steps < 2 {
            return Err(ConfigProblem::TooFewSteps(self.steps));
        }
        if self.mode == TurnMode::Continuous && self.turns < 1 {
            return Err(ConfigProblem::NoTurns(self.turns));
        }
        if self.max_attempts == 0 {
            return Err(ConfigProblem::NoAttempts);
        }
        if self.mode == TurnMode::Steps && !passes_fit(self.passes, self.steps) {
            return Err(ConfigProblem::Passes {
                passes: self.passes,
                steps: self.steps,
            });
        }
        let positive = [
            ("yaw_rate_dps", self.yaw_rate_dps),
            ("dwell_s", self.dwell_s),
            ("step_timeout_s", self.step_timeout_s),
            ("ack_timeout_s", self.ack_timeout_s),
            ("climb_timeout_s", self.climb_timeout_s),
            ("heading_tolerance_deg", self.heading_tolerance_deg),
            ("heading_bound_deg", self.heading_bound_deg),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigProblem::NotPositive { key, value });
            }
        }
        let non_negative = [("settle_s", self.settle_s), ("esc_stale_s", self.esc_stale_s)];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigProblem::Negative { key, value });
            }
        }
        Ok(())
    }
}

/// Whether `passes` shares `steps` headings out evenly, two or more to a
/// pass (one pass always does).
pub fn passes_fit(passes: usize, steps: usize) -> bool {
    passes == 1 || (passes >= 1 && steps % passes == 0 && steps / passes >= 2)
}
