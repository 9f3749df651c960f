//! Plans to and from the bus contract (`ascent-msgs`).

use crate::horizon::{Attempt, AttemptStage, Plan};
use crate::sqp::{SolveStats, SolveStatus};
use ascent_msgs::{Header, PlanOutcome, PlannerStatus, Reference, SolveAttempt, SolveStage};

pub const SENDER: &str = "planner";

pub fn outcome(status: SolveStatus) -> PlanOutcome {
    match status {
        SolveStatus::Converged => PlanOutcome::Converged,
        SolveStatus::Acceptable => PlanOutcome::Acceptable,
        SolveStatus::IterationLimit => PlanOutcome::IterationLimit,
        SolveStatus::Infeasible => PlanOutcome::Infeasible,
        SolveStatus::Diverged => PlanOutcome::Diverged,
        SolveStatus::TimeBudget => PlanOutcome::TimeBudget,
    }
}

/// The Reference message of a plan: its collocation data, valid from `valid_from_s` to
/// its final time.
pub fn reference_msg(plan: &Plan, id: u64, planned_from_s: f64, valid_from_s: f64) -> Reference {
    let t = &plan.trajectory;
    let mesh = plan.mesh();
    Reference {
        header: Header::new(SENDER, planned_from_s),
        id,
        planned_from_s,
        valid_from_s: valid_from_s.max(t.t_s[0]),
        valid_until_s: plan.tf_s(),
        k_thrust: plan.factors.thrust,
        k_drag: plan.factors.drag,
        k_lift: plan.factors.lift,
        mesh_fractions: mesh.fractions().to_vec(),
        mesh_degrees: mesh.degrees().iter().map(|&n| n as u32).collect(),
        t_s: t.t_s.clone(),
        altitude_m: t.h_m.clone(),
        range_m: t.s_m.clone(),
        velocity_mps: t.v_mps.clone(),
        path_angle_rad: t.theta_rad.clone(),
        mass_kg: t.m_kg.clone(),
        throttle: t.throttle.clone(),
        alpha_rad: t.alpha_rad.clone(),
        throttle_rate_per_s: t.throttle_rate_per_s.clone(),
        alpha_rate_rad_s: t.alpha_rate_rad_s.clone(),
    }
}

fn stage(s: AttemptStage) -> SolveStage {
    match s {
        AttemptStage::Warm => SolveStage::Warm,
        AttemptStage::WarmContinued => SolveStage::WarmContinued,
        AttemptStage::Jump => SolveStage::Jump,
        AttemptStage::LeastMiss => SolveStage::LeastMiss,
        AttemptStage::Continuation => SolveStage::Continuation,
        AttemptStage::FreshMeshContinuation => SolveStage::FreshMeshContinuation,
        AttemptStage::Refinement => SolveStage::Refinement,
    }
}

/// An attempt on the wire (non-finite figures as WIRE.md allows them: +∞ defect, 0 mass).
pub fn attempt_msg(a: &Attempt) -> SolveAttempt {
    SolveAttempt {
        stage: stage(a.stage),
        outcome: outcome(a.status),
        blend: if a.blend > 0.0 && a.blend <= 1.0 {
            a.blend
        } else {
            1.0
        },
        iterations: a.iterations as u32,
        qp_iterations: a.ip_iterations as u32,
        max_defect: if a.max_violation >= 0.0 {
            a.max_violation
        } else {
            f64::INFINITY
        },
        final_mass_kg: if a.final_mass_kg.is_finite() {
            a.final_mass_kg
        } else {
            0.0
        },
        solve_time_ms: (a.time_s * 1e3).max(0.0),
    }
}

/// An attempt from the wire (the inverse of [`attempt_msg`]; a wire defect of +∞ stays
/// +∞, a mass of 0 is none).
pub fn attempt_of_msg(a: &SolveAttempt) -> Attempt {
    Attempt {
        stage: match a.stage {
            SolveStage::Warm => AttemptStage::Warm,
            SolveStage::WarmContinued => AttemptStage::WarmContinued,
            SolveStage::Jump => AttemptStage::Jump,
            SolveStage::LeastMiss => AttemptStage::LeastMiss,
            SolveStage::Continuation => AttemptStage::Continuation,
            SolveStage::FreshMeshContinuation => AttemptStage::FreshMeshContinuation,
            SolveStage::Refinement => AttemptStage::Refinement,
        },
        status: match a.outcome {
            PlanOutcome::Converged => SolveStatus::Converged,
            PlanOutcome::Acceptable => SolveStatus::Acceptable,
            PlanOutcome::IterationLimit => SolveStatus::IterationLimit,
            PlanOutcome::Infeasible => SolveStatus::Infeasible,
            PlanOutcome::TimeBudget => SolveStatus::TimeBudget,
            // Validation refuses Skipped and Refused for an attempt.
            PlanOutcome::Diverged | PlanOutcome::Skipped | PlanOutcome::Refused => {
                SolveStatus::Diverged
            }
        },
        blend: a.blend,
        iterations: a.iterations as usize,
        ip_iterations: a.qp_iterations as usize,
        work: None,
        max_violation: a.max_defect,
        final_mass_kg: if a.final_mass_kg > 0.0 {
            a.final_mass_kg
        } else {
            f64::NAN
        },
        time_s: a.solve_time_ms * 1e-3,
    }
}

pub fn status_msg(
    request_id: u64,
    planned_from_s: f64,
    stats: &SolveStats,
    (final_mass_kg, final_time_s): (f64, f64),
    attempts: &[Attempt],
) -> PlannerStatus {
    PlannerStatus {
        header: Header::new(SENDER, planned_from_s),
        request_id,
        planned_from_s,
        outcome: outcome(stats.status),
        iterations: stats.iterations as u32,
        qp_solves: stats.qp_solves as u32,
        solve_time_ms: stats.times.total_s * 1e3,
        max_defect: if stats.max_violation.is_finite() {
            stats.max_violation
        } else {
            f64::INFINITY
        },
        final_mass_kg: if final_mass_kg.is_finite() {
            final_mass_kg
        } else {
            0.0
        },
        final_time_s: if final_time_s.is_finite() {
            final_time_s
        } else {
            0.0
        },
        attempts: attempts.iter().map(attempt_msg).collect(),
        message: stats.message.clone(),
    }
}
