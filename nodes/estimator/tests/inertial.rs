//! The inertial channel against the truth simulator: without noise it follows the true h
//! and θ, and its measured disturbances are the true ones; with altimeter noise its
//! altitude error has the variance that its correction loop's noise bandwidth predicts,
//! several times below the observer's (17).
use ascent_estimator::{Estimator, EstimatorSettings, InertialSettings};
use ascent_model::dynamics::{forces, tracking_accelerations};
use ascent_model::{Bias, ModelParams, ScaleFactors, Vehicle};
use ascent_plant::config::SensorNoise;
use ascent_plant::{Plant, PlantConfig};
mod common;

use common::meas;
use std::sync::Arc;

/// The Table 3 biases, full throttle, from α = 6° on the runway.
fn climb(noise: SensorNoise) -> (Arc<Vehicle>, Plant) {
    let veh = Arc::new(Vehicle::default_vehicle());
    let cfg = PlantConfig {
        bias: Bias::TABLE3,
        noise,
        seed: 7,
        initial_throttle: 2.0,
        initial_alpha_deg: 6.0,
        ..Default::default()
    };
    (veh.clone(), Plant::new(veh, cfg).unwrap())
}

/// One step's truth and estimate: (t, h − ĥ, θ − θ̂, true z4, z5 against `factors`, ẑ4, ẑ5).
struct Sample {
    t: f64,
    dh: f64,
    dtheta: f64,
    dist: [f64; 2],
    est_dist: [f64; 2],
}

/// A climb at θ = 15°: α by a proportional law on the true path angle, within 0–10°.
fn climb_alpha(theta: f64) -> f64 {
    (6f64.to_radians() + 0.5 * (15f64.to_radians() - theta)).clamp(0.0, 10f64.to_radians())
}

/// Fly `steps` frames with `settings`, full throttle, α by [`climb_alpha`].
fn fly(settings: EstimatorSettings, noise: SensorNoise, steps: u64) -> Vec<Sample> {
    let (veh, mut plant) = climb(noise);
    let mut est = Estimator::new(settings).unwrap();
    let mut u_prev = None;
    let mut out = Vec::new();
    for _ in 0..steps {
        let y = meas(&mut plant);
        let e = est.update(&veh, Some(&y), u_prev.as_ref()).unwrap();
        let x = plant.state();
        let u = plant.command();
        let truth = |p: &ModelParams| {
            let f = forces(&veh, p, x.h, x.v, &u);
            tracking_accelerations(&f, x.m, u.alpha)
        };
        let (tv, tt) = truth(&ModelParams {
            bias: Bias::TABLE3,
            factors: ScaleFactors::default(),
        });
        let (mv, mt) = truth(&ModelParams::reference(e.factors));
        out.push(Sample {
            t: plant.time_s(),
            dh: x.h - e.estimate.h_m,
            dtheta: x.theta - e.estimate.theta_rad,
            dist: [tv - mv, tt - mt],
            est_dist: [e.estimate.dist_v_mps2, e.estimate.dist_theta_mps2],
        });
        plant.apply(2.0, climb_alpha(x.theta));
        u_prev = Some(plant.command());
        plant.advance().unwrap();
    }
    out
}

fn inertial() -> EstimatorSettings {
    EstimatorSettings {
        inertial: Some(InertialSettings::default()),
        ..Default::default()
    }
}

fn observer_alone() -> EstimatorSettings {
    EstimatorSettings {
        inertial: None,
        ..Default::default()
    }
}

#[test]
fn without_noise_it_follows_the_true_state() {
    let run = fly(inertial(), SensorNoise::default(), 3000);
    let worst_h = run.iter().map(|s| s.dh.abs()).fold(0.0, f64::max);
    let worst_theta = run.iter().map(|s| s.dtheta.abs()).fold(0.0, f64::max);
    let observer = fly(observer_alone(), SensorNoise::default(), 3000);
    let obs_theta = observer.iter().map(|s| s.dtheta.abs()).fold(0.0, f64::max);
    println!(
        "30 s: worst |h − ĥ| {worst_h:.2e} m, |θ − θ̂| {worst_theta:.2e} rad \
         (the observer (17) alone: |θ − θ̂| {obs_theta:.2e} rad)"
    );
    assert!(worst_h < 0.02, "{worst_h}");
    assert!(worst_theta < 5e-5, "{worst_theta}");
}

#[test]
fn without_noise_its_disturbances_are_the_true_ones() {
    // Model modification off: the factors stay 1, so the disturbances are the whole 33 %
    // thrust deficit and the drag and lift biases of Table 3.
    let s = EstimatorSettings {
        model_modification: false,
        ..inertial()
    };
    let run = fly(s, SensorNoise::default(), 3000);
    // From 5 s the disturbances change by under 2 m/s² per second: the filter's lag
    // (τ = 0.1 s) is under 0.2 m/s² of them.
    let late = || run.iter().filter(|s| s.t >= 5.0);
    let worst = late()
        .map(|s| {
            (0..2)
                .map(|i| (s.dist[i] - s.est_dist[i]).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    let smallest = late().map(|s| s.dist[0].abs()).fold(f64::MAX, f64::min);
    println!("5–30 s: |z4| at least {smallest:.2} m/s², worst error of (z4, z5) {worst:.2e} m/s²");
    assert!(smallest > 10.0, "a disturbance to measure: {smallest}");
    assert!(worst < 0.2, "{worst}");
}

/// The standard deviation of x over the samples after `t0`.
fn std_after(run: &[Sample], t0: f64, x: impl Fn(&Sample) -> f64) -> f64 {
    let xs: Vec<f64> = run.iter().filter(|s| s.t >= t0).map(x).collect();
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt()
}

#[test]
fn with_altimeter_noise_the_altitude_error_is_what_the_loop_bandwidth_predicts() {
    let sigma = 0.5;
    let noise = SensorNoise {
        altitude_m: sigma,
        velocity_mps: 0.02,
        ..Default::default()
    };
    let s = InertialSettings::default();
    // The loop s² + k1 s + k2 passes white noise of variance σ² at the period dt with
    // variance σ² dt (k2 + k1²) / (2 k1) (its two-sided noise bandwidth, in Hz, times dt).
    let (k1, k2) = (2.0 * s.zeta * s.omega_rad_s, s.omega_rad_s.powi(2));
    let predicted = sigma * (0.01 * (k2 + k1 * k1) / (2.0 * k1)).sqrt();
    let run = fly(inertial(), noise, 6000);
    let measured = std_after(&run, 15.0, |s| s.dh);
    let observer = std_after(&fly(observer_alone(), noise, 6000), 15.0, |s| s.dh);
    println!(
        "σ(h − ĥ) over 15–60 s: inertial {measured:.4} m (predicted {predicted:.4} m), \
         observer (17) {observer:.4} m"
    );
    assert!(
        (0.7..1.3).contains(&(measured / predicted)),
        "{measured} against {predicted}"
    );
    assert!(observer > 3.0 * measured, "{observer} against {measured}");
}
