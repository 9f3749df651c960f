//! The first guess of a regeneration after a factor jump: the plan in force, stretched in
//! time to the horizon the new model needs.
//!
//! A jump of the scale factors (16) moves t_f far (under Table 3 at t = 1 s, nominal →
//! (0.665, 0.91, 0.91): 126 → 284 s), and a warm start with the old horizon then starts
//! far from the new optimum. The horizon is predicted from the specific-energy balance
//! ė = (P cos α − D) v / m (lift does no work, gravity is in e = g h + v²/2): along the
//! old plan's remaining path the energy to gain is fixed, so the time to gain it scales
//! with the ratio of the old model's energy rate to the new one's.

use crate::solution::Trajectory;
use ascent_model::dynamics::{forces, Control};
use ascent_model::{ModelParams, ScaleFactors, Vehicle};

/// The horizon t_f − t0 [s] over which a vehicle with `to` factors gains the specific energy
/// that `path` (flown with `from`) gains from `t0` to its end; `None` where the new model
/// gains none along that path.
pub fn energy_rate_horizon(
    vehicle: &Vehicle,
    path: &Trajectory,
    t0: f64,
    from: ScaleFactors,
    to: ScaleFactors,
) -> Option<f64> {
    let (old, new) = (ModelParams::reference(from), ModelParams::reference(to));
    let rate = |p: &ModelParams, j: usize| {
        let u = Control {
            throttle: path.throttle[j],
            alpha: path.alpha_rad[j],
        };
        let f = forces(vehicle, p, path.h_m[j], path.v_mps[j], &u);
        (f.thrust * u.alpha.cos() - f.drag) * path.v_mps[j] / path.m_kg[j]
    };
    let (mut gain_old, mut gain_new, mut span) = (0.0, 0.0, 0.0);
    for j in 1..path.t_s.len() {
        let (a, b) = (path.t_s[j - 1].max(t0), path.t_s[j]);
        if b <= a {
            continue;
        }
        // Trapezoid rule over the part of each step after t0.
        gain_old += 0.5 * (rate(&old, j - 1) + rate(&old, j)) * (b - a);
        gain_new += 0.5 * (rate(&new, j - 1) + rate(&new, j)) * (b - a);
        span += b - a;
    }
    (gain_new > 0.0 && gain_old > 0.0).then(|| span * gain_old / gain_new)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn level_path(n: usize, tf: f64) -> Trajectory {
        let t_s: Vec<f64> = (0..n).map(|j| tf * j as f64 / (n - 1) as f64).collect();
        let c = |v: f64| vec![v; n];
        Trajectory {
            t_s,
            h_m: c(5_000.0),
            s_m: c(0.0),
            v_mps: c(400.0),
            theta_rad: c(0.0),
            m_kg: c(120_000.0),
            throttle: c(1.9),
            alpha_rad: c(0.05),
            throttle_rate_per_s: c(0.0),
            alpha_rate_rad_s: c(0.0),
        }
    }

    #[test]
    fn unchanged_factors_keep_the_horizon_and_less_thrust_lengthens_it() {
        let v = Vehicle::default_vehicle();
        let path = level_path(21, 100.0);
        let n = ScaleFactors::NOMINAL;
        let same = energy_rate_horizon(&v, &path, 20.0, n, n).unwrap();
        assert!((same - 80.0).abs() < 1e-9, "{same}");
        let weak = ScaleFactors { thrust: 0.9, ..n };
        let longer = energy_rate_horizon(&v, &path, 20.0, n, weak).unwrap();
        // On a constant path the ratio is exact: (P − D) / (0.9 P − D).
        let u = Control {
            throttle: 1.9,
            alpha: 0.05,
        };
        let f = forces(&v, &ModelParams::reference(n), 5_000.0, 400.0, &u);
        let (p, d) = (f.thrust * 0.05f64.cos(), f.drag);
        let exact = 80.0 * (p - d) / (0.9 * p - d);
        assert!((longer - exact).abs() < 1e-6 * exact, "{longer} vs {exact}");
        assert!(longer > 80.0);
    }

    #[test]
    fn a_model_that_cannot_gain_energy_gives_no_horizon() {
        let v = Vehicle::default_vehicle();
        let path = level_path(11, 50.0);
        let none = ScaleFactors {
            thrust: 0.01,
            drag: 5.0,
            lift: 1.0,
        };
        assert_eq!(
            energy_rate_horizon(&v, &path, 0.0, ScaleFactors::NOMINAL, none),
            None
        );
    }
}
