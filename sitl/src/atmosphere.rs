//! The air: ISA density and pressure, the mean wind by altitude, Dryden
//! turbulence and discrete gusts.
//!
//! Owns only the air's state; it knows nothing of the vehicle except the
//! altitude it is asked about. Turbulence follows the Dryden spectra of
//! MIL-F-8785C with Taylor's frozen-turbulence hypothesis: a hovering vehicle
//! sees the turbulence field carried past it at the mean wind speed, so the
//! temporal corner frequency is V/L.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::scenario::{AtmosphereConfig, WindConfig};

/// ISA sea-level temperature, K.
const T0_K: f64 = 288.15;
/// ISA tropospheric lapse rate, K/m.
const LAPSE_K_PER_M: f64 = 0.0065;
/// Specific gas constant of dry air, J/(kg K).
const R_AIR: f64 = 287.053;
/// Standard gravity, m/s^2.
pub const G: f64 = 9.80665;
/// Lowest speed used to convert the spatial spectrum to time, m/s; below it
/// the frozen-field picture breaks down and turbulence would freeze.
const MIN_ADVECTION_MPS: f64 = 1.0;

/// Air state at one altitude.
#[derive(Debug, Clone, Copy)]
pub struct AirState {
    /// Static pressure, Pa.
    pub pressure_pa: f64,
    /// Temperature, K.
    pub temperature_k: f64,
    /// Density, kg/m^3.
    pub density_kg_m3: f64,
}

/// Pressure, temperature and density at `alt_m_msl` (geopotential ~ geometric at these heights).
pub fn isa(cfg: &AtmosphereConfig, alt_m_msl: f64) -> AirState {
    let t_std = T0_K - LAPSE_K_PER_M * alt_m_msl;
    // Pressure follows the standard column; a warm or cold day changes density
    // through the temperature (the offset is what the baro-temperature sees).
    let pressure_pa = cfg.sea_level_pressure_pa * (t_std / T0_K).powf(G / (R_AIR * LAPSE_K_PER_M));
    let temperature_k = t_std + cfg.temperature_offset_c;
    AirState {
        pressure_pa,
        temperature_k,
        density_kg_m3: pressure_pa / (R_AIR * temperature_k),
    }
}

/// Converts a horizontal wind given as speed and from-direction into NED (pointing where the air goes).
pub fn wind_vector(speed_mps: f64, from_deg: f64) -> Vector3<f64> {
    let to = from_deg.to_radians() + std::f64::consts::PI;
    Vector3::new(speed_mps * to.cos(), speed_mps * to.sin(), 0.0)
}

/// From-direction (deg, [0, 360)) and horizontal speed of a NED wind vector.
pub fn wind_from_deg(wind_ned: &Vector3<f64>) -> (f64, f64) {
    let speed = wind_ned.x.hypot(wind_ned.y);
    if speed < 1e-9 {
        return (0.0, 0.0);
    }
    let from = (-wind_ned.y).atan2(-wind_ned.x).to_degrees();
    (from.rem_euclid(360.0) % 360.0, speed)
}

/// The mean wind profile.
#[derive(Debug, Clone)]
pub struct WindProfile {
    cfg: WindConfig,
}

impl WindProfile {
    /// Builds a profile from `[wind]`.
    pub fn new(cfg: &WindConfig) -> Self {
        Self { cfg: cfg.clone() }
    }

    /// Mean wind (NED, m/s) at `alt_m` above the start point.
    pub fn mean_at(&self, alt_m: f64) -> Vector3<f64> {
        let c = &self.cfg;
        if let (Some(first), Some(last)) = (c.layers.first(), c.layers.last()) {
            if alt_m <= first.alt_m {
                return wind_vector(first.speed_mps, first.from_deg);
            }
            if alt_m >= last.alt_m {
                return wind_vector(last.speed_mps, last.from_deg);
            }
            for pair in c.layers.windows(2) {
                let (a, b) = (&pair[0], &pair[1]);
                if alt_m <= b.alt_m {
                    // Interpolate the vectors, not speed and angle, so a veer
                    // through north does not swing the long way round.
                    let f = (alt_m - a.alt_m) / (b.alt_m - a.alt_m);
                    let va = wind_vector(a.speed_mps, a.from_deg);
                    let vb = wind_vector(b.speed_mps, b.from_deg);
                    return va + (vb - va) * f;
                }
            }
            return wind_vector(last.speed_mps, last.from_deg);
        }
        if let Some(p) = &c.power_law {
            // Below 1 m the power law heads to zero; hold its 1 m value.
            let h = alt_m.max(1.0);
            let speed = c.speed_mps * (h / p.ref_alt_m).powf(p.exponent);
            return wind_vector(speed, c.from_deg);
        }
        wind_vector(c.speed_mps, c.from_deg)
    }

    /// Extra wind from scripted gusts at time `t_s` (NED).
    pub fn gust_at(&self, t_s: f64, mean: &Vector3<f64>) -> Vector3<f64> {
        let mut sum = Vector3::zeros();
        for g in &self.cfg.gusts {
            let tau = t_s - g.at_s;
            if tau < 0.0 || tau > g.duration_s {
                continue;
            }
            let shape = 0.5 * (1.0 - (2.0 * std::f64::consts::PI * tau / g.duration_s).cos());
            let from = match g.from_deg {
                Some(from) => from,
                None if mean.norm() > 1e-9 => wind_from_deg(mean).0,
                None => self.cfg.from_deg,
            };
            sum += wind_vector(g.speed_mps * shape, from);
        }
        sum
    }
}

/// Dryden turbulence in the mean-wind axes (longitudinal u along the mean
/// wind, lateral v, vertical w), shaped from seeded white noise.
///
/// u is the Dryden longitudinal process, a first-order Gauss-Markov process
/// with PSD sigma^2 (2L/(pi V)) / (1 + (L w / V)^2), discretised exactly.
/// v and w use the transverse form sigma^2 (L/(pi V)) (1 + 3 (L w/V)^2) /
/// (1 + (L w/V)^2)^2, realised as (1 + sqrt(3) T s)/(1 + T s) acting on a
/// unit Gauss-Markov process (T = L/V), which has exactly that shape.
#[derive(Debug, Clone)]
pub struct Dryden {
    rng: StdRng,
    sigma_h: f64,
    sigma_w: f64,
    length_h_m: f64,
    length_w_m: f64,
    /// Gauss-Markov states (unit variance) and the second lag of v, w.
    u: f64,
    v1: f64,
    v2: f64,
    w1: f64,
    w2: f64,
}

impl Dryden {
    /// A turbulence generator; all zero when both intensities are zero.
    pub fn new(cfg: &WindConfig, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        // Start in the stationary distribution so there is no warm-up transient.
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let (u, v1, w1) = (n(), n(), n());
        Self {
            sigma_h: cfg.turbulence_sd_mps,
            sigma_w: cfg
                .turbulence_vertical_sd_mps
                .unwrap_or(0.5 * cfg.turbulence_sd_mps),
            length_h_m: cfg.turbulence_length_m,
            length_w_m: cfg.turbulence_vertical_length_m,
            u,
            v1,
            v2: v1,
            w1,
            w2: w1,
            rng,
        }
    }

    /// Advances by `dt_s` with the mean wind `mean` (NED) carrying the field;
    /// returns the turbulent wind (NED).
    pub fn step(&mut self, dt_s: f64, mean: &Vector3<f64>) -> Vector3<f64> {
        if self.sigma_h == 0.0 && self.sigma_w == 0.0 {
            return Vector3::zeros();
        }
        let speed = mean.x.hypot(mean.y).max(MIN_ADVECTION_MPS);
        let a_h = (-speed * dt_s / self.length_h_m).exp();
        let a_w = (-speed * dt_s / self.length_w_m).exp();
        let b_h = (1.0 - a_h * a_h).sqrt();
        let b_w = (1.0 - a_w * a_w).sqrt();
        let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
        let (nu, nv, nw) = (n(), n(), n());
        self.u = a_h * self.u + b_h * nu;
        self.v1 = a_h * self.v1 + b_h * nv;
        self.w1 = a_w * self.w1 + b_w * nw;
        // Second lag with the same time constant (exact for a piecewise-
        // constant input over the step).
        self.v2 = a_h * self.v2 + (1.0 - a_h) * self.v1;
        self.w2 = a_w * self.w2 + (1.0 - a_w) * self.w1;
        let s3 = 3f64.sqrt();
        // y = sqrt(3) x1 + (1 - sqrt(3)) x2 has variance 2 when x1 has variance 1.
        let v = (s3 * self.v1 + (1.0 - s3) * self.v2) / 2f64.sqrt();
        let w = (s3 * self.w1 + (1.0 - s3) * self.w2) / 2f64.sqrt();
        let (u_m, v_m, w_m) = (self.sigma_h * self.u, self.sigma_h * v, self.sigma_w * w);
        // Rotate from mean-wind axes to NED (u along the mean wind).
        let heading = if mean.x.hypot(mean.y) > 1e-9 {
            mean.y.atan2(mean.x)
        } else {
            0.0
        };
        let (s, c) = heading.sin_cos();
        Vector3::new(c * u_m - s * v_m, s * u_m + c * v_m, w_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isa_sea_level() {
        let a = isa(&AtmosphereConfig::default(), 0.0);
        assert!((a.density_kg_m3 - 1.225).abs() < 0.001, "{}", a.density_kg_m3);
        let hot = isa(
            &AtmosphereConfig {
                temperature_offset_c: 15.0,
                ..Default::default()
            },
            0.0,
        );
        assert!(hot.density_kg_m3 < a.density_kg_m3);
        let high = isa(&AtmosphereConfig::default(), 1000.0);
        assert!((high.pressure_pa - 89_875.0).abs() < 50.0, "{}", high.pressure_pa);
    }

    #[test]
    fn wind_direction_convention() {
        // From the north: the air moves south.
        let w = wind_vector(5.0, 0.0);
        assert!((w.x + 5.0).abs() < 1e-9 && w.y.abs() < 1e-9);
        for from in [0.0, 45.0, 90.0, 240.0, 359.0] {
            let (f, s) = wind_from_deg(&wind_vector(3.0, from));
            assert!((f - from).abs() < 1e-9 && (s - 3.0).abs() < 1e-9, "{from} -> {f}");
        }
    }

    #[test]
    fn layers_interpolate_and_hold_at_the_ends() {
        let cfg = WindConfig {
            layers: vec![
                crate::scenario::WindLayer {
                    alt_m: 10.0,
                    speed_mps: 2.0,
                    from_deg: 90.0,
                },
                crate::scenario::WindLayer {
                    alt_m: 30.0,
                    speed_mps: 6.0,
                    from_deg: 90.0,
                },
            ],
            ..Default::default()
        };
        let p = WindProfile::new(&cfg);
        assert!((p.mean_at(0.0).norm() - 2.0).abs() < 1e-9);
        assert!((p.mean_at(20.0).norm() - 4.0).abs() < 1e-9);
        assert!((p.mean_at(100.0).norm() - 6.0).abs() < 1e-9);
    }

    #[test]
    fn power_law() {
        let cfg = WindConfig {
            speed_mps: 5.0,
            power_law: Some(crate::scenario::PowerLaw {
                ref_alt_m: 10.0,
                exponent: 0.14,
            }),
            ..Default::default()
        };
        let p = WindProfile::new(&cfg);
        assert!((p.mean_at(10.0).norm() - 5.0).abs() < 1e-9);
        let expect = 5.0 * 8f64.powf(0.14);
        assert!((p.mean_at(80.0).norm() - expect).abs() < 1e-9);
    }

    #[test]
    fn gust_peaks_mid_way() {
        let cfg = WindConfig {
            gusts: vec![crate::scenario::Gust {
                at_s: 10.0,
                duration_s: 4.0,
                speed_mps: 3.0,
                from_deg: Some(0.0),
            }],
            ..Default::default()
        };
        let p = WindProfile::new(&cfg);
        let mean = p.mean_at(20.0);
        assert!(p.gust_at(9.0, &mean).norm() < 1e-12);
        assert!((p.gust_at(12.0, &mean).norm() - 3.0).abs() < 1e-9);
    }
}
