//! Legendre–Gauss–Radau (LGR) collocation on one mesh interval, τ ∈ [−1, 1].
//!
//! The segmented pseudospectral method of section III.A (details in the paper's ref. [25])
//! collocates the dynamics at the `n` LGR points of every interval: the roots of
//! P_{n−1}(τ) + P_n(τ), which include τ = −1 and exclude τ = +1. The state is approximated
//! by the Lagrange polynomial through the `n + 1` *support* points (the LGR points plus
//! τ = +1), so the differentiation matrix is `n × (n + 1)`. Interpolation and
//! differentiation use the barycentric form (Berrut & Trefethen, SIAM Review 46, 2004).

/// Smallest number of collocation points per interval.
pub const MIN_POINTS: usize = 1;
/// Largest number of collocation points per interval.
pub const MAX_POINTS: usize = 40;

/// Errors of [`LgrInterval::new`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LgrError {
    #[error("LGR point count {n} outside [{MIN_POINTS}, {MAX_POINTS}]")]
    PointCountOutOfRange { n: usize },
    /// Newton's iteration for a root of P_{n−1} + P_n did not settle (never expected for
    /// n ≤ 40; kept so that a regression surfaces as an error, not as wrong nodes).
    #[error("LGR points for n = {n}: Newton iteration for root {index} did not converge")]
    NoConvergence { n: usize, index: usize },
}

/// The LGR nodes, quadrature, barycentric weights and differentiation matrix of one
/// interval with `n` collocation points.
#[derive(Debug, Clone, PartialEq)]
pub struct LgrInterval {
    /// Number of collocation (LGR) points.
    pub n: usize,
    /// The `n` LGR points, ascending: τ_0 = −1, all < 1.
    pub points: Vec<f64>,
    /// The `n` LGR quadrature weights (exact for polynomials of degree ≤ 2n − 2; sum 2).
    pub weights: Vec<f64>,
    /// The `n + 1` support points: `points` followed by τ = +1.
    pub support: Vec<f64>,
    /// Barycentric weights of the `support` points, scaled so that the largest magnitude is 1.
    pub barycentric: Vec<f64>,
    /// Row-major `n × (n + 1)` differentiation matrix: `diff[i * (n + 1) + j]` = ℓ_j'(τ_i),
    /// ℓ_j the Lagrange basis of the support points.
    pub diff: Vec<f64>,
}

/// Value and derivative of the Legendre polynomial P_k at `x` (three-term recurrence).
pub fn legendre(k: usize, x: f64) -> (f64, f64) {
    let (_, _, p, dp) = legendre_pair(k, x);
    (p, dp)
}

/// (P_{k−1}, P'_{k−1}, P_k, P'_k) at `x`; P_{−1} is taken as 0.
fn legendre_pair(k: usize, x: f64) -> (f64, f64, f64, f64) {
    let (mut p0, mut dp0) = (0.0, 0.0); // P_{j-1}
    let (mut p1, mut dp1) = (1.0, 0.0); // P_j, j = 0
    for j in 0..k {
        let jf = j as f64;
        // (j+1) P_{j+1} = (2j+1) x P_j − j P_{j−1};  P'_{j+1} = P'_{j−1} + (2j+1) P_j.
        let p2 = ((2.0 * jf + 1.0) * x * p1 - jf * p0) / (jf + 1.0);
        let dp2 = dp0 + (2.0 * jf + 1.0) * p1;
        (p0, dp0, p1, dp1) = (p1, dp1, p2, dp2);
    }
    (p0, dp0, p1, dp1)
}

/// P_{n−1} + P_n and its derivative: the LGR points are its roots.
fn radau_poly(n: usize, x: f64) -> (f64, f64) {
    let (pm, dpm, p, dp) = legendre_pair(n, x);
    (pm + p, dpm + dp)
}

impl LgrInterval {
    /// Builds the interval for `n` ∈ [1, 40] collocation points.
    ///
    /// The interior points come from Newton's iteration started at the Chebyshev–Gauss–Radau
    /// points −cos(2πj/(2n − 1)), deflated (Maehly) by the roots already found so that no
    /// two guesses converge to the same root, then polished by one plain Newton step.
    pub fn new(n: usize) -> Result<Self, LgrError> {
        if !(MIN_POINTS..=MAX_POINTS).contains(&n) {
            return Err(LgrError::PointCountOutOfRange { n });
        }
        let points = lgr_points(n)?;
        let weights = lgr_weights(n, &points);
        let mut support = points.clone();
        support.push(1.0);
        let barycentric = barycentric_weights(&support);
        let diff = differentiation_matrix(n, &support, &barycentric);
        Ok(Self {
            n,
            points,
            weights,
            support,
            barycentric,
            diff,
        })
    }

    /// Row `i` (collocation point τ_i) of the differentiation matrix: `n + 1` entries.
    pub fn diff_row(&self, i: usize) -> &[f64] {
        let w = self.n + 1;
        &self.diff[i * w..(i + 1) * w]
    }

    /// The `n + 1` Lagrange basis values ℓ_j(τ) of the support points, into `out`.
    ///
    /// Exact (a unit vector) when τ is a support point. Outside [−1, 1] this extrapolates.
    /// Panics if `out.len() != n + 1`.
    pub fn lagrange_row(&self, tau: f64, out: &mut [f64]) {
        assert_eq!(
            out.len(),
            self.n + 1,
            "lagrange_row: out must have n + 1 entries"
        );
        if let Some(i) = self.support.iter().position(|&x| x == tau) {
            out.fill(0.0);
            out[i] = 1.0;
            return;
        }
        let mut sum = 0.0;
        for ((o, &x), &b) in out.iter_mut().zip(&self.support).zip(&self.barycentric) {
            *o = b / (tau - x);
            sum += *o;
        }
        out.iter_mut().for_each(|o| *o /= sum);
    }

    /// Value at τ of the polynomial through the `n + 1` support `values` (barycentric
    /// formula of the second kind; exact at support points). Panics on a length mismatch.
    pub fn interpolate(&self, values: &[f64], tau: f64) -> f64 {
        assert_eq!(
            values.len(),
            self.n + 1,
            "interpolate: values must have n + 1 entries"
        );
        if let Some(i) = self.support.iter().position(|&x| x == tau) {
            return values[i];
        }
        let (mut num, mut den) = (0.0, 0.0);
        for ((&f, &x), &b) in values.iter().zip(&self.support).zip(&self.barycentric) {
            let c = b / (tau - x);
            num += c * f;
            den += c;
        }
        num / den
    }

    /// Derivative d/dτ at τ of the polynomial through the `n + 1` support `values`.
    ///
    /// At a support point τ_i this is Σ_{j≠i} (b_j/b_i)(f_j − f_i)/(τ_i − τ_j) (row i of D,
    /// also at τ = +1). Elsewhere those n + 1 nodal derivatives are interpolated
    /// barycentrically (p' has degree n − 1, so this is exact), which stays accurate close
    /// to a node, unlike the divided-difference form. O(n²). Panics on a length mismatch.
    pub fn derivative_at(&self, values: &[f64], tau: f64) -> f64 {
        assert_eq!(
            values.len(),
            self.n + 1,
            "derivative_at: values must have n + 1 entries"
        );
        if let Some(i) = self.support.iter().position(|&xi| xi == tau) {
            return self.nodal_derivative(values, i);
        }
        let (mut num, mut den) = (0.0, 0.0);
        for (j, (&xj, &bj)) in self.support.iter().zip(&self.barycentric).enumerate() {
            let c = bj / (tau - xj);
            num += c * self.nodal_derivative(values, j);
            den += c;
        }
        num / den
    }

    /// p'(τ_i) at support point i: Σ_{j≠i} (b_j/b_i)(f_j − f_i)/(τ_i − τ_j).
    fn nodal_derivative(&self, values: &[f64], i: usize) -> f64 {
        let (x, b) = (&self.support, &self.barycentric);
        (0..x.len())
            .filter(|&j| j != i)
            .map(|j| (b[j] / b[i]) * (values[j] - values[i]) / (x[i] - x[j]))
            .sum()
    }
}

/// The `n` LGR points, ascending, τ_0 = −1.
fn lgr_points(n: usize) -> Result<Vec<f64>, LgrError> {
    let mut roots = Vec::with_capacity(n);
    roots.push(-1.0);
    let denom = (2 * n - 1) as f64;
    for j in 1..n {
        let mut x = -(2.0 * std::f64::consts::PI * j as f64 / denom).cos();
        let mut converged = false;
        for _ in 0..100 {
            let (f, df) = radau_poly(n, x);
            let deflate: f64 = roots.iter().map(|&r| 1.0 / (x - r)).sum();
            let step = f / (df - f * deflate);
            x -= step;
            if step.abs() <= 1e-15 * x.abs().max(1.0) {
                converged = true;
                break;
            }
        }
        // Polish on the undeflated polynomial.
        let (f, df) = radau_poly(n, x);
        x -= f / df;
        if !converged || !x.is_finite() || x <= -1.0 || x >= 1.0 {
            return Err(LgrError::NoConvergence { n, index: j });
        }
        roots.push(x);
    }
    roots.sort_by(f64::total_cmp);
    if roots.windows(2).any(|w| w[1] - w[0] <= 1e-12) {
        return Err(LgrError::NoConvergence { n, index: 0 });
    }
    Ok(roots)
}

/// LGR weights: w_0 = 2/n², w_i = (1 − τ_i)/(n² P_{n−1}(τ_i)²).
///
/// At a root of P_{n−1} + P_n this equals 1/((1 − τ_i) P'_{n−1}(τ_i)²); each weight is
/// evaluated by whichever form is less sensitive to the rounding of τ_i (relative
/// sensitivities |2P'_{n−1}/P_{n−1}| and |2P''_{n−1}/P'_{n−1}|). Near τ = 1, where P_{n−1} is
/// small, the first form alone loses up to 6e-13 (n = 27); the choice keeps every weight
/// within ~2e-14 of its exact value for n ≤ 40.
fn lgr_weights(n: usize, points: &[f64]) -> Vec<f64> {
    let nf = n as f64;
    let k = (n - 1) as f64;
    let mut w = Vec::with_capacity(n);
    w.push(2.0 / (nf * nf));
    for &t in &points[1..] {
        let (p, dp) = legendre(n - 1, t);
        // Legendre's equation: (1 − τ²) P'' = 2τ P' − k(k + 1) P.
        let d2p = (2.0 * t * dp - k * (k + 1.0) * p) / (1.0 - t * t);
        let by_value = (dp / p).abs();
        let by_slope = (d2p / dp).abs();
        w.push(if by_value <= by_slope {
            (1.0 - t) / (nf * nf * p * p)
        } else {
            1.0 / ((1.0 - t) * dp * dp)
        });
    }
    w
}

/// Barycentric weights b_j = 1/∏_{k≠j}(x_j − x_k), scaled so that max |b_j| = 1.
fn barycentric_weights(x: &[f64]) -> Vec<f64> {
    let mut b: Vec<f64> = (0..x.len())
        .map(|j| {
            let prod: f64 = (0..x.len())
                .filter(|&k| k != j)
                .map(|k| x[j] - x[k])
                .product();
            1.0 / prod
        })
        .collect();
    let max = b.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    b.iter_mut().for_each(|v| *v /= max);
    b
}

/// D[i][j] = (b_j/b_i)/(x_i − x_j) for j ≠ i, D[i][i] = −Σ_{j≠i} D[i][j] (rows of n).
fn differentiation_matrix(n: usize, x: &[f64], b: &[f64]) -> Vec<f64> {
    let w = n + 1;
    let mut d = vec![0.0; n * w];
    for i in 0..n {
        let row = &mut d[i * w..(i + 1) * w];
        let mut diag = 0.0;
        for j in (0..w).filter(|&j| j != i) {
            row[j] = (b[j] / b[i]) / (x[i] - x[j]);
            diag -= row[j];
        }
        row[i] = diag;
    }
    d
}
