//! The power signal a point uses. It is the airframe's when that carries
//! information (present, different between motors, changing over the turn),
//! else the next that does, else none: the tilt alone.

use crate::airframe::{Airframe, PowerSource};
use crate::samples::StepSample;
use crate::steps::CollectedStep;

const FALLBACK_ORDER: [PowerSource; 3] = [PowerSource::EscPower, PowerSource::EscRpm, PowerSource::ServoPwm];

fn values(step: &CollectedStep, s: PowerSource) -> &[f64] {
    match s {
        PowerSource::EscPower => &step.esc_power_w,
        PowerSource::EscRpm => &step.esc_rpm,
        PowerSource::ServoPwm => &step.servo_pwm,
    }
}

/// Does a signal carry information? It must be present on at least half
/// the steps, differ between motors, and change from step to step: ESC
/// current that is constant or identical across motors (ArduPilot's own
/// simulator fakes it so) does not.
pub fn informative(steps: &[CollectedStep], motors: usize, s: PowerSource) -> Result<(), String> {
    let rows: Vec<&[f64]> = steps
        .iter()
        .map(|st| values(st, s))
        .filter(|v| v.len() == motors && v.iter().all(|x| x.is_finite()))
        .collect();
    if rows.len() * 2 < steps.len() || rows.is_empty() {
        return Err(format!(
            "{} missing on {} of {} steps",
            s.as_str(),
            steps.len() - rows.len(),
            steps.len()
        ));
    }
    let differs = rows
        .iter()
        .filter(|r| {
            let max = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let min = r.iter().copied().fold(f64::INFINITY, f64::min);
            let mean = r.iter().sum::<f64>() / r.len() as f64;
            max - min > 1e-4 * mean.abs().max(1e-9)
        })
        .count();
    if differs * 2 < rows.len() {
        return Err(format!("{} identical across motors", s.as_str()));
    }
    let first = rows[0];
    if rows.iter().all(|r| r == &first) {
        return Err(format!("{} constant over the turn", s.as_str()));
    }
    Ok(())
}

/// Pick the power signal: the airframe's, else the next informative one in
/// the order esc_power, esc_rpm, servo_pwm; None means tilt only.
pub fn choose_power(airframe: &Airframe, steps: &[CollectedStep]) -> (Option<PowerSource>, Option<String>) {
    let start = FALLBACK_ORDER
        .iter()
        .position(|s| *s == airframe.power_source)
        .unwrap_or(0);
    let mut reasons = Vec::new();
    for s in &FALLBACK_ORDER[start..] {
        match informative(steps, airframe.motors.len(), *s) {
            Ok(()) => {
                let why = (!reasons.is_empty()).then(|| reasons.join("; "));
                return (Some(*s), why);
            }
            Err(e) => reasons.push(e),
        }
    }
    (None, Some(reasons.join("; ")))
}

/// The step samples with the chosen power signal filled in.
pub fn samples_with_power(
    steps: &[CollectedStep],
    source: Option<PowerSource>,
    motors: usize,
) -> Vec<StepSample> {
    steps
        .iter()
        .map(|st| {
            let mut s = st.sample.clone();
            s.power = match source {
                Some(src) => values(st, src).to_vec(),
                None => vec![f64::NAN; motors],
            };
            s
        })
        .collect()
}
