//! `[manoeuvre]`, `[control]` and `[safety]`: how a point is flown, whether
//! a trigger may switch the vehicle's mode, and the limits every job keeps.
//! Their defaults are the core's (`ManoeuvreConfig::default()`,
//! `Safety::default()`), read once into each table's `Default` here.

use serde::Deserialize;

use super::Check;
use crate::manoeuvre::{passes_fit, ManoeuvreConfig, Safety, TurnMode};

/// `[manoeuvre]` as written; a key left out is the core's default.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct ManoeuvreToml {
    steps: usize,
    first_heading_deg: f64,
    passes: usize,
    yaw_rate_dps: f64,
    heading_tolerance_deg: f64,
    heading_bound_deg: f64,
    heading_prior_sd_deg: f64,
    settle_s: f64,
    dwell_s: f64,
    step_timeout_s: f64,
    mode: TurnMode,
    turns: usize,
    alternate: bool,
    /// Left out: off.
    target_speed_se_mps: Option<f64>,
    /// Left out: the core's, or `turns` when that is more.
    max_turns: Option<usize>,
}

impl Default for ManoeuvreToml {
    fn default() -> Self {
        let d = ManoeuvreConfig::default();
        ManoeuvreToml {
            steps: d.steps,
            first_heading_deg: d.first_heading_deg,
            passes: d.passes,
            yaw_rate_dps: d.yaw_rate_dps,
            heading_tolerance_deg: d.heading_tolerance_deg,
            heading_bound_deg: d.heading_bound_deg,
            heading_prior_sd_deg: d.heading_prior_sd_deg,
            settle_s: d.settle_s,
            dwell_s: d.dwell_s,
            step_timeout_s: d.step_timeout_s,
            mode: d.mode,
            turns: d.turns,
            alternate: d.alternate,
            target_speed_se_mps: d.target_speed_se_mps,
            max_turns: None,
        }
    }
}

/// `[control]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct ControlToml {
    take_control: bool,
    restore_mode: bool,
    /// The operator's acceptance of `take_control` on an unsigned link.
    pub(super) allow_unsigned_take_control: bool,
}

impl Default for ControlToml {
    fn default() -> Self {
        let d = ManoeuvreConfig::default();
        ControlToml {
            take_control: d.take_control,
            restore_mode: d.restore_mode,
            allow_unsigned_take_control: false,
        }
    }
}

/// `[safety]` as written; a key left out is the core's default.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct SafetyToml {
    max_tilt_deg: f64,
    max_drift_m: f64,
    abort_drift_m: f64,
    min_battery_pct: f64,
    min_alt_m: f64,
    max_alt_m: f64,
}

impl Default for SafetyToml {
    fn default() -> Self {
        let d = Safety::default();
        SafetyToml {
            max_tilt_deg: d.max_tilt_deg,
            max_drift_m: d.max_drift_m,
            abort_drift_m: d.abort_drift_m,
            min_battery_pct: d.min_battery_pct,
            min_alt_m: d.min_alt_m,
            max_alt_m: d.max_alt_m,
        }
    }
}

/// The flight as checked: the core's config (its pattern and motor count
/// are the other tables', filled in once they are checked too), and
/// whether every safety limit was read and in range, which the checks
/// against the limits (the profile's heights) need.
pub(super) struct Flight {
    pub(super) config: ManoeuvreConfig,
    pub(super) safety_ok: bool,
}

/// `[manoeuvre]`, `[safety]` and `[control]`, each value in its range; a
/// value out of range is an error and its default stands in.
pub(super) fn check(c: &mut Check<'_>, m: &ManoeuvreToml, s: &SafetyToml, control: &ControlToml) -> Flight {
    const T: &str = "manoeuvre";
    let d = ManoeuvreConfig::default();
    let steps = match m.steps {
        n @ 2..=72 => n,
        n => {
            c.at(T, &["steps"], format!("steps = {n}: need 2 to 72"));
            d.steps
        }
    };
    let (safety, safety_ok) = safety_limits(c, s);
    let first_heading_deg = c.range(
        T,
        "first_heading_deg",
        m.first_heading_deg,
        d.first_heading_deg,
        0.0..=360.0,
    );
    // Judged against `steps` only when that is in range itself; a
    // continuous turn flies no passes.
    let passes = if m.mode == TurnMode::Steps && m.steps == steps && !passes_fit(m.passes, steps) {
        c.at(
            T,
            &["passes"],
            format!(
                "passes = {}: need a count that divides steps = {steps} into passes of 2 headings or more",
                m.passes
            ),
        );
        d.passes
    } else {
        m.passes
    };
    let yaw_rate_dps = c.range(T, "yaw_rate_dps", m.yaw_rate_dps, d.yaw_rate_dps, 1.0..=180.0);
    let heading_tolerance_deg = c.range(
        T,
        "heading_tolerance_deg",
        m.heading_tolerance_deg,
        d.heading_tolerance_deg,
        0.2..=20.0,
    );
    let heading_prior_sd_deg = c.range(
        T,
        "heading_prior_sd_deg",
        m.heading_prior_sd_deg,
        d.heading_prior_sd_deg,
        0.0..=45.0,
    );
    let heading_bound_deg = c.range(
        T,
        "heading_bound_deg",
        m.heading_bound_deg,
        d.heading_bound_deg,
        1.0..=45.0,
    );
    let settle_s = c.range(T, "settle_s", m.settle_s, d.settle_s, 0.0..=60.0);
    let dwell_s = c.range(T, "dwell_s", m.dwell_s, d.dwell_s, 0.2..=120.0);
    let step_timeout_s = c.range(
        T,
        "step_timeout_s",
        m.step_timeout_s,
        d.step_timeout_s,
        1.0..=300.0,
    );
    let mode = m.mode;
    let turns = match m.turns {
        t @ 1..=10 => t,
        t => {
            c.at(T, &["turns"], format!("turns = {t}: need 1 to 10"));
            d.turns
        }
    };
    let target_speed_se_mps = m
        .target_speed_se_mps
        .map(|v| c.range(T, "target_speed_se_mps", v, v, 0.01..=5.0));
    let max_turns = m.max_turns.unwrap_or(d.max_turns.max(m.turns));
    // Judged against `turns` only when that is in range itself.
    let max_turns = if m.turns == turns && (!(1..=20).contains(&max_turns) || max_turns < turns) {
        c.at(
            T,
            &["max_turns"],
            format!("max_turns = {max_turns}: need turns..20"),
        );
        d.max_turns.max(turns)
    } else {
        max_turns
    };
    let config = ManoeuvreConfig {
        steps,
        first_heading_deg,
        passes,
        yaw_rate_dps,
        heading_tolerance_deg,
        heading_prior_sd_deg,
        heading_bound_deg,
        settle_s,
        dwell_s,
        step_timeout_s,
        take_control: control.take_control,
        restore_mode: control.restore_mode,
        safety,
        mode,
        turns,
        alternate: m.alternate,
        target_speed_se_mps,
        max_turns,
        ..d
    };
    Flight { config, safety_ok }
}

/// `[safety]`'s limits, each in its range, then against each other (only
/// when each was read and in range); and whether other tables can be
/// judged against them: every limit read and in range, the lowest height
/// below the highest.
fn safety_limits(c: &mut Check<'_>, s: &SafetyToml) -> (Safety, bool) {
    const T: &str = "safety";
    let d = Safety::default();
    let before = c.count();
    let safety = Safety {
        max_tilt_deg: c.range(T, "max_tilt_deg", s.max_tilt_deg, d.max_tilt_deg, 5.0..=45.0),
        max_drift_m: c.range(T, "max_drift_m", s.max_drift_m, d.max_drift_m, 0.5..=100.0),
        abort_drift_m: c.range(T, "abort_drift_m", s.abort_drift_m, d.abort_drift_m, 0.5..=200.0),
        min_battery_pct: c.range(
            T,
            "min_battery_pct",
            s.min_battery_pct,
            d.min_battery_pct,
            0.0..=100.0,
        ),
        min_alt_m: c.range(T, "min_alt_m", s.min_alt_m, d.min_alt_m, 0.0..=10_000.0),
        max_alt_m: c.range(T, "max_alt_m", s.max_alt_m, d.max_alt_m, 1.0..=10_000.0),
    };
    let mut ok = c.read(&[T]) && c.count() == before;
    if ok && safety.abort_drift_m < safety.max_drift_m {
        c.at(
            T,
            &["abort_drift_m", "max_drift_m"],
            format!(
                "abort_drift_m = {} must not be below max_drift_m = {}",
                safety.abort_drift_m, safety.max_drift_m
            ),
        );
    }
    if ok && safety.min_alt_m >= safety.max_alt_m {
        // The key that is there (a default min_alt_m has no line).
        c.at(
            T,
            &["min_alt_m", "max_alt_m"],
            format!(
                "min_alt_m = {} must be below max_alt_m = {}",
                safety.min_alt_m, safety.max_alt_m
            ),
        );
        ok = false;
    }
    (safety, ok)
}

/// `[control] take_control` on an unsigned link needs the operator's
/// `allow_unsigned_take_control` (judged when `[link]` was read).
pub(super) fn check_signed_control(c: &mut Check<'_>, control: &ControlToml, signed: bool) {
    if control.take_control && c.read(&["link"]) && !signed && !control.allow_unsigned_take_control {
        c.at(
            "control",
            &["take_control"],
            "take_control = true on an unsigned link lets anyone who can send to it switch the \
             vehicle's mode: set [link] signing_key_file, or accept that with [control] \
             allow_unsigned_take_control = true",
        );
    }
}
