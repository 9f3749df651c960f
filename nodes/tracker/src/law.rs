//! The tracking law (22) and the dynamic compensation (20).
//!
//! ```text
//! u'1 = v̇_ref + κv1 fal(v_ref − z2, ωv1, δv) + κv2 fal(h_ref − z1, ωv2, δh)
//! u'2 = (θ̇_ref + κθ1 fal(θ_ref − z3, ωθ1, δθ) + κθ2 fal(h_ref − z1, ωθ2, δh)) z2
//! a_v = u'1 − z4 + g sin z3,   a_θ = u'2 − z5 + (g − z2²/(R_e + z1)) cos z3      (20)
//! ```
//!
//! The paper uses one δ for errors in m, m/s and rad, which is ill-posed
//! (docs/numerics.md): here each error has its own δ in its own units, and every ω defaults
//! to 1, i.e. linear feedback (fal(e, 1, δ) = e). Defaults (notes' prototypes):
//! κv1 = 0.1 1/s, κv2 = 0, κθ1 = 0.3 1/s, κθ2 = 1e-4 rad/(m·s).
//!
//! Linearised about the reference, the altitude error closes through the θ channel as
//! s² + κθ1 s + κθ2 v cos θ: its damping falls as the vehicle speeds up (ζ = 0.3 at
//! 2500 m/s). κθ1 is raised where needed to keep ζ ≥ [`LawSettings::altitude_damping`]
//! ([`LawSettings::kappa_theta1_at`]); below v = (κθ1 / 2ζ)² / (κθ2 cos θ), 225 m/s in level
//! flight with the defaults, the gain is κθ1.

use ascent_estimator::{fal, EsoEstimate};
use ascent_model::Vehicle;

/// The default [`LawSettings::altitude_damping`]: critical, the least Δh without more α
/// rate limiting (the measurements are in docs/results.md).
const ALTITUDE_DAMPING: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawSettings {
    /// κv1 [1/s]. Default 0.1.
    pub kappa_v1: f64,
    /// κv2 [1/s² per m of altitude error → m/s²]. Default 0 (the notes used none).
    pub kappa_v2: f64,
    /// κθ1 [1/s]. Default 0.3.
    pub kappa_theta1: f64,
    /// κθ2 [rad/(m·s)]. Default 1e-4.
    pub kappa_theta2: f64,
    /// The least damping ζ of the altitude loop s² + κθ1 s + κθ2 v cos θ; 0 keeps κθ1
    /// fixed, as in (22).
    pub altitude_damping: f64,
    /// ω of the v-error, h-error (v channel), θ-error, h-error (θ channel) terms. Default 1.
    pub omega: [f64; 4],
    /// δ of the v error [m/s], h error [m], θ error [rad]. Defaults 1 m/s, 10 m, 0.01 rad.
    pub delta_v_mps: f64,
    pub delta_h_m: f64,
    pub delta_theta_rad: f64,
}

impl Default for LawSettings {
    fn default() -> Self {
        LawSettings {
            kappa_v1: 0.1,
            kappa_v2: 0.0,
            kappa_theta1: 0.3,
            kappa_theta2: 1e-4,
            altitude_damping: ALTITUDE_DAMPING,
            omega: [1.0; 4],
            delta_v_mps: 1.0,
            delta_h_m: 10.0,
            delta_theta_rad: 0.01,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LawError {
    #[error("law.{field}: {reason}")]
    Settings { field: &'static str, reason: String },
    #[error("tracking-law input is not finite: {0}")]
    NonFinite(String),
}

impl LawSettings {
    pub fn validate(&self) -> Result<(), LawError> {
        let bad = |field, reason: String| Err(LawError::Settings { field, reason });
        for (field, k) in [
            ("kappa_v1", self.kappa_v1),
            ("kappa_v2", self.kappa_v2),
            ("kappa_theta1", self.kappa_theta1),
            ("kappa_theta2", self.kappa_theta2),
            ("altitude_damping", self.altitude_damping),
        ] {
            if !(k.is_finite() && k >= 0.0) {
                return bad(field, format!("must be finite and >= 0, found {k}"));
            }
        }
        if !self.omega.iter().all(|w| *w > 0.0 && *w <= 1.0) {
            return bad(
                "omega",
                format!("each must be in (0, 1], found {:?}", self.omega),
            );
        }
        for (field, d) in [
            ("delta_v_mps", self.delta_v_mps),
            ("delta_h_m", self.delta_h_m),
            ("delta_theta_rad", self.delta_theta_rad),
        ] {
            if !(d.is_finite() && d > 0.0) {
                return bad(field, format!("must be a positive number, found {d}"));
            }
        }
        Ok(())
    }

    /// κθ1 at the reference point `r`: the larger of κθ1 and 2 ζ ωn, ωn² = κθ2 v cos θ.
    pub fn kappa_theta1_at(&self, r: &ReferencePoint) -> f64 {
        let wn2 = (self.kappa_theta2 * r.v_mps * r.theta_rad.cos()).max(0.0);
        self.kappa_theta1
            .max(2.0 * self.altitude_damping * wn2.sqrt())
    }
}

/// The reference state and rates at the current time (evaluated by the caller).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferencePoint {
    pub h_m: f64,
    pub v_mps: f64,
    pub theta_rad: f64,
    pub v_dot_mps2: f64,
    pub theta_dot_rad_s: f64,
}

/// (22) then (20): the desired (a_v, a_θ) [m/s²] of (19) from the observer estimate.
pub fn desired_accelerations(
    veh: &Vehicle,
    s: &LawSettings,
    z: &EsoEstimate,
    r: &ReferencePoint,
) -> Result<(f64, f64), LawError> {
    let all = [
        z.h_m,
        z.v_mps,
        z.theta_rad,
        z.dist_v_mps2,
        z.dist_theta_mps2,
        r.h_m,
        r.v_mps,
        r.theta_rad,
        r.v_dot_mps2,
        r.theta_dot_rad_s,
    ];
    if !all.iter().all(|x| x.is_finite()) {
        return Err(LawError::NonFinite(format!(
            "estimate {z:?}, reference {r:?}"
        )));
    }
    let eh = r.h_m - z.h_m;
    let u1 = r.v_dot_mps2
        + s.kappa_v1 * fal(r.v_mps - z.v_mps, s.omega[0], s.delta_v_mps)
        + s.kappa_v2 * fal(eh, s.omega[1], s.delta_h_m);
    let u2 = (r.theta_dot_rad_s
        + s.kappa_theta1_at(r) * fal(r.theta_rad - z.theta_rad, s.omega[2], s.delta_theta_rad)
        + s.kappa_theta2 * fal(eh, s.omega[3], s.delta_h_m))
        * z.v_mps;
    let radius = veh.earth_radius + z.h_m;
    let g = veh.gravity(z.h_m);
    let (st, ct) = z.theta_rad.sin_cos();
    let a_v = u1 - z.dist_v_mps2 + g * st;
    let a_theta = u2 - z.dist_theta_mps2 + (g - z.v_mps * z.v_mps / radius) * ct;
    Ok((a_v, a_theta))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn law_on_the_reference_returns_feed_forward_plus_gravity_minus_disturbance() {
        let veh = Vehicle::default_vehicle();
        let s = LawSettings::default();
        let z = EsoEstimate {
            h_m: 1000.0,
            v_mps: 300.0,
            theta_rad: 0.1,
            dist_v_mps2: 0.5,
            dist_theta_mps2: -0.2,
        };
        let r = ReferencePoint {
            h_m: 1000.0,
            v_mps: 300.0,
            theta_rad: 0.1,
            v_dot_mps2: 2.0,
            theta_dot_rad_s: 0.01,
        };
        let (av, at) = desired_accelerations(&veh, &s, &z, &r).unwrap();
        let radius = veh.earth_radius + 1000.0;
        let g = veh.g0 * (veh.earth_radius / radius).powi(2);
        assert!((av - (2.0 - 0.5 + g * 0.1f64.sin())).abs() < 1e-12);
        assert!(
            (at - (0.01 * 300.0 + 0.2 + (g - 300.0 * 300.0 / radius) * 0.1f64.cos())).abs() < 1e-12
        );
        // A 1 m/s velocity deficit adds κv1 · 1 m/s.
        let (av2, _) =
            desired_accelerations(&veh, &s, &EsoEstimate { v_mps: 299.0, ..z }, &r).unwrap();
        assert!((av2 - av - 0.1).abs() < 1e-12);
        assert!(desired_accelerations(&veh, &s, &EsoEstimate { h_m: f64::NAN, ..z }, &r).is_err());
        assert!(LawSettings {
            delta_h_m: 0.0,
            ..s
        }
        .validate()
        .unwrap_err()
        .to_string()
        .contains("law.delta_h_m"));
    }
}
