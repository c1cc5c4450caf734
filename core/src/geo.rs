//! Distances on the ground, the one formula the manoeuvre and replay use.

/// Distance between two (lat, lon) points in degrees, m. Equirectangular:
/// exact enough over the metres a hover drifts.
pub fn distance_m(a: (f64, f64), b: (f64, f64)) -> f64 {
    let r = 6_371_000.0;
    let dlat = (b.0 - a.0).to_radians();
    let dlon = (b.1 - a.1).to_radians() * ((a.0 + b.0) * 0.5).to_radians().cos();
    r * dlat.hypot(dlon)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_thousandth_of_a_degree_of_latitude_is_111_m() {
        let d = super::distance_m((56.0, 84.0), (56.001, 84.0));
        assert!((d - 111.19).abs() < 0.01, "{d}");
        assert_eq!(super::distance_m((1.0, 2.0), (1.0, 2.0)), 0.0);
    }
}
