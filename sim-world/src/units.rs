//! Physical constants and unit conversions.

/// Speed of light (m/s), as the paper uses it.
pub const SPEED_OF_LIGHT: f64 = 3e8;

/// Power ratio → dB. A zero power maps to -inf.
pub fn to_db(ratio: f64) -> f64 {
    10.0 * ratio.log10()
}

/// dB → power ratio.
pub fn from_db(db: f64) -> f64 {
    10f64.powf(db / 10.0)
}

/// dBm → W.
pub fn dbm_to_w(dbm: f64) -> f64 {
    from_db(dbm - 30.0)
}

/// Wraps an angle into (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x <= -std::f64::consts::PI {
        x += two_pi;
    } else if x > std::f64::consts::PI {
        x -= two_pi;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn db_conversions() {
        assert!((to_db(1000.0) - 30.0).abs() < 1e-12);
        assert!((from_db(-30.0) - 1e-3).abs() < 1e-15);
        assert!((dbm_to_w(-90.0) - 1e-12).abs() < 1e-24);
    }

    #[test]
    fn wraps_angles() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
    }
}
