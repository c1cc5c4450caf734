//! The force balance a segment is read by. Each segment's tilt, ground
//! velocity and air density are prepared and the parameters laid out, and
//! the tilt the drag and the wind predict for a segment is computed, with
//! the air speeds they give.

use nalgebra::DVector;

use crate::airframe::{tilt_factor, Airframe};
use crate::estimator::density;
use crate::estimator::direction::{attitude_of_tilt, tilt_vector_ne};
use crate::estimator::speed::G;
use crate::samples::StepSample;

/// One segment's data, prepared.
#[derive(Debug, Clone, Copy)]
pub(super) struct Seg {
    pub(super) t: f64,
    pub(super) tilt: [f64; 2],
    pub(super) heading_rad: f64,
    pub(super) ground: [f64; 2],
    pub(super) rho: f64,
    /// Standard error of each tilt component (from the sample's scatter, or a floor).
    pub(super) sigma: f64,
    /// Averaged over a whole turn ([`StepSample::is_turned`]): no flow
    /// angle, so neither the harmonics nor the body-frame tilt offset act.
    pub(super) turned: bool,
}

/// A segment's tilt standard error: 0.25 deg of tilt, what light
/// turbulence and the position loop leave on a 7 s average (the
/// covariance is scaled by the fit's own residual in any case).
const SIGMA_FLOOR: f64 = 0.004_4;

pub(super) fn prepare(af: &Airframe, segs: &[StepSample]) -> Vec<Seg> {
    segs.iter()
        .filter_map(|s| {
            let (vn, ve) = (s.vn_mps?, s.ve_mps?);
            let turned = s.is_turned();
            let heading = if turned { 0.0 } else { s.heading_deg };
            if ![s.roll_deg, s.pitch_deg, heading, vn, ve, s.t_s]
                .iter()
                .all(|v| v.is_finite())
            {
                return None;
            }
            Some(Seg {
                t: s.t_s,
                tilt: tilt_vector_ne(s.roll_deg, s.pitch_deg, heading),
                heading_rad: heading.to_radians(),
                ground: [vn, ve],
                rho: density::density(af.air_density, s),
                sigma: SIGMA_FLOOR,
                turned,
            })
        })
        .collect()
}

/// Parameter layout: [wn, we, (dwn, dwe), cda, k, (a_n, b_n)..., tx, ty, (bias)]:
/// tx, ty is a constant tilt offset in the body frame (an attitude
/// estimate's roll and pitch bias, or a centre of gravity off the thrust
/// axis), which the turns of a measurement average out but a pattern at
/// one heading would read as wind; the pattern varies the heading, so it
/// is fitted (and held at zero when every leg turned through a turn, which
/// averages it out of the tilt).
#[derive(Debug, Clone)]
pub(super) struct Layout {
    pub(super) drift: bool,
    pub(super) orders: Vec<u32>,
    pub(super) bias: bool,
    /// A prior on C_D A: (mean, standard deviation), m^2.
    pub(super) cda_prior: Option<(f64, f64)>,
    /// Per-segment gusts (1-sigma m/s) and how many segments: two
    /// parameters each, after the others.
    pub(super) gusts: Option<(f64, usize)>,
    /// Parameters held at a value (index, value): the drag, in the second
    /// stage of a fit with gusts.
    pub(super) pins: Vec<(usize, f64)>,
    /// The drag area's tilt term, held.
    pub(super) tilt_coeff: f64,
}

impl Layout {
    /// The parameters but the gusts.
    pub(super) fn base_len(&self) -> usize {
        2 + 2 * usize::from(self.drift) + 2 + 2 * self.orders.len() + 2 + usize::from(self.bias)
    }
    pub(super) fn len(&self) -> usize {
        self.base_len() + self.gusts.map_or(0, |(_, n)| 2 * n)
    }
    /// Segment i's gust (north, east), m/s.
    pub(super) fn gust(&self, p: &DVector<f64>, i: usize) -> [f64; 2] {
        match self.gusts {
            Some((_, n)) if i < n => [p[self.base_len() + 2 * i], p[self.base_len() + 2 * i + 1]],
            _ => [0.0, 0.0],
        }
    }
    /// Residuals the gusts' prior adds.
    pub(super) fn gust_residuals(&self) -> usize {
        self.gusts.map_or(0, |(_, n)| 2 * n)
    }
    /// Residuals beyond the segments': the C_D A prior, the gusts', the pins.
    pub(super) fn extra_residuals(&self) -> usize {
        usize::from(self.cda_prior.is_some()) + self.gust_residuals() + self.pins.len()
    }
    /// The drag's parameters: C_D A, k and the harmonics.
    pub(super) fn drag_indices(&self) -> std::ops::Range<usize> {
        self.cda()..self.cda() + 2 + 2 * self.orders.len()
    }
    pub(super) fn offset(&self) -> usize {
        self.cda() + 2 + 2 * self.orders.len()
    }
    pub(super) fn cda(&self) -> usize {
        2 + 2 * usize::from(self.drift)
    }
    pub(super) fn bias(&self) -> Option<usize> {
        self.bias.then(|| self.base_len() - 1)
    }
}

/// The model's predicted tilt vector for one segment.
pub(super) fn predict(
    l: &Layout,
    p: &DVector<f64>,
    s: &Seg,
    t0: f64,
    weight_n: f64,
    gust: [f64; 2],
) -> [f64; 2] {
    let (mut wn, mut we) = (p[0] + gust[0], p[1] + gust[1]);
    if l.drift {
        wn += p[2] * (s.t - t0);
        we += p[3] * (s.t - t0);
    }
    let c = l.cda();
    let (cda, k) = (p[c], p[c + 1]);
    let bias = l.bias().map_or(0.0, |i| p[i]);
    let u = [wn - s.ground[0], we - s.ground[1]];
    let v = u[0].hypot(u[1]);
    if v < 1e-6 {
        return [0.0, 0.0];
    }
    // psi: where the air comes from, clockwise from the (true) nose.
    let from = (-u[1]).atan2(-u[0]);
    let psi = from - (s.heading_rad + bias);
    let mut rel = 1.0;
    let mut d_rel = 0.0;
    let orders = if s.turned { &[][..] } else { &l.orders[..] };
    for (j, &n) in orders.iter().enumerate() {
        let n = f64::from(n);
        let (a, b) = (p[c + 2 + 2 * j], p[c + 3 + 2 * j]);
        rel += a * (n * psi).cos() + b * (n * psi).sin();
        d_rel += n * (-a * (n * psi).sin() + b * (n * psi).cos());
    }
    // The drag area at the segment's measured tilt, as a measurement
    // reads it (`DragParams::tilt_factor`).
    let q = 0.5 * s.rho * v * v * tilt_factor(l.tilt_coeff, s.tilt[0].hypot(s.tilt[1]));
    let d = q * cda * rel + k * v;
    // A drag area that changes with the flow angle goes with a side force,
    // -1/2 dCdA/dpsi q, towards decreasing psi (for the 2nd harmonic
    // exactly a body with different drag areas along x and y): the force
    // leans off the flow, which a 16-step turn averages out but a pattern
    // at a few headings does not. Along the air's motion u / v and across
    // it, (u_e, -u_n) / v being the direction of increasing psi's opposite.
    let side = -0.5 * q * cda * d_rel;
    let fn_ = d * u[0] / v + side * (-u[1] / v);
    let fe = d * u[1] / v + side * (u[0] / v);
    // True-frame tilt, then into the autopilot's frame (rotated by -bias).
    let tn = -fn_ / weight_n;
    let te = -fe / weight_n;
    let (sb, cb) = bias.sin_cos();
    let (ox, oy) = if s.turned {
        (0.0, 0.0)
    } else {
        (p[l.offset()], p[l.offset() + 1])
    };
    // The body-frame offset rotated by the reported heading (x forward,
    // y right; north, east as tilt_vector_ne).
    let (sh, ch) = s.heading_rad.sin_cos();
    [
        cb * tn + sb * te + ch * ox - sh * oy,
        -sb * tn + cb * te + sh * ox + ch * oy,
    ]
}

/// Distinct directions of travel among segments faster than 0.5 m/s, in 45 deg bins.
pub(super) fn directions(segs: &[Seg]) -> usize {
    let mut bins = [false; 8];
    for s in segs {
        if s.ground[0].hypot(s.ground[1]) > 0.5 {
            let a = s.ground[1].atan2(s.ground[0]).to_degrees().rem_euclid(360.0);
            bins[((a / 45.0).round() as usize) % 8] = true;
        }
    }
    bins.iter().filter(|b| **b).count()
}

/// C_D A (m^2) and k (N/(m/s)) as known before any self-calibration: the
/// airframe's drag model, or for an airframe without one (the paper's
/// speed model) 0.025 m^2 and 0.1 N/(m/s) per kg, about an X500's.
pub fn drag_guess(af: &Airframe) -> (f64, f64) {
    af.drag
        .as_ref()
        .map_or((0.05 * af.mass_kg / 2.0, 0.1 * af.mass_kg), |d| {
            (d.cd_area_m2.max(1e-3), d.linear_coeff)
        })
}

/// Air speed the fit gives a segment from its ground velocity, and the one
/// its tilt gives through the fitted drag model along the same flow.
pub(super) fn speeds(
    layout: &Layout,
    p: &DVector<f64>,
    s: &Seg,
    t0: f64,
    weight_n: f64,
    gust: [f64; 2],
) -> (f64, f64) {
    let (mut wn, mut we) = (p[0] + gust[0], p[1] + gust[1]);
    if layout.drift {
        wn += p[2] * (s.t - t0);
        we += p[3] * (s.t - t0);
    }
    let u = [wn - s.ground[0], we - s.ground[1]];
    let v = u[0].hypot(u[1]);
    let c = layout.cda();
    let bias = layout.bias().map_or(0.0, |i| p[i]);
    let psi = (-u[1]).atan2(-u[0]) - (s.heading_rad + bias);
    let mut rel = 1.0;
    let orders = if s.turned { &[][..] } else { &layout.orders[..] };
    for (j, &n) in orders.iter().enumerate() {
        let n = f64::from(n);
        rel += p[c + 2 + 2 * j] * (n * psi).cos() + p[c + 3 + 2 * j] * (n * psi).sin();
    }
    let tan_alpha = s.tilt[0].hypot(s.tilt[1]);
    let force = weight_n * tan_alpha;
    let cda = p[c] * rel * tilt_factor(layout.tilt_coeff, tan_alpha);
    let from_tilt = crate::estimator::speed::invert_drag(force, s.rho, cda.max(1e-6), p[c + 1].max(0.0));
    (v, from_tilt)
}

/// A leg still gaining speed: its tilt is the drag's plus m a (the thrust
/// leans by a/g more than the drag needs: m a = T_h + F). Takes the mean
/// acceleration (north, east, m/s^2) out of a mean attitude and returns
/// the roll and pitch (deg) of the drag's share, exactly: in the body
/// frame forward = -tan(pitch), right = tan(roll) / cos(pitch).
pub fn without_acceleration(
    roll_deg: f64,
    pitch_deg: f64,
    heading_deg: f64,
    accel_ne: (f64, f64),
) -> (f64, f64) {
    let [n, e] = tilt_vector_ne(roll_deg, pitch_deg, heading_deg);
    attitude_of_tilt(n - accel_ne.0 / G, e - accel_ne.1 / G, heading_deg)
}
