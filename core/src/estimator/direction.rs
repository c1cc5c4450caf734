//! Where the wind comes from, relative to the nose, by three cues.
//!
//! - Table (paper, section 3 and eq. 13): the ranking of motor powers names
//!   one of 16 sectors of 22.5 deg. The table is not hard-coded: a motor's
//!   predicted rank for relative direction beta is how close its azimuth is
//!   to the harder side (downwind beta+180 by default, or upwind beta), so
//!   the paper's quad table falls out of the ArduPilot/PX4 quad-X geometry
//!   and hexa/octo layouts get theirs for free.
//! - Power vector: the power-weighted sum of motor position vectors points
//!   to the harder side; a continuous refinement of the table.
//! - Tilt: the horizontal projection of the thrust vector points to where
//!   the wind comes from (it balances the drag), from ATTITUDE alone.

use std::cmp::Ordering;

use crate::airframe::{HarderSide, Motor};

use super::circular::wrap_360;

/// Number of sectors in the paper's table.
pub const SECTORS: usize = 16;

/// Width of one sector, degrees.
pub const SECTOR_DEG: f64 = 360.0 / SECTORS as f64;

/// How strongly each motor is predicted to work for relative direction
/// `beta_deg` (from, clockwise from the nose): cos of the angle between its
/// azimuth and the harder side. Higher means more power.
pub fn predicted_scores(motors: &[Motor], harder: HarderSide, beta_deg: f64) -> Vec<f64> {
    let toward = match harder {
        HarderSide::Downwind => beta_deg + 180.0,
        HarderSide::Upwind => beta_deg,
    };
    motors
        .iter()
        .map(|m| (m.azimuth_deg - toward).to_radians().cos())
        .collect()
}

/// The relation of every motor pair under a tie tolerance: entry (j, l) for
/// j < l, in row-major order.
fn pair_relations(values: &[f64], tolerance: f64) -> Vec<Ordering> {
    let mut out = Vec::with_capacity(values.len() * values.len() / 2);
    for j in 0..values.len() {
        for l in (j + 1)..values.len() {
            let d = values[j] - values[l];
            out.push(if d > tolerance {
                Ordering::Greater
            } else if d < -tolerance {
                Ordering::Less
            } else {
                Ordering::Equal
            });
        }
    }
    out
}

/// A ranking written as the paper writes it, e.g. "W2 = W4 > W1 = W3".
pub fn ranking_string(values: &[f64], tolerance: f64) -> String {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    // Stable: equal values keep motor-number order, as the paper lists them.
    idx.sort_by(|&a, &b| values[b].partial_cmp(&values[a]).unwrap_or(Ordering::Equal));
    let mut out = String::new();
    for (k, &i) in idx.iter().enumerate() {
        if k > 0 {
            let prev = values[idx[k - 1]];
            out.push_str(if prev - values[i] > tolerance {
                " > "
            } else {
                " = "
            });
        }
        out.push_str(&format!("W{}", i + 1));
    }
    out
}

/// The sector (index 0..16) whose predicted ranking best matches the
/// measured motor powers, and its relative direction beta, degrees.
///
/// Matching counts motor pairs whose relation (greater, equal, less) agrees;
/// two powers are equal when they differ by less than `tie_tolerance` times
/// the spread between the strongest and weakest motor. Among sectors that
/// agree equally, the one nearest `hint_deg` (the continuous power-vector
/// estimate) wins, so noise cannot flip the answer to the far side.
pub fn table_sector(
    motors: &[Motor],
    harder: HarderSide,
    powers: &[f64],
    tie_tolerance: f64,
    hint_deg: Option<f64>,
) -> Option<(usize, f64)> {
    if powers.len() != motors.len() || powers.iter().any(|p| !p.is_finite()) {
        return None;
    }
    let max = powers.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = powers.iter().copied().fold(f64::INFINITY, f64::min);
    let spread = max - min;
    if spread <= 0.0 {
        // All motors equal: no information about direction.
        return None;
    }
    let measured = pair_relations(powers, tie_tolerance * spread);
    let mut best: Option<(usize, usize, f64)> = None; // (agree, sector, distance to hint)
    for k in 0..SECTORS {
        let beta = k as f64 * SECTOR_DEG;
        // Predicted scores are exact cosines; ties in geometry differ only
        // by rounding, hence the tiny tolerance.
        let predicted = pair_relations(&predicted_scores(motors, harder, beta), 1e-9);
        let agree = predicted.iter().zip(&measured).filter(|(a, b)| a == b).count();
        let dist = hint_deg.map_or(0.0, |h| super::circular::wrap_180(beta - h).abs());
        let better = match best {
            None => true,
            Some((a, _, d)) => agree > a || (agree == a && dist < d),
        };
        if better {
            best = Some((agree, k, dist));
        }
    }
    best.map(|(_, k, _)| (k, k as f64 * SECTOR_DEG))
}

/// Continuous relative direction (from, clockwise from the nose) from the
/// power-weighted motor positions. `None` when powers are missing or equal.
pub fn power_vector_beta(motors: &[Motor], harder: HarderSide, powers: &[f64]) -> Option<f64> {
    if powers.len() != motors.len() || powers.iter().any(|p| !p.is_finite()) {
        return None;
    }
    let mean = powers.iter().sum::<f64>() / powers.len() as f64;
    let (mut x, mut y) = (0.0, 0.0);
    for (m, &p) in motors.iter().zip(powers) {
        let a = m.azimuth_deg.to_radians();
        x += (p - mean) * a.cos();
        y += (p - mean) * a.sin();
    }
    if x.hypot(y) <= 1e-9 * mean.abs().max(1.0) {
        return None;
    }
    let toward_harder = y.atan2(x).to_degrees();
    Some(wrap_360(match harder {
        HarderSide::Downwind => toward_harder + 180.0,
        HarderSide::Upwind => toward_harder,
    }))
}

/// Horizontal thrust per unit weight, in the north-east frame: the thrust
/// vector's horizontal projection divided by its vertical part, so its
/// magnitude is tan(alpha) with cos(alpha) = cos(roll) cos(pitch) (eq. 6:
/// F_B = m g tan(alpha)). It points where the wind comes from.
///
/// Attitude is the ZYX Euler of MAVLink ATTITUDE. Body z (down) in NED is
/// R e3 = [c(psi) s(theta) c(phi) + s(psi) s(phi), s(psi) s(theta) c(phi) - c(psi) s(phi), c(theta) c(phi)];
/// thrust acts along -z.
pub fn tilt_vector_ne(roll_deg: f64, pitch_deg: f64, heading_deg: f64) -> [f64; 2] {
    let (sphi, cphi) = roll_deg.to_radians().sin_cos();
    let (sth, cth) = pitch_deg.to_radians().sin_cos();
    let (spsi, cpsi) = heading_deg.to_radians().sin_cos();
    let up = cth * cphi;
    let n = -(cpsi * sth * cphi + spsi * sphi);
    let e = -(spsi * sth * cphi - cpsi * sphi);
    [n / up, e / up]
}

/// The roll and pitch, deg, of a body at `heading_deg` whose tilt vector
/// (`tilt_vector_ne`) is (n, e): its inverse.
pub fn attitude_of_tilt(n: f64, e: f64, heading_deg: f64) -> (f64, f64) {
    let (sh, ch) = heading_deg.to_radians().sin_cos();
    let fwd = n * ch + e * sh;
    let right = -n * sh + e * ch;
    let pitch = (-fwd).atan();
    ((right * pitch.cos()).atan().to_degrees(), pitch.to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::motor_preset;

    #[test]
    fn nose_down_tilts_north_at_heading_zero() {
        let [n, e] = tilt_vector_ne(0.0, -10.0, 0.0);
        assert!((n - 10f64.to_radians().tan()).abs() < 1e-12 && e.abs() < 1e-12);
        // Right wing down at heading 0: thrust leans east.
        let [n, e] = tilt_vector_ne(10.0, 0.0, 0.0);
        assert!(n.abs() < 1e-12 && e > 0.0);
        // Nose down while facing east: thrust leans east.
        let [n, e] = tilt_vector_ne(0.0, -10.0, 90.0);
        assert!(n.abs() < 1e-12 && e > 0.17);
    }

    #[test]
    fn power_vector_points_away_from_harder_motors() {
        let m = motor_preset("quad-x-ardupilot").unwrap();
        // M2 (225) works hardest: the wind comes from 45 deg.
        let b = power_vector_beta(&m, HarderSide::Downwind, &[100.0, 110.0, 105.0, 105.0]).unwrap();
        assert!((b - 45.0).abs() < 1e-9, "{b}");
        assert!(power_vector_beta(&m, HarderSide::Downwind, &[1.0; 4]).is_none());
    }

    #[test]
    fn ranking_string_matches_paper_notation() {
        assert_eq!(ranking_string(&[1.0, 2.0, 1.0, 2.0], 0.01), "W2 = W4 > W1 = W3");
    }
}
