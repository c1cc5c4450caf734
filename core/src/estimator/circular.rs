//! Circular statistics for directions in degrees.
//!
//! Eq. 14 of the paper averages angles arithmetically, which fails across
//! north (the mean of 350 and 10 is 180). Everything here averages unit
//! vectors instead (Mardia & Jupp, Directional Statistics, 2000, ch. 2).

/// Wrap to [0, 360).
pub fn wrap_360(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    // rem_euclid can return 360.0 for tiny negative inputs by rounding.
    if w >= 360.0 {
        0.0
    } else {
        w
    }
}

/// Wrap to [-180, 180).
pub fn wrap_180(deg: f64) -> f64 {
    wrap_360(deg + 180.0) - 180.0
}

/// The signed smallest angle from `b` to `a`, degrees in [-180, 180).
pub fn angle_diff(a: f64, b: f64) -> f64 {
    wrap_180(a - b)
}

/// Circular mean and standard deviation of a set of angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircularStats {
    /// Mean direction, [0, 360).
    pub mean_deg: f64,
    /// Circular standard deviation sqrt(-2 ln R), degrees.
    pub sd_deg: f64,
    /// Mean resultant length R in [0, 1].
    pub resultant: f64,
}

/// Circular statistics of `angles` (degrees), optionally weighted. `None`
/// when there is nothing to average or the vectors cancel.
pub fn circular_stats(angles: impl IntoIterator<Item = (f64, f64)>) -> Option<CircularStats> {
    let (mut s, mut c, mut w_sum) = (0.0, 0.0, 0.0);
    for (a, w) in angles {
        if !a.is_finite() || !w.is_finite() || w <= 0.0 {
            continue;
        }
        let r = a.to_radians();
        s += w * r.sin();
        c += w * r.cos();
        w_sum += w;
    }
    if w_sum <= 0.0 {
        return None;
    }
    let resultant = (s.hypot(c) / w_sum).min(1.0);
    if resultant < 1e-12 {
        return None;
    }
    Some(CircularStats {
        mean_deg: wrap_360(s.atan2(c).to_degrees()),
        sd_deg: (-2.0 * resultant.ln()).max(0.0).sqrt().to_degrees(),
        resultant,
    })
}

/// A running sum of the unit vectors of angles: how every heading and
/// direction in windhover is averaged (step headings in the manoeuvre and
/// in replay, pattern legs, report means).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AngleSum {
    s: f64,
    c: f64,
}

impl AngleSum {
    /// Add an angle, degrees.
    pub fn add(&mut self, deg: f64) {
        let (s, c) = deg.to_radians().sin_cos();
        self.s += s;
        self.c += c;
    }

    /// The mean angle, degrees in [0, 360) (0 for an empty sum).
    pub fn mean_deg(&self) -> f64 {
        wrap_360(self.s.atan2(self.c).to_degrees())
    }

    /// The mean angle, or None when the vectors cancel (or none were added).
    pub fn mean_if_defined(&self) -> Option<f64> {
        (self.s.hypot(self.c) > 1e-9).then(|| self.mean_deg())
    }
}

impl FromIterator<f64> for AngleSum {
    fn from_iter<I: IntoIterator<Item = f64>>(it: I) -> AngleSum {
        let mut a = AngleSum::default();
        for d in it {
            a.add(d);
        }
        a
    }
}

/// Unweighted circular mean of angles in degrees.
pub fn circular_mean(angles: &[f64]) -> Option<CircularStats> {
    circular_stats(angles.iter().map(|&a| (a, 1.0)))
}

/// The heading bin of a continuous turn of `n` bins whose bin 0 is centred
/// on `first_deg` (the daemon's, `replay`'s and the self-calibration
/// pattern's one rule).
pub fn heading_bin(yaw_deg: f64, first_deg: f64, n: usize) -> usize {
    let width = 360.0 / n as f64;
    let rel = (yaw_deg - first_deg).rem_euclid(360.0);
    ((rel / width).round() as usize) % n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_across_north() {
        let m = circular_mean(&[350.0, 10.0]).unwrap();
        assert!(wrap_180(m.mean_deg).abs() < 1e-9, "{m:?}");
        assert!((m.sd_deg - 10.0).abs() < 0.2, "{m:?}");
    }

    #[test]
    fn opposite_angles_have_no_mean() {
        assert!(circular_mean(&[90.0, 270.0]).is_none());
        assert!(circular_mean(&[]).is_none());
    }

    #[test]
    fn wraps() {
        assert_eq!(wrap_360(-1e-17), 0.0);
        assert_eq!(wrap_360(720.5), 0.5);
        assert_eq!(wrap_180(190.0), -170.0);
    }
}
