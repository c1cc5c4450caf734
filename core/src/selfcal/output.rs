//! What a self-calibration gives out. It writes the airframe file with its
//! drag and compass correction and the autopilots' own drag parameters, and
//! folds the gyros' referral into the correction's error.

use super::SelfCalibration;
use crate::airframe::DragParams;

/// A compass correction fitted to legs referred to the pattern's end
/// through the gyros carries the gyros' integration error as well, which
/// the fit's residuals do not show: its standard error gets
/// [`crate::yaw_track::REFERRAL_SD_DEG`] in quadrature.
pub fn fold_referral(cal: &mut SelfCalibration) {
    if let Some(b) = &mut cal.heading_bias_deg {
        b.se = b.se.hypot(crate::yaw_track::REFERRAL_SD_DEG);
    }
}

/// The autopilots' own drag parameters for this model, as `NAME VALUE`
/// lines a ground station loads: ballistic coefficients B = m / C_D A along
/// the body's x and y axes, and the momentum-drag coefficient mu = k / m.
pub fn autopilot_params(mass_kg: f64, drag: &DragParams) -> String {
    let (bx, by, mu) = autopilot_coefficients(mass_kg, drag);
    format!(
        "# ArduPilot (EKF3)\nEK3_DRAG_BCOEF_X {bx:.2}\nEK3_DRAG_BCOEF_Y {by:.2}\nEK3_DRAG_MCOEF {mu:.3}\n\
         # PX4 (EKF2)\nEKF2_BCOEF_X {bx:.2}\nEKF2_BCOEF_Y {by:.2}\nEKF2_MCOEF {mu:.3}\n"
    )
}

/// The autopilots' coefficients of this drag model: (B_x, B_y, mu), with
/// B = m / C_D A for flow along the body's x and y axes (kg/m^2) and
/// mu = k / m (1/s).
pub fn autopilot_coefficients(mass_kg: f64, drag: &DragParams) -> (f64, f64, f64) {
    let bx = mass_kg / drag.cd_area_at(0.0).max(1e-6);
    let by = mass_kg / drag.cd_area_at(std::f64::consts::FRAC_PI_2).max(1e-6);
    (bx, by, drag.linear_coeff / mass_kg)
}

/// The airframe file with the self-calibration in it: `[speed.drag]` as
/// `calibrate` writes it, and the compass bias as
/// `[direction] heading_correction_deg` (with its standard error as
/// `heading_correction_sd_deg`) when it was fitted.
pub fn airframe_toml(original: &str, cal: &SelfCalibration) -> Result<String, String> {
    let text = crate::calibrate::airframe_toml_with(original, &cal.drag)?;
    let Some(b) = cal.heading_bias_deg else {
        return Ok(text);
    };
    let mut doc: toml::Table = toml::from_str(&text).map_err(|e| e.to_string())?;
    let dir = doc
        .entry("direction")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    match dir {
        toml::Value::Table(t) => {
            t.insert(
                "heading_correction_deg".into(),
                toml::Value::Float((b.value * 100.0).round() / 100.0),
            );
            t.insert(
                "heading_correction_sd_deg".into(),
                toml::Value::Float((b.se * 100.0).round() / 100.0),
            );
        }
        _ => return Err("`direction` in the airframe is not a table".into()),
    }
    toml::to_string(&doc).map_err(|e| e.to_string())
}
