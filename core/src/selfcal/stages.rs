//! The fit in its stages. The segments are checked for spread, the drag and
//! the wind fitted together (without the harmonics where the data cannot
//! fix them), the wind fitted again with the drag held, and each segment
//! left out in turn.

use nalgebra::DVector;

use super::model::{directions, prepare, speeds, Layout, Seg};
use super::solve::{sd_along, solve, Fit};
use super::{Estimate, SelfCalError, SelfCalSpec, SelfCalibration, MIN_SPEED_SPREAD_MPS};
use crate::airframe::{Airframe, DragParams, Harmonic};
use crate::estimator::speed::G;
use crate::samples::StepSample;

/// Fit drag and wind from pattern segments (one [`StepSample`] per steady
/// segment: its mean attitude, ground velocity and air data).
pub fn self_calibrate(
    af: &Airframe,
    segments: &[StepSample],
    spec: &SelfCalSpec,
) -> Result<SelfCalibration, SelfCalError> {
    let segs = prepare(af, segments);
    let layout = layout_for(af, &segs, spec);
    let need = layout.base_len().div_ceil(2) + 3;
    if segs.len() < need {
        return Err(SelfCalError::TooFewSegments {
            usable: segs.len(),
            total: segments.len(),
            need,
        });
    }
    let gs: Vec<f64> = segs.iter().map(|s| s.ground[0].hypot(s.ground[1])).collect();
    let spread = gs.iter().copied().fold(f64::MIN, f64::max) - gs.iter().copied().fold(f64::MAX, f64::min);
    let dirs = directions(&segs);
    if spread < MIN_SPEED_SPREAD_MPS || dirs < 3 {
        return Err(SelfCalError::NotSpread {
            spread,
            directions: dirs,
            need_spread: MIN_SPEED_SPREAD_MPS,
        });
    }
    let Some(fit) = drag_stage(&layout, &segs, af)? else {
        let plain = SelfCalSpec {
            orders: Vec::new(),
            ..spec.clone()
        };
        return self_calibrate(af, segments, &plain);
    };
    let (wfit, wlayout) = wind_stage(&layout, &fit, &segs, af)?;
    let se = |i: usize| fit.cov[(i, i)].max(0.0).sqrt();
    let wse = |i: usize| wfit.cov[(i, i)].max(0.0).sqrt();
    let c = layout.cda();
    let (cda, k) = (fit.p[c], fit.p[c + 1]);
    // What must be determined is the drag itself, not how it splits into
    // its quadratic and linear parts: a frame whose drag is nearly linear
    // (rotor drag dominating, as PX4 SIH's is by construction) has a C_D A
    // near zero, and that is an answer. So: the drag force at 10 m/s of
    // air (where a pattern flown in calm air must extrapolate to measure
    // the upper half of the range) to within a quarter, and C_D A not
    // negative beyond its error.
    let (v_ref, rho_ref) = (10.0, 1.2);
    let g = [0.5 * rho_ref * v_ref * v_ref, v_ref];
    let f_ref = g[0] * cda + g[1] * k;
    let (f_se, f_design) = (sd_along(&fit.cov, c, g), sd_along(&fit.design, c, g));
    if !(f_ref.is_finite() && f_ref > 0.0 && f_design < 0.25 * f_ref) {
        return Err(SelfCalError::Unobservable("the drag at 10 m/s", f_design, f_ref));
    }
    let cda_design = fit.design[(c, c)].max(0.0).sqrt();
    if !(cda.is_finite() && cda > -2.0 * cda_design) {
        return Err(SelfCalError::Unobservable("C_D A", cda_design, cda));
    }
    let cda = cda.max(0.0);
    if wfit.normalised_rms > 4.0 {
        return Err(SelfCalError::PoorFit(wfit.normalised_rms));
    }
    let weight_n = af.mass_kg * G;
    let t0 = segs.iter().map(|s| s.t).fold(f64::INFINITY, f64::min);
    let residuals: Vec<(f64, f64)> = segs
        .iter()
        .map(|s| speeds(&wlayout, &wfit.p, s, t0, weight_n, [0.0, 0.0]))
        .collect();
    let leave_one_out = segments_left_out(&layout, &fit, &segs, af, t0, weight_n);
    // The model's error for one measured turn: the fit's own uncertainty
    // of C_D A and k propagated to the air speed at 10 m/s (dv = -(dF/dp) dp
    // / (dF/dv)); the leave-one-out figures are per segment, noisier than a
    // turn of 16 steps, and are reported, not used here.
    let model_sd = f_se / (rho_ref * cda * v_ref + k.max(0.0)).max(1e-6);
    let harmonics = layout
        .orders
        .iter()
        .enumerate()
        .map(|(j, &n)| Harmonic {
            order: n,
            cos: fit.p[c + 2 + 2 * j],
            sin: fit.p[c + 3 + 2 * j],
        })
        .collect();
    let (wn, we) = (wfit.p[0], wfit.p[1]);
    // The speed's gradient in (wn, we) is the wind's unit vector.
    let speed = wn.hypot(we).max(1e-6);
    let gw = [wn / speed, we / speed];
    let wind_speed_se = sd_along(&fit.cov, 0, gw);
    Ok(SelfCalibration {
        drag: DragParams {
            cd_area_m2: cda,
            linear_coeff: k.max(0.0),
            tilt_coeff: spec.tilt_coeff,
            // As `calibrate` records it: the tilt term is judged only over
            // the leans the legs flew.
            tilt_judged_deg: (spec.tilt_coeff != 0.0)
                .then(|| {
                    segs.iter()
                        .map(|s| s.tilt[0].hypot(s.tilt[1]).atan().to_degrees())
                        .filter(|d| d.is_finite())
                        .reduce(f64::max)
                })
                .flatten(),
            model_sd_mps: if model_sd.is_finite() {
                model_sd.min(4.9)
            } else {
                0.0
            },
            harmonics,
            // The pattern fits the drag along the flow alone; its side
            // force is `calibrate`'s, from turns in a reference wind.
            side_harmonics: Vec::new(),
        },
        wind_n: Estimate {
            value: wn,
            se: wse(0),
        },
        wind_e: Estimate {
            value: we,
            se: wse(1),
        },
        wind_speed_mps: wn.hypot(we),
        wind_from_deg: crate::estimator::from_of_vector(wn, we),
        wind_speed_se_mps: wind_speed_se,
        cd_area: Estimate {
            value: cda,
            se: se(c),
        },
        linear: Estimate {
            value: k,
            se: se(c + 1),
        },
        heading_bias_deg: wlayout.bias().map(|i| Estimate {
            value: wfit.p[i].to_degrees(),
            se: wse(i).to_degrees(),
        }),
        residuals,
        leave_one_out,
        normalised_rms: wfit.normalised_rms,
        segments: segs.len(),
    })
}

/// The parameters' layout for `spec` on these segments: the harmonics
/// and the body-frame tilt offset left out where every leg turned through
/// a whole turn, and the known winds held.
fn layout_for(af: &Airframe, segs: &[Seg], spec: &SelfCalSpec) -> Layout {
    // Legs turned through whole turns (the default pattern) see no single
    // flow angle: with every leg so, the harmonics and the tilt offset are
    // not in the data (the offset is held at zero).
    let all_turned = !segs.is_empty() && segs.iter().all(|s| s.turned);
    let mut layout = Layout {
        drift: spec.wind_drift,
        orders: if all_turned {
            Vec::new()
        } else {
            spec.orders.clone()
        },
        bias: spec.heading_bias,
        cda_prior: match (spec.cda_prior_rel_sd, &af.drag) {
            (Some(rel), Some(d)) if d.cd_area_m2 > 0.0 => Some((d.cd_area_m2, rel * d.cd_area_m2)),
            _ => None,
        },
        gusts: spec.gust_sd_mps.map(|g| (g, segs.len())),
        pins: spec.known_wind.map_or(Vec::new(), |w| vec![(0, w[0]), (1, w[1])]),
        tilt_coeff: spec.tilt_coeff,
    };
    if let Some(w) = spec
        .known_segment_winds
        .as_ref()
        .filter(|w| w.len() == segs.len())
    {
        // The pattern's wind at the segments' mean, each segment's gust
        // the rest, all held.
        let n = w.len() as f64;
        let mean = [
            w.iter().map(|x| x[0]).sum::<f64>() / n,
            w.iter().map(|x| x[1]).sum::<f64>() / n,
        ];
        let sd = layout.gusts.map_or(1.0, |(g, _)| g);
        layout.gusts = Some((sd, w.len()));
        let base = layout.base_len();
        layout.pins = vec![(0, mean[0]), (1, mean[1])];
        for (i, x) in w.iter().enumerate() {
            layout.pins.push((base + 2 * i, x[0] - mean[0]));
            layout.pins.push((base + 2 * i + 1, x[1] - mean[1]));
        }
    }
    if all_turned {
        let o = layout.offset();
        layout.pins.push((o, 0.0));
        layout.pins.push((o + 1, 0.0));
    }
    layout
}

/// The first stage: the drag and the wind fitted together. None where
/// the harmonics are not determined, and the fit is to be made without them.
fn drag_stage(layout: &Layout, segs: &[Seg], af: &Airframe) -> Result<Option<Fit>, SelfCalError> {
    // Harmonics scale C_D A: with a drag area that the plain model cannot
    // tell from zero they are not determined, and the solver wanders in
    // their flat directions (7400 evaluations, 28 s in a debug build, on
    // PX4 SIH's linear drag) before the check below throws them out. So
    // ask the plain model first.
    if !layout.orders.is_empty() {
        let plain = Layout {
            orders: Vec::new(),
            ..layout.clone()
        };
        if let Ok(f) = solve(&plain, segs, af, None) {
            let c = plain.cda();
            if f.p[c] <= 2.0 * f.design[(c, c)].max(0.0).sqrt() {
                return Ok(None);
            }
        }
    }
    let fit = match solve(layout, segs, af, None) {
        Ok(f) => f,
        // Harmonics that the data cannot fix (a drag area near zero) can
        // keep the solver wandering: try the plain model before giving up.
        Err(SelfCalError::NoConvergence(_)) if !layout.orders.is_empty() => return Ok(None),
        Err(e) => return Err(e),
    };
    // Harmonics scale C_D A: where it is near zero they are not determined
    // and come out as noise too large for an airframe to carry (the
    // airframe refuses amplitudes summing to 0.9). Then fit without them.
    let c = layout.cda();
    let amplitude: f64 = (0..layout.orders.len())
        .map(|j| fit.p[c + 2 + 2 * j].hypot(fit.p[c + 3 + 2 * j]))
        .sum();
    if amplitude >= 0.9 {
        return Ok(None);
    }
    Ok(Some(fit))
}

/// The second stage, with gusts: the drag held where the first put it, the
/// wind, tilt offset and compass bias fitted again with one wind for the
/// whole pattern. The gusts weigh the legs right for the drag, but they
/// also give every leg a wind direction of its own to explain its lean
/// with, which left the compass bias two to three times less certain
/// than it was (the bench: +-3.5 to 6 deg, where it was found within 1
/// to 2 of the truth). Without gusts, the first stage's fit and layout.
fn wind_stage(
    layout: &Layout,
    fit: &Fit,
    segs: &[Seg],
    af: &Airframe,
) -> Result<(Fit, Layout), SelfCalError> {
    if layout.gusts.is_some() {
        let l = Layout {
            gusts: None,
            pins: layout
                .drag_indices()
                .map(|i| (i, fit.p[i]))
                .chain(
                    layout
                        .pins
                        .iter()
                        .copied()
                        .filter(|(i, _)| *i >= layout.offset() && *i < layout.base_len()),
                )
                .collect(),
            ..layout.clone()
        };
        Ok((solve(&l, segs, af, Some(&fit.p))?, l))
    } else {
        Ok((fit.clone(), layout.clone()))
    }
}

/// Each segment left out in turn: its air speed from the pattern's wind
/// and the one its tilt gives, with the fit from the others (started from
/// the whole fit, the left-out segment's gust taken out).
fn segments_left_out(
    layout: &Layout,
    fit: &Fit,
    segs: &[Seg],
    af: &Airframe,
    t0: f64,
    weight_n: f64,
) -> Vec<(f64, f64)> {
    (0..segs.len())
        .filter_map(|j| {
            let others: Vec<Seg> = segs
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != j)
                .map(|(_, s)| *s)
                .collect();
            // The left-out segment's gust is not known to the others' fit:
            // judged against the pattern's wind.
            let base = layout.base_len();
            let l = Layout {
                gusts: layout.gusts.map(|(g, _)| (g, others.len())),
                // Held gusts (known segment winds) follow their segments.
                pins: layout
                    .pins
                    .iter()
                    .filter(|(i, _)| *i < base || (*i - base) / 2 != j)
                    .map(|&(i, v)| if i >= base + 2 * j { (i - 2, v) } else { (i, v) })
                    .collect(),
                ..layout.clone()
            };
            // Started from the whole fit (less the left-out gust): the same
            // answer as from scratch, in a few iterations.
            let skip = layout.gusts.map(|_| layout.base_len() + 2 * j);
            let start = DVector::from_iterator(
                l.len(),
                (0..layout.len())
                    .filter(|&i| skip.is_none_or(|g| i != g && i != g + 1))
                    .map(|i| fit.p[i]),
            );
            solve(&l, &others, af, Some(&start))
                .ok()
                .map(|f| speeds(&l, &f.p, &segs[j], t0, weight_n, [0.0, 0.0]))
        })
        .collect()
}
