//! Plans to and from the bus contract (`ascent-msgs`).

use crate::horizon::Plan;
use crate::sqp::{SolveStats, SolveStatus};
use ascent_msgs::{Header, PlanOutcome, PlannerStatus, Reference};

pub const SENDER: &str = "planner";

pub fn outcome(status: SolveStatus) -> PlanOutcome {
    match status {
        // An acceptable plan is published like a converged one (its message says so).
        SolveStatus::Converged | SolveStatus::Acceptable => PlanOutcome::Converged,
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

pub fn status_msg(
    request_id: u64,
    planned_from_s: f64,
    stats: &SolveStats,
    final_mass_kg: f64,
    final_time_s: f64,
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
        message: stats.message.clone(),
    }
}
