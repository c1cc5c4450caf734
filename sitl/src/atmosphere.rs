//! The air: ISA density and pressure, the mean wind by altitude, Dryden or
//! von Kármán turbulence and discrete gusts.
//!
//! Owns only the air's state; it knows nothing of the vehicle except where
//! it is asked about. Both turbulence models use Taylor's frozen-turbulence
//! hypothesis: a hovering vehicle sees the turbulence field carried past it
//! at the mean wind speed. [`Dryden`] follows the Dryden spectra of
//! MIL-F-8785C as shaping filters in time (temporal corner frequency V/L);
//! [`VonKarman`] is a spatial random field with the von Kármán spectra of
//! MIL-HDBK-1797 and ESDU 74031, sampled where the vehicle is in the air.

use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use crate::scenario::{AtmosphereConfig, TurbulenceModel, WindConfig};
use crate::truth::TurbulenceTruth;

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

/// The von Kármán constant a = Gamma(1/3) / (sqrt(pi) Gamma(5/6)) = 1.33898...,
/// which makes the spectra below integrate to sigma^2 (MIL-HDBK-1797 and
/// ESDU 74031 round it to 1.339).
pub const VON_KARMAN_A: f64 = 1.3389852790652803;
/// Kolmogorov's constant of the three-dimensional energy spectrum in the
/// inertial subrange, E(k) = C epsilon^(2/3) k^(-5/3) (Pope, *Turbulent
/// Flows*, 2000, ch. 6: C = 1.5).
pub const KOLMOGOROV_C: f64 = 1.5;
/// The one-dimensional longitudinal constant, F_u(k) = C1 epsilon^(2/3)
/// k^(-5/3) for the one-sided F_u that integrates to sigma_u^2 over k in
/// 0..inf: C1 = (18/55) C = 0.4909 (isotropy; Pope, ch. 6). The second-order
/// structure function that goes with it is D_LL(r) = 2 int F_u (1 - cos kr) dk
/// = C2 (epsilon r)^(2/3) with C2 = 2 C1 (-Gamma(-2/3) cos(pi/3)) = 4.018 C1 =
/// 1.97; the transverse one, D_NN, is 4/3 of that.
pub const KOLMOGOROV_C1: f64 = 18.0 / 55.0 * KOLMOGOROV_C;
/// Fourier modes per velocity component of the von Kármán field.
pub const VON_KARMAN_MODES: usize = 200;
/// Lowest wavenumber of the von Kármán field, times L: the spectra's flat
/// low end below 0.01/L holds 0.6 % (u) and 0.3 % (v, w) of the variance,
/// in wavelengths over 600 L.
const VON_KARMAN_K_MIN_PER_L: f64 = 0.01;
/// Highest wavenumber of the von Kármán field, rad/m: a 0.5 m wavelength,
/// about the vehicle's size (smaller eddies average out over its rotors). The
/// 400 Hz physics step samples the field U/400 apart, which resolves far
/// shorter waves (pi / (U dt) is 4 pi rad/m only at U = 100 m/s). What lies
/// beyond, (3/pi) a^(-5/3) (L k_max)^(-2/3) of the variance, is 0.5 % at
/// L = 100 m and 2.3 % at L = 10 m.
const VON_KARMAN_K_MAX_RAD_M: f64 = 4.0 * PI;
/// Lowest speed at which the von Kármán field is carried past, m/s: below it
/// Taylor's hypothesis no longer holds, and in a calm the field still
/// changes slowly instead of freezing.
const VON_KARMAN_MIN_ADVECTION_MPS: f64 = 0.5;

/// The von Kármán longitudinal spectrum, one-sided in wavenumber k (rad/m),
/// m^3/s^2: F_u(k) = sigma^2 (2L/pi) / (1 + (a L k)^2)^(5/6) (MIL-HDBK-1797;
/// ESDU 74031). It integrates to sigma^2 and falls as k^(-5/3) for k >> 1/L.
pub fn von_karman_longitudinal(k: f64, sigma: f64, length_m: f64) -> f64 {
    let z = (VON_KARMAN_A * length_m * k).powi(2);
    sigma * sigma * (2.0 * length_m / PI) / (1.0 + z).powf(5.0 / 6.0)
}

/// The von Kármán transverse spectrum (v and w), m^3/s^2:
/// F_v(k) = F_w(k) = sigma^2 (L/pi) (1 + (8/3)(a L k)^2) / (1 + (a L k)^2)^(11/6).
/// It integrates to sigma^2 and tends to 4/3 of F_u for k >> 1/L (isotropy).
pub fn von_karman_transverse(k: f64, sigma: f64, length_m: f64) -> f64 {
    let z = (VON_KARMAN_A * length_m * k).powi(2);
    sigma * sigma * (length_m / PI) * (1.0 + 8.0 / 3.0 * z) / (1.0 + z).powf(11.0 / 6.0)
}

/// The eddy dissipation rate epsilon of a von Kármán field, m^2/s^3, from
/// the inertial-subrange asymptote of its longitudinal spectrum: F_u(k) ->
/// sigma^2 (2L/pi) (a L)^(-5/3) k^(-5/3) = C1 epsilon^(2/3) k^(-5/3), so
/// epsilon = [sigma^2 (2L/pi) (a L)^(-5/3) / C1]^(3/2) = 0.7118 sigma^3 / L.
/// (The transverse spectra give the same: their asymptote is 4/3 of F_u's.)
pub fn von_karman_epsilon(sigma: f64, length_m: f64) -> f64 {
    let level = sigma * sigma * (2.0 * length_m / PI) * (VON_KARMAN_A * length_m).powf(-5.0 / 3.0);
    (level / KOLMOGOROV_C1).powf(1.5)
}

/// One Fourier mode of one velocity component: `amp cos(k . x + phase)`.
#[derive(Debug, Clone, Copy)]
struct FourierMode {
    /// Wavenumber along the wind, across it and down, rad/m.
    k: [f64; 3],
    /// Amplitude, m/s; the mode's variance is amp^2 / 2.
    amp: f64,
    /// Phase, rad.
    phase: f64,
}

/// Von Kármán turbulence: a frozen, statistically isotropic random field of
/// the along-wind (u), cross-wind (v) and vertical (w) components, carried
/// by the mean wind (Taylor) and sampled where the vehicle is in it.
///
/// Each component is a sum of [`VON_KARMAN_MODES`] random-phase Fourier
/// modes (the spectral representation method; Shinozuka & Deodatis, Appl.
/// Mech. Rev. 44, 1991), one in each of as many log-spaced bands of
/// along-wind wavenumber k1 from 0.01/L to 4 pi rad/m, placed at random
/// within its band (uniform in log k) so that the modes are no regular comb.
/// A mode's amplitude carries its band's share of the one-dimensional
/// spectrum, sqrt(2 int F dk), so over a long stretch the variance is the
/// spectrum's integral over the bands ([`TurbulenceTruth`]'s resolved
/// sigmas: the key's sigma less what lies outside them), and in the
/// inertial subrange the spectrum falls as k^(-5/3) and the structure
/// function grows as r^(2/3).
///
/// Each mode also varies across the wind and with height, with a transverse
/// wavenumber (k2, k3) drawn from the isotropic spectrum tensor given k1,
/// Phi_ii(k) = E(k) / (4 pi k^4) (k^2 - k_i^2) (no sum over i) with the von
/// Kármán energy spectrum E(k) proportional to (a L k)^4 / (1 + (a L k)^2)^(17/6).
/// So the ensemble's correlation between any two points, not only two along
/// the wind, is the isotropic field's: a vehicle that climbs or drifts
/// across the wind meets other air, and a lateral increment of u is 4/3 of
/// a longitudinal one in the inertial subrange. With b = (a L)^2,
/// c = 1 + b k1^2, z = b k1^2 and x = b kappa^2 / c, kappa = |(k2, k3)|:
///
/// - u: Phi_11 is proportional to kappa^2 / (c + b kappa^2)^(17/6), so
///   x ~ beta-prime(2, 5/6), the direction of (k2, k3) uniform;
/// - v: Phi_22 to (k1^2 + k3^2) / (c + b kappa^2)^(17/6), a mixture of
///   x ~ beta-prime(1, 11/6) with a uniform direction, weight (5/3) z / (1 + z),
///   and x ~ beta-prime(2, 5/6) with k3 = kappa sin(theta), theta distributed
///   as sin^2, weight 1 (together (1 + (8/3) z) / (1 + z)^(11/6), F_v's shape);
/// - w: as v with k2 and k3 exchanged.
///
/// Transverse wavenumbers are drawn below the same 4 pi rad/m (the
/// distributions truncated there). Each component has its own modes, so
/// their one-point cross-correlations vanish, as isotropy requires; the
/// field is not made divergence-free.
///
/// Near the ground the vertical component is weaker than the horizontal
/// two (sigma_w about half of sigma_u in the surface layer; Panofsky and
/// Dutton, *Atmospheric Turbulence*, 1984, ch. 7): `turbulence_vertical_sd_mps`
/// scales w's modes to it, leaving u and v (and their draws) as they are.
#[derive(Debug, Clone)]
pub struct VonKarman {
    sigma: f64,
    sigma_w: f64,
    length_m: f64,
    k_min: f64,
    k_max: f64,
    /// The modes of u, v and w (empty when sigma is zero).
    modes: [Vec<FourierMode>; 3],
    /// Where the air at the vehicle is in the frozen field: along the wind,
    /// across it and down, m.
    at: [f64; 3],
    /// Unit vector (north, east) along which the field is carried: the mean
    /// wind's, held through a calm.
    dir: (f64, f64),
}

impl VonKarman {
    /// The field of `[wind]`'s sigma and length scale, drawn from `seed`;
    /// all zero (and no random numbers drawn) when sigma is zero.
    pub fn new(cfg: &WindConfig, seed: u64) -> Self {
        let sigma = cfg.turbulence_sd_mps;
        let length_m = cfg.turbulence_length_m;
        let k_min = VON_KARMAN_K_MIN_PER_L / length_m;
        let k_max = VON_KARMAN_K_MAX_RAD_M;
        let sigma_w = cfg.turbulence_vertical_sd_mps.unwrap_or(sigma);
        let mut modes: [Vec<FourierMode>; 3] = Default::default();
        if sigma > 0.0 {
            let mut rng = StdRng::seed_from_u64(seed);
            for (axis, m) in modes.iter_mut().enumerate() {
                *m = draw_modes(axis, sigma, length_m, k_min, k_max, &mut rng);
            }
            for mode in &mut modes[2] {
                mode.amp *= sigma_w / sigma;
            }
        }
        // Until the first step, the field is carried along the configured
        // direction (where the air goes).
        let to = wind_vector(1.0, cfg.from_deg);
        Self {
            sigma,
            sigma_w,
            length_m,
            k_min,
            k_max,
            modes,
            at: [0.0; 3],
            dir: (to.x, to.y),
        }
    }

    /// The field at along-wind `s`, cross-wind `y` (90 deg clockwise of the
    /// mean wind seen from above) and down `z`, m, in the frozen field's
    /// frame: (u, v, w), m/s.
    pub fn sample(&self, s: f64, y: f64, z: f64) -> Vector3<f64> {
        let [u, v, w] = &self.modes;
        Vector3::new(mode_sum(u, s, y, z), mode_sum(v, s, y, z), mode_sum(w, s, y, z))
    }

    /// Advances by `dt_s` with the vehicle at `pos` (NED from the start
    /// point, m) moving at `vel` (NED, m/s) in the mean wind `mean` (NED);
    /// returns the turbulent wind at the vehicle (NED).
    pub fn step(
        &mut self,
        dt_s: f64,
        mean: &Vector3<f64>,
        pos: &Vector3<f64>,
        vel: &Vector3<f64>,
    ) -> Vector3<f64> {
        if self.modes[0].is_empty() {
            return Vector3::zeros();
        }
        let speed = mean.x.hypot(mean.y);
        if speed > 1e-9 {
            self.dir = (mean.x / speed, mean.y / speed);
        }
        let (c, s) = self.dir;
        let carried = speed.max(VON_KARMAN_MIN_ADVECTION_MPS);
        // The air at the vehicle moves through the frozen field at the
        // vehicle's velocity relative to the mean wind: along the wind
        // ds/dt = v_along - U (s = x_along - U t while U holds; integrated,
        // so a mean wind that changes with height moves the air on smoothly),
        // across it dy/dt = v_cross. The air has no mean vertical motion,
        // so its depth in the field is the vehicle's own.
        self.at[0] += (c * vel.x + s * vel.y - carried) * dt_s;
        self.at[1] += (-s * vel.x + c * vel.y) * dt_s;
        self.at[2] = pos.z;
        let t = self.sample(self.at[0], self.at[1], self.at[2]);
        // From the mean-wind axes to NED (u along the mean wind).
        Vector3::new(c * t.x - s * t.y, s * t.x + c * t.y, t.z)
    }

    /// Where the last step sampled the frozen field: along the wind, across
    /// it and down, m (the arguments of [`VonKarman::sample`]).
    pub fn air_position_m(&self) -> [f64; 3] {
        self.at
    }

    /// The model's parameters and what its spectra imply.
    pub fn truth(&self) -> TurbulenceTruth {
        let resolved = |axis: usize| {
            self.modes[axis]
                .iter()
                .map(|m| 0.5 * m.amp * m.amp)
                .sum::<f64>()
                .sqrt()
        };
        let epsilon = von_karman_epsilon(self.sigma, self.length_m);
        TurbulenceTruth {
            model: "von_karman".to_owned(),
            length_m: self.length_m,
            sigma_u_mps: self.sigma,
            sigma_v_mps: self.sigma,
            sigma_w_mps: self.sigma_w,
            tke_m2_s2: self.sigma * self.sigma + 0.5 * self.sigma_w * self.sigma_w,
            epsilon_m2_s3: epsilon,
            edr_m23_s: epsilon.cbrt(),
            kolmogorov_c: KOLMOGOROV_C,
            resolved_sigma_u_mps: resolved(0),
            resolved_sigma_v_mps: resolved(1),
            resolved_sigma_w_mps: resolved(2),
            k_min_rad_m: self.k_min,
            k_max_rad_m: self.k_max,
            modes_per_component: VON_KARMAN_MODES,
        }
    }
}

/// One component's sum of modes at (s, y, z).
fn mode_sum(modes: &[FourierMode], s: f64, y: f64, z: f64) -> f64 {
    modes
        .iter()
        .map(|m| m.amp * (m.k[0] * s + m.k[1] * y + m.k[2] * z + m.phase).cos())
        .sum()
}

/// The modes of one component (0 = u, 1 = v, 2 = w), in band order; per
/// mode the draws are its place in the band, its transverse wavenumber and
/// its phase.
fn draw_modes(
    axis: usize,
    sigma: f64,
    length_m: f64,
    k_min: f64,
    k_max: f64,
    rng: &mut StdRng,
) -> Vec<FourierMode> {
    let ratio = (k_max / k_min).powf(1.0 / VON_KARMAN_MODES as f64);
    let b = (VON_KARMAN_A * length_m).powi(2);
    let spectrum = |k: f64| {
        if axis == 0 {
            von_karman_longitudinal(k, sigma, length_m)
        } else {
            von_karman_transverse(k, sigma, length_m)
        }
    };
    let mut modes = Vec::with_capacity(VON_KARMAN_MODES);
    for i in 0..VON_KARMAN_MODES {
        let lo = k_min * ratio.powf(i as f64);
        let hi = lo * ratio;
        let amp = (2.0 * band_integral(&spectrum, lo, hi)).sqrt();
        let k1 = lo * ratio.powf(rng.gen::<f64>());
        let (k2, k3) = transverse_wavenumber(axis, k1, b, k_max, rng);
        let phase = 2.0 * PI * rng.gen::<f64>();
        modes.push(FourierMode {
            k: [k1, k2, k3],
            amp,
            phase,
        });
    }
    modes
}

/// The integral of `f` over [lo, hi] by Simpson's rule in log k
/// (int f dk = int f k d(ln k)) on eight intervals: ample for these smooth
/// spectra over bands a few per cent wide.
fn band_integral(f: &impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
    const INTERVALS: usize = 8;
    let (a, b) = (lo.ln(), hi.ln());
    let h = (b - a) / INTERVALS as f64;
    let mut sum = 0.0;
    for j in 0..=INTERVALS {
        let k = (a + h * j as f64).exp();
        let weight = if j == 0 || j == INTERVALS {
            1.0
        } else if j % 2 == 1 {
            4.0
        } else {
            2.0
        };
        sum += weight * f(k) * k;
    }
    sum * h / 3.0
}

/// A mode's transverse wavenumber (cross-wind k2, down k3), rad/m, for
/// along-wind `k1`: drawn from the isotropic spectrum tensor's component
/// `axis` given k1, below `k_max` (the mixture is set out at [`VonKarman`]).
fn transverse_wavenumber(axis: usize, k1: f64, b: f64, k_max: f64, rng: &mut StdRng) -> (f64, f64) {
    let z = b * k1 * k1;
    let c = 1.0 + z;
    let x_max = b * k_max * k_max / c;
    // theta is the angle of (k2, k3) whose sine gives the component Phi_ii
    // weights (k3 for v, k2 for w); for u, and the first term of v and w,
    // it is uniform.
    let (x, theta) = if axis == 0 {
        let x = beta_prime_2_inv(rng.gen::<f64>() * beta_prime_2_cdf(x_max), x_max);
        (x, 2.0 * PI * rng.gen::<f64>())
    } else {
        let uniform = 5.0 / 3.0 * z / c * beta_prime_1_cdf(x_max);
        let aligned = beta_prime_2_cdf(x_max);
        if rng.gen::<f64>() * (uniform + aligned) < uniform {
            let x = beta_prime_1_inv(rng.gen::<f64>() * beta_prime_1_cdf(x_max)).min(x_max);
            (x, 2.0 * PI * rng.gen::<f64>())
        } else {
            let x = beta_prime_2_inv(rng.gen::<f64>() * beta_prime_2_cdf(x_max), x_max);
            (x, sin_squared_angle(rng))
        }
    };
    let kappa = (x * c / b).sqrt();
    let (weighted, other) = (kappa * theta.sin(), kappa * theta.cos());
    if axis == 2 {
        (weighted, other)
    } else {
        (other, weighted)
    }
}

/// An angle in [0, 2 pi) with density proportional to sin^2, by rejection
/// (two tries on average).
fn sin_squared_angle(rng: &mut StdRng) -> f64 {
    for _ in 0..1000 {
        let theta = 2.0 * PI * rng.gen::<f64>();
        if rng.gen::<f64>() < theta.sin().powi(2) {
            return theta;
        }
    }
    0.5 * PI
}

/// CDF of the beta-prime(1, 11/6) distribution, density (11/6)(1 + x)^(-17/6):
/// 1 - (1 + x)^(-11/6).
fn beta_prime_1_cdf(x: f64) -> f64 {
    1.0 - (1.0 + x).powf(-11.0 / 6.0)
}

/// Inverse of [`beta_prime_1_cdf`], p in [0, 1).
fn beta_prime_1_inv(p: f64) -> f64 {
    (1.0 - p).powf(-6.0 / 11.0) - 1.0
}

/// CDF of the beta-prime(2, 5/6) distribution, density (55/36) x (1 + x)^(-17/6):
/// 1 - (11/6) t + (5/6) t^(11/5) with t = (1 + x)^(-5/6).
fn beta_prime_2_cdf(x: f64) -> f64 {
    let t = (1.0 + x).powf(-5.0 / 6.0);
    1.0 - 11.0 / 6.0 * t + 5.0 / 6.0 * t.powf(11.0 / 5.0)
}

/// Inverse of [`beta_prime_2_cdf`] for p below its value at `x_max`, by
/// bisection on t, in which the CDF falls monotonically (1 at t = 0, 0 at t = 1).
fn beta_prime_2_inv(p: f64, x_max: f64) -> f64 {
    let (mut lo, mut hi) = ((1.0 + x_max).powf(-5.0 / 6.0), 1.0_f64);
    for _ in 0..64 {
        let t = 0.5 * (lo + hi);
        if 1.0 - 11.0 / 6.0 * t + 5.0 / 6.0 * t.powf(11.0 / 5.0) > p {
            lo = t;
        } else {
            hi = t;
        }
    }
    ((0.5 * (lo + hi)).powf(-6.0 / 5.0) - 1.0).min(x_max)
}

/// The scenario's turbulence, stepped by the simulation.
// One per simulation, built once and never moved in a loop: Dryden's
// inline random generator making it the larger variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Turbulence {
    /// `turbulence_model = "dryden"`.
    Dryden(Dryden),
    /// `turbulence_model = "von_karman"`.
    VonKarman(VonKarman),
}

impl Turbulence {
    /// The model `[wind]` asks for. Each model has its own seed and only the
    /// chosen one is built, so a Dryden run never draws from the von Kármán
    /// stream: its draws are those of [`Dryden::new`] with `dryden_seed`
    /// alone.
    pub fn new(cfg: &WindConfig, dryden_seed: u64, von_karman_seed: u64) -> Self {
        match cfg.turbulence_model {
            TurbulenceModel::Dryden => Self::Dryden(Dryden::new(cfg, dryden_seed)),
            TurbulenceModel::VonKarman => Self::VonKarman(VonKarman::new(cfg, von_karman_seed)),
        }
    }

    /// Advances by `dt_s`; returns the turbulent wind at the vehicle (NED).
    /// Dryden is a process in time and ignores where the vehicle is.
    pub fn step(
        &mut self,
        dt_s: f64,
        mean: &Vector3<f64>,
        pos: &Vector3<f64>,
        vel: &Vector3<f64>,
    ) -> Vector3<f64> {
        match self {
            Self::Dryden(d) => d.step(dt_s, mean),
            Self::VonKarman(v) => v.step(dt_s, mean, pos, vel),
        }
    }

    /// The von Kármán model's parameters and derived truths; None for
    /// Dryden, whose spectra have no inertial subrange to define them.
    pub fn truth(&self) -> Option<TurbulenceTruth> {
        match self {
            Self::Dryden(_) => None,
            Self::VonKarman(v) => Some(v.truth()),
        }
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
    fn beta_prime_inverses_invert_their_cdfs() {
        for x_max in [0.5, 30.0, 1e6] {
            for p in [0.0, 0.01, 0.3, 0.7, 0.99, 0.999_999] {
                let q1 = p * beta_prime_1_cdf(x_max);
                let x1 = beta_prime_1_inv(q1);
                assert!(x1 <= x_max * (1.0 + 1e-9), "{x1} > {x_max}");
                assert!((beta_prime_1_cdf(x1) - q1).abs() < 1e-9, "p {p} x_max {x_max}");
                let q2 = p * beta_prime_2_cdf(x_max);
                let x2 = beta_prime_2_inv(q2, x_max);
                assert!(x2 <= x_max, "{x2} > {x_max}");
                assert!((beta_prime_2_cdf(x2) - q2).abs() < 1e-9, "p {p} x_max {x_max}");
            }
        }
        // Beta-prime(2, 5/6) has its median where the CDF is 1/2.
        let median = beta_prime_2_inv(0.5, f64::INFINITY);
        assert!((beta_prime_2_cdf(median) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn von_karman_spectra_integrate_to_sigma_squared_and_give_epsilon() {
        let (sigma, l): (f64, f64) = (1.3, 80.0);
        // Out to k = 1e6 / L the tails beyond hold (3/pi) a^(-5/3) 1e6^(-2/3), 6e-5 of it.
        let (lo, hi) = (1e-6 / l, 1e6 / l);
        let n = 4000;
        let r = (hi / lo).powf(1.0 / n as f64);
        let (mut fu, mut fv) = (0.0, 0.0);
        for i in 0..n {
            let a = lo * r.powf(i as f64);
            fu += band_integral(&|k| von_karman_longitudinal(k, sigma, l), a, a * r);
            fv += band_integral(&|k| von_karman_transverse(k, sigma, l), a, a * r);
        }
        assert!(
            (fu / (sigma * sigma) - 1.0).abs() < 2e-4,
            "int F_u / sigma^2 = {}",
            fu / (sigma * sigma)
        );
        assert!(
            (fv / (sigma * sigma) - 1.0).abs() < 2e-4,
            "int F_v / sigma^2 = {}",
            fv / (sigma * sigma)
        );
        // Deep in the inertial subrange F_u = C1 epsilon^(2/3) k^(-5/3), F_v 4/3 of it.
        let eps = von_karman_epsilon(sigma, l);
        assert!(
            (eps / (0.7118 * sigma.powi(3) / l) - 1.0).abs() < 1e-4,
            "epsilon {eps}"
        );
        let k = 1e4 / l;
        let kolmogorov = KOLMOGOROV_C1 * eps.powf(2.0 / 3.0) * k.powf(-5.0 / 3.0);
        assert!((von_karman_longitudinal(k, sigma, l) / kolmogorov - 1.0).abs() < 1e-6);
        assert!((von_karman_transverse(k, sigma, l) / kolmogorov - 4.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn von_karman_is_silent_without_sigma_and_draws_nothing_then() {
        let cfg = WindConfig {
            turbulence_model: TurbulenceModel::VonKarman,
            turbulence_sd_mps: 0.0,
            ..Default::default()
        };
        let mut vk = VonKarman::new(&cfg, 3);
        let mean = wind_vector(6.0, 240.0);
        let x = vk.step(0.0025, &mean, &Vector3::new(0.0, 0.0, -20.0), &Vector3::zeros());
        assert_eq!(x, Vector3::zeros());
        let t = vk.truth();
        assert_eq!((t.epsilon_m2_s3, t.resolved_sigma_u_mps), (0.0, 0.0));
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
