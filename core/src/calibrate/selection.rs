//! Choosing the drag's form by the turns. Every candidate is fitted and
//! left out turn by turn, and the simplest within one standard error of the
//! best is kept; the 4th harmonic is then judged on the form chosen.

use super::calibration::{
    calibrate_spec, default_orders, leave_one_out, residual, speed_rms, speed_spread, sub_turn_errors,
    too_few, MIN_DISTINCT_SPEEDS_MPS,
};
use super::fit::{fit_spec, steepest_lean_deg};
use super::{CalibrateError, Calibration, FitSpec, RefTurn, Residual, TiltTerm};
use crate::airframe::{Airframe, CROSS_FLOW_TILT_COEFF};

/// How a model was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    /// Leave-one-turn-out cross-validation of the speed, the simplest
    /// model within one standard error of the best.
    CrossValidation,
    /// The turns are too few to judge any term beyond what they determine
    /// ([`too_few`]): that alone is fitted.
    WhatTheTurnsDetermine,
    /// Forced by the command line.
    Forced,
}

/// One candidate model and how it fares.
#[derive(Debug, Clone)]
pub struct Score {
    /// The model.
    pub spec: FitSpec,
    /// Speed RMS error of the turns under the fit from all of them, m/s.
    pub fit_rms_mps: f64,
    /// Leave-one-turn-out speed RMS error, m/s, and its standard error.
    pub cv: Option<(f64, f64)>,
    /// The same of the turns left out flown as 4-step turns
    /// (`sub_turn_errors`): what the harmonics are judged by.
    pub cv4: Option<(f64, f64)>,
    /// Leave-one-turn-out direction RMS error, degrees.
    pub cv_dir_deg: Option<f64>,
    /// Each turn's speed error when left out, m/s, in the turns' order.
    pub cv_errors: Vec<f64>,
    /// Why the model could not be fitted (or cross-validated).
    pub error: Option<String>,
}

/// The candidates, how they fared, and the one chosen.
#[derive(Debug, Clone)]
pub struct Selection {
    /// Every candidate, simplest first.
    pub scores: Vec<Score>,
    /// Index of the chosen one.
    pub chosen: usize,
    /// How it was chosen.
    pub criterion: Criterion,
    /// Why, in words.
    pub reason: String,
    /// Why the turns are too few to judge the richer terms, if they are.
    pub too_few: Option<String>,
}

/// A candidate as the one-standard-error rule ranks it.
#[derive(Debug, Clone)]
pub struct Ranked {
    /// Its index among the candidates (listed simplest, then plainest, first).
    pub index: usize,
    /// Its score (a leave-one-out RMS error).
    pub value: f64,
    /// The score's standard error.
    pub se: f64,
    /// Parameters it fits.
    pub parameters: usize,
    /// Its RMS error on the data it was fitted to, for choosing between
    /// candidates with as many parameters (as free as each other, the
    /// better fit is not the more overfitted).
    pub fit: f64,
    /// Its error on each thing left out, in one order for every candidate
    /// (empty where not kept): two candidates are compared turn by turn.
    pub errors: Vec<f64>,
}

/// How much `c` gains on `base` turn by turn, and the standard error of
/// that gain: the mean over the left-out turns of base's squared error
/// less c's. None unless both have the same turns, two or more. Paired,
/// the noise of the turns themselves (a gusty turn is hard for every
/// model) cancels, and what remains is whether one form reads the turns
/// better than the other by more than chance.
fn paired_gain(c: &Ranked, base: &Ranked) -> Option<(f64, f64)> {
    if c.errors.len() != base.errors.len() || c.errors.len() < 2 {
        return None;
    }
    let d: Vec<f64> = base
        .errors
        .iter()
        .zip(&c.errors)
        .map(|(b, e)| b * b - e * e)
        .filter(|x| x.is_finite())
        .collect();
    if d.len() < 2 {
        return None;
    }
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    Some((mean, (var / n).sqrt()))
}

/// The one-standard-error rule: of `scored`, those whose value is within
/// one standard error of the smallest; of them the ones with the fewest
/// parameters; of those the first listed (the plainer: the tilt term at 0
/// before -1) unless a later one is better on the data it was fitted to
/// and, turn by turn, on what was left out by more than one standard
/// error of that gain (`paired_gain`). So a richer model must earn its
/// terms by more than the noise of the score that ranks it, and a form as
/// rich as the plainer must read the left-out turns better by more than
/// chance: on ArduCopter SITL, five turns read 0.056 m/s left out with the
/// cross-flow term and 0.057 without, and the term, extrapolated to
/// stronger winds, read them 0.75 m/s off.
/// (chosen, best) indices.
pub fn one_se_rule(scored: &[Ranked]) -> Option<(usize, usize)> {
    let finite = || scored.iter().filter(|s| s.value.is_finite());
    let best = finite().min_by(|a, b| a.value.total_cmp(&b.value))?;
    let bar = best.value + if best.se.is_finite() { best.se } else { 0.0 };
    let fewest = finite().filter(|s| s.value <= bar).map(|s| s.parameters).min()?;
    let fit = |s: &Ranked| if s.fit.is_finite() { s.fit } else { f64::INFINITY };
    let mut tied = finite().filter(|s| s.value <= bar && s.parameters == fewest);
    let mut chosen = tied.next()?;
    for c in tied {
        // Past the plainer only when better both on the data it was fitted
        // to and on what was left out.
        let better_left_out = match paired_gain(c, chosen) {
            Some((gain, se)) => gain > se,
            None => c.value < chosen.value,
        };
        if fit(c) < fit(chosen) && better_left_out {
            chosen = c;
        }
    }
    Some((chosen.index, best.index))
}

/// RMS of `e` and its standard error (from the scatter of the squares).
pub fn rms_and_se(e: &[f64]) -> Option<(f64, f64)> {
    let e: Vec<f64> = e.iter().copied().filter(|x| x.is_finite()).collect();
    if e.is_empty() {
        return None;
    }
    let n = e.len() as f64;
    let sq: Vec<f64> = e.iter().map(|x| x * x).collect();
    let mse = sq.iter().sum::<f64>() / n;
    let sd_sq = if e.len() > 1 {
        (sq.iter().map(|s| (s - mse).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    let rms = mse.sqrt();
    Some((rms, sd_sq / n.sqrt() / (2.0 * rms.max(1e-9))))
}

/// The harmonics a selection can add to the chosen form: the 4th order
/// (a quad's arms and a box-shaped body), where every turn has more than 8
/// steps to tell it from the mean and 4-step sub-turns to judge it by.
/// Only an order the step count divides moves a turn's mean
/// (`DragParams::cd_area_for_turn`), so for the 16 and 5 steps points
/// are flown with the others are not applied, and a 4-step point applies
/// this one.
fn judged_orders(af: &Airframe, turns: &[RefTurn]) -> Option<Vec<u32>> {
    let sub_turns = turns.iter().all(|t| t.steps.len() >= 8 && t.steps.len() % 4 == 0);
    (sub_turns && default_orders(af, turns).contains(&4)).then(|| vec![4])
}

/// The nested family of drag forms, simplest first: quadratic, plus
/// linear, plus the cross-flow tilt term held at -1, plus the tilt term
/// fitted (the 4th harmonic is judged after, on the form chosen: see
/// [`select`]). With turns too few to judge ([`too_few`]) only what they
/// determine: the quadratic-plus-linear drag where two winds differ
/// ([`MIN_DISTINCT_SPEEDS_MPS`]), else the force in that one wind split
/// evenly between the two terms; and no harmonics, which only held-out
/// turns can judge (on the recorded ArduPilot SITL turns the harmonics an
/// information criterion over the steps chose made two-turn calibrations
/// worse: 0.21 against 0.17-0.19 m/s).
pub fn candidates(turns: &[RefTurn]) -> Vec<FitSpec> {
    let plain = TiltTerm::Held(0.0);
    if too_few(turns).is_some() {
        let linear = speed_spread(turns) >= MIN_DISTINCT_SPEEDS_MPS;
        let mut one = FitSpec::new(Vec::new(), plain).with_linear(linear);
        one.even_split = !linear;
        return vec![one];
    }
    [
        (false, plain),
        (true, plain),
        (true, TiltTerm::Held(CROSS_FLOW_TILT_COEFF)),
        (true, TiltTerm::Fitted),
    ]
    .into_iter()
    .map(|(linear, tilt)| FitSpec::new(Vec::new(), tilt).with_linear(linear))
    .collect()
}

/// Fit every candidate, choose by the data, calibrate with the chosen one.
pub fn select(af: &Airframe, turns: &[RefTurn]) -> Result<(Calibration, Selection), CalibrateError> {
    let few = too_few(turns);
    let mut first_error = None;
    let mut scores: Vec<Score> = candidates(turns)
        .into_iter()
        .map(|spec| score(af, turns, spec, few.is_none(), &mut first_error))
        .collect();
    let ranked = |scores: &[Score], by: fn(&Score) -> Option<(f64, f64)>| -> Vec<Ranked> {
        scores
            .iter()
            .enumerate()
            .filter(|(_, s)| s.error.is_none())
            .filter_map(|(i, s)| {
                by(s).map(|(value, se)| Ranked {
                    index: i,
                    value,
                    se,
                    parameters: s.spec.parameters(),
                    fit: s.fit_rms_mps,
                    errors: s.cv_errors.clone(),
                })
            })
            .collect()
    };
    let (criterion, stage1) = if few.is_none() {
        (Criterion::CrossValidation, ranked(&scores, |s| s.cv))
    } else {
        (
            Criterion::WhatTheTurnsDetermine,
            ranked(&scores, |s| Some((s.fit_rms_mps, 0.0))),
        )
    };
    let Some((mut chosen, best)) = one_se_rule(&stage1) else {
        return Err(
            first_error.unwrap_or_else(|| CalibrateError::Degenerate("no candidate model fits".into()))
        );
    };
    let mut reason = match criterion {
        Criterion::CrossValidation if chosen == best => {
            "the smallest leave-one-turn-out speed error, and no simpler form within its standard error"
                .to_string()
        }
        Criterion::CrossValidation => {
            let (v, se) = scores[best].cv.unwrap_or((f64::NAN, f64::NAN));
            format!(
                "the simplest form within one standard error of the best ({}: {v:.3} +- {se:.3} m/s leave-one-turn-out)",
                scores[best].spec.label()
            )
        }
        _ => "the only model these turns determine".into(),
    };
    // The 4th harmonic, on the form chosen, judged by the turns left out
    // flown as 4-step turns: the only points it changes.
    if let (None, Some(orders)) = (&few, judged_orders(af, turns)) {
        let base = scores[chosen].spec.clone();
        let plain4 = sub_turn_errors(af, turns, &base).and_then(|e| rms_and_se(&e));
        scores[chosen].cv4 = plain4;
        let with = FitSpec { orders, ..base };
        let mut s = score(af, turns, with, true, &mut first_error);
        s.cv4 = sub_turn_errors(af, turns, &s.spec).and_then(|e| rms_and_se(&e));
        if let (Some((p, _)), Some((h, hse)), None) = (plain4, s.cv4, &s.error) {
            // The simpler (no harmonic) unless the harmonic beats it by
            // more than its own standard error.
            if h + hse < p {
                reason.push_str(&format!(
                    "; the 4th harmonic, for 4-step points: {h:.3} +- {hse:.3} m/s against {p:.3} without"
                ));
                scores.push(s);
                chosen = scores.len() - 1;
            } else {
                reason.push_str(&format!(
                    "; no harmonic: for 4-step points {h:.3} +- {hse:.3} m/s with the 4th, {p:.3} without"
                ));
                scores.push(s);
            }
        } else {
            scores.push(s);
        }
    }
    if scores[chosen].spec.tilt != TiltTerm::Held(0.0) {
        // The tilt term is judged only over the leans the turns flew;
        // beyond the steepest it is held (`DragParams::tilt_factor`).
        let refs: Vec<&RefTurn> = turns.iter().collect();
        let top = turns.iter().map(|t| t.speed_mps).fold(0.0, f64::max);
        if let Some(lean) = steepest_lean_deg(&refs) {
            reason.push_str(&format!(
                "; its tilt term is judged up to a lean of {lean:.1} deg (the fastest turn {top:.1} m/s) and held \
                 beyond: a turn in the strongest wind you will measure lets it be judged there"
            ));
        }
    }
    let calibration = calibrate_spec(af, turns, &scores[chosen].spec)?;
    Ok((
        calibration,
        Selection {
            scores,
            chosen,
            criterion,
            reason,
            too_few: few,
        },
    ))
}

/// One candidate fitted to all the turns and, with `cross_validate`,
/// left out turn by turn.
fn score(
    af: &Airframe,
    turns: &[RefTurn],
    spec: FitSpec,
    cross_validate: bool,
    first_error: &mut Option<CalibrateError>,
) -> Score {
    let refs: Vec<&RefTurn> = turns.iter().collect();
    let mut score = Score {
        spec,
        fit_rms_mps: f64::NAN,
        cv: None,
        cv4: None,
        cv_dir_deg: None,
        cv_errors: Vec::new(),
        error: None,
    };
    match fit_spec(af, &refs, &score.spec) {
        Err(e) => {
            score.error = Some(e.to_string());
            first_error.get_or_insert(e);
        }
        Ok(f) => {
            let residuals: Vec<Residual> = turns.iter().map(|t| residual(af, &f, t)).collect();
            score.fit_rms_mps = speed_rms(&residuals);
            if cross_validate {
                let loo = leave_one_out(af, turns, &score.spec);
                if loo.len() == turns.len() {
                    let e: Vec<f64> = loo.iter().map(|r| r.speed_mps - r.ref_speed_mps).collect();
                    score.cv = rms_and_se(&e);
                    score.cv_errors = e;
                    let d: Vec<f64> = loo.iter().map(|r| r.from_error_deg).collect();
                    score.cv_dir_deg = rms_and_se(&d).map(|x| x.0);
                    if score.cv.is_none() {
                        score.error = Some("no turn could be estimated when left out".into());
                    }
                } else {
                    score.error = Some(format!(
                        "{} of {} turns could not be fitted without them",
                        turns.len() - loo.len(),
                        turns.len()
                    ));
                }
            }
        }
    }
    score
}
