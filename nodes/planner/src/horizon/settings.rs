//! The planner's settings: the meshes and solves, the terminal phase, the branch check and
//! the continuation fallback, with the values a regeneration uses by default.

use super::Budget;
use crate::guess::ColdGuess;
use crate::mesh::FirstInterval;
use crate::problem::PlanningMargins;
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
    /// Largest re-integration error of a regenerated plan's intervals: beyond it the plan
    /// is re-solved on an hp-refined mesh, up to three times. 0 turns this off.
    pub refine_tolerance: f64,
    /// The budget of one regeneration, all of its solves together ([`Budget`]).
    pub budget: Budget,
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
    /// lets t_f overshoot (under Table 3, a jump from a = 0.75 to 1 led to t_f ≈ 380 s
    /// instead of 285 s, and hundreds of iterations to come back).
    pub carried_step: f64,
    /// Below this step the continuation gives up.
    pub min_step: f64,
    /// It gives up, too, after this many failed steps before any step succeeded: where
    /// even the first small change of the data fails, the shifted mesh is the trouble, not
    /// the step (under Table 3 at 10 s and 270 s, five halvings from a = 0.25 failed with
    /// 100-150 iterations each, then the fresh-mesh continuation converged in 40-70).
    pub max_failures_at_start: usize,
    /// It gives up after this many failed steps in all: under Table 3 at t = 10 s (the
    /// vehicle 0.5° steeper than the plan, near its 85° bound) the shifted-mesh steps from
    /// a = 0.75 wandered between branches (t_f 251-264 s against 284 s) for eight failed
    /// steps and 1200 iterations; the fresh-mesh continuation then converged in 111.
    pub max_failures: usize,
    /// Largest max. violation of a non-converged iterate that is handed on.
    pub carry_violation: f64,
    /// SQP settings of every step. No time budget: the outcome must not depend on wall time.
    pub sqp: SqpSettings,
    /// SQP iterations of all steps together (of both continuations of one regeneration).
    pub max_total_iterations: usize,
    /// When a factor moved by more than this fraction from the plan the solve starts from,
    /// the continuation starts at once: the plain warm solve of such a jump fails (under
    /// Table 3 at t = 1 s, nominal → (0.665, 0.91, 0.91): 60 iterations to its 2 s budget
    /// before the continuation converged in 86). 0 never skips it.
    pub direct_factor_change: f64,
}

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
            // A step whose t_f moves far crawls along the flat valley: the QP's predicted
            // decrease is first-order small, the constraints' curvature raises the L1
            // violation by more, and the steps pass only through the second-order
            // correction or the nonmonotone test. A longer memory of that test (15
            // accepted iterates instead of 5) lets them pass. The Table 3 recovery at
            // t = 1 s (`examples/regen_table3.rs 1`, the failed warm solve included) took
            // 148 iterations instead of 274 with it (memory 0: 608; 10: 162; 20: 148; 25
            // and 40 wandered at a = 1: 225, 259). ρ = 4 as in the warm solve: the warm
            // start's multipliers (up to 0.5) belong to the previous problem, and with
            // ρ = 1 the first steps traded violation for mass. Both together, in the Table 3
            // closed loop: 167 iterations at t = 1 s (was 249), 199 at t = 10 s (was 276).
            // The inertia shift, tried here too, made late regenerations of Table 3 fail.
            sqp: SqpSettings {
                max_iterations: 150,
                inertia_shift: false,
                nonmonotone_memory: 15,
                penalty: 4.0,
                ..SqpSettings::default()
            },
            max_total_iterations: 1500,
            direct_factor_change: 0.1,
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
            // Measured with `ascent bench plan`: from a warm start the inertia shift lowers
            // the share of converged regenerations, from a cold guess it raises it; the
            // rate proximal term (needed from cold guesses) costs a warm start QPs. A warm
            // start's multipliers (max ≈ 0.5) belong to the previous problem: with ρ = 1 the
            // first steps of perturbed regenerations trade violation for mass; ρ = 4 saves
            // about one QP per regeneration (in-flight median 4 → 3 QPs).
            // From a warm start the iterate is near a solution, where the per-node blocks
            // clipped to be positive definite (`Clip`) step as well as the augmented exact
            // Hessian, without its σ search (LDLᵀ factorisations) and with a sparse P; and
            // the linearised constraints can nearly always be met, so the plain QP (no
            // elastic slacks: half the rows) is tried first. Measured with the `sweep`
            // example (50 in-flight cases): median 58 → 43 ms, p99 197 → 160 ms.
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
            // Under Table 3 at t = 10 s (factors unchanged, the vehicle 190 m, −25 m/s and
            // +275 kg off the plan) a warm solve that converges reaches t_f 164 s and
            // 96.4 t instead of the branch's 284 s and 100.8 t, and the flight that follows
            // fails its late regenerations (−1.1 km): a drop of 4.4 t, where the state's
            // own deviations move the optimum by tens of kg.
            branch_mass_drop: 0.01,
            branch_factor_change: 0.02,
            shift_first_interval: FirstInterval::KeepDegree,
            path_angle_penalty: 1.0,
            refine_tolerance: 5e-3,
            budget: Budget::default(),
        }
    }
}
