//! Air density for the drag model.
//!
//! rho = p / (R T) from the barometer when a sample has pressure and
//! temperature; otherwise the International Standard Atmosphere (ISO 2533)
//! troposphere at the sample's altitude, or at the pressure altitude when
//! only pressure is known. An autopilot's barometer temperature is its
//! board's, often 5-20 C warmer than the air, so calibration and measurement
//! must use the same convention (docs/src/method.md, "Air density").

use crate::airframe::AirDensity;
use crate::samples::StepSample;

/// Specific gas constant of dry air, J/(kg K).
pub const R_AIR: f64 = 287.052_87;
/// Sea-level ISA density, kg/m^3.
pub const RHO_SEA_LEVEL: f64 = 1.225;
const T0_K: f64 = 288.15;
const P0_PA: f64 = 101_325.0;
const LAPSE_K_PER_M: f64 = 0.0065;
const G0: f64 = 9.806_65;

/// ISA temperature, K, at geopotential altitude `h_m` (troposphere).
fn isa_temperature_k(h_m: f64) -> f64 {
    T0_K - LAPSE_K_PER_M * h_m.clamp(-500.0, 11_000.0)
}

/// ISA density at altitude `h_m` above mean sea level.
pub fn isa_density(h_m: f64) -> f64 {
    let t = isa_temperature_k(h_m);
    let exponent = G0 / (R_AIR * LAPSE_K_PER_M);
    let p = P0_PA * (t / T0_K).powf(exponent);
    p / (R_AIR * t)
}

/// ISA density at the altitude where the ISA pressure equals `p_pa`.
fn isa_density_at_pressure(p_pa: f64) -> f64 {
    let exponent = R_AIR * LAPSE_K_PER_M / G0;
    let t = T0_K * (p_pa / P0_PA).powf(exponent);
    p_pa / (R_AIR * t)
}

/// A static pressure a barometer on a flying multicopter can read, Pa.
pub fn plausible_pressure(p: f64) -> bool {
    p.is_finite() && (20_000.0..=110_000.0).contains(&p)
}

fn plausible_temperature(t: f64) -> bool {
    t.is_finite() && (-80.0..=80.0).contains(&t)
}

/// Density for one sample, kg/m^3, per the airframe's choice.
pub fn density(choice: AirDensity, s: &StepSample) -> f64 {
    let alt = s
        .alt_m_msl
        .filter(|a| a.is_finite() && (-500.0..11_000.0).contains(a));
    let pressure = s.pressure_pa.filter(|&p| plausible_pressure(p));
    match choice {
        AirDensity::Fixed(rho) => rho,
        AirDensity::Isa => match (alt, pressure) {
            (Some(h), _) => isa_density(h),
            (None, Some(p)) => isa_density_at_pressure(p),
            (None, None) => RHO_SEA_LEVEL,
        },
        AirDensity::Samples => match (pressure, s.temperature_c.filter(|&t| plausible_temperature(t))) {
            (Some(p), Some(t)) => p / (R_AIR * (t + 273.15)),
            (Some(p), None) => isa_density_at_pressure(p),
            (None, _) => alt.map_or(RHO_SEA_LEVEL, isa_density),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isa_reference_values() {
        // ISO 2533: 1.2250 at 0 m, 1.1117 at 1000 m, 0.9093 at 3000 m.
        assert!((isa_density(0.0) - 1.2250).abs() < 5e-4);
        assert!((isa_density(1000.0) - 1.1117).abs() < 5e-4);
        assert!((isa_density(3000.0) - 0.9093).abs() < 5e-4);
        assert!((isa_density_at_pressure(89_874.6) - 1.1117).abs() < 1e-3);
    }
}
