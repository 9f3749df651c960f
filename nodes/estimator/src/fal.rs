//! The nonlinear gain function fal of (18).

/// fal(e, ω, δ) of (18): e/δ^(1−ω) for |e| ≤ δ, sgn(e)|e|^ω otherwise.
/// Continuous at |e| = δ; ω = 1 gives the linear gain fal(e, 1, δ) = e.
/// δ carries the units of e (a δ per channel, docs/numerics.md, "Estimator and tracker").
#[inline]
pub fn fal(e: f64, omega: f64, delta: f64) -> f64 {
    if e.abs() <= delta {
        e / delta.powf(1.0 - omega)
    } else {
        e.signum() * e.abs().powf(omega)
    }
}

#[cfg(test)]
mod tests {
    use super::fal;

    #[test]
    fn fal_is_continuous_at_delta_and_odd() {
        for &(w, d) in &[(0.5, 0.2), (0.25, 1.0), (0.9, 0.01)] {
            let inside = fal(d, w, d);
            let outside = fal(d * (1.0 + 1e-12), w, d);
            assert!((inside - outside).abs() < 1e-9);
            assert_eq!(fal(-0.7, w, d), -fal(0.7, w, d));
        }
        assert_eq!(fal(3.0, 1.0, 0.2), 3.0);
        assert_eq!(fal(0.1, 1.0, 0.2), 0.1);
    }
}
