//! The receding-horizon planner of section III.A (Fig. 2): keeps the newest solution,
//! regenerates P_k(x_k, t_k) warm-started by the recursive initialisation (7)-(9) — the
//! previous mesh shifted to t_k and the previous solution interpolated onto it, the current
//! state as its first node — and keeps the previous reference when a solve fails or runs
//! out of its time budget (the paper's rule).
//!
//! Terminal-phase rule: close to t_f the horizon collapses and the problem loses its
//! freedom, so no regeneration is attempted once t_f − t_k < `min_remaining_s`; the last
//! reference then flies the vehicle to the end.

use crate::guess::ColdGuess;
use crate::mesh::{Mesh, MeshError};
use crate::problem::{InitialState, Ocp, PlanningMargins, ProblemError};
use crate::solution::Trajectory;
use crate::sqp::{solve, SolveStats, SolveStatus, SqpSettings};
use crate::transcription::{Transcription, TIME_UNIT};
use ascent_model::{ScaleFactors, Vehicle};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerSettings {
    /// Mesh of the off-board solve: intervals × LGR points per interval.
    pub mesh_intervals: usize,
    pub mesh_degree: usize,
    pub margins: PlanningMargins,
    /// Settings of the off-board (cold) solve.
    pub cold: SqpSettings,
    /// Settings of the onboard regenerations (set a time budget here).
    pub warm: SqpSettings,
    pub guess: ColdGuess,
    /// No regeneration once t_f − t_k is below this [s].
    pub min_remaining_s: f64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        PlannerSettings {
            mesh_intervals: 16,
            mesh_degree: 6,
            margins: PlanningMargins::default(),
            cold: SqpSettings::default(),
            // Measured with `ascent bench plan`: from a warm start the inertia shift lowers
            // the share of converged regenerations, from a cold guess it raises it; the
            // rate proximal term (needed from cold guesses) costs a warm start QPs. A warm
            // start's multipliers (max ≈ 0.5) belong to the previous problem: with ρ = 1 the
            // first steps of perturbed regenerations trade violation for mass; ρ = 4 saves
            // about one QP per regeneration (in-flight median 4 → 3 QPs).
            warm: SqpSettings {
                max_iterations: 60,
                time_budget_s: Some(2.0),
                inertia_shift: false,
                rate_proximal: 0.0,
                penalty: 4.0,
                ..SqpSettings::default()
            },
            guess: ColdGuess::default(),
            min_remaining_s: 10.0,
        }
    }
}

/// One solved plan.
#[derive(Debug, Clone)]
pub struct Plan {
    pub transcription: Transcription,
    pub w: Vec<f64>,
    /// Multipliers of the equality (defect, terminal) and inequality rows.
    pub lambda: Vec<f64>,
    pub mu: Vec<f64>,
    pub trajectory: Trajectory,
    pub factors: ScaleFactors,
    pub stats: SolveStats,
}

impl Plan {
    /// The plan of a converged solve; any other outcome is the error.
    fn from_solve(
        transcription: Transcription,
        r: crate::sqp::SqpResult,
        factors: ScaleFactors,
    ) -> Result<Self, PlanError> {
        if r.stats.status != SolveStatus::Converged {
            return Err(PlanError::not_converged(r.stats));
        }
        let trajectory = Trajectory::from_vector(&transcription, &r.w);
        Ok(Plan {
            transcription,
            w: r.w,
            lambda: r.lambda,
            mu: r.mu,
            trajectory,
            factors,
            stats: r.stats,
        })
    }

    pub fn t0_s(&self) -> f64 {
        self.transcription.ocp.initial.t0_s
    }
    pub fn tf_s(&self) -> f64 {
        self.trajectory.final_time_s()
    }
    pub fn mesh(&self) -> &Mesh {
        &self.transcription.mesh
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("problem: {0}")]
    Problem(#[from] ProblemError),
    #[error("mesh: {0}")]
    Mesh(#[from] MeshError),
    #[error("the solve ended {status:?}: {message}")]
    NotConverged {
        status: SolveStatus,
        message: String,
        stats: Box<SolveStats>,
    },
    #[error("no previous plan to regenerate from")]
    NoPlan,
}

impl PlanError {
    fn not_converged(stats: SolveStats) -> Self {
        PlanError::NotConverged {
            status: stats.status,
            message: stats.message.clone(),
            stats: Box::new(stats),
        }
    }
}

/// What a regeneration request led to.
#[derive(Debug, Clone, PartialEq)]
pub enum Regeneration {
    /// A new plan replaced the previous one.
    Updated(SolveStats),
    /// The solve failed or overran; the previous plan stands.
    Kept(PlanError),
    /// Not attempted (terminal phase).
    Skipped(String),
}

pub struct RecedingPlanner {
    vehicle: Arc<Vehicle>,
    pub settings: PlannerSettings,
    current: Option<Plan>,
}

impl RecedingPlanner {
    pub fn new(vehicle: Arc<Vehicle>, settings: PlannerSettings) -> Self {
        RecedingPlanner {
            vehicle,
            settings,
            current: None,
        }
    }

    pub fn current(&self) -> Option<&Plan> {
        self.current.as_ref()
    }

    /// The off-board solve from the mission's initial state (Table 1).
    pub fn cold_start(&mut self, factors: ScaleFactors) -> Result<&Plan, PlanError> {
        let ocp = Ocp::from_mission(self.vehicle.clone(), factors, &self.settings.margins)?;
        let mesh = Mesh::uniform(self.settings.mesh_intervals, self.settings.mesh_degree)?;
        let mut tr = Transcription::new(ocp, mesh);
        let w0 = self.settings.guess.vector(&tr);
        let r = solve(&mut tr, &w0, None, &self.settings.cold);
        self.current = Some(Plan::from_solve(tr, r, factors)?);
        Ok(self.current.as_ref().expect("just set"))
    }

    /// Regenerate from `state` (its t0 is t_k) with the current scale factors.
    pub fn regenerate(&mut self, state: InitialState, factors: ScaleFactors) -> Regeneration {
        let Some(prev) = self.current.as_ref() else {
            return Regeneration::Kept(PlanError::NoPlan);
        };
        let t_prevf = prev.tf_s();
        if t_prevf - state.t0_s < self.settings.min_remaining_s {
            return Regeneration::Skipped(format!(
                "terminal phase: t_f - t = {:.1} s < {:.1} s",
                t_prevf - state.t0_s,
                self.settings.min_remaining_s
            ));
        }
        match self.warm_solve(state, factors) {
            Ok(plan) => {
                let stats = plan.stats.clone();
                self.current = Some(plan);
                Regeneration::Updated(stats)
            }
            Err(e) => Regeneration::Kept(e),
        }
    }

    /// Solve P_k warm from the current plan without replacing it.
    pub fn warm_solve(
        &self,
        state: InitialState,
        factors: ScaleFactors,
    ) -> Result<Plan, PlanError> {
        let prev = self.current.as_ref().ok_or(PlanError::NoPlan)?;
        let shifted = prev.mesh().shift(prev.t0_s(), prev.tf_s(), state.t0_s)?;
        let mut ocp = prev.transcription.ocp.clone();
        // The command in force may lie outside the plan's margins (the tracker may use the
        // full Table 2 throttle): the plan starts from it clamped into its own limits.
        let l = ocp.limits;
        let state = InitialState {
            throttle: state.throttle.map(|p| p.clamp(l.throttle_min, l.throttle_max)),
            alpha_rad: state.alpha_rad.map(|a| a.clamp(l.alpha_min_rad, l.alpha_max_rad)),
            ..state
        };
        ocp.initial = state;
        ocp.factors = factors;
        ocp.validate()?;
        let mut tr = Transcription::new(ocp, shifted.mesh.clone());
        let w0 = warm_vector(prev, &shifted, &tr);
        let (lambda0, mu0) = warm_multipliers(prev, &shifted, &tr);
        let r = solve(&mut tr, &w0, Some((&lambda0, &mu0)), &self.settings.warm);
        Plan::from_solve(tr, r, factors)
    }
}

/// The recursive initialisation: the previous solution's node values interpolated onto
/// the shifted mesh (its polynomials evaluated at the new nodes' old positions), the
/// horizon t_f,k−1 − t_k, and the current state at the first node.
pub fn warm_vector(
    prev: &Plan,
    shifted: &crate::mesh::ShiftedMesh,
    tr: &Transcription,
) -> Vec<f64> {
    let old = &prev.transcription;
    let old_mesh = &old.mesh;
    let mut w = vec![0.0; tr.n_var];
    for r in 0..7 {
        let vals: Vec<f64> = (0..old.n_nodes).map(|j| prev.w[old.x(j, r)]).collect();
        let new = shifted.resample(old_mesh, &vals);
        for (j, v) in new.iter().enumerate() {
            w[tr.x(j, r)] = *v;
        }
    }
    for c in 0..2 {
        let mut vals: Vec<f64> = (0..old.n_coll).map(|i| prev.w[old.u(i, c)]).collect();
        vals.push(*vals.last().unwrap_or(&0.0));
        let new = shifted.resample(old_mesh, &vals);
        for i in 0..tr.n_coll {
            w[tr.u(i, c)] = new[i];
        }
    }
    let u = tr.state_units();
    let s = &tr.ocp.initial;
    let first = [
        Some(s.h_m / u[0]),
        Some(s.s_m / u[1]),
        Some(s.v_mps / u[2]),
        Some(s.theta_rad),
        Some(s.m_kg / u[4]),
        s.throttle,
        s.alpha_rad,
    ];
    for (r, v) in first.iter().enumerate() {
        if let Some(v) = v {
            w[tr.x(0, r)] = *v;
        }
    }
    w[tr.t()] = (shifted.t_final - shifted.t_start) / TIME_UNIT;
    w
}

/// Multipliers for the warm start. An interval the shift keeps whole has the same absolute
/// length, degree and defect functions (Δs_k T̃ is unchanged), so its defect multipliers
/// carry over; the partial first interval starts from zero; the terminal rows carry over.
pub fn warm_multipliers(
    prev: &Plan,
    shifted: &crate::mesh::ShiftedMesh,
    tr: &Transcription,
) -> (Vec<f64>, Vec<f64>) {
    let old = &prev.transcription;
    let mut lambda = vec![0.0; tr.n_eq];
    let mut mu = vec![0.0; tr.n_ineq];
    if prev.lambda.len() != old.n_eq {
        return (lambda, mu);
    }
    let first_whole = if shifted.merged_sliver { 0 } else { 1 };
    for k in first_whole..tr.mesh.interval_count() {
        let src = shifted.source_intervals[k];
        let n = tr.mesh.degrees()[k];
        if old.mesh.degrees()[src] != n {
            continue;
        }
        let (o_new, o_old) = (tr.mesh.offset(k), old.mesh.offset(src));
        for j in 0..n {
            for r in 0..7 {
                lambda[7 * (o_new + j) + r] = prev.lambda[7 * (o_old + j) + r];
            }
            if prev.mu.len() == old.n_ineq {
                mu[o_new + j] = prev.mu[o_old + j];
            }
        }
    }
    for r in 0..3 {
        lambda[7 * tr.n_coll + r] = prev.lambda[7 * old.n_coll + r];
    }
    (lambda, mu)
}
