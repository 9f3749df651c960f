//! How a solve ended, and its figures.

use serde::{Deserialize, Serialize};

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Feasible and stationary to the tolerances.
    Converged,
    IterationLimit,
    /// The constraints could not be satisfied: the trust region collapsed at an infeasible
    /// point.
    Infeasible,
    /// A non-finite value, a QP the solver could not solve, or the trust region collapsing
    /// at a feasible but non-stationary point.
    Diverged,
    /// The budget ran out before the iterate met the tolerances (nor the acceptable ones).
    TimeBudget,
    /// The budget ran out at an iterate feasible to `feasibility_tol` and stationary to
    /// `acceptable_stationarity_tol`: a plan that meets every constraint, a little short
    /// of the optimum (Ipopt's "solved to acceptable level").
    Acceptable,
}

impl SolveStatus {
    /// Whether the solve's iterate is a plan: converged, or acceptable at its deadline.
    pub fn is_plan(self) -> bool {
        matches!(self, SolveStatus::Converged | SolveStatus::Acceptable)
    }
}

/// Wall time per phase [s].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    pub evaluate_s: f64,
    pub derivatives_s: f64,
    pub qp_s: f64,
    pub total_s: f64,
}

/// Figures of a solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    pub status: SolveStatus,
    pub iterations: usize,
    pub qp_solves: usize,
    /// Clarabel interior-point iterations of all QPs (a measure of the work that does not
    /// depend on the machine's load).
    #[serde(default)]
    pub ip_iterations: usize,
    /// The same iterations weighted by their QP's size, in reference iterations
    /// ([`crate::qp::work_weight`]): what the work budgets count.
    #[serde(default)]
    pub work: f64,
    pub second_order_corrections: usize,
    pub rejected_steps: usize,
    /// Iterations whose augmented Hessian was not positive definite for any σ (blocks clipped).
    pub hessian_fallbacks: usize,
    /// Max |scaled constraint violation| at the returned point.
    pub max_violation: f64,
    /// Projected Lagrangian gradient (∞-norm) at the returned point.
    pub stationarity: f64,
    pub objective: f64,
    pub penalty: f64,
    pub trust_radius: f64,
    pub times: PhaseTimes,
    pub message: String,
}

impl SolveStats {
    /// Figures of a solve that did not run (or was skipped), with its reason.
    pub fn not_run(status: SolveStatus, message: impl Into<String>) -> Self {
        SolveStats {
            status,
            iterations: 0,
            qp_solves: 0,
            ip_iterations: 0,
            work: 0.0,
            second_order_corrections: 0,
            rejected_steps: 0,
            hessian_fallbacks: 0,
            max_violation: f64::INFINITY,
            stationarity: f64::INFINITY,
            objective: f64::NAN,
            penalty: 0.0,
            trust_radius: 0.0,
            times: PhaseTimes::default(),
            message: message.into(),
        }
    }
}
