//! The altitude loop of the tracking law (22) with (20), closed through the model's own
//! path-angle equation: a 1 m altitude offset on a level reference at 2 500 m/s, 45 km.
//! Linearised, the error closes as s² + κθ1 s + κθ2 v cos θ; with the defaults
//! (κθ2 = 1e-4) ωn = 0.5 rad/s, so the paper's fixed κθ1 = 0.3 gives ζ = 0.3 and an
//! overshoot of exp(−πζ/√(1−ζ²)) = 37 %, and the damping floor ζ = 1 none.
use ascent_estimator::EsoEstimate;
use ascent_model::Vehicle;
use ascent_tracker::law::{desired_accelerations, LawSettings, ReferencePoint};

/// The altitude error's extremes after a 1 m offset: (most negative, |e| at the end) [m].
fn altitude_response(s: &LawSettings, seconds: f64) -> (f64, f64) {
    let veh = Vehicle::default_vehicle();
    let (h_ref, v) = (45_000.0, 2_500.0);
    let reference = ReferencePoint {
        h_m: h_ref,
        v_mps: v,
        theta_rad: 0.0,
        v_dot_mps2: 0.0,
        theta_dot_rad_s: 0.0,
    };
    let (mut h, mut theta) = (h_ref + 1.0, 0.0f64);
    let dt = 1e-3;
    let mut lowest = f64::INFINITY;
    for _ in 0..(seconds / dt) as usize {
        let z = EsoEstimate {
            h_m: h,
            v_mps: v,
            theta_rad: theta,
            dist_v_mps2: 0.0,
            dist_theta_mps2: 0.0,
        };
        let (_, a_theta) = desired_accelerations(&veh, s, &z, &reference).unwrap();
        // The path-angle equation of (1) under the commanded path-normal acceleration.
        let r = veh.earth_radius + h;
        let g = veh.gravity(h);
        let theta_dot = (a_theta - (g - v * v / r) * theta.cos()) / v;
        h += dt * v * theta.sin();
        theta += dt * theta_dot;
        lowest = lowest.min(h - h_ref);
    }
    (lowest, (h - h_ref).abs())
}

#[test]
fn the_damping_floor_removes_the_altitude_loops_overshoot_at_hypersonic_speed() {
    let fixed = LawSettings {
        altitude_damping: 0.0,
        ..LawSettings::default()
    };
    let (lowest, _) = altitude_response(&fixed, 30.0);
    assert!(
        (-0.42..=-0.32).contains(&lowest),
        "κθ1 fixed at 0.3: overshoot {lowest} m, expected about −0.37 m (ζ = 0.3)"
    );
    let floored = LawSettings::default();
    assert_eq!(floored.altitude_damping, 1.0);
    let (lowest, end) = altitude_response(&floored, 20.0);
    assert!(lowest > -1e-3, "ζ = 1: overshoot {lowest} m, expected none");
    // Critical damping: e(t) = (1 + ωn t) e^{−ωn t}, 4.5e-4 at 20 s.
    assert!(end < 1e-3, "ζ = 1: |e| = {end} m after 20 s");
}

#[test]
fn the_damping_floor_leaves_the_gain_alone_at_low_speed() {
    let s = LawSettings::default();
    let at = |v_mps: f64, theta_deg: f64| {
        s.kappa_theta1_at(&ReferencePoint {
            h_m: 1000.0,
            v_mps,
            theta_rad: f64::to_radians(theta_deg),
            v_dot_mps2: 0.0,
            theta_dot_rad_s: 0.0,
        })
    };
    // Below (κθ1 / 2ζ)² / κθ2 = 225 m/s in level flight, and in the climb at 400 m/s, 80°.
    assert_eq!(at(200.0, 0.0), s.kappa_theta1);
    assert_eq!(at(400.0, 80.0), s.kappa_theta1);
    // 2 ζ √(κθ2 v cos θ) above it.
    assert!((at(2_500.0, 0.0) - 1.0).abs() < 1e-12);
    assert!((at(900.0, 60.0) - 2.0 * (1e-4f64 * 900.0 * 0.5).sqrt()).abs() < 1e-12);
}
