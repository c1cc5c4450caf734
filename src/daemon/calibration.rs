//! Self-calibration in the core: a flown pattern is fitted at the next tick,
//! the calibrated airframe is adopted for later points when configured, and
//! the shell writes the fit's files beside the results.

use crate::config::DaemonConfig;
use crate::manoeuvre::Severity;
use crate::point;
use crate::results::utc_now;

use super::{CalibrationOutcome, Core};

/// The speed's standard error the estimator gives a continuous turn's bins
/// as they stand: what `[manoeuvre] target_speed_se_mps` is judged by.
pub(super) fn precision_check(
    airframe: &crate::airframe::Airframe,
    heading_sd_deg: f64,
) -> crate::manoeuvre::PrecisionCheck {
    let af = airframe.clone();
    crate::manoeuvre::PrecisionCheck(Box::new(move |steps| {
        point::speed_se_of_steps(&af, steps, heading_sd_deg)
    }))
}

impl Core {
    /// A self-calibration pattern waits for its fit (at the next tick).
    pub fn fits_pending(&self) -> bool {
        !self.fits.is_empty()
    }

    /// Fit the patterns flown (see `drain`), then say the job finished if
    /// it did meanwhile.
    pub(super) fn run_fits(&mut self) {
        while let Some(p) = self.fits.pop_front() {
            self.fit_pattern(p);
        }
        if std::mem::take(&mut self.finish_after_fits) {
            self.finished = true;
            self.point_mark = None;
        }
        self.drain();
    }

    /// Fit the airframe to a flown pattern and say what came out.
    fn fit_pattern(&mut self, p: crate::pattern::PatternData) {
        use crate::manoeuvre::Status;
        use crate::selfcal::{airframe_toml, fold_referral, select, SelfCalSpec};
        let mut selection = Vec::new();
        let fit = match &p.status {
            Status::Aborted(why) => Err(format!("pattern aborted: {why}")),
            Status::Ok => select(&self.cfg.airframe, &p.segments, &SelfCalSpec::default())
                .map(|(mut cal, sel)| {
                    selection =
                        crate::calibrate::selection_table(&sel.rows(), sel.chosen, &sel.reason, "leg");
                    for line in &selection {
                        tracing::info!("self-calibration model: {line}");
                    }
                    // The legs came referred to the end through the gyros.
                    if p.heading_anchor.is_some() {
                        fold_referral(&mut cal);
                    }
                    cal
                })
                .map_err(|e| e.to_string()),
        };
        let toml = match &fit {
            Ok(cal) => {
                let text = format!(
                    "windhover: self-cal wind {:.1} m/s from {:.0}, CdA {:.3}",
                    cal.wind_speed_mps, cal.wind_from_deg, cal.cd_area.value
                );
                self.status(Severity::Info, &text);
                match airframe_toml(&self.cfg.airframe_source, cal) {
                    Ok(t) => {
                        if self.cfg.calibration_apply {
                            let anchor = p.heading_anchor.filter(|_| self.cfg.calibration_follow_gyro);
                            self.adopt_airframe(&t, anchor);
                        }
                        Some(t)
                    }
                    Err(e) => {
                        tracing::error!("writing the calibrated airframe: {e}");
                        None
                    }
                }
            }
            Err(why) => {
                self.status(Severity::Warning, "windhover: self-cal: no fit (see log)");
                tracing::warn!("self-calibration: {why}");
                None
            }
        };
        self.calibrations.push_back(CalibrationOutcome {
            pattern: p,
            fit,
            selection,
            airframe_toml: toml,
            samples_file: None,
            airframe_file: None,
            params_file: None,
        });
    }

    /// Points measured after a self-calibration in the same run use its
    /// airframe: the drag it found and its compass correction.
    fn adopt_airframe(&mut self, text: &str, anchor: Option<crate::yaw_track::YawDrift>) {
        match crate::airframe::Airframe::from_str(std::path::Path::new("self-calibrated airframe"), text) {
            Ok(af) => {
                // The correction holds for the heading as it was at the
                // pattern's end; later points follow it through the gyros.
                self.manoeuvre
                    .set_heading_anchor(anchor.filter(|_| af.heading_correction_deg != 0.0));
                tracing::info!(
                    "later points use the self-calibrated airframe (heading correction {:+.2} +- {:.2} deg)",
                    af.heading_correction_deg,
                    af.heading_correction_sd_deg
                );
                if self.cfg.manoeuvre.target_speed_se_mps.is_some() {
                    self.manoeuvre
                        .set_precision_check(precision_check(&af, self.cfg.manoeuvre.heading_prior_sd_deg));
                }
                self.manoeuvre.set_hover_drag(crate::pattern::HoverDrag::of(&af));
                self.cfg.airframe = af;
                self.cfg.airframe_source = text.to_string();
                self.status(Severity::Info, "windhover: later points use the self-cal");
            }
            Err(e) => {
                tracing::error!("the self-calibrated airframe does not load, points keep the old one: {e}")
            }
        }
    }
}

/// Write a self-calibration's files: the segments beside the results
/// (always, so the fit can be redone offline, aborted or not), and when the
/// fit succeeded the airframe (`[calibration] output`, else beside the
/// results) and the autopilots' parameters beside it (`.parm`). A write
/// that fails is logged with what it would have written: nothing is lost.
pub(super) fn write_calibration(cfg: &DaemonConfig, results: &std::path::Path, c: &mut CalibrationOutcome) {
    let dir = results
        .parent()
        .map_or_else(|| std::path::PathBuf::from("."), std::path::Path::to_path_buf);
    let stamp = utc_now().replace(':', "").replace('.', "_");
    let write = |path: &std::path::Path, text: &str| -> bool {
        let r = path
            .parent()
            .map_or(Ok(()), std::fs::create_dir_all)
            .and_then(|()| std::fs::write(path, text));
        match r {
            Ok(()) => {
                tracing::info!("wrote {}", path.display());
                true
            }
            Err(e) => {
                tracing::error!("could not write {} ({e}); it was:\n{text}", path.display());
                false
            }
        }
    };
    if !c.pattern.segments.is_empty() {
        let p = dir.join(format!("selfcal-{stamp}.csv"));
        if write(&p, &crate::samples::to_csv(&c.pattern.segments)) {
            c.samples_file = Some(p);
        }
    }
    let (Some(text), Ok(cal)) = (&c.airframe_toml, &c.fit) else {
        return;
    };
    let path = cfg
        .calibration_output
        .clone()
        .unwrap_or_else(|| dir.join(format!("airframe-selfcal-{stamp}.toml")));
    let body = format!(
        "# self-calibrated in flight by windhover from {} legs; wind {}\n{text}",
        cal.segments,
        crate::logging::wind(Some(cal.wind_speed_mps), Some(cal.wind_from_deg), None, None)
    );
    if write(&path, &body) {
        c.airframe_file = Some(path.clone());
    }
    let parm = path.with_extension("parm");
    if write(
        &parm,
        &crate::selfcal::autopilot_params(cfg.airframe.mass_kg, &cal.drag),
    ) {
        c.params_file = Some(parm);
    }
}
