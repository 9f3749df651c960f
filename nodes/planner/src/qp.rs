//! The convex QP subproblem of the SQP, in Clarabel's form (min ½xᵀPx + qᵀx,
//! Ax + s = b, s ∈ K), with L1 elastic slacks so that it is always feasible:
//!
//! ```text
//!   x = [d, p, n, t]        (step; slacks of the equalities ±; slacks of the inequalities)
//!   min ½ dᵀHd + gᵀd + ρ Σ(p + n + t)
//!   s.t. c_E + J_E d = p − n          (zero cone)
//!        d_i = 0 for fixed variables   (zero cone)
//!        c_I + J_I d ≤ t               (nonnegative cone)
//!        lo ≤ d ≤ hi                   (bounds ∩ trust region, nonnegative cone)
//!        p, n, t ≥ 0
//! ```
//!
//! The sparsity pattern is fixed for a transcription, so after the first QP every later one
//! is an in-place data update of the same Clarabel solver (presolve off); a second-order
//! correction or a rejected step changes only b.

use crate::ceiling::Ceiling;
use crate::sparse::PatternMatrix;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSettingsBuilderError, DefaultSolver, IPSolver, SolverError,
    SolverStatus, SupportedConeT,
};

/// Why a QP gave no solution. The causes are in the messages, not `source`s, so chained
/// reports print them once.
#[derive(Debug, thiserror::Error)]
pub enum QpError {
    #[error("QP settings: {0}")]
    Settings(DefaultSettingsBuilderError),
    #[error("QP setup: {0}")]
    Setup(SolverError),
    /// Clarabel ran and ended with this status (neither solved nor almost solved).
    #[error("QP not solved: {0:?}")]
    NotSolved(SolverStatus),
}

/// Settings of the QP solver (Clarabel) that the SQP uses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QpSettings {
    /// Iterative refinement of each KKT solve: stop below this relative / absolute
    /// residual, after at most this many steps. Clarabel's defaults (1e-13, 1e-12, 10)
    /// refine far past what a step of an SQP stopping at 1e-6 needs: measured with
    /// `ascent bench plan` (50 in-flight cases), 1e-9 / 1e-10 / 2 keeps the same QP
    /// iterations (median 48 per regeneration) and cuts the wall time by about a quarter
    /// (the refinement's solves and KKT products were 40 % of the profile).
    pub refinement_reltol: f64,
    pub refinement_abstol: f64,
    pub refinement_max_iter: u32,
    /// Most interior-point iterations of one QP.
    pub max_iter: u32,
    /// Inexact steps far from the solution (an inexact Newton method with quadratic
    /// forcing): each QP's gap and residuals are solved to this coefficient times the
    /// square of the iterate's optimality error (the larger of its scaled violation and
    /// relative stationarity), between Clarabel's 1e-8 and 1e-4; 0: always 1e-8.
    pub inexact: f64,
}

impl Default for QpSettings {
    fn default() -> Self {
        QpSettings {
            refinement_reltol: 1e-9,
            refinement_abstol: 1e-10,
            refinement_max_iter: 2,
            max_iter: 100,
            inexact: 0.0,
        }
    }
}

pub struct QpWorkspace {
    /// With L1 slacks (always feasible) or without (smaller; may be infeasible).
    elastic: bool,
    n: usize,
    m_eq: usize,
    m_in: usize,
    fixed: Vec<usize>,
    nx: usize,
    a: PatternMatrix,
    p: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    settings: QpSettings,
    solver: Option<DefaultSolver<f64>>,
    /// Clarabel interior-point iterations of the last solve.
    pub last_ip_iterations: u32,
    /// The cost of one of its interior-point iterations in reference iterations
    /// ([`work_weight`]).
    work_weight: f64,
}

/// The KKT dimension of the reference QP iteration, the unit of the planner's work: the
/// plain (non-elastic) QP of the 16 × 6 planner mesh (97 nodes) has 4 206 rows and columns.
pub const REFERENCE_KKT_DIMENSION: f64 = 4206.0;

/// The cost of one interior-point iteration of a QP with `core` KKT rows and columns of the
/// step, its Jacobians and its box, and `slack` more of the elastic slacks and their bounds,
/// in reference iterations. Fitted to 639 QPs of the Table 3 and (+,−,+) flights and the
/// Table 3 factor jump on five meshes (AMD EPYC, 2 cores): per iteration 0.45 µs per core
/// row and 0.23 µs per slack row, within 12 % (mean absolute error); the slack rows are
/// diagonal and add no fill to the factorisation, so they cost about half.
pub fn work_weight(core: usize, slack: usize) -> f64 {
    (core as f64 + 0.5 * slack as f64) / REFERENCE_KKT_DIMENSION
}

/// What a QP solve returns.
#[derive(Debug, Clone)]
pub struct QpSolution {
    pub d: Vec<f64>,
    /// Multipliers of the equality rows (λ) and of the inequality rows (μ ≥ 0).
    pub lambda: Vec<f64>,
    pub mu: Vec<f64>,
    /// Multipliers of the step box rows d ≥ lo and d ≤ hi (≥ 0).
    pub nu_lo: Vec<f64>,
    pub nu_hi: Vec<f64>,
    pub status: SolverStatus,
    /// Clarabel's objective ½xᵀPx + qᵀx and its primal/dual residuals.
    pub objective: f64,
    pub residuals: (f64, f64),
}

impl QpWorkspace {
    pub fn new(
        n: usize,
        jac_eq: &PatternMatrix,
        jac_in: &PatternMatrix,
        hess: &PatternMatrix,
        fixed: Vec<usize>,
        elastic: bool,
        settings: QpSettings,
    ) -> Self {
        let m_eq = jac_eq.rows;
        let m_in = jac_in.rows;
        let nf = fixed.len();
        let n_slack = if elastic { 2 * m_eq + m_in } else { 0 };
        let nx = n + n_slack;
        let (col_p, col_n, col_t) = (n, n + m_eq, n + 2 * m_eq);
        let mut entries = Vec::new();
        push_pattern(&mut entries, jac_eq, 0);
        if elastic {
            for i in 0..m_eq {
                entries.push((i, col_p + i));
                entries.push((i, col_n + i));
            }
        }
        for (k, &i) in fixed.iter().enumerate() {
            entries.push((m_eq + k, i));
        }
        let r_in = m_eq + nf;
        push_pattern(&mut entries, jac_in, r_in);
        if elastic {
            for i in 0..m_in {
                entries.push((r_in + i, col_t + i));
            }
        }
        let r_lo = r_in + m_in;
        let r_hi = r_lo + n;
        let r_sl = r_hi + n;
        for i in 0..n {
            entries.push((r_lo + i, i));
            entries.push((r_hi + i, i));
        }
        for k in 0..n_slack {
            entries.push((r_sl + k, n + k));
        }
        let rows = r_sl + n_slack;
        let a = PatternMatrix::new(rows, nx, &entries, false);
        let core = n + r_sl;
        // P: the Hessian's pattern, padded with empty columns for the slacks.
        let mut colptr = hess.csc.colptr.clone();
        let last = *colptr.last().unwrap_or(&0);
        colptr.resize(nx + 1, last);
        let p = CscMatrix::new(
            nx,
            nx,
            colptr,
            hess.csc.rowval.clone(),
            hess.csc.nzval.clone(),
        );
        let cones = vec![
            SupportedConeT::ZeroConeT(m_eq + nf),
            SupportedConeT::NonnegativeConeT(rows - m_eq - nf),
        ];
        QpWorkspace {
            elastic,
            n,
            m_eq,
            m_in,
            fixed,
            nx,
            a,
            p,
            q: vec![0.0; nx],
            b: vec![0.0; rows],
            cones,
            settings,
            solver: None,
            last_ip_iterations: 0,
            work_weight: work_weight(core, 2 * n_slack),
        }
    }

    /// The work of the last solve in reference iterations ([`work_weight`]).
    pub fn last_work(&self) -> f64 {
        f64::from(self.last_ip_iterations) * self.work_weight
    }

    /// Load the matrices: H (upper triangle), J_E, J_I, and the objective gradient g with
    /// penalty ρ.
    pub fn set_matrices(
        &mut self,
        hess: &PatternMatrix,
        jac_eq: &PatternMatrix,
        jac_in: &PatternMatrix,
        g: &[f64],
        rho: f64,
    ) {
        self.p.nzval.copy_from_slice(&hess.csc.nzval);
        let mut vals = Vec::with_capacity(self.a.contributions());
        vals.extend_from_slice(&jac_eq.csc.nzval);
        if self.elastic {
            for _ in 0..self.m_eq {
                vals.push(-1.0);
                vals.push(1.0);
            }
        }
        vals.extend(std::iter::repeat_n(1.0, self.fixed.len()));
        vals.extend_from_slice(&jac_in.csc.nzval);
        if self.elastic {
            vals.extend(std::iter::repeat_n(-1.0, self.m_in));
        }
        for _ in 0..self.n {
            vals.push(-1.0);
            vals.push(1.0);
        }
        if self.elastic {
            vals.extend(std::iter::repeat_n(-1.0, 2 * self.m_eq + self.m_in));
        }
        self.a.assemble(&vals);
        self.q[..self.n].copy_from_slice(g);
        self.q[self.n..].iter_mut().for_each(|v| *v = rho);
        if let Some(s) = self.solver.as_mut() {
            let ok = s.update_P(&self.p.nzval).is_ok()
                && s.update_A(&self.a.csc.nzval).is_ok()
                && s.update_q(&self.q).is_ok();
            if !ok {
                self.solver = None;
            }
        }
    }

    /// Replace the objective's linear term only: gradient g, penalty ρ on the slacks.
    pub fn set_gradient(&mut self, g: &[f64], rho: f64) {
        self.q[..self.n].copy_from_slice(g);
        self.q[self.n..].iter_mut().for_each(|v| *v = rho);
        if let Some(s) = self.solver.as_mut() {
            if s.update_q(&self.q).is_err() {
                self.solver = None;
            }
        }
    }

    /// Load the right-hand side: constraint values (or their second-order-corrected
    /// replacements) and the step box lo ≤ d ≤ hi.
    pub fn set_rhs(&mut self, c_eq: &[f64], c_in: &[f64], lo: &[f64], hi: &[f64]) {
        let mut k = 0;
        for &c in c_eq {
            self.b[k] = -c;
            k += 1;
        }
        for _ in &self.fixed {
            self.b[k] = 0.0;
            k += 1;
        }
        for &c in c_in {
            self.b[k] = -c;
            k += 1;
        }
        for &l in lo {
            self.b[k] = -l;
            k += 1;
        }
        for &h in hi {
            self.b[k] = h;
            k += 1;
        }
        self.b[k..].iter_mut().for_each(|v| *v = 0.0);
        if let Some(s) = self.solver.as_mut() {
            if s.update_b(&self.b).is_err() {
                self.solver = None;
            }
        }
    }

    /// Solve the loaded QP to the tolerance `tol` on its gap and residuals (building the
    /// Clarabel solver on first use), stopped between interior-point iterations once their
    /// work reaches `ceiling` (`QpError::NotSolved(CallbackTerminated)`).
    pub fn solve(&mut self, tol: f64, ceiling: Option<&Ceiling>) -> Result<QpSolution, QpError> {
        if let Some(s) = self.solver.as_mut() {
            if s.settings().tol_feas != tol {
                let mut settings = s.settings().clone();
                set_tolerance(&mut settings, tol);
                if s.update_settings(settings).is_err() {
                    self.solver = None;
                }
            }
        }
        if self.solver.is_none() {
            let mut settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .presolve_enable(false)
                .max_iter(self.settings.max_iter)
                .iterative_refinement_reltol(self.settings.refinement_reltol)
                .iterative_refinement_abstol(self.settings.refinement_abstol)
                .iterative_refinement_max_iter(self.settings.refinement_max_iter)
                .build()
                .map_err(QpError::Settings)?;
            set_tolerance(&mut settings, tol);
            let s = DefaultSolver::new(
                &self.p,
                &self.q,
                &self.a.csc,
                &self.b,
                &self.cones,
                settings,
            )
            .map_err(QpError::Setup)?;
            self.solver = Some(s);
        }
        let s = self.solver.as_mut().expect("built above");
        match ceiling {
            Some(c) => {
                let (c, weight) = (c.clone(), self.work_weight);
                s.set_termination_callback(move |info| {
                    c.reached(f64::from(info.iterations) * weight)
                });
            }
            None => s.unset_termination_callback(),
        }
        s.solve();
        let sol = &s.solution;
        self.last_ip_iterations = sol.iterations;
        let status = sol.status;
        if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return Err(QpError::NotSolved(status));
        }
        let r_in = self.m_eq + self.fixed.len();
        let r_lo = r_in + self.m_in;
        let r_hi = r_lo + self.n;
        Ok(QpSolution {
            d: sol.x[..self.n].to_vec(),
            lambda: sol.z[..self.m_eq].to_vec(),
            mu: sol.z[r_in..r_in + self.m_in].to_vec(),
            nu_lo: sol.z[r_lo..r_lo + self.n].to_vec(),
            nu_hi: sol.z[r_hi..r_hi + self.n].to_vec(),
            status,
            objective: sol.obj_val,
            residuals: (sol.r_prim, sol.r_dual),
        })
    }

    pub fn size(&self) -> (usize, usize) {
        (self.nx, self.b.len())
    }
}

/// The QPs' tolerance when they are solved exactly: Clarabel's default.
pub const EXACT_TOLERANCE: f64 = 1e-8;

/// Clarabel's stopping tolerances on the duality gap and the residuals, all at `tol`.
fn set_tolerance(s: &mut clarabel::solver::DefaultSettings<f64>, tol: f64) {
    s.tol_gap_abs = tol;
    s.tol_gap_rel = tol;
    s.tol_feas = tol;
}

/// The tolerance of the QPs at an iterate whose optimality error is `error`: k·error²
/// within [1e-8, 1e-4] (see [`QpSettings::inexact`]).
pub fn qp_tolerance(settings: &QpSettings, error: f64) -> f64 {
    const LOOSEST: f64 = 1e-4;
    if settings.inexact > 0.0 && error.is_finite() {
        (settings.inexact * error * error).clamp(EXACT_TOLERANCE, LOOSEST)
    } else {
        EXACT_TOLERANCE
    }
}

fn push_pattern(out: &mut Vec<(usize, usize)>, m: &PatternMatrix, row_offset: usize) {
    for c in 0..m.cols {
        for k in m.csc.colptr[c]..m.csc.colptr[c + 1] {
            out.push((row_offset + m.csc.rowval[k], c));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_inexact_qp_is_solved_to_the_square_of_the_error_within_its_bounds() {
        let exact = QpSettings::default();
        assert_eq!(qp_tolerance(&exact, 0.5), EXACT_TOLERANCE);
        let inexact = QpSettings {
            inexact: 0.1,
            ..exact
        };
        assert!((qp_tolerance(&inexact, 1e-2) - 1e-5).abs() < 1e-18);
        assert_eq!(qp_tolerance(&inexact, 1.0), 1e-4, "at most 1e-4");
        assert_eq!(
            qp_tolerance(&inexact, 1e-5),
            EXACT_TOLERANCE,
            "never tighter"
        );
        assert_eq!(qp_tolerance(&inexact, f64::NAN), EXACT_TOLERANCE);
    }

    #[test]
    fn a_qp_not_solved_carries_the_clarabel_status() {
        let e = QpError::NotSolved(SolverStatus::MaxIterations);
        assert!(matches!(e, QpError::NotSolved(SolverStatus::MaxIterations)));
        assert_eq!(e.to_string(), "QP not solved: MaxIterations");
    }
}
