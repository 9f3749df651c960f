//! What a regeneration tried: each solve of the ladder (warm solve, jump solve, least-miss
//! form, continuation steps, refinement re-solves) as a typed entry, in the order they ran.
//! `PlannerStatus.attempts` carries them on the bus and `regenerations.json` in a run folder.

use crate::sqp::{SolveStats, SolveStatus};
use serde::{Deserialize, Serialize};

/// The rung of the regeneration ladder a solve was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttemptStage {
    /// From the plan in force, shifted to the new state (7)-(9), with its share of the budget.
    Warm,
    /// The warm solve, nearly feasible at its share, given the rest of the budget.
    WarmContinued,
    /// The jump solve, after a factor jump or a failed warm solve: the plan in force
    /// stretched to the predicted horizon on a fresh mesh.
    Jump,
    /// Near t_f: the terminal conditions as exact penalties (the plan that misses least).
    LeastMiss,
    /// A continuation step on the shifted mesh, at its blend a.
    Continuation,
    /// A continuation step on a fresh uniform mesh.
    FreshMeshContinuation,
    /// The accepted plan re-solved on a refined mesh.
    Refinement,
}

/// One solve of a regeneration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    pub stage: AttemptStage,
    pub status: SolveStatus,
    /// The continuation's parameter a ∈ (0, 1]; 1 for the other stages.
    pub blend: f64,
    pub iterations: usize,
    /// QP interior-point iterations.
    pub ip_iterations: usize,
    /// Their work in reference iterations (what the budget counts, independent of the
    /// machine's load); the wire does not carry it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub work: Option<f64>,
    /// Max scaled constraint violation of the solve's last iterate (+∞ if none).
    pub max_violation: f64,
    /// m(t_f) of its last iterate [kg] (NaN if none).
    pub final_mass_kg: f64,
    /// Wall time [s].
    pub time_s: f64,
}

impl Attempt {
    pub(super) fn new(
        stage: AttemptStage,
        blend: f64,
        stats: &SolveStats,
        final_mass_kg: f64,
    ) -> Self {
        Attempt {
            stage,
            status: stats.status,
            blend,
            iterations: stats.iterations,
            ip_iterations: stats.ip_iterations,
            work: Some(stats.work),
            max_violation: stats.max_violation,
            final_mass_kg,
            time_s: stats.times.total_s,
        }
    }
}
