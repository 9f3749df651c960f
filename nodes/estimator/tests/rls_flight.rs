//! RLS (10)–(15) against the truth simulator.

use ascent_estimator::{Measurement, Rls, RlsSettings, RlsStatus};
use ascent_model::dynamics::Control;
use ascent_model::{Bias, ScaleFactors, Vehicle};
use ascent_plant::{Plant, PlantConfig, SensorFrame, SensorNoise};
use std::sync::Arc;

/// Full throttle, α a 1°/s triangle wave between 4° and 8° (within the Table 2 rate limit).
fn command(t: f64) -> Control<f64> {
    let p = t % 8.0;
    let deg = if p < 4.0 { 4.0 + p } else { 12.0 - p };
    Control {
        throttle: 2.0,
        alpha: deg.to_radians(),
    }
}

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

fn rel_err(f: ScaleFactors, t: ScaleFactors) -> f64 {
    [(f.thrust, t.thrust), (f.drag, t.drag), (f.lift, t.lift)]
        .iter()
        .map(|(a, b)| ((a - b) / b).abs())
        .fold(0.0, f64::max)
}

/// Fly `plant` for `duration` s feeding the RLS; returns (time first within tol and staying
/// within it, final relative error).
fn fly(
    plant: &mut Plant,
    rls: &mut Rls,
    duration: f64,
    truth: ScaleFactors,
    tol: f64,
) -> (Option<f64>, f64) {
    let veh = plant.vehicle().clone();
    let t0 = plant.time_s();
    let mut within_since = None;
    let mut first = !rls.is_initialised();
    while plant.time_s() < t0 + duration - 1e-9 {
        let u = command(plant.time_s());
        plant.apply(u.throttle, u.alpha);
        let s = plant.sensors();
        let status = rls.observe(&veh, &meas(&s), &plant.command());
        if first {
            assert!(matches!(status, RlsStatus::Collecting { .. }), "{status:?}");
            first = false;
        }
        assert_ne!(status, RlsStatus::Rejected);
        let e = rel_err(rls.factors(), truth);
        if rls.is_initialised() && e < tol {
            within_since.get_or_insert(s.t_s - t0);
        } else {
            within_since = None;
        }
        plant.advance().expect("the flight stays in the envelope");
    }
    (within_since, rel_err(rls.factors(), truth))
}

fn plant(bias: Bias, noise: SensorNoise) -> Plant {
    let veh = Arc::new(Vehicle::default_vehicle());
    Plant::new(
        veh,
        PlantConfig {
            bias,
            noise,
            seed: 7,
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn rls_converges_to_table3_factors_without_noise() {
    let truth = Bias::TABLE3.implied_factors();
    let mut p = plant(Bias::TABLE3, SensorNoise::default());
    let mut rls = Rls::new(RlsSettings::default()).unwrap();
    let (t, e) = fly(&mut p, &mut rls, 10.0, truth, 1e-3);
    println!(
        "noise-free: within 1e-3 from t = {t:?} s, final rel err {e:.2e}, factors {:?}",
        rls.factors()
    );
    assert!(t.is_some() && e < 1e-3);
}

#[test]
fn rls_converges_to_table3_factors_within_1_percent_with_1mg_noise() {
    let truth = Bias::TABLE3.implied_factors();
    let noise = SensorNoise {
        overload_g: 1e-3,
        ..Default::default()
    };
    let mut p = plant(Bias::TABLE3, noise);
    let mut rls = Rls::new(RlsSettings::default()).unwrap();
    let (t, e) = fly(&mut p, &mut rls, 10.0, truth, 1e-2);
    println!(
        "1 mg noise: within 1 % from t = {t:?} s, final rel err {e:.2e}, factors {:?}",
        rls.factors()
    );
    assert!(t.is_some() && e < 1e-2);
}

#[test]
fn rls_with_forgetting_tracks_a_bias_change_and_plain_rls_does_not() {
    let b2 = Bias {
        density: -0.15,
        lift: 0.10,
        drag: 0.20,
        isp: 0.05,
    };
    let (f1, f2) = (Bias::TABLE3.implied_factors(), b2.implied_factors());
    let mut results = Vec::new();
    for lambda in [1.0, 0.99, 0.95, 0.9] {
        let mut p = plant(Bias::TABLE3, SensorNoise::default());
        let mut rls = Rls::new(RlsSettings {
            forgetting: lambda,
            ..Default::default()
        })
        .unwrap();
        let (_, e1) = fly(&mut p, &mut rls, 5.0, f1, 1e-3);
        assert!(e1 < 1e-3, "lambda {lambda}: before the change {e1:e}");
        // The bias changes at t = 5 s: continue from the same state with the new truth.
        let cfg = PlantConfig {
            bias: b2,
            ..p.config().clone()
        };
        let mut p2 = Plant::with_state(p.vehicle().clone(), cfg, p.state()).unwrap();
        let (t, e2) = fly(&mut p2, &mut rls, 5.0, f2, 1e-3);
        println!("lambda {lambda}: after the change within 1e-3 from {t:?} s, final rel err {e2:.2e}: {:?} vs {f2:?}", rls.factors());
        results.push((t, e2));
    }
    assert!(
        results[0].1 > 1e-2,
        "without forgetting the old data dominate"
    );
    // K_T and K_D are nearly collinear in row x of (10) (P and D cos α vary alike along
    // the flight), so old data leave that direction slowly: λ = 0.95 (memory ≈ 0.2 s).
    assert!(results[2].0.is_some_and(|t| t < 4.0) && results[2].1 < 1e-3);
}
