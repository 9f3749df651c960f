//! Helpers on evaluations and steps: the violation measures, the step onto the bounds,
//! the augmented gradient and the product with the Hessian's upper triangle.

use crate::transcription::{Evaluation, Transcription};

/// ‖c_E‖₁ + ‖max(0, c_I)‖₁: the violation the L1 merit weighs by ρ.
pub(super) fn l1_violation(e: &Evaluation) -> f64 {
    e.c_eq.iter().map(|c| c.abs()).sum::<f64>() + e.c_ineq.iter().map(|c| c.max(0.0)).sum::<f64>()
}

/// Max |c_E|, max(0, c_I): the violation the feasibility tolerance bounds.
pub(super) fn max_violation(e: &Evaluation) -> f64 {
    let a = e.c_eq.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    e.c_ineq.iter().fold(a, |m, c| m.max(c.max(0.0)))
}

/// Whether the objective and every constraint value are finite.
pub(super) fn finite(e: &Evaluation) -> bool {
    e.objective.is_finite()
        && e.c_eq.iter().all(|v| v.is_finite())
        && e.c_ineq.iter().all(|v| v.is_finite())
}

/// A variable this close to a bound (relative) counts as on it: the interior-point QP
/// approaches bounds without reaching them, so steps are snapped onto a bound within it.
const ACTIVE_BOUND_TOL: f64 = 1e-7;

/// A variable this close to a bound (relative) at an iterate gets the σ term of the
/// augmented Hessian on its step. Not [`ACTIVE_BOUND_TOL`]: that one decides where a step
/// ends, this one which iterates' variables count as on their bound for the Hessian.
const ON_BOUND_TOL: f64 = 1e-6;

/// Which variables of w are on a bound, to [`ON_BOUND_TOL`].
pub(super) fn on_bounds(w: &[f64], lb: &[f64], ub: &[f64]) -> Vec<bool> {
    (0..w.len())
        .map(|i| {
            let tol = ON_BOUND_TOL * (1.0 + w[i].abs());
            w[i] - lb[i] <= tol || ub[i] - w[i] <= tol
        })
        .collect()
}

/// w + d projected on the bounds. A component that the QP (an interior-point method)
/// brings within [`ACTIVE_BOUND_TOL`] of a bound is put on it — but only if that moves it
/// no more than its own step: the defects' differentiation matrix amplifies any unplanned
/// move by its large entries, and a snap larger than a tiny trust-region step would make
/// the merit rise where the model predicts a decrease.
pub(super) fn step_to(w: &[f64], d: &[f64], lb: &[f64], ub: &[f64]) -> Vec<f64> {
    (0..w.len())
        .map(|i| {
            let v = (w[i] + d[i]).clamp(lb[i], ub[i]);
            let tol = (ACTIVE_BOUND_TOL * (1.0 + v.abs())).min(1e-3 * d[i].abs());
            if v - lb[i] <= tol {
                lb[i]
            } else if ub[i] - v <= tol {
                ub[i]
            } else {
                v
            }
        })
        .collect()
}

/// g + σ J_Eᵀ c_E.
pub(super) fn augmented_gradient(
    tr: &Transcription,
    g: &[f64],
    sigma: f64,
    c_eq: &[f64],
) -> Vec<f64> {
    let mut q = g.to_vec();
    if sigma > 0.0 {
        let sc: Vec<f64> = c_eq.iter().map(|c| sigma * c).collect();
        tr.jac_eq.mul_t_add(&sc, &mut q);
    }
    q
}

/// y += H d for H stored as its upper triangle.
pub(super) fn sym_upper_mul_add(h: &crate::sparse::PatternMatrix, d: &[f64], y: &mut [f64]) {
    for c in 0..h.cols {
        for k in h.csc.colptr[c]..h.csc.colptr[c + 1] {
            let r = h.csc.rowval[k];
            let v = h.csc.nzval[k];
            y[r] += v * d[c];
            if r != c {
                y[c] += v * d[r];
            }
        }
    }
}

/// ∞-norm.
pub(super) fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}
