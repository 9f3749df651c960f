//! Inversion of (19): round trip, saturation priority, bad input.

use ascent_model::dynamics::{forces, tracking_accelerations, Control};
use ascent_model::{Bias, ModelParams, ScaleFactors, Vehicle};
use ascent_tracker::{invert, InversionSettings, InversionStatus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn acc(
    veh: &Vehicle,
    k: &ScaleFactors,
    h: f64,
    v: f64,
    m: f64,
    phi: f64,
    alpha: f64,
) -> (f64, f64) {
    let f = forces(
        veh,
        &ModelParams::reference(*k),
        h,
        v,
        &Control {
            throttle: phi,
            alpha,
        },
    );
    tracking_accelerations(&f, m, alpha)
}

#[test]
fn inversion_round_trip_recovers_the_command_to_1e9_across_the_envelope() {
    let veh = Vehicle::default_vehicle();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let s = InversionSettings::default();
    let (mut worst, mut worst_iter) = (0.0f64, 0);
    for i in 0..500 {
        let k = if i % 2 == 0 {
            ScaleFactors::NOMINAL
        } else {
            Bias::TABLE3.implied_factors()
        };
        let h = rng.random_range(0.0..40_000.0);
        let a = veh.atmosphere.speed_of_sound(h);
        let v = a * rng.random_range(0.3..11.5);
        let m = rng.random_range(70_000.0..128_000.0);
        let phi = rng.random_range(0.05..1.95);
        let alpha = rng.random_range(-2.5f64..20.5).to_radians();
        let (av, at) = acc(&veh, &k, h, v, m, phi, alpha);
        let r = invert(&veh, &k, h, v, m, av, at, None, &s).unwrap();
        assert_eq!(
            r.status,
            InversionStatus::Solved,
            "h {h} v {v} m {m} phi {phi} alpha {alpha}: {r:?}"
        );
        let e = (r.command.throttle - phi)
            .abs()
            .max((r.command.alpha - alpha).abs());
        assert!(e < 1e-9, "h {h} v {v} phi {phi} alpha {alpha}: {r:?}");
        worst = worst.max(e);
        worst_iter = worst_iter.max(r.iterations);
    }
    println!("round trip over 500 points: worst |error| {worst:.2e}, worst Newton iterations {worst_iter}");
}

#[test]
fn unreachable_acceleration_saturates_throttle_and_keeps_the_path_angle_channel() {
    let veh = Vehicle::default_vehicle();
    let k = ScaleFactors::NOMINAL;
    let (h, v, m) = (10_000.0, 900.0, 110_000.0);
    let (_, at) = acc(&veh, &k, h, v, m, 1.0, 4f64.to_radians());
    // Far more a_v than full throttle gives: φ at its maximum, α still meets a_θ.
    let r = invert(
        &veh,
        &k,
        h,
        v,
        m,
        500.0,
        at,
        None,
        &InversionSettings::default(),
    )
    .unwrap();
    println!("saturated: {r:?}");
    assert_eq!(
        r.status,
        InversionStatus::Saturated {
            throttle: true,
            alpha: false
        }
    );
    assert_eq!(r.command.throttle, veh.limits.throttle_max);
    assert!(r.residual[1].abs() < 1e-9, "{r:?}");
    // Rate limits: from φ = 1, α = 4°, dt = 0.01 s, the command moves at most 0.001 and 0.01°.
    let prev = Control {
        throttle: 1.0,
        alpha: 4f64.to_radians(),
    };
    let (av2, at2) = acc(&veh, &k, h, v, m, 1.5, 10f64.to_radians());
    let r = invert(
        &veh,
        &k,
        h,
        v,
        m,
        av2,
        at2,
        Some((prev, 0.01)),
        &InversionSettings::default(),
    )
    .unwrap();
    println!("rate limited: {r:?}");
    assert!(matches!(r.status, InversionStatus::Saturated { .. }));
    assert!((r.command.throttle - 1.0).abs() <= 0.001 + 1e-15);
    assert!((r.command.alpha - prev.alpha).abs() <= 0.01f64.to_radians() + 1e-15);
    // Both out of reach.
    let r = invert(
        &veh,
        &k,
        h,
        v,
        m,
        500.0,
        500.0,
        None,
        &InversionSettings::default(),
    )
    .unwrap();
    assert_eq!(
        r.status,
        InversionStatus::Saturated {
            throttle: true,
            alpha: true
        }
    );
    assert_eq!(
        (r.command.throttle, r.command.alpha),
        (veh.limits.throttle_max, veh.limits.alpha_max_rad)
    );
}

#[test]
fn non_finite_input_is_an_error_not_a_panic() {
    let veh = Vehicle::default_vehicle();
    let k = ScaleFactors::NOMINAL;
    let s = InversionSettings::default();
    assert!(invert(&veh, &k, 1000.0, 300.0, 1e5, f64::NAN, 1.0, None, &s).is_err());
    assert!(invert(&veh, &k, 1000.0, f64::INFINITY, 1e5, 1.0, 1.0, None, &s).is_err());
    assert!(invert(&veh, &k, 1000.0, 0.0, 1e5, 1.0, 1.0, None, &s).is_err());
    let bad_prev = Control {
        throttle: f64::NAN,
        alpha: 0.0,
    };
    assert!(invert(
        &veh,
        &k,
        1000.0,
        300.0,
        1e5,
        1.0,
        1.0,
        Some((bad_prev, 0.01)),
        &s
    )
    .is_err());
    let kn = ScaleFactors {
        drag: f64::NAN,
        ..k
    };
    assert!(invert(&veh, &kn, 1000.0, 300.0, 1e5, 1.0, 1.0, None, &s).is_err());
}
