//! Tests of the C² interpolating splines (`ascent_model::spline`).
//!
//! Derivatives come from num-dual: `Dual64` (first), `Dual2_64` (first and second) and
//! `HyperDual64` (mixed second derivative ∂²f/∂x∂y).

use ascent_model::spline::{Spline1, Spline2, SplineError};
use num_dual::{Dual2_64, Dual64, HyperDual64};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Value, first and second derivative of a 1-D spline at x.
fn d2(s: &Spline1, x: f64) -> (f64, f64, f64) {
    let r = s.eval(Dual2_64::new(x, 1.0, 0.0));
    (r.re, r.v1, r.v2)
}

/// Value and first derivative of a 1-D spline at x.
fn d1(s: &Spline1, x: f64) -> (f64, f64) {
    let r = s.eval(Dual64::new(x, 1.0));
    (r.re, r.eps)
}

/// f, ∂f/∂x, ∂f/∂y, ∂²f/∂x∂y of a 2-D spline at (x, y).
fn mixed(s: &Spline2, x: f64, y: f64) -> (f64, f64, f64, f64) {
    let r = s.eval(
        HyperDual64::new(x, 1.0, 0.0, 0.0),
        HyperDual64::new(y, 0.0, 1.0, 0.0),
    );
    (r.re, r.eps1, r.eps2, r.eps1eps2)
}

/// (f, ∂f/∂x, ∂²f/∂x²) along x at fixed y.
fn along_x(s: &Spline2, x: f64, y: f64) -> (f64, f64, f64) {
    let r = s.eval(Dual2_64::new(x, 1.0, 0.0), Dual2_64::from_re(y));
    (r.re, r.v1, r.v2)
}

/// (f, ∂f/∂y, ∂²f/∂y²) along y at fixed x.
fn along_y(s: &Spline2, x: f64, y: f64) -> (f64, f64, f64) {
    let r = s.eval(Dual2_64::from_re(x), Dual2_64::new(y, 1.0, 0.0));
    (r.re, r.v1, r.v2)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Strictly increasing, irregularly spaced knots starting at `start`.
fn irregular_knots(rng: &mut ChaCha8Rng, n: usize, start: f64) -> Vec<f64> {
    let mut x = vec![start];
    for _ in 1..n {
        let last = *x.last().unwrap();
        x.push(last + rng.random_range(0.2..1.5));
    }
    x
}

fn random_values(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-2.0..2.0)).collect()
}

/// p(x) = 0.7 − 1.3x + 0.45x² − 0.11x³ and its derivatives.
fn cubic(x: f64) -> (f64, f64, f64) {
    (
        0.7 - 1.3 * x + 0.45 * x * x - 0.11 * x * x * x,
        -1.3 + 0.9 * x - 0.33 * x * x,
        0.9 - 0.66 * x,
    )
}

/// q(y) = −0.4 + 0.8y + 0.2y² + 0.05y³ and its derivatives.
fn cubic_q(y: f64) -> (f64, f64, f64) {
    (
        -0.4 + 0.8 * y + 0.2 * y * y + 0.05 * y * y * y,
        0.8 + 0.4 * y + 0.15 * y * y,
        0.4 + 0.3 * y,
    )
}

// ------------------------------------------------------------------------------------------
// Spline1
// ------------------------------------------------------------------------------------------

#[test]
fn spline1_reproduces_cubic_polynomials_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for n in 4..=12 {
        let x = irregular_knots(&mut rng, n, -2.0);
        let y: Vec<f64> = x.iter().map(|&x| cubic(x).0).collect();
        let s = Spline1::new(&x, &y).unwrap();
        let (a, b) = s.range();
        for k in 0..=400 {
            let t = a + (b - a) * k as f64 / 400.0;
            let (v, dv, ddv) = d2(&s, t);
            let (p, dp, ddp) = cubic(t);
            assert!(close(v, p, 1e-12), "n={n} x={t}: {v} vs {p}");
            assert!(close(dv, dp, 1e-11), "n={n} x={t}: S'={dv} vs {dp}");
            assert!(close(ddv, ddp, 1e-10), "n={n} x={t}: S''={ddv} vs {ddp}");
        }
    }
}

#[test]
fn spline1_with_four_points_is_the_interpolating_cubic() {
    // Not-a-knot with 4 knots leaves one cubic through the 4 points (here also on a uniform
    // grid, which takes the uniform-grid cell locator).
    let x = [0.0, 1.0, 2.0, 3.0];
    let y: Vec<f64> = x.iter().map(|&x| cubic(x).0).collect();
    let s = Spline1::new(&x, &y).unwrap();
    for k in 0..=30 {
        let t = k as f64 * 0.1;
        assert!(close(s.eval_f64(t), cubic(t).0, 1e-13));
    }
}

#[test]
fn spline1_interpolates_the_knots_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for n in 2..=15 {
        let x = irregular_knots(&mut rng, n, 3.0);
        let y = random_values(&mut rng, n);
        let s = Spline1::new(&x, &y).unwrap();
        for i in 0..n {
            // Every knot but the last is the left end of its cell, where S = y_i exactly.
            let v = s.eval_f64(x[i]);
            if i + 1 < n {
                assert_eq!(v, y[i], "n={n} knot {i}");
            } else {
                assert!(close(v, y[i], 1e-14), "n={n} last knot: {v} vs {}", y[i]);
            }
            assert!(close(s.eval(Dual64::from_re(x[i])).re, y[i], 1e-14));
        }
    }
}

#[test]
fn spline1_value_slope_and_curvature_are_continuous_across_every_knot() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let eps = 1e-9;
    for n in [3usize, 4, 5, 8, 20] {
        let x = irregular_knots(&mut rng, n, 0.0);
        let y = random_values(&mut rng, n);
        let s = Spline1::new(&x, &y).unwrap();
        for (i, &k) in x.iter().enumerate().take(n - 1).skip(1) {
            let (v_l, d_l, dd_l) = d2(&s, k - eps);
            let (v_r, d_r, dd_r) = d2(&s, k + eps);
            assert!(
                close(v_l, v_r, 1e-7),
                "n={n} knot {i}: value {v_l} vs {v_r}"
            );
            assert!(
                close(d_l, d_r, 1e-7),
                "n={n} knot {i}: slope {d_l} vs {d_r}"
            );
            assert!(
                close(dd_l, dd_r, 1e-6),
                "n={n} knot {i}: curvature {dd_l} vs {dd_r}"
            );
        }
    }
}

#[test]
fn spline1_third_derivative_is_continuous_at_the_not_a_knot_knots() {
    // The defining property of the not-a-knot end condition: S''' does not jump at x_1 and
    // x_{n-2}, so the first two and the last two cells are one cubic each.
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let x = irregular_knots(&mut rng, 9, 0.0);
    let y = random_values(&mut rng, 9);
    let s = Spline1::new(&x, &y).unwrap();
    let third = |t: f64| {
        let h = 1e-4;
        (d2(&s, t + h).2 - d2(&s, t - h).2) / (2.0 * h)
    };
    for &k in &[x[1], x[7]] {
        let left = third(k - 1e-3);
        let right = third(k + 1e-3);
        assert!(
            close(left, right, 1e-5),
            "S''' jumps at {k}: {left} vs {right}"
        );
    }
    // ... whereas at an ordinary interior knot it generally does jump.
    let (l, r) = (third(x[4] - 1e-3), third(x[4] + 1e-3));
    assert!(
        !close(l, r, 1e-3),
        "expected a jump of S''' at an interior knot"
    );
}

#[test]
fn spline1_with_two_points_is_the_straight_line() {
    let s = Spline1::new(&[1.0, 3.0], &[2.0, -2.0]).unwrap();
    for k in 0..=20 {
        let t = 1.0 + k as f64 * 0.1;
        let (v, dv, ddv) = d2(&s, t);
        assert!(close(v, 2.0 - 2.0 * (t - 1.0), 1e-15));
        assert!(close(dv, -2.0, 1e-15));
        assert_eq!(ddv, 0.0);
    }
}

#[test]
fn spline1_with_three_points_is_the_natural_spline() {
    let x = [0.0, 1.0, 3.0];
    let y = [1.0, 3.0, 0.0];
    let s = Spline1::new(&x, &y).unwrap();
    // Natural ends: zero curvature at both end knots; interpolation at the middle knot.
    assert!(d2(&s, 0.0).2.abs() < 1e-14);
    assert!(d2(&s, 3.0).2.abs() < 1e-13);
    assert_eq!(s.eval_f64(1.0), 3.0);
    // A natural spline reproduces straight lines.
    let line = Spline1::new(&x, &[0.5, 1.0, 2.0]).unwrap();
    for k in 0..=30 {
        let t = k as f64 * 0.1;
        assert!(close(line.eval_f64(t), 0.5 + 0.5 * t, 1e-14));
    }
}

#[test]
fn spline1_derivative_by_automatic_differentiation_equals_central_difference() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let x = irregular_knots(&mut rng, 12, -1.0);
    let y = random_values(&mut rng, 12);
    let s = Spline1::new(&x, &y).unwrap();
    let (a, b) = s.range();
    let h = 1e-6;
    for _ in 0..500 {
        let t = rng.random_range(a + 2.0 * h..b - 2.0 * h);
        let fd = (s.eval_f64(t + h) - s.eval_f64(t - h)) / (2.0 * h);
        let (_, ad) = d1(&s, t);
        assert!(close(ad, fd, 1e-7), "x={t}: AD {ad} vs FD {fd}");
        let fd2 = (d1(&s, t + h).1 - d1(&s, t - h).1) / (2.0 * h);
        let (_, _, ad2) = d2(&s, t);
        assert!(close(ad2, fd2, 1e-6), "x={t}: AD'' {ad2} vs FD {fd2}");
    }
}

#[test]
fn spline1_clamps_outside_the_knot_range_with_zero_derivative() {
    let x = [0.0, 1.0, 2.5, 4.0, 5.0];
    let y = [1.0, -1.0, 2.0, 0.5, 3.0];
    let s = Spline1::new(&x, &y).unwrap();
    assert_eq!(s.range(), (0.0, 5.0));
    for t in [-1e-12, -0.5, -1e6, f64::NEG_INFINITY] {
        let (v, dv, ddv) = d2(&s, t);
        assert_eq!(v, 1.0, "x={t}");
        assert_eq!((dv, ddv), (0.0, 0.0), "x={t}");
        assert_eq!(s.eval_f64(t), 1.0);
    }
    let end = s.eval_f64(5.0);
    assert!(close(end, 3.0, 1e-14));
    for t in [5.0 + 1e-12, 7.0, 1e300, f64::INFINITY] {
        let (v, dv, ddv) = d2(&s, t);
        assert_eq!(v, end, "x={t}");
        assert_eq!((dv, ddv), (0.0, 0.0), "x={t}");
        assert_eq!(s.eval_f64(t), end);
    }
    // At the end knots themselves the derivative is the one-sided spline derivative.
    assert!(d1(&s, 0.0).1.abs() > 0.1);
    assert!(d1(&s, 5.0).1.abs() > 0.1);
}

#[test]
fn spline1_nan_argument_gives_nan() {
    let s = Spline1::new(&[0.0, 1.0, 2.0, 3.0], &[0.0, 1.0, 0.0, 1.0]).unwrap();
    assert!(s.eval_f64(f64::NAN).is_nan());
    assert!(s.eval(Dual64::new(f64::NAN, 1.0)).re.is_nan());
}

#[test]
fn spline1_eval_f64_equals_generic_eval() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let x = irregular_knots(&mut rng, 10, 0.0);
    let y = random_values(&mut rng, 10);
    let s = Spline1::new(&x, &y).unwrap();
    for _ in 0..1000 {
        let t = rng.random_range(-1.0..x[9] + 1.0);
        let a = s.eval_f64(t);
        assert!(close(a, s.eval(t), 1e-15));
        assert!(close(a, s.eval(Dual64::from_re(t)).re, 1e-15));
    }
}

#[test]
fn spline1_on_a_uniform_grid_locates_cells_at_and_between_knots() {
    // 0, 0.1, ..., 9.0: knots whose decimal values are not exact in binary, so the uniform
    // shortcut's division must be corrected at the knots. Compared against the same data on
    // a slightly non-uniform grid, which uses binary search.
    let x: Vec<f64> = (0..=90).map(|k| k as f64 * 0.1).collect();
    let y: Vec<f64> = x.iter().map(|&t| (t * 0.7).sin()).collect();
    let s = Spline1::new(&x, &y).unwrap();
    for (i, &k) in x.iter().enumerate() {
        assert!(close(s.eval_f64(k), y[i], 1e-14), "knot {i}");
    }
    for k in 0..9000 {
        let t = k as f64 * 0.001;
        assert!((s.eval_f64(t) - (t * 0.7).sin()).abs() < 1e-5, "x={t}");
    }
}

#[test]
fn spline1_rejects_every_invalid_input() {
    use SplineError::*;
    assert!(matches!(
        Spline1::new(&[0.0, 1.0, 2.0], &[0.0, 1.0]),
        Err(LengthMismatch {
            what: "y",
            expected: 3,
            found: 2
        })
    ));
    assert!(matches!(
        Spline1::new(&[], &[]),
        Err(TooFewPoints {
            axis: "x",
            found: 0
        })
    ));
    assert!(matches!(
        Spline1::new(&[1.0], &[1.0]),
        Err(TooFewPoints {
            axis: "x",
            found: 1
        })
    ));
    assert!(matches!(
        Spline1::new(&[0.0, 1.0, 1.0, 2.0], &[0.0; 4]),
        Err(NotIncreasing {
            axis: "x",
            index: 2,
            ..
        })
    ));
    assert!(matches!(
        Spline1::new(&[0.0, 1.0, 2.0, 1.5], &[0.0; 4]),
        Err(NotIncreasing {
            axis: "x",
            index: 3,
            value: 1.5,
            previous: 2.0
        })
    ));
    assert!(matches!(
        Spline1::new(&[0.0, f64::NAN, 2.0], &[0.0; 3]),
        Err(NonFinite {
            what: "x",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        Spline1::new(&[0.0, 1.0, f64::INFINITY], &[0.0; 3]),
        Err(NonFinite {
            what: "x",
            index: 2,
            ..
        })
    ));
    assert!(matches!(
        Spline1::new(&[0.0, 1.0, 2.0], &[0.0, 1.0, f64::NEG_INFINITY]),
        Err(NonFinite {
            what: "y",
            index: 2,
            ..
        })
    ));
    assert!(matches!(
        Spline1::new(&[0.0, 1.0, 2.0], &[f64::NAN, 1.0, 2.0]),
        Err(NonFinite {
            what: "y",
            index: 0,
            ..
        })
    ));
    // The messages name the offending index.
    let e = Spline1::new(&[0.0, 1.0, 2.0, 1.5], &[0.0; 4])
        .unwrap_err()
        .to_string();
    assert!(e.contains("knot 3") && e.contains("knot 2"), "{e}");
    let e = Spline1::new(&[0.0, 1.0, 2.0], &[0.0, f64::NAN, 1.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("y[1]"), "{e}");
}

// ------------------------------------------------------------------------------------------
// Spline2
// ------------------------------------------------------------------------------------------

fn random_grid(rng: &mut ChaCha8Rng, nx: usize, ny: usize) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
    let x = irregular_knots(rng, nx, -1.0);
    let y = irregular_knots(rng, ny, 2.0);
    let z = (0..nx).map(|_| random_values(rng, ny)).collect();
    (x, y, z)
}

#[test]
fn spline2_reproduces_bicubic_polynomials_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    // A product of cubics p(x)·q(y) ...
    for (nx, ny) in [(4, 4), (5, 7), (9, 6)] {
        let x = irregular_knots(&mut rng, nx, -2.0);
        let y = irregular_knots(&mut rng, ny, -1.0);
        let z: Vec<Vec<f64>> = x
            .iter()
            .map(|&a| y.iter().map(|&b| cubic(a).0 * cubic_q(b).0).collect())
            .collect();
        let s = Spline2::new(&x, &y, &z).unwrap();
        for _ in 0..300 {
            let a = rng.random_range(x[0]..x[nx - 1]);
            let b = rng.random_range(y[0]..y[ny - 1]);
            let (p, dp, ddp) = cubic(a);
            let (q, dq, ddq) = cubic_q(b);
            let (f, fx, fy, fxy) = mixed(&s, a, b);
            assert!(close(f, p * q, 1e-12), "({a},{b}): {f} vs {}", p * q);
            assert!(close(fx, dp * q, 1e-11));
            assert!(close(fy, p * dq, 1e-11));
            assert!(close(fxy, dp * dq, 1e-10));
            assert!(close(along_x(&s, a, b).2, ddp * q, 1e-10));
            assert!(close(along_y(&s, a, b).2, p * ddq, 1e-10));
        }
    }
    // ... and a general bicubic Σ c_kl x^k y^l (not a product).
    let c = [
        [0.3, -0.2, 0.1, 0.05],
        [1.1, 0.4, -0.3, 0.02],
        [-0.6, 0.25, 0.07, -0.01],
        [0.08, -0.03, 0.02, 0.004],
    ];
    let poly = |a: f64, b: f64| -> f64 {
        (0..4)
            .map(|k| {
                (0..4)
                    .map(|l| c[k][l] * a.powi(k as i32) * b.powi(l as i32))
                    .sum::<f64>()
            })
            .sum()
    };
    let x = irregular_knots(&mut rng, 6, -1.0);
    let y = irregular_knots(&mut rng, 5, -2.0);
    let z: Vec<Vec<f64>> = x
        .iter()
        .map(|&a| y.iter().map(|&b| poly(a, b)).collect())
        .collect();
    let s = Spline2::new(&x, &y, &z).unwrap();
    for _ in 0..300 {
        let a = rng.random_range(x[0]..x[5]);
        let b = rng.random_range(y[0]..y[4]);
        assert!(close(s.eval_f64(a, b), poly(a, b), 1e-12));
    }
}

#[test]
fn spline2_interpolates_the_grid_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (nx, ny) in [(2, 2), (2, 5), (3, 3), (4, 6), (8, 9)] {
        let (x, y, z) = random_grid(&mut rng, nx, ny);
        let s = Spline2::new(&x, &y, &z).unwrap();
        for i in 0..nx {
            for j in 0..ny {
                let v = s.eval_f64(x[i], y[j]);
                assert!(
                    close(v, z[i][j], 1e-13),
                    "({nx}x{ny}) node ({i},{j}): {v} vs {}",
                    z[i][j]
                );
                assert!(close(
                    s.eval(Dual64::from_re(x[i]), Dual64::from_re(y[j])).re,
                    z[i][j],
                    1e-13
                ));
            }
        }
    }
}

#[test]
fn spline2_equals_the_tensor_product_of_one_dimensional_splines() {
    // S(x, y) = spline in y through the values at x of the x-splines along each grid column.
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for (nx, ny) in [(3, 5), (5, 4), (7, 8)] {
        let (x, y, z) = random_grid(&mut rng, nx, ny);
        let s = Spline2::new(&x, &y, &z).unwrap();
        let columns: Vec<Spline1> = (0..ny)
            .map(|j| Spline1::new(&x, &z.iter().map(|row| row[j]).collect::<Vec<_>>()).unwrap())
            .collect();
        for _ in 0..200 {
            let a = rng.random_range(x[0]..x[nx - 1]);
            let b = rng.random_range(y[0]..y[ny - 1]);
            let g: Vec<f64> = columns.iter().map(|c| c.eval_f64(a)).collect();
            let want = Spline1::new(&y, &g).unwrap().eval_f64(b);
            assert!(
                close(s.eval_f64(a, b), want, 1e-12),
                "{nx}x{ny} at ({a},{b})"
            );
        }
    }
}

#[test]
fn spline2_is_c2_across_every_grid_line() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let eps = 1e-9;
    let (x, y, z) = random_grid(&mut rng, 7, 6);
    let s = Spline2::new(&x, &y, &z).unwrap();
    for _ in 0..20 {
        let b = rng.random_range(y[0]..y[5]);
        for &k in &x[1..6] {
            let l = along_x(&s, k - eps, b);
            let r = along_x(&s, k + eps, b);
            assert!(
                close(l.0, r.0, 1e-7) && close(l.1, r.1, 1e-7) && close(l.2, r.2, 1e-6),
                "x={k}: {l:?} vs {r:?}"
            );
            let (lm, rm) = (mixed(&s, k - eps, b), mixed(&s, k + eps, b));
            assert!(
                close(lm.2, rm.2, 1e-7) && close(lm.3, rm.3, 1e-6),
                "x={k}: {lm:?} vs {rm:?}"
            );
        }
        let a = rng.random_range(x[0]..x[6]);
        for &k in &y[1..5] {
            let l = along_y(&s, a, k - eps);
            let r = along_y(&s, a, k + eps);
            assert!(
                close(l.0, r.0, 1e-7) && close(l.1, r.1, 1e-7) && close(l.2, r.2, 1e-6),
                "y={k}: {l:?} vs {r:?}"
            );
            let (lm, rm) = (mixed(&s, a, k - eps), mixed(&s, a, k + eps));
            assert!(
                close(lm.1, rm.1, 1e-7) && close(lm.3, rm.3, 1e-6),
                "y={k}: {lm:?} vs {rm:?}"
            );
        }
    }
}

#[test]
fn spline2_derivatives_by_automatic_differentiation_equal_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let (x, y, z) = random_grid(&mut rng, 6, 7);
    let s = Spline2::new(&x, &y, &z).unwrap();
    let h = 1e-6;
    for _ in 0..300 {
        let a = rng.random_range(x[0] + 2.0 * h..x[5] - 2.0 * h);
        let b = rng.random_range(y[0] + 2.0 * h..y[6] - 2.0 * h);
        let (_, fx, fy, fxy) = mixed(&s, a, b);
        let fd_x = (s.eval_f64(a + h, b) - s.eval_f64(a - h, b)) / (2.0 * h);
        let fd_y = (s.eval_f64(a, b + h) - s.eval_f64(a, b - h)) / (2.0 * h);
        let fd_xy = (mixed(&s, a, b + h).1 - mixed(&s, a, b - h).1) / (2.0 * h);
        assert!(close(fx, fd_x, 1e-7), "∂x at ({a},{b}): {fx} vs {fd_x}");
        assert!(close(fy, fd_y, 1e-7), "∂y at ({a},{b}): {fy} vs {fd_y}");
        assert!(
            close(fxy, fd_xy, 1e-6),
            "∂xy at ({a},{b}): {fxy} vs {fd_xy}"
        );
    }
}

#[test]
fn spline2_clamps_each_axis_independently() {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let (x, y, z) = random_grid(&mut rng, 5, 5);
    let s = Spline2::new(&x, &y, &z).unwrap();
    assert_eq!(s.x_range(), (x[0], x[4]));
    assert_eq!(s.y_range(), (y[0], y[4]));
    let b = 0.5 * (y[1] + y[2]);
    // x below the grid: constant in x (∂x = 0), still a spline in y.
    for a in [x[0] - 1e-9, x[0] - 3.0, f64::NEG_INFINITY] {
        let (f, fx, fy, fxy) = mixed(&s, a, b);
        let (f0, _, fy0, _) = mixed(&s, x[0], b);
        assert_eq!((f, fy), (f0, fy0));
        assert_eq!((fx, fxy), (0.0, 0.0));
        assert_eq!(s.eval_f64(a, b), s.eval_f64(x[0], b));
    }
    // y above the grid: constant in y.
    let a = 0.5 * (x[2] + x[3]);
    for yy in [y[4] + 1e-9, y[4] + 10.0, f64::INFINITY] {
        let (f, fx, fy, fxy) = mixed(&s, a, yy);
        let (f0, fx0, _, _) = mixed(&s, a, y[4]);
        assert_eq!((f, fx), (f0, fx0));
        assert_eq!((fy, fxy), (0.0, 0.0));
    }
    // Both outside: the corner value, all derivatives zero.
    let (f, fx, fy, fxy) = mixed(&s, x[4] + 1.0, y[0] - 1.0);
    assert!(close(f, z[4][0], 1e-13));
    assert_eq!((fx, fy, fxy), (0.0, 0.0, 0.0));
    assert!(s.eval_f64(f64::NAN, b).is_nan());
}

#[test]
fn spline2_on_a_two_by_two_grid_is_bilinear() {
    let s = Spline2::new(&[0.0, 2.0], &[1.0, 2.0], &[vec![1.0, 3.0], vec![5.0, -1.0]]).unwrap();
    for k in 0..=10 {
        for l in 0..=10 {
            let (u, v) = (k as f64 / 10.0, l as f64 / 10.0);
            let want =
                1.0 * (1.0 - u) * (1.0 - v) + 3.0 * (1.0 - u) * v + 5.0 * u * (1.0 - v) - u * v;
            assert!(close(s.eval_f64(2.0 * u, 1.0 + v), want, 1e-14));
        }
    }
}

#[test]
fn spline2_eval_f64_equals_generic_eval() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let (x, y, z) = random_grid(&mut rng, 9, 5);
    let s = Spline2::new(&x, &y, &z).unwrap();
    for _ in 0..1000 {
        let a = rng.random_range(x[0] - 1.0..x[8] + 1.0);
        let b = rng.random_range(y[0] - 1.0..y[4] + 1.0);
        let v = s.eval_f64(a, b);
        assert!(close(v, s.eval(a, b), 1e-14));
        assert!(close(
            v,
            s.eval(Dual64::from_re(a), Dual64::from_re(b)).re,
            1e-14
        ));
    }
}

#[test]
fn spline2_rejects_every_invalid_input() {
    use SplineError::*;
    let ok_x = [0.0, 1.0, 2.0];
    let ok_y = [0.0, 0.5];
    let ok_z = vec![vec![0.0; 2]; 3];
    assert!(Spline2::new(&ok_x, &ok_y, &ok_z).is_ok());
    assert!(matches!(
        Spline2::new(&[0.0], &ok_y, &[vec![0.0; 2]]),
        Err(TooFewPoints {
            axis: "x",
            found: 1
        })
    ));
    assert!(matches!(
        Spline2::new(&ok_x, &[], &ok_z),
        Err(TooFewPoints {
            axis: "y",
            found: 0
        })
    ));
    assert!(matches!(
        Spline2::new(&[0.0, 2.0, 1.0], &ok_y, &ok_z),
        Err(NotIncreasing {
            axis: "x",
            index: 2,
            ..
        })
    ));
    assert!(matches!(
        Spline2::new(&ok_x, &[0.5, 0.5], &ok_z),
        Err(NotIncreasing {
            axis: "y",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        Spline2::new(&[0.0, f64::NAN, 2.0], &ok_y, &ok_z),
        Err(NonFinite {
            what: "x",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        Spline2::new(&ok_x, &[0.0, f64::INFINITY], &ok_z),
        Err(NonFinite {
            what: "y",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        Spline2::new(&ok_x, &ok_y, &ok_z[..2]),
        Err(LengthMismatch {
            what: "z rows",
            expected: 3,
            found: 2
        })
    ));
    let mut short_row = ok_z.clone();
    short_row[1] = vec![0.0; 3];
    assert!(matches!(
        Spline2::new(&ok_x, &ok_y, &short_row),
        Err(LengthMismatch {
            what: "z row",
            expected: 2,
            found: 3
        })
    ));
    let mut bad = ok_z.clone();
    bad[2][1] = f64::NAN;
    assert!(matches!(
        Spline2::new(&ok_x, &ok_y, &bad),
        Err(NonFiniteGrid { i: 2, j: 1, .. })
    ));
    let e = Spline2::new(&ok_x, &ok_y, &bad).unwrap_err().to_string();
    assert!(e.contains("z[2][1]"), "{e}");
}
