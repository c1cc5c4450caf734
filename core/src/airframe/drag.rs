//! The drag model an airframe carries: the mean drag area, the linear term,
//! the tilt term and the heading harmonics. It says what drag area a step,
//! or a turn of so many steps, reads.

use serde::{Deserialize, Serialize};

/// A heading-dependent term of the drag area: relative amplitude of
/// cos(order*psi) and sin(order*psi), psi = where the air comes from,
/// clockwise from the nose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    /// 1, 2, 3, ...
    pub order: u32,
    /// Relative amplitude of cos(order * psi).
    #[serde(default)]
    pub cos: f64,
    /// Relative amplitude of sin(order * psi).
    #[serde(default)]
    pub sin: f64,
}

/// Calibrated drag: F = 1/2 rho CdA(psi) V^2 + k V.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DragParams {
    /// Mean drag area C_D A, m^2.
    pub cd_area_m2: f64,
    /// Linear (rotor momentum) drag, N per m/s.
    pub linear_coeff: f64,
    /// Tilt term gamma: the drag area is C_D A (1 + gamma tan^2 alpha) at
    /// tilt alpha (0 = the quadratic-plus-linear model). A real body's
    /// projected area changes with the tilt the wind causes (its front
    /// turns away from the flow, its top into it), so the force is not
    /// quadratic in speed; the tilt is measured at every step, so this
    /// costs one coefficient. `windhover calibrate --tilt-term` fits it.
    pub tilt_coeff: f64,
    /// The steepest lean the tilt term was calibrated on, degrees: beyond
    /// it the term's factor is held at its value there
    /// ([`DragParams::tilt_factor`]). None: no limit.
    pub tilt_judged_deg: Option<f64>,
    /// How far the calibrated model is off for one turn, m/s (1 sd), as
    /// `windhover calibrate` writes it: its leave-one-out speed error beyond
    /// the turns' scatter, or from too few turns that scatter carried
    /// through the fit (`calibrate::propagated_sd`); the self-calibration's
    /// fit uncertainty at 10 m/s. Added
    /// in quadrature to the turn's own scatter in `speed_se_mps`, so the
    /// reported uncertainty includes the model's error, not only noise.
    pub model_sd_mps: f64,
    /// Heading-dependent terms of CdA, relative to `cd_area_m2`.
    pub harmonics: Vec<Harmonic>,
    /// The drag's side force, across the flow (positive clockwise of
    /// where the air comes from, seen from above), as harmonics of the
    /// flow angle relative to `cd_area_m2`: a body whose drag differs
    /// along its axes, or slender arms that feel only the flow across
    /// them, push the air's force off the flow's direction. The mean wind
    /// does not need it (over a turn the lean averages out); the wind's
    /// time series does, or the lean goes round with the heading as a
    /// variance. Empty: the force lies along the flow.
    pub side_harmonics: Vec<Harmonic>,
}

/// The tilt term both calibrations hold unless told otherwise:
/// C_D A (1 - tan^2 alpha), nearly C_D A cos^2 alpha.
///
/// Why a fixed value: a body leaning by alpha into a horizontal flow meets
/// it on its upright faces at V cos alpha, and by the cross-flow principle
/// (Hoerner, *Fluid-Dynamic Drag*, 1965, ch. 3) their pressure force goes
/// with the square of that normal component and acts along their normal,
/// so its horizontal part is C_D A cos^3 alpha (1 - 1.5 tan^2 alpha for
/// small tilts), while the top faces turned into the flow add some back
/// (a sin^3 alpha term). Gamma lies between -1.5 and 0 on that argument;
/// -1 was chosen where the simulator's four airframes' hover curves
/// (each m g tan alpha against the air speed, 1 to 15 m/s) fitted best,
/// -0.84 to -1.41, so that figure is not an independent test of it.
/// Held, not fitted: a pattern in light wind leans too little to fit
/// it, and fitted on anemometer turns (`TiltTerm::Fitted`) each step's
/// noisy tilt dilutes it towards zero (the accuracy bench: -0.1 to -0.4).
pub const CROSS_FLOW_TILT_COEFF: f64 = -1.0;

/// The tilt terms an airframe may carry: beyond them the drag area could
/// turn negative within the tilts a multicopter flies.
pub const TILT_COEFF_RANGE: std::ops::RangeInclusive<f64> = -1.4..=3.0;

/// The tilt term's factor 1 + gamma tan^2(alpha) on the drag area,
/// floored at 0.2 for tilts beyond any a calibration saw.
pub fn tilt_factor(gamma: f64, tan_alpha: f64) -> f64 {
    (1.0 + gamma * tan_alpha * tan_alpha).max(0.2)
}

impl DragParams {
    /// The tilt term's factor on the drag area at tilt tan(alpha), the
    /// tilt taken no steeper than the calibration's steepest
    /// (`tilt_judged_deg`). A tilt term is judged only over the leans its
    /// turns flew, and 1 + gamma tan^2 alpha bends fastest beyond them:
    /// on ArduCopter SITL, calibrated with the cross-flow term on winds up
    /// to 7-8.5 m/s and extrapolated, 10-12 m/s winds read 0.6-0.75 m/s
    /// RMS off. Held, a drag that truly has the term reads a wind beyond
    /// the calibration a little low instead (0.2 m/s at 12 m/s from turns
    /// up to 10 m/s: `calibrate`'s tests).
    pub fn tilt_factor(&self, tan_alpha: f64) -> f64 {
        let tan_alpha = match self.tilt_judged_deg {
            Some(deg) => tan_alpha.min(deg.to_radians().tan()),
            None => tan_alpha,
        };
        tilt_factor(self.tilt_coeff, tan_alpha)
    }

    /// CdA for air arriving from `psi_rad` clockwise from the nose.
    /// The drag area a turn of `steps` headings, evenly spread, reads at
    /// flow angle `psi_rad`: the harmonics whose order the step count
    /// divides (a quad's 4th in a 4-step turn), which land at one phase on
    /// every step and so move the turn's mean, and none of the others,
    /// which the turn's headings average out. Applying those step by step
    /// adds only their misfit: on ArduCopter SITL's recorded turns,
    /// calibrated with orders 1, 2 and 4, 16-step turns read 0.12-0.14 m/s
    /// RMS with every harmonic applied and 0.08-0.10 with only the aliased
    /// ones (none at 16 steps), while 4-step turns read 0.12-0.14 with the
    /// 4th applied against 0.27-0.29 without it.
    pub fn cd_area_for_turn(&self, psi_rad: f64, steps: usize) -> f64 {
        let aliased = DragParams {
            harmonics: self
                .harmonics
                .iter()
                .filter(|h| steps > 0 && h.order as usize % steps == 0)
                .cloned()
                .collect(),
            ..self.clone()
        };
        aliased.cd_area_at(psi_rad)
    }

    /// The drag area at flow angle `psi_rad` with every harmonic.
    pub fn cd_area_at(&self, psi_rad: f64) -> f64 {
        // Harmonics are validated to sum below 1 in magnitude; the floor
        // only guards a sample far outside calibration.
        self.cd_area_m2 * (1.0 + harmonic_sum(&self.harmonics, psi_rad)).max(0.05)
    }

    /// How far the air's force leans off the flow, radians, positive
    /// clockwise, for air arriving from `psi_rad` at `speed` m/s, density
    /// `rho`, and the tilt factor `tilt` ([`DragParams::tilt_factor`]):
    /// atan(side / along), the side force quadratic in the speed like the
    /// drag area's harmonics and the linear (rotor) drag along the flow.
    pub fn lean_rad(&self, psi_rad: f64, speed: f64, rho: f64, tilt: f64) -> f64 {
        if self.side_harmonics.is_empty() {
            return 0.0;
        }
        let q = 0.5 * rho * speed * speed * tilt;
        let side = q * self.cd_area_m2 * harmonic_sum(&self.side_harmonics, psi_rad);
        let along = q * self.cd_area_at(psi_rad) + self.linear_coeff * speed;
        if along > 0.0 {
            side.atan2(along)
        } else {
            0.0
        }
    }
}

/// sum of cos cos(order psi) + sin sin(order psi).
fn harmonic_sum(harmonics: &[Harmonic], psi_rad: f64) -> f64 {
    harmonics
        .iter()
        .map(|h| {
            let n = f64::from(h.order);
            h.cos * (n * psi_rad).cos() + h.sin * (n * psi_rad).sin()
        })
        .sum()
}
