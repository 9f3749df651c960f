//! Automatic derivatives of the model equal central finite differences across the envelope.

use ascent_model::dynamics::{
    extended_derivatives, forces, overloads, specific_forces, tracking_accelerations, Control,
};
use ascent_model::num_dual::Dual64;
use ascent_model::{Bias, ModelParams, ScaleFactors, Vehicle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Random interior point of the flight envelope: (extended state, rates).
fn random_point(rng: &mut ChaCha8Rng) -> ([f64; 7], [f64; 2]) {
    let h = rng.random_range(500.0..60_000.0);
    let v = rng.random_range(90.0..3_200.0);
    let x = [
        h,
        rng.random_range(0.0..500_000.0),
        v,
        rng.random_range(-0.3..1.2),
        rng.random_range(90_000.0..128_000.0),
        rng.random_range(0.1..1.95),
        rng.random_range(-2.5f64..20.5).to_radians(),
    ];
    (
        x,
        [rng.random_range(-0.1..0.1), rng.random_range(-0.017..0.017)],
    )
}

/// Relative comparison that tolerates entries that are zero to rounding.
fn close(ad: f64, fd: f64, scale: f64, tol: f64) -> bool {
    (ad - fd).abs() <= tol * ad.abs().max(fd.abs()).max(scale)
}

#[test]
fn dynamics_jacobian_by_dual_numbers_equals_central_differences() {
    let veh = Vehicle::default_vehicle();
    let params = [
        ModelParams::NOMINAL,
        ModelParams::truth(Bias::TABLE3),
        ModelParams::reference(ScaleFactors {
            thrust: 0.665,
            drag: 0.91,
            lift: 0.91,
        }),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for trial in 0..200 {
        let p = &params[trial % params.len()];
        let (x, u) = random_point(&mut rng);
        let f0 = extended_derivatives(&veh, p, &x, &u);
        // Typical magnitude of each output, so entries that vanish are compared absolutely.
        let scale: Vec<f64> = f0.iter().map(|v| v.abs().max(1e-12)).collect();
        for j in 0..9 {
            // AD: seed input j.
            let xd: [Dual64; 7] =
                std::array::from_fn(|i| Dual64::new(x[i], if i == j { 1.0 } else { 0.0 }));
            let ud: [Dual64; 2] =
                std::array::from_fn(|i| Dual64::new(u[i], if i + 7 == j { 1.0 } else { 0.0 }));
            let ad = extended_derivatives(&veh, p, &xd, &ud);
            // Central difference with a step relative to the input's own size.
            let base = if j < 7 { x[j] } else { u[j - 7] };
            let step = 1e-6 * base.abs().max(if j == 6 { 0.1 } else { 1.0 });
            let eval = |delta: f64| {
                let mut xp = x;
                let mut up = u;
                if j < 7 {
                    xp[j] += delta
                } else {
                    up[j - 7] += delta
                }
                extended_derivatives(&veh, p, &xp, &up)
            };
            let (fp, fm) = (eval(step), eval(-step));
            for i in 0..7 {
                let fd = (fp[i] - fm[i]) / (2.0 * step);
                // Scale of the column for this output: |f_i| / |input| (the size a relative
                // change of the input moves the output by), so tiny cross terms compare absolutely.
                let col_scale = scale[i] / base.abs().max(1.0) * 1e-3;
                let err = (ad[i].eps - fd).abs() / ad[i].eps.abs().max(fd.abs()).max(col_scale);
                worst = worst.max(err);
                assert!(
                    close(ad[i].eps, fd, col_scale, 1e-6),
                    "d f[{i}]/d x[{j}] at {x:?}, {u:?}: AD {} vs FD {fd} (rel err {err:e})",
                    ad[i].eps
                );
                checked += 1;
            }
        }
    }
    println!(
        "checked {checked} Jacobian entries at 200 random points: worst relative error {worst:.2e}"
    );
}

#[test]
fn overload_derivatives_by_dual_numbers_equal_central_differences() {
    let veh = Vehicle::default_vehicle();
    let p = ModelParams::truth(Bias::TABLE3);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..100 {
        let (x, _) = random_point(&mut rng);
        let ny_of = |h: Dual64, v: Dual64, phi: Dual64, alpha: Dual64| {
            let f = forces(
                &veh,
                &p,
                h,
                v,
                &Control {
                    throttle: phi,
                    alpha,
                },
            );
            overloads(&veh, &f, Dual64::from(x[4]), alpha)
        };
        let args = [x[0], x[2], x[5], x[6]];
        for j in 0..4 {
            let d: [Dual64; 4] =
                std::array::from_fn(|i| Dual64::new(args[i], if i == j { 1.0 } else { 0.0 }));
            let (nx, ny) = ny_of(d[0], d[1], d[2], d[3]);
            let step = 1e-6 * args[j].abs().max(0.1);
            let at = |delta: f64| {
                let mut a = args;
                a[j] += delta;
                let (nx, ny) = ny_of(a[0].into(), a[1].into(), a[2].into(), a[3].into());
                (nx.re, ny.re)
            };
            let (p1, m1) = (at(step), at(-step));
            let fdx = (p1.0 - m1.0) / (2.0 * step);
            let fdy = (p1.1 - m1.1) / (2.0 * step);
            let sx = nx.re.abs() / args[j].abs().max(0.1) * 1e-3;
            let sy = ny.re.abs() / args[j].abs().max(0.1) * 1e-3;
            assert!(
                close(nx.eps, fdx, sx, 1e-6),
                "dn_x/d arg{j}: AD {} FD {fdx}",
                nx.eps
            );
            assert!(
                close(ny.eps, fdy, sy, 1e-6),
                "dn_y/d arg{j}: AD {} FD {fdy}",
                ny.eps
            );
        }
    }
}

/// The accelerometers' overloads (10), turned back onto the velocity and its normal, are
/// the specific forces of (19), across the envelope.
#[test]
fn specific_forces_invert_the_overloads() {
    let veh = Vehicle::default_vehicle();
    let p = ModelParams::truth(Bias::TABLE3);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for _ in 0..100 {
        let (x, _) = random_point(&mut rng);
        let u = Control {
            throttle: x[5],
            alpha: x[6],
        };
        let f = forces(&veh, &p, x[0], x[2], &u);
        let (nx, ny) = overloads(&veh, &f, x[4], u.alpha);
        let (a_v, a_theta) = specific_forces(&veh, nx, ny, u.alpha);
        let (want_v, want_theta) = tracking_accelerations(&f, x[4], u.alpha);
        let scale = want_v.abs().max(want_theta.abs()).max(1.0);
        assert!(
            (a_v - want_v).abs() <= 1e-12 * scale,
            "a_v {a_v} against {want_v}"
        );
        assert!(
            (a_theta - want_theta).abs() <= 1e-12 * scale,
            "a_θ {a_theta} against {want_theta}"
        );
    }
}
