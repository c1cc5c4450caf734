//! A selection as a person reads it. One line per candidate model with its
//! errors, the chosen one marked, then why; `calibrate` and the
//! self-calibration print the same table.

use super::Selection;

/// One candidate's line in a selection table: what `calibrate` and the
/// self-calibration both print.
#[derive(Debug, Clone)]
pub struct Row {
    /// The model.
    pub label: String,
    /// Parameters it fits.
    pub parameters: usize,
    /// Speed RMS error on the data it was fitted to, m/s.
    pub fit_rms_mps: f64,
    /// Leave-one-out speed RMS error and its standard error, m/s.
    pub cv: Option<(f64, f64)>,
    /// Each left-out turn's (or leg's) speed error, m/s, in one order for
    /// every candidate: what two candidates are compared by, pairwise.
    pub cv_errors: Vec<f64>,
    /// The same of the turns left out flown as 4-step turns, m/s.
    pub cv4: Option<(f64, f64)>,
    /// Why it could not be fitted.
    pub error: Option<String>,
}

/// A selection as lines of text: the candidates with their errors, the
/// one chosen marked, then why. `left_out` names what cross-validation
/// leaves out ("turn", "leg").
pub fn selection_table(rows: &[Row], chosen: usize, reason: &str, left_out: &str) -> Vec<String> {
    let mut out = vec![format!(
        "{:<46} {:>6} {:>8} {:>20} {:>22}",
        "candidate model",
        "params",
        "fit m/s",
        format!("leave-one-{left_out}-out"),
        "as 4-step turns"
    )];
    for (i, r) in rows.iter().enumerate() {
        let mark = if i == chosen { "  <- chosen" } else { "" };
        out.push(match &r.error {
            Some(e) => format!("{:<46} {:>6} not fitted: {e}", r.label, r.parameters),
            None => format!(
                "{:<46} {:>6} {:>8.3} {:>20} {:>22}{mark}",
                r.label,
                r.parameters,
                r.fit_rms_mps,
                r.cv.map_or("-".to_string(), |(v, se)| format!("{v:.3} +- {se:.3} m/s")),
                r.cv4
                    .map_or("-".to_string(), |(v, se)| format!("{v:.3} +- {se:.3} m/s"))
            ),
        });
    }
    if let Some(r) = rows.get(chosen) {
        out.push(format!("chosen: {}: {reason}", r.label));
    }
    out
}

impl Selection {
    /// The table's rows.
    pub fn rows(&self) -> Vec<Row> {
        self.scores
            .iter()
            .map(|s| Row {
                label: s.spec.label(),
                parameters: s.spec.parameters(),
                fit_rms_mps: s.fit_rms_mps,
                cv: s.cv,
                cv_errors: s.cv_errors.clone(),
                cv4: s.cv4,
                error: s.error.clone(),
            })
            .collect()
    }
}
