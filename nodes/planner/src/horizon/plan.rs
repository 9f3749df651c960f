//! A solved plan, and what a regeneration request leads to: the new plan, the error that
//! kept the plan in force, or the reason it was not attempted.

use crate::mesh::{Mesh, MeshError};
use crate::problem::InitialState;
use crate::problem::ProblemError;
use crate::solution::Trajectory;
use crate::sqp::{SolveStats, SolveStatus};
use crate::transcription::Transcription;
use ascent_model::ScaleFactors;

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
    pub(super) fn from_solve(
        transcription: Transcription,
        r: crate::sqp::SqpResult,
        factors: ScaleFactors,
    ) -> Result<Self, PlanError> {
        if !r.stats.status.is_plan() {
            return Err(PlanError::not_converged(r.stats));
        }
        Ok(Plan::iterate(transcription, r, factors))
    }

    /// Any solve's iterate as a plan: a converged one, or work carried into the next
    /// regeneration (never flown).
    pub(super) fn iterate(
        transcription: Transcription,
        r: crate::sqp::SqpResult,
        factors: ScaleFactors,
    ) -> Self {
        Plan {
            trajectory: Trajectory::from_vector(&transcription, &r.w),
            transcription,
            w: r.w,
            lambda: r.lambda,
            mu: r.mu,
            factors,
            stats: r.stats,
        }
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

    /// One of the trajectory's node values (`values`, e.g. `&self.trajectory.h_m`) at time
    /// `t`, interpolated on the mesh (clamped to [t0, t_f]).
    pub fn value_at(&self, values: &[f64], t: f64) -> f64 {
        let s = ((t - self.t0_s()) / (self.tf_s() - self.t0_s())).clamp(0.0, 1.0);
        self.mesh().interpolate(values, s)
    }

    /// The plan's state and command at time `t` ([`Plan::value_at`]): where a vehicle on it
    /// would be, as a regeneration's start.
    pub fn state_at(&self, t: f64) -> InitialState {
        let x = &self.trajectory;
        let at = |v: &[f64]| self.value_at(v, t);
        InitialState {
            t0_s: t,
            h_m: at(&x.h_m),
            s_m: at(&x.s_m),
            v_mps: at(&x.v_mps),
            theta_rad: at(&x.theta_rad),
            m_kg: at(&x.m_kg),
            throttle: Some(at(&x.throttle)),
            alpha_rad: Some(at(&x.alpha_rad)),
        }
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
    pub(super) fn not_converged(stats: SolveStats) -> Self {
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
    /// Not attempted, for this reason.
    Skipped(Skip),
}

/// Why a regeneration was not attempted.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Skip {
    /// Too close to t_f (`min_remaining_s`): the last reference flies the vehicle to the end.
    #[error("terminal phase: t_f - t = {remaining_s:.1} s < {min_remaining_s:.1} s")]
    TerminalPhase {
        remaining_s: f64,
        min_remaining_s: f64,
    },
}
