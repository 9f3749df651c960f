//! ESO (17)(18) against the truth simulator.

use ascent_estimator::{Eso, EsoEstimate, EsoSettings, EsoStatus, Measurement};
use ascent_model::dynamics::{Control, State};
use ascent_model::{Bias, ScaleFactors, Vehicle};
use ascent_plant::{Plant, PlantConfig, SensorFrame};
use std::sync::Arc;

fn meas(s: &SensorFrame) -> Measurement {
    Measurement {
        range_m: s.range_m,
        altitude_m: s.altitude_m,
        velocity_mps: s.velocity_mps,
        mass_kg: s.mass_kg,
        overload_x: s.overload_x,
        overload_y: s.overload_y,
    }
}

/// φ = 1, α = 3°, from an airborne state (X0): a gentle climb (at full throttle from
/// take-off the vehicle loops within 10 s; at low throttle from take-off it hits the ground).
const U: Control<f64> = Control {
    throttle: 1.0,
    alpha: 0.05235987755982988,
};
const X0: State<f64> = State {
    h: 3000.0,
    s: 0.0,
    v: 300.0,
    theta: 0.08726646259971647,
    m: 120000.0,
};

/// Follow the plant for `duration` s; returns the max |errors| (h, v, θ) over t ∈ [1 s, end]
/// and the final estimate and truth.
fn follow(
    bias: Bias,
    factors: ScaleFactors,
    dz0: [f64; 3],
    duration: f64,
) -> ([f64; 3], Eso, Plant) {
    let veh = Arc::new(Vehicle::default_vehicle());
    let mut p = Plant::with_state(
        veh.clone(),
        PlantConfig {
            bias,
            ..Default::default()
        },
        X0,
    )
    .unwrap();
    p.apply(U.throttle, U.alpha);
    let y0 = meas(&p.sensors());
    let mut z0 = EsoEstimate::from_measurement(&y0, p.state().theta);
    z0.h_m += dz0[0];
    z0.v_mps += dz0[1];
    z0.theta_rad += dz0[2];
    let mut eso = Eso::new(EsoSettings::default(), z0, factors).unwrap();
    let mut max = [0.0f64; 3];
    while p.time_s() < duration - 1e-9 {
        let s = p.sensors();
        let x = p.state();
        let z = eso.estimate();
        if s.t_s >= 1.0 - 1e-9 {
            let e = [z.h_m - x.h, z.v_mps - x.v, z.theta_rad - x.theta];
            for i in 0..3 {
                max[i] = max[i].max(e[i].abs());
            }
        }
        assert_eq!(eso.step(&veh, &meas(&s), &p.command()), EsoStatus::Updated);
        p.advance().unwrap();
    }
    let x = p.state();
    println!(
        "  end of flight: h {:.0} m, v {:.1} m/s, theta {:.2} deg",
        x.h,
        x.v,
        x.theta.to_degrees()
    );
    (max, eso, p)
}

#[test]
fn eso_follows_the_unbiased_plant_to_centimetres_after_1s() {
    let (e, _, _) = follow(Bias::default(), ScaleFactors::NOMINAL, [0.0; 3], 10.0);
    println!(
        "no bias, exact start: max |e| over 1..10 s: h {:.3e} m, v {:.3e} m/s, theta {:.3e} deg",
        e[0],
        e[1],
        e[2].to_degrees()
    );
    assert!(e[0] < 0.05 && e[1] < 0.05 && e[2].to_degrees() < 0.1);
}

/// With a wrong start the 1-s targets are not met (θ is 0.89° off at 1 s); they are met by
/// 5 s. What remains later (~2e-3°) is the explicit-Euler floor while θ̇ changes.
#[test]
fn eso_converges_from_a_wrong_start() {
    // 10 m, 2 m/s and 1° off at t = 0.
    let dz0 = [10.0, 2.0, 1f64.to_radians()];
    let err_at = |t: f64| {
        let (_, eso, p) = follow(Bias::default(), ScaleFactors::NOMINAL, dz0, t);
        let (z, x) = (eso.estimate(), p.state());
        [
            z.h_m - x.h,
            z.v_mps - x.v,
            (z.theta_rad - x.theta).to_degrees(),
        ]
    };
    let (e1, e5, e10, e20) = (err_at(1.0), err_at(5.0), err_at(10.0), err_at(20.0));
    for (t, e) in [(1, e1), (5, e5), (10, e10), (20, e20)] {
        println!(
            "wrong start, error at {t} s: h {:.3e} m, v {:.3e} m/s, theta {:.3e} deg",
            e[0], e[1], e[2]
        );
    }
    assert!(e20[0].abs() < 0.05 && e20[1].abs() < 0.05 && e20[2].abs() < 0.1);
    assert!(e5[0].abs() < 0.05 && e5[2].abs() < 0.1 && e1[2].abs() > 0.1);
}

#[test]
fn eso_converges_under_table3_bias_with_nominal_factors() {
    let (e, eso, p) = follow(Bias::TABLE3, ScaleFactors::NOMINAL, [0.0; 3], 10.0);
    // The disturbance the nominal model misses, at the truth: true v̇ − f_v(nominal).
    let veh = p.vehicle().clone();
    let x = p.state();
    let u = p.command();
    let truth = ascent_model::dynamics::derivatives(
        &veh,
        &ascent_model::ModelParams::truth(Bias::TABLE3),
        &x,
        &u,
    );
    let nom =
        ascent_model::dynamics::derivatives(&veh, &ascent_model::ModelParams::NOMINAL, &x, &u);
    let z = eso.estimate();
    println!(
        "table 3, nominal factors: max |e| over 1..10 s: h {:.3e} m, v {:.3e} m/s, theta {:.3e} deg; z4 {:.4} vs {:.4}, z5 {:.4} vs {:.4} m/s2",
        e[0], e[1], e[2].to_degrees(), z.dist_v_mps2, truth.v - nom.v, z.dist_theta_mps2, (truth.theta - nom.theta) * x.v
    );
    assert!(e[0] < 0.5 && e[1] < 0.1 && e[2].to_degrees() < 0.1);
    assert!((z.dist_v_mps2 - (truth.v - nom.v)).abs() < 0.05);
    // z5 lags a changing disturbance: measured 0.32 m/s² behind at 10 s.
    assert!((z.dist_theta_mps2 - (truth.theta - nom.theta) * x.v).abs() < 0.5);
}

#[test]
fn set_factors_shifts_the_disturbance_so_the_total_rate_is_unchanged() {
    let (_, mut eso, p) = follow(Bias::TABLE3, ScaleFactors::NOMINAL, [0.0; 3], 3.0);
    let veh = p.vehicle().clone();
    let before = eso.modelled_rates(&veh).unwrap();
    let z_before = eso.estimate();
    assert!(eso.set_factors(&veh, Bias::TABLE3.implied_factors()));
    let after = eso.modelled_rates(&veh).unwrap();
    let z_after = eso.estimate();
    println!(
        "rates before {before:?} after {after:?}; z4 {} -> {}, z5 {} -> {}",
        z_before.dist_v_mps2,
        z_after.dist_v_mps2,
        z_before.dist_theta_mps2,
        z_after.dist_theta_mps2
    );
    assert!((before.0 - after.0).abs() < 1e-12 && (before.1 - after.1).abs() < 1e-12);
    // With the true factors the remaining v disturbance is nearly zero; z5 lags a
    // changing disturbance, so its remainder is its lag, not the bias.
    assert!(z_after.dist_v_mps2.abs() < 0.1 && z_after.dist_theta_mps2.abs() < 1.5);
    assert!(!eso.set_factors(
        &veh,
        ScaleFactors {
            thrust: f64::NAN,
            ..ScaleFactors::NOMINAL
        }
    ));
}

#[test]
fn eso_rejects_non_finite_measurements_and_settings_name_the_field() {
    let veh = Vehicle::default_vehicle();
    let y = Measurement {
        range_m: 0.0,
        altitude_m: 0.0,
        velocity_mps: 80.0,
        mass_kg: 128000.0,
        overload_x: 0.0,
        overload_y: 0.0,
    };
    let mut eso = Eso::new(
        EsoSettings::default(),
        EsoEstimate::from_measurement(&y, 0.0),
        ScaleFactors::NOMINAL,
    )
    .unwrap();
    let before = eso.estimate();
    let bad = Measurement {
        altitude_m: f64::NAN,
        ..y
    };
    assert_eq!(eso.step(&veh, &bad, &U), EsoStatus::Rejected);
    assert_eq!(eso.estimate(), before);
    let s = EsoSettings {
        delta0: 0.0,
        ..Default::default()
    };
    assert!(s.validate().unwrap_err().to_string().contains("eso.delta0"));
}

/// The Table 3 plan climbs at up to 85° (the plan's bound), and the vehicle overshoots it.
/// The guard on z3 (the division by cos z3 in e3) must lie above that: at 80° it held z3 on
/// the guard, e3 never closed, z5 wound up to 44 m/s² and the tracker lost the path angle
/// by 9°. From 83° the ESO with its default guard follows; with the old 80° guard it cannot.
#[test]
fn eso_follows_a_climb_steeper_than_80_degrees() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let steep = State {
        theta: 83f64.to_radians(),
        ..X0
    };
    let follow_steep = |settings: EsoSettings| {
        let mut p = Plant::with_state(veh.clone(), PlantConfig::default(), steep).unwrap();
        p.apply(U.throttle, U.alpha);
        let z0 = EsoEstimate::from_measurement(&meas(&p.sensors()), p.state().theta);
        let mut eso = Eso::new(settings, z0, ScaleFactors::NOMINAL).unwrap();
        let (mut max_theta_deg, mut max_z5) = (0.0f64, 0.0f64);
        let (mut min_truth_deg, mut max_truth_deg) = (f64::INFINITY, 0.0f64);
        while p.time_s() < 2.0 - 1e-9 {
            let s = p.sensors();
            let z = eso.estimate();
            min_truth_deg = min_truth_deg.min(p.state().theta.to_degrees());
            max_truth_deg = max_truth_deg.max(p.state().theta.to_degrees());
            max_theta_deg = max_theta_deg.max((z.theta_rad - p.state().theta).abs().to_degrees());
            max_z5 = max_z5.max(z.dist_theta_mps2.abs());
            eso.step(&veh, &meas(&s), &p.command());
            p.advance().unwrap();
        }
        (max_theta_deg, max_z5, [min_truth_deg, max_truth_deg])
    };
    let (e, z5, truth) = follow_steep(EsoSettings::default());
    println!("guard 88°: max |θ error| {e:.4}°, max |z5| {z5:.3} m/s², truth in {truth:.2?}°");
    assert!(
        truth[0] > 81.0 && truth[1] < 88.0,
        "the climb stays between the old guard and the new one: {truth:?}°"
    );
    assert!(e < 0.05 && z5 < 0.5, "{e}°, z5 {z5}");
    let (e80, z5_80, _) = follow_steep(EsoSettings {
        theta_max_rad: 80f64.to_radians(),
        ..EsoSettings::default()
    });
    println!("guard 80°: max |θ error| {e80:.4}°, max |z5| {z5_80:.3} m/s²");
    assert!(e80 > 1.0, "{e80}°");
}
