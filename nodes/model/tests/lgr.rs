//! LGR points, quadrature, differentiation and interpolation on one interval.
//!
//! Run with `--nocapture` to see the measured worst errors per n.

use ascent_model::lgr::{legendre, LgrError, LgrInterval, MAX_POINTS};

/// Every n the tests sweep (the brief asks for 1..=25; the tables go to 40).
const NS: std::ops::RangeInclusive<usize> = 1..=25;

fn lgr(n: usize) -> LgrInterval {
    LgrInterval::new(n).expect("valid n")
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

/// Sample points in [−1, 1] that are not support points.
fn probes() -> Vec<f64> {
    (0..41)
        .map(|i| -0.995 + 1.99 * (i as f64 + 0.29) / 41.0)
        .collect()
}

#[test]
fn lgr_points_and_weights_match_closed_forms_for_n_1_2_3() {
    let s6 = 6.0_f64.sqrt();
    let cases: [(usize, Vec<f64>, Vec<f64>); 3] = [
        (1, vec![-1.0], vec![2.0]),
        (2, vec![-1.0, 1.0 / 3.0], vec![0.5, 1.5]),
        (
            3,
            vec![-1.0, (1.0 - s6) / 5.0, (1.0 + s6) / 5.0],
            vec![2.0 / 9.0, (16.0 + s6) / 18.0, (16.0 - s6) / 18.0],
        ),
    ];
    for (n, points, weights) in cases {
        let g = lgr(n);
        assert_eq!(g.n, n);
        assert_eq!(g.points.len(), n);
        for (a, b) in g.points.iter().zip(&points) {
            assert!(close(*a, *b, 1e-15), "n={n}: point {a} vs {b}");
        }
        for (a, b) in g.weights.iter().zip(&weights) {
            assert!(close(*a, *b, 1e-15), "n={n}: weight {a} vs {b}");
        }
        assert_eq!(g.support.len(), n + 1);
        assert_eq!(*g.support.last().unwrap(), 1.0);
    }
}

/// n = 10: LGR points and weights from 50-digit arithmetic (mpmath), rounded to the nearest f64.
const REF_N10: [(f64, f64); 10] = [
    (-1.0, 0.02),
    (-0.9274843742335811, 0.12029667055748162),
    (-0.7638420424200026, 0.20427013187900067),
    (-0.5256460303700792, 0.2681948378411787),
    (-0.23623446939058804, 0.3058592877244226),
    (0.07605919783797813, 0.3135824572269384),
    (0.38066484014472435, 0.2906101648329183),
    (0.6477666876740095, 0.2391934317143797),
    (0.8512252205816079, 0.16437601273692148),
    (0.971175180702247, 0.0736170054867585),
];
/// n = 40: LGR points and weights from 50-digit arithmetic (mpmath), rounded to the nearest f64.
const REF_N40: [(f64, f64); 40] = [
    (-1.0, 0.00125),
    (-0.9954153916787257, 0.0076940362835037765),
    (-0.9846586212247592, 0.0138071320622285),
    (-0.9678304017664825, 0.01983186082418261),
    (-0.9450358001527009, 0.025733874023863255),
    (-0.9164155856388387, 0.03147711827557959),
    (-0.8821462780565977, 0.03702625776123845),
    (-0.8424391839392782, 0.0423471023407912),
    (-0.7975391217070815, 0.047406855483086215),
    (-0.7477229206417213, 0.05217432567524115),
    (-0.6932977171633036, 0.05662012157836592),
    (-0.6345990624830786, 0.06071683426811914),
    (-0.5719888543927604, 0.06443920664197035),
    (-0.5058531063300128, 0.0677642893270686),
    (-0.43659956762900554, 0.07067158226247242),
    (-0.364655209695188, 0.07314316113614056),
    (-0.290463593634313, 0.07516378792002351),
    (-0.2144821355808011, 0.07672100483228377),
    (-0.13717928659378448, 0.07780521115246825),
    (-0.0590316445121542, 0.07840972241868636),
    (0.01947898442254391, 0.07853081164326328),
    (0.09786855605792524, 0.0781677322935994),
    (0.17565377262253135, 0.07732272289709659),
    (0.2523550624181726, 0.07600099324218387),
    (0.32749953654225, 0.07421069226094432),
    (0.40062390441155243, 0.07196285779191221),
    (0.4712773301137235, 0.06927134853363799),
    (0.5390242119785589, 0.06615275861006553),
    (0.603446868236773, 0.06262631527729566),
    (0.6641481122169377, 0.05871376040805119),
    (0.720753701220667, 0.05443921649640792),
    (0.7729146440131122, 0.04982903803557423),
    (0.8203093527800627, 0.0449116492495344),
    (0.8626456264701811, 0.03971736934994685),
    (0.899662453786403, 0.034278226902629334),
    (0.9311316261877628, 0.028627766184371753),
    (0.9568591562079821, 0.0228008539289863),
    (0.9766865160140206, 0.016833526930503113),
    (0.9904918427200206, 0.010763210466285946),
    (0.9981931104753564, 0.004635665230396502),
];

#[test]
fn lgr_points_and_weights_match_50_digit_reference_for_n_10_and_40() {
    for (n, table) in [(10, &REF_N10[..]), (40, &REF_N40[..])] {
        let g = lgr(n);
        for (i, &(t, w)) in table.iter().enumerate() {
            assert!(
                (g.points[i] - t).abs() <= 2e-16,
                "n={n}, i={i}: point {} vs {t}",
                g.points[i]
            );
            // Measured worst relative weight error: 1.7e-15 (n = 10), 1.0e-14 (n = 40).
            assert!(
                (g.weights[i] - w).abs() <= 3e-14 * w,
                "n={n}, i={i}: weight {} vs {w}",
                g.weights[i]
            );
        }
    }
}

#[test]
fn lgr_points_are_ascending_roots_of_p_nm1_plus_p_n_for_every_n_to_40() {
    for n in 1..=MAX_POINTS {
        let g = lgr(n);
        assert_eq!(g.points[0], -1.0, "n={n}");
        assert!(
            g.points.windows(2).all(|w| w[0] < w[1]),
            "n={n}: not ascending"
        );
        assert!(*g.points.last().unwrap() < 1.0, "n={n}");
        assert_eq!(g.support[..n], g.points[..]);
        for &t in &g.points {
            let (pm, dpm) = legendre(n - 1, t);
            let (p, dp) = legendre(n, t);
            // A root to machine precision: |f| within a few ulps of |f'| · |τ| (the
            // residual a correctly rounded root leaves).
            let resid = (pm + p).abs() / ((dpm + dp).abs() * t.abs().max(1e-3));
            assert!(
                resid < 4.0 * f64::EPSILON,
                "n={n}: τ={t}: relative residual {resid:e}"
            );
        }
        let sum: f64 = g.weights.iter().sum();
        assert!(
            g.weights.iter().all(|&w| w > 0.0),
            "n={n}: non-positive weight"
        );
        assert!((sum - 2.0).abs() < 4e-15, "n={n}: weights sum to {sum}");
    }
}

/// ∫_{−1}^{1} τ^k dτ and the scale ∫|τ|^k dτ = 2/(k + 1) used for relative errors.
fn monomial_integral(k: usize) -> (f64, f64) {
    let scale = 2.0 / (k as f64 + 1.0);
    (if k.is_multiple_of(2) { scale } else { 0.0 }, scale)
}

fn quadrature(g: &LgrInterval, f: impl Fn(f64) -> f64) -> f64 {
    g.points
        .iter()
        .zip(&g.weights)
        .map(|(&t, &w)| w * f(t))
        .sum()
}

#[test]
fn lgr_quadrature_exact_to_degree_2n_minus_2() {
    let mut worst_all = 0.0_f64;
    for n in NS {
        let g = lgr(n);
        let mut worst = 0.0_f64;
        for k in 0..=2 * n - 2 {
            let (exact, scale) = monomial_integral(k);
            let q = quadrature(&g, |t| t.powi(k as i32));
            worst = worst.max((q - exact).abs() / scale);
            // Legendre P_k: ∫ = 2 δ_k0, scale 2/(2k+1) = ∫ P_k².
            let q = quadrature(&g, |t| legendre(k, t).0);
            let exact = if k == 0 { 2.0 } else { 0.0 };
            worst = worst.max((q - exact).abs() / (2.0 / (2.0 * k as f64 + 1.0)).sqrt());
        }
        eprintln!("n={n:2}: quadrature worst relative error, degree ≤ 2n−2: {worst:.2e}");
        assert!(worst < 1e-12, "n={n}: {worst:e}");
        worst_all = worst_all.max(worst);
    }
    eprintln!("quadrature worst over n ≤ 25: {worst_all:.2e}");
}

#[test]
fn lgr_quadrature_not_exact_for_degree_2n_minus_1() {
    for n in NS {
        let g = lgr(n);
        let k = 2 * n - 1;
        // Legendre P_{2n−1} (∫ = 0, ∫P² = 2/(4n−1)): the error stays O(1/n) for every n.
        let q = quadrature(&g, |t| legendre(k, t).0);
        let rel_legendre = q.abs() / (2.0 / (2.0 * k as f64 + 1.0)).sqrt();
        // The monomial τ^{2n−1}: its error is the Radau kernel, which decays like ~4^{−n}.
        let (exact, scale) = monomial_integral(k);
        let rel_monomial = (quadrature(&g, |t| t.powi(k as i32)) - exact).abs() / scale;
        eprintln!(
            "n={n:2}: degree 2n−1 error: P_(2n−1) {rel_legendre:.2e}, τ^(2n−1) {rel_monomial:.2e}"
        );
        assert!(
            rel_legendre > 1e-3,
            "n={n}: P_(2n−1) integrated almost exactly: {rel_legendre:e}"
        );
        if n <= 12 {
            assert!(
                rel_monomial > 1e-8,
                "n={n}: τ^(2n−1) integrated almost exactly: {rel_monomial:e}"
            );
        }
    }
}

/// A polynomial returning (value, derivative).
type PolyWithDerivative = Box<dyn Fn(f64) -> (f64, f64)>;

/// max_i |(D f)_i − f'(τ_i)| / max_i |f'(τ_i)| over monomials and Legendre polynomials of
/// degree 1..=n (max over the collocation points).
fn worst_diff_error(g: &LgrInterval) -> f64 {
    let n = g.n;
    let mut worst = 0.0_f64;
    for deg in 1..=n {
        let polys: [PolyWithDerivative; 2] = [
            Box::new(move |t: f64| (t.powi(deg as i32), deg as f64 * t.powi(deg as i32 - 1))),
            Box::new(move |t: f64| legendre(deg, t)),
        ];
        for f in &polys {
            let values: Vec<f64> = g.support.iter().map(|&t| f(t).0).collect();
            let size = g.points.iter().fold(0.0_f64, |m, &t| m.max(f(t).1.abs()));
            for i in 0..n {
                let d: f64 = g.diff_row(i).iter().zip(&values).map(|(a, b)| a * b).sum();
                worst = worst.max((d - f(g.points[i]).1).abs() / size);
            }
        }
    }
    worst
}

#[test]
fn lgr_diff_matrix_differentiates_polynomials_of_degree_up_to_n() {
    for n in NS {
        let g = lgr(n);
        assert_eq!(g.diff.len(), n * (n + 1));
        let worst = worst_diff_error(&g);
        eprintln!("n={n:2}: D worst relative error, degree ≤ n: {worst:.2e}");
        // Measured: ≤ 2.2e-14 for n ≤ 22, 9.4e-14 at n = 23, ≤ 1.4e-13 up to n = 40.
        assert!(worst < 1e-12, "n={n}: {worst:e}");
    }
    for n in 26..=MAX_POINTS {
        let worst = worst_diff_error(&lgr(n));
        eprintln!("n={n:2}: D worst relative error, degree ≤ n: {worst:.2e}");
        assert!(worst < 1e-12, "n={n}: {worst:e}");
    }
}

#[test]
fn lgr_diff_rows_sum_to_zero() {
    for n in 1..=MAX_POINTS {
        let g = lgr(n);
        for i in 0..n {
            let row = g.diff_row(i);
            let sum: f64 = row.iter().sum();
            let size = row.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            assert!(
                sum.abs() <= 1e-14 * size,
                "n={n}, row {i}: sum {sum:e} (size {size:e})"
            );
        }
    }
}

#[test]
fn lgr_interpolation_reproduces_polynomials_of_degree_up_to_n() {
    let mut row = Vec::new();
    for n in NS {
        let g = lgr(n);
        row.resize(n + 1, 0.0);
        let mut worst = 0.0_f64;
        for deg in 0..=n {
            let values: Vec<f64> = g.support.iter().map(|&t| legendre(deg, t).0).collect();
            for &t in &probes() {
                let exact = legendre(deg, t).0;
                let p = g.interpolate(&values, t);
                g.lagrange_row(t, &mut row);
                let via_row: f64 = row.iter().zip(&values).map(|(a, b)| a * b).sum();
                worst = worst.max((p - exact).abs()).max((via_row - exact).abs());
            }
            for (j, &t) in g.support.iter().enumerate() {
                assert_eq!(
                    g.interpolate(&values, t),
                    values[j],
                    "n={n}: not exact at a support point"
                );
            }
        }
        eprintln!("n={n:2}: interpolation worst error (|P_k| ≤ 1), degree ≤ n: {worst:.2e}");
        assert!(worst < 1e-13, "n={n}: {worst:e}");
    }
}

#[test]
fn lgr_lagrange_row_is_a_partition_of_unity_and_a_unit_vector_at_support_points() {
    for n in NS {
        let g = lgr(n);
        let mut row = vec![0.0; n + 1];
        for &t in &probes() {
            g.lagrange_row(t, &mut row);
            let sum: f64 = row.iter().sum();
            assert!((sum - 1.0).abs() < 1e-13, "n={n}, τ={t}: Σℓ = {sum}");
        }
        for (j, &t) in g.support.iter().enumerate() {
            g.lagrange_row(t, &mut row);
            for (i, &v) in row.iter().enumerate() {
                assert_eq!(v, if i == j { 1.0 } else { 0.0 });
            }
        }
    }
}

#[test]
fn lgr_derivative_at_matches_polynomial_derivatives_and_the_diff_matrix() {
    for n in NS {
        let g = lgr(n);
        let mut worst = 0.0_f64;
        for deg in 0..=n {
            let values: Vec<f64> = g.support.iter().map(|&t| legendre(deg, t).0).collect();
            let size = (deg * (deg + 1)) as f64 / 2.0; // max |P_k'| on [−1, 1]
            let size = size.max(1.0);
            // Also just beside every node, where a divided-difference formula would cancel.
            let beside: Vec<f64> = g.points.iter().map(|&t| t + 1e-9).collect();
            for &t in probes().iter().chain(&g.support).chain(&beside) {
                let exact = legendre(deg, t).1;
                worst = worst.max((g.derivative_at(&values, t) - exact).abs() / size);
            }
            for i in 0..n {
                let d: f64 = g.diff_row(i).iter().zip(&values).map(|(a, b)| a * b).sum();
                let at = g.derivative_at(&values, g.points[i]);
                assert!(
                    (d - at).abs() <= 1e-13 * size,
                    "n={n}, i={i}: D row {d} vs derivative_at {at}"
                );
            }
        }
        eprintln!("n={n:2}: derivative_at worst relative error, degree ≤ n: {worst:.2e}");
        // Measured ≤ 2.9e-14 for n ≤ 25.
        assert!(worst < 1e-12, "n={n}: {worst:e}");
    }
}

#[test]
fn lgr_rejects_point_counts_outside_1_to_40() {
    assert_eq!(
        LgrInterval::new(0),
        Err(LgrError::PointCountOutOfRange { n: 0 })
    );
    assert_eq!(
        LgrInterval::new(41),
        Err(LgrError::PointCountOutOfRange { n: 41 })
    );
    assert!(LgrInterval::new(40).is_ok());
}
