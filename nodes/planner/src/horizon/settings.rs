//! The planner's settings: the meshes and solves, the terminal phase, the branch check and
//! the continuation fallback, with the values a regeneration uses by default.

use super::Budget;
use crate::guess::ColdGuess;
use crate::mesh::FirstInterval;
use crate::problem::{InitialState, PlanningMargins};
use crate::qp::QpSettings;
use crate::sqp::SqpSettings;
use crate::transcription::Convexify;
use serde::{Deserialize, Serialize};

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
    /// Terminal phase: below this t_f − t_k [s] a failed warm solve is retried with the
    /// terminal conditions as L1 penalties.
    pub terminal_phase_s: f64,
    /// Their weight W per scaled unit (1 km, a(h_f), 10°); 0 turns the terminal phase off.
    /// The nominal optimum's terminal multipliers are below 0.02, so W = 1 is exact there.
    pub terminal_penalty: f64,
    /// A least-miss plan whose planned miss is within these is taken at once; a larger
    /// miss is taken only after the continuation of the hard problem failed too (the L1
    /// form has local optima that trade a velocity miss for a shorter flight).
    pub terminal_accept_altitude_m: f64,
    pub terminal_accept_velocity_mps: f64,
    pub terminal_accept_path_angle_deg: f64,
    /// The fallback when the warm solve fails.
    pub continuation: ContinuationSettings,
    /// A converged warm solve whose final mass is below the plan in force's (moved by the
    /// state's mass offset at t_k) by more than this fraction of the current mass, while
    /// the factors are within `branch_factor_change` of the plan's, has left that plan's
    /// branch for a poorer local optimum: the continuation, which follows the branch, is
    /// tried first, and the warm plan is taken only if it fails. 0 turns this off.
    pub branch_mass_drop: f64,
    /// Largest relative change of any scale factor for which the check above applies (a
    /// new model may move the optimum far: the Table 3 bias costs 11 t of final mass).
    pub branch_factor_change: f64,
    /// How the shifted mesh's first interval keeps its points (see [`FirstInterval`]).
    pub shift_first_interval: FirstInterval,
    /// Weight W of the soft path-angle bound in the regenerations (`Ocp::path_angle_penalty`,
    /// per rad of overshoot at each node and midpoint); 0 keeps the bound hard. The off-board solve starts
    /// level and keeps it hard.
    pub path_angle_penalty: f64,
    /// The share of the horizon over which the soft bound lets a plan that starts above
    /// θ_max down to it (`Ocp::path_angle_funnel`); 0 holds θ_max from the first node on.
    pub path_angle_funnel: f64,
    /// Largest re-integration error of a regenerated plan's intervals: beyond it the plan
    /// is re-solved on an hp-refined mesh, up to three times. 0 turns this off.
    pub refine_tolerance: f64,
    /// The budget of one regeneration, all of its solves together ([`Budget`]).
    pub budget: Budget,
    /// The budget of the idle time after a regeneration its budget cut short, in which
    /// its carried work goes on (`RecedingPlanner::advance_carried`); `None`: the carried
    /// work waits for the next regeneration. The launcher sets it from the schedule
    /// ([`super::idle_budget`]).
    pub idle_budget: Option<Budget>,
    /// A regeneration plans from the plan in force plus the estimates' mean deviation from
    /// it over this many seconds before t_r, not from the last estimate alone
    /// (`RecedingPlanner::request_state`); 0 plans from the last estimate.
    pub estimate_window_s: f64,
    /// A regeneration's plan starts this long after t_r, from the state predicted there
    /// (`RecedingPlanner::delayed_request`); 0 plans from t_r. The launcher sets it to the
    /// delay d (`[guidance] predict_delay`, `delay_s`).
    pub delay_prediction_s: f64,
}

/// A continuation on the problem's data, tried when the plain warm solve fails: the factors
/// and the first node move from those of the current plan (its factors, its state at t_k)
/// to the requested ones by a fraction a ∈ (0, 1], each step warm from the last. A step
/// that converges doubles the next one; one that ends feasible but not stationary (the
/// iteration limit in the flat valley) still hands its iterate on — it is a warm start,
/// never a plan; any other outcome halves the step. Only a converged solve at a = 1 is a
/// plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuationSettings {
    pub enabled: bool,
    /// First step of a.
    pub first_step: f64,
    pub max_step: f64,
    /// Largest step after one that ended unconverged: far from an optimum the flat valley
    /// lets t_f overshoot on a long step (docs/history.md, "the continuation").
    pub carried_step: f64,
    /// Below this step the continuation gives up.
    pub min_step: f64,
    /// It gives up, too, after this many failed steps before any step succeeded: where
    /// even the first small change of the data fails, the shifted mesh is the trouble, not
    /// the step, and the fresh-mesh continuation is tried.
    pub max_failures_at_start: usize,
    /// It gives up after this many failed steps in all: shifted-mesh steps that keep
    /// failing wander between branches, where the fresh mesh converges.
    pub max_failures: usize,
    /// Largest max. violation of a non-converged iterate that is handed on.
    pub carry_violation: f64,
    /// SQP settings of every step. No time budget: the outcome must not depend on wall time.
    pub sqp: SqpSettings,
    /// SQP iterations of all steps together (of both continuations of one regeneration).
    pub max_total_iterations: usize,
    /// When a factor moved by more than this fraction from the plan the solve starts from,
    /// the jump solve replaces the plain warm solve, which fails on such a jump. 0 never
    /// skips the warm solve.
    pub direct_factor_change: f64,
    /// The jump solve runs first on a uniform mesh of this many intervals × points, then
    /// from its optimum on the planner's mesh: a coarse QP iteration costs less than half
    /// a fine one and the fine solve starts near its optimum (docs/numerics.md). 0 (either)
    /// solves the jump on the planner's mesh alone.
    pub jump_coarse_intervals: usize,
    pub jump_coarse_degree: usize,
    /// The coarse mesh's first `jump_coarse_lead_intervals` intervals share the first
    /// `jump_coarse_lead_s` of the predicted horizon, the others the rest evenly: the part
    /// flown until the next regeneration is resolved, where a uniform 12 × 4 mesh put the
    /// whole pull-up in one interval (re-integration errors 1e-2 to 1e-1). 0 (either): a
    /// uniform coarse mesh.
    pub jump_coarse_lead_intervals: usize,
    pub jump_coarse_lead_s: f64,
    /// When the budget cuts the fine stage short, the coarse optimum is the answer if every
    /// interval that begins within this many seconds of its start is within
    /// `refine_tolerance` (`RecedingPlanner::coarse_answer`); the fine stage's iterate is
    /// carried. It is flown until the next regeneration's plan, so sessions set it to
    /// T_r + d; 0: never (the plan in force stays, as before).
    pub jump_coarse_answer_s: f64,
    /// The coarse stage ends at this many times the SQP's tolerances (feasibility,
    /// stationarity, objective gap): its optimum is only the fine stage's start.
    pub jump_coarse_loosening: f64,
    /// The fine stage ends at this many times the tolerances; the plan is then re-solved to
    /// the warm solve's on the refined mesh, or on its own where no interval needs refining
    /// (`RecedingPlanner::polished`). 1 solves the fine stage to the full tolerances.
    pub jump_fine_loosening: f64,
    /// A warm solve that fails on the branch of the plan in force, with the factors within
    /// `branch_factor_change` of the plan's, is retried as the jump solve (a fresh uniform
    /// mesh, coarse first, these SQP settings) before the continuation: states far from the
    /// plan early in the flight, where the continuation ran out of budget
    /// (`docs/numerics.md`). Where the factors moved, the continuation follows them.
    pub jump_fallback: bool,
    /// Where the first rung is the warm solve (outside the terminal phase), the jump solve
    /// runs beside it on a second thread with the same budget, and the plan in force first
    /// (the least work) is taken (`horizon::race`; docs/numerics.md).
    pub jump_beside_warm: bool,
    /// Only a plan start off the plan in force by more than one of these is raced.
    pub race_offset: RaceOffset,
}

/// How far a plan's start must be off the plan in force for its warm solve to be raced by
/// the jump solve (any one of them exceeded; all 0 races every warm solve).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RaceOffset {
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub path_angle_deg: f64,
}

impl Default for RaceOffset {
    /// 16 % of the recorded in-flight warm solves start this far off, among them all that
    /// the race brought into force (docs/numerics.md, "The jump solve raced beside the warm
    /// solve").
    fn default() -> Self {
        RaceOffset {
            altitude_m: 10.0,
            velocity_mps: 2.0,
            path_angle_deg: 0.2,
        }
    }
}

impl RaceOffset {
    /// Whether `state` is off `plan` (the plan in force's state at the same time) by more
    /// than one of the offsets.
    pub fn exceeded(&self, state: InitialState, plan: InitialState) -> bool {
        (state.h_m - plan.h_m).abs() > self.altitude_m
            || (state.v_mps - plan.v_mps).abs() > self.velocity_mps
            || (state.theta_rad - plan.theta_rad).abs().to_degrees() > self.path_angle_deg
    }
}

/// The jump's and the continuation's QPs are solved to 0.1·error² (`QpSettings::inexact`):
/// their SQPs start far from an optimum, where a QP solved to 1e-8 buys nothing
/// (docs/numerics.md, "Inexact QPs").
pub const JUMP_QP_INEXACT: f64 = 0.1;

impl Default for ContinuationSettings {
    fn default() -> Self {
        ContinuationSettings {
            enabled: true,
            first_step: 0.25,
            max_step: 0.5,
            carried_step: 0.1,
            min_step: 1.0 / 64.0,
            max_failures_at_start: 1,
            max_failures: 2,
            carry_violation: 1e-4,
            // Steps far from an optimum crawl along a flat valley and pass only the
            // nonmonotone test: a 15-iterate memory lets them; ρ = 4 because the warm
            // multipliers belong to the previous problem (docs/history.md, "the continuation").
            // Each step starts from the last one's optimum, where the plain QP is feasible
            // and an iteration costs about 0.7 of the elastic one's (`qp::work_weight`).
            sqp: SqpSettings {
                max_iterations: 150,
                inertia_shift: false,
                nonmonotone_memory: 15,
                penalty: 4.0,
                plain_qp_first: true,
                qp: QpSettings {
                    inexact: JUMP_QP_INEXACT,
                    ..QpSettings::default()
                },
                ..SqpSettings::default()
            },
            max_total_iterations: 1500,
            direct_factor_change: 0.1,
            jump_coarse_intervals: 12,
            jump_coarse_degree: 4,
            // Four intervals of 2 s: the first one's error 2e-4 to 3e-3 on the factor jumps
            // of the tail benchmark (docs/numerics.md, the coarse answer).
            jump_coarse_lead_intervals: 4,
            jump_coarse_lead_s: 8.0,
            // T_r + d of the paper's cases.
            jump_coarse_answer_s: 6.0,
            // The Table 3 jump (docs/numerics.md, the factor jump): 630 → 500 reference QP
            // iterations of work, the final mass unchanged.
            jump_coarse_loosening: 100.0,
            jump_fine_loosening: 30.0,
            jump_fallback: true,
            jump_beside_warm: true,
            race_offset: RaceOffset::default(),
        }
    }
}

impl Default for PlannerSettings {
    fn default() -> Self {
        PlannerSettings {
            mesh_intervals: 16,
            mesh_degree: 6,
            margins: PlanningMargins::default(),
            cold: SqpSettings::default(),
            // A warm start is near a solution: clipped per-node Hessian blocks step as well
            // as the exact Hessian without its σ search, and the plain QP (half the rows)
            // can nearly always be met (docs/results.md, "The planner").
            warm: SqpSettings {
                max_iterations: 60,
                inertia_shift: false,
                rate_proximal: 0.0,
                penalty: 4.0,
                convexify: Convexify::Clip,
                plain_qp_first: true,
                ..SqpSettings::default()
            },
            guess: ColdGuess::default(),
            min_remaining_s: 10.0,
            terminal_phase_s: 40.0,
            terminal_penalty: 1.0,
            terminal_accept_altitude_m: 0.5,
            terminal_accept_velocity_mps: 0.5,
            terminal_accept_path_angle_deg: 0.05,
            continuation: ContinuationSettings::default(),
            // A state's own deviations move the optimum by tens of kg; a drop of 1 % (about
            // a tonne) is another branch (docs/history.md, "the continuation").
            branch_mass_drop: 0.01,
            branch_factor_change: 0.02,
            shift_first_interval: FirstInterval::KeepDegree,
            path_angle_penalty: 1.0,
            path_angle_funnel: crate::transcription::PATH_ANGLE_FUNNEL,
            refine_tolerance: 5e-3,
            budget: Budget::default(),
            idle_budget: None,
            estimate_window_s: 1.0,
            delay_prediction_s: 0.0,
        }
    }
}
