//! The truth simulator: integration accuracy, sensors, commands and the envelope.

use ascent_model::dynamics::{forces, overloads};
use ascent_model::{Bias, ModelParams, Vehicle};
use ascent_plant::sim::CommandOutcome;
use ascent_plant::{Plant, PlantConfig, PlantError, SensorNoise};
use std::sync::Arc;

/// The open-loop profile used across the project's open-loop checks: a 3 s boost at full
/// throttle (φ = 2, α = 4°), then φ = 0.8, α = 3°: a subsonic flight that stays in the
/// envelope for 600 s (it ends near 7.5 km at Mach 0.9, having climbed through a 35° peak).
fn scripted(t: f64) -> (f64, f64) {
    if t < 3.0 {
        (2.0, 4f64.to_radians())
    } else {
        (0.8, 3f64.to_radians())
    }
}

fn fly(substeps: u32, duration_s: f64) -> Plant {
    let veh = Arc::new(Vehicle::default_vehicle());
    let cfg = PlantConfig {
        duration_s,
        substeps,
        ..Default::default()
    };
    let mut p = Plant::new(veh, cfg).unwrap();
    while !p.finished() {
        let (phi, alpha) = scripted(p.time_s());
        p.apply(phi, alpha);
        p.advance()
            .expect("the scripted flight stays in the envelope");
    }
    p
}

#[test]
fn rk4_600s_open_loop_flight_agrees_with_a_ten_times_finer_step() {
    let coarse = fly(1, 600.0).state().to_array();
    let fine = fly(10, 600.0).state().to_array();
    let names = ["h", "s", "v", "theta", "m"];
    // Scales: the state's own size (θ crosses zero, so an angle of 1 rad is its scale).
    let scales = [
        coarse[0].abs(),
        coarse[1].abs(),
        coarse[2].abs(),
        1.0,
        coarse[4].abs(),
    ];
    for i in 0..5 {
        let rel = (coarse[i] - fine[i]).abs() / scales[i];
        println!(
            "{:>5}: dt=0.01 s {:>16.6}  dt=0.001 s {:>16.6}  rel diff {rel:.2e}",
            names[i], coarse[i], fine[i]
        );
        assert!(rel < 1e-6, "{}: relative difference {rel:e}", names[i]);
    }
}

#[test]
fn sensors_are_the_true_state_and_the_overloads_of_eq10() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let cfg = PlantConfig {
        bias: Bias::TABLE3,
        initial_throttle: 2.0,
        initial_alpha_deg: 5.0,
        ..Default::default()
    };
    let mut p = Plant::new(veh.clone(), cfg).unwrap();
    for _ in 0..300 {
        p.advance().unwrap();
    }
    let x = p.state();
    let s = p.sensors();
    assert_eq!(
        (s.altitude_m, s.velocity_mps, s.mass_kg, s.range_m),
        (x.h, x.v, x.m, x.s)
    );
    // The overloads use the *true* (biased) forces.
    let f = forces(
        &veh,
        &ModelParams::truth(Bias::TABLE3),
        x.h,
        x.v,
        &p.command(),
    );
    let (nx, ny) = overloads(&veh, &f, x.m, p.command().alpha);
    assert_eq!((s.overload_x, s.overload_y), (nx, ny));
    assert!(nx > 1.0, "full throttle gives a large axial overload: {nx}");
}

#[test]
fn sensor_noise_is_reproducible_by_seed_and_has_the_configured_spread() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let noise = SensorNoise {
        altitude_m: 1.0,
        velocity_mps: 0.1,
        overload_g: 1e-3,
        ..Default::default()
    };
    let run = |seed: u64| {
        let cfg = PlantConfig {
            noise,
            seed,
            initial_throttle: 2.0,
            initial_alpha_deg: 4.0,
            ..Default::default()
        };
        let mut p = Plant::new(veh.clone(), cfg).unwrap();
        (0..2000)
            .map(|_| {
                let s = p.sensors();
                let e = (s.altitude_m - p.state().h, s.velocity_mps - p.state().v);
                p.advance().unwrap();
                e
            })
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (run(1), run(1), run(2));
    assert_eq!(a, b, "same seed, same noise");
    assert_ne!(a, c, "another seed, other noise");
    let n = a.len() as f64;
    let sd_h = (a.iter().map(|e| e.0 * e.0).sum::<f64>() / n).sqrt();
    let sd_v = (a.iter().map(|e| e.1 * e.1).sum::<f64>() / n).sqrt();
    assert!((sd_h - 1.0).abs() < 0.06, "altitude noise sd {sd_h}");
    assert!((sd_v - 0.1).abs() < 0.006, "velocity noise sd {sd_v}");
}

#[test]
fn commands_are_clamped_to_table2_and_non_finite_ones_are_refused() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let mut p = Plant::new(veh.clone(), PlantConfig::default()).unwrap();
    assert_eq!(p.apply(1.5, 0.1), CommandOutcome::Applied);
    assert_eq!(p.apply(2.5, 0.5), CommandOutcome::Clamped);
    assert_eq!(p.command().throttle, veh.limits.throttle_max);
    assert_eq!(p.command().alpha, veh.limits.alpha_max_rad);
    let held = p.command();
    assert_eq!(p.apply(f64::NAN, 0.0), CommandOutcome::RejectedNonFinite);
    assert_eq!(
        p.apply(1.0, f64::INFINITY),
        CommandOutcome::RejectedNonFinite
    );
    assert_eq!(p.command(), held, "the last valid command is held");
}

#[test]
fn leaving_the_envelope_ends_the_flight_with_a_reason() {
    let veh = Arc::new(Vehicle::default_vehicle());
    // No thrust at 80 m/s: the vehicle cannot hold its altitude.
    let mut p = Plant::new(veh.clone(), PlantConfig::default()).unwrap();
    let err = loop {
        if let Err(e) = p.advance() {
            break e;
        }
    };
    match err {
        PlantError::OutOfEnvelope { reason, t_s, .. } => {
            assert!(reason.contains("ground impact"), "{reason}");
            assert!(t_s > 0.0 && t_s < 5.0);
        }
        other => panic!("unexpected {other:?}"),
    }
    // Bad settings are refused by name.
    let bad = PlantConfig {
        step_s: -0.01,
        ..Default::default()
    };
    assert!(
        matches!(Plant::new(veh.clone(), bad), Err(PlantError::Config(e)) if e.key == "step_s")
    );
    let bad = PlantConfig {
        noise: SensorNoise {
            velocity_mps: f64::NAN,
            ..Default::default()
        },
        ..Default::default()
    };
    assert!(
        matches!(Plant::new(veh, bad), Err(PlantError::Config(e)) if e.key == "noise.velocity_mps")
    );
}

#[test]
fn the_initial_offset_moves_the_true_initial_state_and_must_be_finite() {
    use ascent_plant::InitialOffset;
    let veh = Arc::new(Vehicle::default_vehicle());
    let offset = InitialOffset {
        altitude_m: 5.0,
        velocity_mps: -1.5,
        path_angle_deg: 0.2,
        mass_kg: -40.0,
    };
    let cfg = PlantConfig {
        initial_offset: offset,
        ..Default::default()
    };
    let p = Plant::new(veh.clone(), cfg).unwrap();
    let m = &veh.mission;
    let x = p.state();
    assert_eq!(x.h, m.h0_m + 5.0);
    assert_eq!(x.v, m.v0_mps - 1.5);
    assert_eq!(x.theta, m.theta0_rad + 0.2f64.to_radians());
    assert_eq!(x.m, veh.m0 - 40.0);
    assert_eq!(x.s, m.s0_m);
    let bad = PlantConfig {
        initial_offset: InitialOffset {
            mass_kg: f64::INFINITY,
            ..offset
        },
        ..Default::default()
    };
    assert!(
        matches!(Plant::new(veh, bad), Err(PlantError::Config(e)) if e.key == "initial_offset.mass_kg")
    );
}

/// A bias change at t_c: until then the plant flies as with the first biases, from then
/// on its forces are those of the changed ones (the overload sensor shows it at once).
#[test]
fn a_bias_change_switches_the_true_model_at_its_time() {
    use ascent_plant::BiasChange;
    let veh = Arc::new(Vehicle::default_vehicle());
    let first = Bias {
        density: -0.2,
        ..Default::default()
    };
    let change = BiasChange {
        at_s: 2.0,
        density: 0.2,
        drag: 0.3,
        ..Default::default()
    };
    let plant = |bias_change| {
        let cfg = PlantConfig {
            bias: first,
            bias_change,
            duration_s: 4.0,
            ..Default::default()
        };
        Plant::new(veh.clone(), cfg).unwrap()
    };
    let (mut changed, mut unchanged) = (plant(Some(change)), plant(None));
    for p in [&mut changed, &mut unchanged] {
        while p.time_s() < 2.0 - 1e-9 {
            let (phi, alpha) = scripted(p.time_s());
            p.apply(phi, alpha);
            p.advance().unwrap();
        }
    }
    assert_eq!(
        changed.state(),
        unchanged.state(),
        "the same flight until t_c"
    );
    let x = changed.state();
    let u = changed.command();
    let expected = |bias| {
        let f = forces(&veh, &ModelParams::truth(bias), x.h, x.v, &u);
        overloads(&veh, &f, x.m, u.alpha).0
    };
    let (after, before) = (changed.sensors().overload_x, unchanged.sensors().overload_x);
    assert_eq!(after, expected(change.bias()), "from t_c the changed model");
    assert_eq!(before, expected(first));
    assert_ne!(after, before);
}
