//! The estimator object: missing or invalid frames make it coast (and say so), valid frames
//! resume the observer; RLS feeds the factors to the observer once settled.
use ascent_estimator::{Estimator, EstimatorHealth, EstimatorSettings, Measurement};
use ascent_model::{Bias, Vehicle};
use ascent_plant::{Plant, PlantConfig};
mod common;

use common::meas;
use std::sync::Arc;

#[test]
fn coasts_through_missing_frames_and_identifies_the_bias() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let cfg = PlantConfig {
        bias: Bias::TABLE3,
        initial_throttle: 2.0,
        initial_alpha_deg: 6.0,
        ..Default::default()
    };
    let mut plant = Plant::new(veh.clone(), cfg).unwrap();
    let mut est = Estimator::new(EstimatorSettings::default()).unwrap();
    let mut u_prev = None;
    let mut worst_coast_h: f64 = 0.0;
    for k in 0..1000u64 {
        let y = meas(&mut plant);
        // Frames 300..350 are lost; frame 400 is garbage.
        let frame = match k {
            300..350 => None,
            400 => Some(Measurement {
                altitude_m: f64::NAN,
                ..y
            }),
            _ => Some(y),
        };
        let out = est
            .update(&veh, frame.as_ref(), u_prev.as_ref())
            .expect("an estimate");
        match k {
            300..350 => {
                assert_eq!(out.health, EstimatorHealth::Coasting { missed: k - 299 });
                worst_coast_h = worst_coast_h.max((out.estimate.h_m - plant.state().h).abs());
            }
            400 => assert_eq!(out.health, EstimatorHealth::Coasting { missed: 1 }),
            _ => assert_eq!(out.health, EstimatorHealth::Ok, "k {k}"),
        }
        plant.apply(2.0, 6f64.to_radians());
        u_prev = Some(plant.command());
        plant.advance().unwrap();
    }
    println!("worst altitude error while coasting 0.5 s: {worst_coast_h:.3} m");
    assert!(worst_coast_h < 1.0, "{worst_coast_h}");
    let out = est
        .update(&veh, Some(&meas(&mut plant)), u_prev.as_ref())
        .unwrap();
    let k = Bias::TABLE3.implied_factors();
    assert!(out.factors_converged);
    assert!(
        (out.factors.thrust - k.thrust).abs() < 1e-3
            && (out.factors.drag - k.drag).abs() < 1e-3
            && (out.factors.lift - k.lift).abs() < 1e-3,
        "{:?}",
        out.factors
    );
}
