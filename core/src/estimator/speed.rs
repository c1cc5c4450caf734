//! Wind speed from the force balance (METHOD.md section 2).

/// Standard gravity, m/s^2.
pub const G: f64 = 9.806_65;

/// The paper's eq. 11: V_i = g tan(alpha_i) dT_i.
///
/// Kept exactly as written although it is dimensionally an acceleration
/// integrated over the step time, so it scales with how long a step takes,
/// not with the wind (see METHOD.md; `paper_speed_scales_with_step_time`
/// guards it against silent "fixes").
pub fn paper_step_speed(tan_alpha: f64, dt_s: f64) -> f64 {
    G * tan_alpha * dt_s
}

/// Solve F = 1/2 rho CdA V^2 + k V for V >= 0 (the drag model).
///
/// Uses the numerically stable root 2F / (k + sqrt(k^2 + 2 rho CdA F)),
/// which is also right when CdA or k is zero.
pub fn invert_drag(force_n: f64, rho: f64, cd_area_m2: f64, linear_coeff: f64) -> f64 {
    if !(force_n.is_finite() && force_n > 0.0) {
        return 0.0;
    }
    let a2 = rho * cd_area_m2; // = 2 * (1/2 rho CdA)
    let k = linear_coeff;
    let disc = k * k + 2.0 * a2 * force_n;
    let denom = k + disc.sqrt();
    if denom <= 0.0 {
        return 0.0;
    }
    2.0 * force_n / denom
}

/// The drag force at air speed V: 1/2 rho CdA V^2 + k V.
pub fn drag_force(v_mps: f64, rho: f64, cd_area_m2: f64, linear_coeff: f64) -> f64 {
    0.5 * rho * cd_area_m2 * v_mps * v_mps + linear_coeff * v_mps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inversion_round_trips() {
        for &(rho, cda, k) in &[(1.2, 0.05, 0.0), (1.0, 0.0, 0.3), (1.1, 0.04, 0.25)] {
            for v in [0.5, 3.0, 12.0] {
                let f = drag_force(v, rho, cda, k);
                assert!((invert_drag(f, rho, cda, k) - v).abs() < 1e-9);
            }
        }
        assert_eq!(invert_drag(-1.0, 1.2, 0.05, 0.0), 0.0);
        assert_eq!(invert_drag(f64::NAN, 1.2, 0.05, 0.0), 0.0);
    }
}
