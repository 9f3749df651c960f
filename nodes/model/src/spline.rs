//! C²-smooth interpolating cubic splines in one and two variables, evaluated generically over
//! the scalar type so that the optimiser gets exact derivatives by automatic differentiation
//! (any `num_dual` number: `f64`, `Dual64`, `Dual2_64`, `HyperDual64`, `DualVec`, …).
//!
//! * [`Spline1`]: the cubic interpolating spline through (x_i, y_i). End conditions:
//!   **not-a-knot** when there are at least 4 knots (the third derivative is continuous at
//!   the second and the next-to-last knot, so any cubic is reproduced exactly), **natural**
//!   (zero second derivative at both ends) for 2 or 3 knots (2 knots: the straight line;
//!   3 knots: the natural cubic spline, which reproduces straight lines).
//! * [`Spline2`]: the tensor product of two such splines on a rectangular grid, C² in each
//!   variable (and with continuous mixed derivative ∂²f/∂x∂y). It is stored as one bicubic
//!   patch per grid cell built from f, ∂f/∂x, ∂f/∂y and ∂²f/∂x∂y at the grid nodes, these
//!   derivatives being those of the 1-D splines along each grid line (∂²f/∂x∂y is the
//!   y-spline derivative of the nodal ∂f/∂x). A bicubic is fixed by these 16 numbers, and the
//!   tensor-product spline is bicubic on each cell, so the patches reproduce it exactly.
//!
//! **Outside the knot range the argument is clamped** to the nearest end knot (per axis for
//! [`Spline2`]): the value is held constant and the derivative with respect to that argument is
//! zero. The model is thus total and never extrapolates.
//!
//! Evaluation does no allocation: the cell is found by a uniform-grid shortcut when the knots
//! are equally spaced, by binary search otherwise, then one Horner scheme is evaluated in the
//! local coordinate u = (x − x_i)/h_i ∈ [0, 1]. The cell is located with the real part of the
//! argument (`re()`), so dual numbers follow the same branch as plain floats.

use num_dual::DualNum;

/// Why a spline could not be built. Indices are 0-based.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// Two inputs that must have the same length do not.
    #[error("length mismatch: {what} has {found} values, expected {expected}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    /// An axis has fewer than 2 knots.
    #[error("{axis} axis needs at least 2 knots, found {found}")]
    TooFewPoints { axis: &'static str, found: usize },
    /// Knot `index` is not greater than knot `index − 1`.
    #[error("{axis} knots must be strictly increasing: knot {index} = {value} is not greater than knot {prev} = {previous}", prev = .index - 1)]
    NotIncreasing {
        axis: &'static str,
        index: usize,
        value: f64,
        previous: f64,
    },
    /// A knot or a value of a 1-D input is NaN or infinite.
    #[error("{what}[{index}] = {value} is not finite")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    /// A grid value z[i][j] is NaN or infinite.
    #[error("z[{i}][{j}] = {value} is not finite")]
    NonFiniteGrid { i: usize, j: usize, value: f64 },
}

/// Finds the cell of a sorted knot vector: equally spaced knots are located by one division,
/// others by binary search.
#[derive(Debug, Clone, PartialEq)]
struct Locator {
    knots: Vec<f64>,
    /// 1/(knots[c+1] − knots[c]) per cell.
    inv_h: Vec<f64>,
    /// 1/step if the knots are equally spaced (to 1e-12 relative), else 0.
    inv_step: f64,
}

impl Locator {
    fn new(knots: &[f64]) -> Self {
        let n = knots.len();
        let first = knots[0];
        let span = knots[n - 1] - first;
        let step = span / (n - 1) as f64;
        let scale = first.abs().max(knots[n - 1].abs()).max(span);
        let uniform = knots
            .iter()
            .enumerate()
            .all(|(i, &k)| (k - (first + i as f64 * step)).abs() <= 1e-12 * scale);
        Locator {
            knots: knots.to_vec(),
            inv_h: knots.windows(2).map(|w| 1.0 / (w[1] - w[0])).collect(),
            inv_step: if uniform { 1.0 / step } else { 0.0 },
        }
    }

    #[inline]
    fn first(&self) -> f64 {
        self.knots[0]
    }

    #[inline]
    fn last(&self) -> f64 {
        self.knots[self.knots.len() - 1]
    }

    /// Cell index c ∈ [0, n−2] with knots[c] ≤ x < knots[c+1] (the last cell also takes the
    /// last knot; values outside the range and NaN get an end cell).
    #[inline]
    fn cell(&self, x: f64) -> usize {
        let cells = self.knots.len() - 1;
        if self.inv_step > 0.0 {
            // `as usize` saturates: negative and NaN give 0, huge values usize::MAX.
            let mut c = (((x - self.knots[0]) * self.inv_step) as usize).min(cells - 1);
            // The division may be off by one at a knot: correct against the stored knots.
            while c > 0 && x < self.knots[c] {
                c -= 1;
            }
            while c + 1 < cells && x >= self.knots[c + 1] {
                c += 1;
            }
            c
        } else {
            self.knots[1..cells].partition_point(|&k| k <= x)
        }
    }

    /// The argument with its real part clamped to the knot range (a constant outside).
    #[inline]
    fn clamp<D: DualNum<Primitive = f64> + Copy>(&self, x: D) -> D {
        let r = x.re();
        if r < self.first() {
            D::from(self.first())
        } else if r > self.last() {
            D::from(self.last())
        } else {
            x
        }
    }
}

/// Check that `x` (named `axis`) is a valid knot vector.
fn check_knots(axis: &'static str, x: &[f64]) -> Result<(), SplineError> {
    if x.len() < 2 {
        return Err(SplineError::TooFewPoints {
            axis,
            found: x.len(),
        });
    }
    for (index, &value) in x.iter().enumerate() {
        if !value.is_finite() {
            return Err(SplineError::NonFinite {
                what: axis,
                index,
                value,
            });
        }
    }
    for index in 1..x.len() {
        if x[index] <= x[index - 1] {
            return Err(SplineError::NotIncreasing {
                axis,
                index,
                value: x[index],
                previous: x[index - 1],
            });
        }
    }
    Ok(())
}

/// Second derivatives M_i = S''(x_i) of the interpolating cubic spline (not-a-knot for n ≥ 4,
/// natural for n = 2, 3). `x` strictly increasing, n ≥ 2.
fn second_derivatives(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let d: Vec<f64> = (0..n - 1).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
    let mut m = vec![0.0; n];
    match n {
        2 => {}
        3 => {
            // Natural: M0 = M2 = 0, h0·M0 + 2(h0+h1)·M1 + h1·M2 = 6(d1 − d0).
            m[1] = 3.0 * (d[1] - d[0]) / (h[0] + h[1]);
        }
        _ => {
            // Continuity of S' at the interior knots i = 1 … n−2:
            //   h_{i−1}·M_{i−1} + 2(h_{i−1}+h_i)·M_i + h_i·M_{i+1} = 6(d_i − d_{i−1}),
            // and not-a-knot (S''' continuous at x_1 and x_{n−2}):
            //   M_0 = ((h0+h1)·M1 − h0·M2)/h1,  M_{n−1} = ((a+b)·M_{n−2} − b·M_{n−3})/a
            //   with a = h_{n−3}, b = h_{n−2}.
            // Eliminating M_0 and M_{n−1} leaves a diagonally dominant tridiagonal system in
            // M_1 … M_{n−2}, solved by the Thomas algorithm.
            let k = n - 2;
            let mut sub = vec![0.0; k];
            let mut diag = vec![0.0; k];
            let mut sup = vec![0.0; k];
            let mut rhs = vec![0.0; k];
            for r in 0..k {
                let i = r + 1;
                sub[r] = h[i - 1];
                diag[r] = 2.0 * (h[i - 1] + h[i]);
                sup[r] = h[i];
                rhs[r] = 6.0 * (d[i] - d[i - 1]);
            }
            let (h0, h1) = (h[0], h[1]);
            diag[0] = (h0 + h1) * (h0 + 2.0 * h1);
            sup[0] = (h1 - h0) * (h1 + h0);
            rhs[0] *= h1;
            sub[0] = 0.0;
            let (a, b) = (h[n - 3], h[n - 2]);
            diag[k - 1] = (a + b) * (2.0 * a + b);
            sub[k - 1] = (a - b) * (a + b);
            rhs[k - 1] *= a;
            sup[k - 1] = 0.0;
            // Thomas algorithm.
            for r in 1..k {
                let w = sub[r] / diag[r - 1];
                diag[r] -= w * sup[r - 1];
                rhs[r] -= w * rhs[r - 1];
            }
            m[k] = rhs[k - 1] / diag[k - 1];
            for r in (0..k - 1).rev() {
                m[r + 1] = (rhs[r] - sup[r] * m[r + 2]) / diag[r];
            }
            m[0] = ((h0 + h1) * m[1] - h0 * m[2]) / h1;
            m[n - 1] = ((a + b) * m[n - 2] - b * m[n - 3]) / a;
        }
    }
    m
}

/// Slopes S'(x_i) at every knot of the interpolating spline through (x, y).
fn knot_slopes(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let m = second_derivatives(x, y);
    let mut s = Vec::with_capacity(n);
    for i in 0..n - 1 {
        let h = x[i + 1] - x[i];
        s.push((y[i + 1] - y[i]) / h - h * (2.0 * m[i] + m[i + 1]) / 6.0);
    }
    let h = x[n - 1] - x[n - 2];
    s.push((y[n - 1] - y[n - 2]) / h + h * (m[n - 2] + 2.0 * m[n - 1]) / 6.0);
    s
}

/// One cell of a [`Spline1`]: S(x) = c0 + u(c1 + u(c2 + u·c3)), u = (x − x0)·inv_h.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cell1 {
    x0: f64,
    inv_h: f64,
    c: [f64; 4],
}

/// Cubic interpolating spline in one variable (not-a-knot for ≥ 4 knots, natural for 2–3),
/// clamped outside its knot range. See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline1 {
    locator: Locator,
    cells: Vec<Cell1>,
}

impl Spline1 {
    /// Spline through (x[i], y[i]); `x` strictly increasing, at least 2 points, all finite.
    ///
    /// Errors (checked in this order): [`SplineError::LengthMismatch`] (`y` vs `x`),
    /// [`SplineError::TooFewPoints`], [`SplineError::NonFinite`] (first bad index of `x`, then
    /// of `y`), [`SplineError::NotIncreasing`].
    pub fn new(x: &[f64], y: &[f64]) -> Result<Self, SplineError> {
        if x.len() != y.len() {
            return Err(SplineError::LengthMismatch {
                what: "y",
                expected: x.len(),
                found: y.len(),
            });
        }
        if x.len() < 2 {
            return Err(SplineError::TooFewPoints {
                axis: "x",
                found: x.len(),
            });
        }
        for (index, &value) in x.iter().enumerate() {
            if !value.is_finite() {
                return Err(SplineError::NonFinite {
                    what: "x",
                    index,
                    value,
                });
            }
        }
        for (index, &value) in y.iter().enumerate() {
            if !value.is_finite() {
                return Err(SplineError::NonFinite {
                    what: "y",
                    index,
                    value,
                });
            }
        }
        check_knots("x", x)?;
        let m = second_derivatives(x, y);
        let cells = (0..x.len() - 1)
            .map(|i| {
                let h = x[i + 1] - x[i];
                let slope = (y[i + 1] - y[i]) / h - h * (2.0 * m[i] + m[i + 1]) / 6.0;
                Cell1 {
                    x0: x[i],
                    inv_h: 1.0 / h,
                    c: [
                        y[i],
                        slope * h,
                        0.5 * m[i] * h * h,
                        (m[i + 1] - m[i]) * h * h / 6.0,
                    ],
                }
            })
            .collect();
        Ok(Spline1 {
            locator: Locator::new(x),
            cells,
        })
    }

    /// Value at `x` for any scalar type (f64 or a dual number). The argument is clamped to
    /// [`range`](Self::range): outside it the value is constant and the derivative zero.
    #[inline]
    pub fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: D) -> D {
        let x = self.locator.clamp(x);
        let cell = &self.cells[self.locator.cell(x.re())];
        let u = (x - cell.x0) * cell.inv_h;
        let c = &cell.c;
        ((u * c[3] + c[2]) * u + c[1]) * u + c[0]
    }

    /// Value at `x` for plain floats (same result as `eval::<f64>`).
    #[inline]
    pub fn eval_f64(&self, x: f64) -> f64 {
        let x = x.clamp(self.locator.first(), self.locator.last());
        let cell = &self.cells[self.locator.cell(x)];
        let u = (x - cell.x0) * cell.inv_h;
        let c = &cell.c;
        ((u * c[3] + c[2]) * u + c[1]) * u + c[0]
    }

    /// First and last knot.
    pub fn range(&self) -> (f64, f64) {
        (self.locator.first(), self.locator.last())
    }

    /// The knots.
    pub fn knots(&self) -> &[f64] {
        &self.locator.knots
    }
}

/// Unit-interval cubic Hermite basis to power basis: p(u) = Σ_k (H·[p0, p1, m0, m1])_k u^k,
/// with p(0) = p0, p(1) = p1, p'(0) = m0, p'(1) = m1.
const HERMITE: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [-3.0, 3.0, -2.0, -1.0],
    [2.0, -2.0, 1.0, 1.0],
];

/// Tensor-product bicubic spline on a rectangular grid, C² in each variable, clamped per axis
/// outside the grid. See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline2 {
    x: Locator,
    y: Locator,
    /// Per cell (i, j) at index i·(ny−1) + j: a[k][l] is the coefficient of u^k·v^l, with
    /// u = (x − x_i)/hx_i and v = (y − y_j)/hy_j.
    patches: Vec<[[f64; 4]; 4]>,
}

impl Spline2 {
    /// Spline through z[i][j] at (x[i], y[j]); both axes strictly increasing with at least 2
    /// knots, `z` has `x.len()` rows of `y.len()` values, all finite.
    ///
    /// Errors (checked in this order): the x axis ([`SplineError::TooFewPoints`],
    /// [`SplineError::NonFinite`], [`SplineError::NotIncreasing`]), the same for the y axis,
    /// [`SplineError::LengthMismatch`] for the number of rows of `z` (`what` = "z rows") and
    /// then for each row (`what` = "z row"), [`SplineError::NonFiniteGrid`].
    pub fn new(x: &[f64], y: &[f64], z: &[Vec<f64>]) -> Result<Self, SplineError> {
        check_knots("x", x)?;
        check_knots("y", y)?;
        if z.len() != x.len() {
            return Err(SplineError::LengthMismatch {
                what: "z rows",
                expected: x.len(),
                found: z.len(),
            });
        }
        for row in z {
            if row.len() != y.len() {
                return Err(SplineError::LengthMismatch {
                    what: "z row",
                    expected: y.len(),
                    found: row.len(),
                });
            }
        }
        for (i, row) in z.iter().enumerate() {
            for (j, &value) in row.iter().enumerate() {
                if !value.is_finite() {
                    return Err(SplineError::NonFiniteGrid { i, j, value });
                }
            }
        }
        let (nx, ny) = (x.len(), y.len());
        // ∂f/∂x at the nodes: x-spline along each column j.
        let mut fx = vec![vec![0.0; ny]; nx];
        let mut column = vec![0.0; nx];
        for j in 0..ny {
            for i in 0..nx {
                column[i] = z[i][j];
            }
            for (i, s) in knot_slopes(x, &column).into_iter().enumerate() {
                fx[i][j] = s;
            }
        }
        // ∂f/∂y and ∂²f/∂x∂y at the nodes: y-splines along each row of f and of ∂f/∂x.
        let fy: Vec<Vec<f64>> = z.iter().map(|row| knot_slopes(y, row)).collect();
        let fxy: Vec<Vec<f64>> = fx.iter().map(|row| knot_slopes(y, row)).collect();

        let mut patches = Vec::with_capacity((nx - 1) * (ny - 1));
        for i in 0..nx - 1 {
            let hx = x[i + 1] - x[i];
            for j in 0..ny - 1 {
                let hy = y[j + 1] - y[j];
                // Hermite data in the unit square: rows (f(x_i), f(x_{i+1}), ∂u at x_i, ∂u at
                // x_{i+1}), columns likewise in v; ∂u = hx·∂x, ∂v = hy·∂y.
                let mut f = [[0.0; 4]; 4];
                for (a, ia) in [(0usize, i), (1, i + 1)] {
                    for (b, jb) in [(0usize, j), (1, j + 1)] {
                        f[a][b] = z[ia][jb];
                        f[a][b + 2] = hy * fy[ia][jb];
                        f[a + 2][b] = hx * fx[ia][jb];
                        f[a + 2][b + 2] = hx * hy * fxy[ia][jb];
                    }
                }
                // a = H · F · Hᵀ.
                let mut hf = [[0.0; 4]; 4];
                for k in 0..4 {
                    for b in 0..4 {
                        hf[k][b] = (0..4).map(|a| HERMITE[k][a] * f[a][b]).sum();
                    }
                }
                let mut coef = [[0.0; 4]; 4];
                for k in 0..4 {
                    for l in 0..4 {
                        coef[k][l] = (0..4).map(|b| hf[k][b] * HERMITE[l][b]).sum();
                    }
                }
                patches.push(coef);
            }
        }
        Ok(Spline2 {
            x: Locator::new(x),
            y: Locator::new(y),
            patches,
        })
    }

    #[inline]
    fn patch(&self, xr: f64, yr: f64) -> (usize, usize, &[[f64; 4]; 4]) {
        let i = self.x.cell(xr);
        let j = self.y.cell(yr);
        let ny = self.y.knots.len();
        (i, j, &self.patches[i * (ny - 1) + j])
    }

    /// Value at (x, y) for any scalar type. Each argument is clamped to its axis range: outside
    /// it the spline is constant in that argument (zero derivative with respect to it).
    #[inline]
    pub fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: D, y: D) -> D {
        let x = self.x.clamp(x);
        let y = self.y.clamp(y);
        let (i, j, a) = self.patch(x.re(), y.re());
        let u = (x - self.x.knots[i]) * self.x.inv_h[i];
        let v = (y - self.y.knots[j]) * self.y.inv_h[j];
        let p = |k: usize| ((v * a[k][3] + a[k][2]) * v + a[k][1]) * v + a[k][0];
        ((u * p(3) + p(2)) * u + p(1)) * u + p(0)
    }

    /// Value at (x, y) for plain floats (same result as `eval::<f64>`).
    #[inline]
    pub fn eval_f64(&self, x: f64, y: f64) -> f64 {
        let x = x.clamp(self.x.first(), self.x.last());
        let y = y.clamp(self.y.first(), self.y.last());
        let (i, j, a) = self.patch(x, y);
        let u = (x - self.x.knots[i]) * self.x.inv_h[i];
        let v = (y - self.y.knots[j]) * self.y.inv_h[j];
        let p = |k: usize| ((a[k][3] * v + a[k][2]) * v + a[k][1]) * v + a[k][0];
        ((p(3) * u + p(2)) * u + p(1)) * u + p(0)
    }

    /// First and last knot of the x axis.
    pub fn x_range(&self) -> (f64, f64) {
        (self.x.first(), self.x.last())
    }

    /// First and last knot of the y axis.
    pub fn y_range(&self) -> (f64, f64) {
        (self.y.first(), self.y.last())
    }

    /// The x knots.
    pub fn x_knots(&self) -> &[f64] {
        &self.x.knots
    }

    /// The y knots.
    pub fn y_knots(&self) -> &[f64] {
        &self.y.knots
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dense Gaussian elimination of the full (n × n) not-a-knot system, as an independent
    /// check of the eliminated tridiagonal solve.
    fn dense_not_a_knot(x: &[f64], y: &[f64]) -> Vec<f64> {
        let n = x.len();
        let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        let mut a = vec![vec![0.0; n + 1]; n];
        a[0][0] = h[1];
        a[0][1] = -(h[0] + h[1]);
        a[0][2] = h[0];
        for i in 1..n - 1 {
            a[i][i - 1] = h[i - 1];
            a[i][i] = 2.0 * (h[i - 1] + h[i]);
            a[i][i + 1] = h[i];
            a[i][n] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1]);
        }
        a[n - 1][n - 3] = h[n - 2];
        a[n - 1][n - 2] = -(h[n - 3] + h[n - 2]);
        a[n - 1][n - 1] = h[n - 3];
        for c in 0..n {
            let p = (c..n)
                .max_by(|&r, &s| a[r][c].abs().total_cmp(&a[s][c].abs()))
                .unwrap();
            a.swap(c, p);
            for r in 0..n {
                if r != c {
                    let w = a[r][c] / a[c][c];
                    for k in c..=n {
                        a[r][k] -= w * a[c][k];
                    }
                }
            }
        }
        (0..n).map(|i| a[i][n] / a[i][i]).collect()
    }

    #[test]
    fn tridiagonal_solve_matches_dense_not_a_knot_system() {
        let x = [0.0, 0.3, 1.1, 1.5, 2.9, 3.0, 4.2];
        let y = [1.0, -0.5, 2.0, 0.7, 0.1, 0.4, 3.3];
        for n in 4..=x.len() {
            let fast = second_derivatives(&x[..n], &y[..n]);
            let dense = dense_not_a_knot(&x[..n], &y[..n]);
            for (f, d) in fast.iter().zip(&dense) {
                assert!(
                    (f - d).abs() < 1e-10 * (1.0 + d.abs()),
                    "n={n}: {fast:?} vs {dense:?}"
                );
            }
        }
    }

    #[test]
    fn locator_agrees_with_binary_search_on_uniform_grids() {
        let knots: Vec<f64> = (0..=90).map(|k| k as f64 * 0.1).collect();
        let uniform = Locator::new(&knots);
        assert!(uniform.inv_step > 0.0);
        let general = Locator {
            inv_step: 0.0,
            ..uniform.clone()
        };
        for k in 0..=9000 {
            let x = k as f64 * 0.001;
            assert_eq!(uniform.cell(x), general.cell(x), "x = {x}");
        }
        for &x in &knots {
            assert_eq!(uniform.cell(x), general.cell(x), "knot {x}");
        }
        assert_eq!(uniform.cell(-1.0), 0);
        assert_eq!(uniform.cell(1e300), 89);
        assert_eq!(uniform.cell(f64::NAN), 0);
    }

    #[test]
    fn locator_detects_non_uniform_grids() {
        assert_eq!(Locator::new(&[0.0, 1.0, 3.0]).inv_step, 0.0);
    }
}
