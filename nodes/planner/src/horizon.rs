//! The receding-horizon planner of section III.A (Fig. 2): keeps the newest solution,
//! regenerates P_k(x_k, t_k) warm-started by the recursive initialisation (7)-(9) — the
//! previous mesh shifted to t_k and the previous solution interpolated onto it, the current
//! state as its first node — and keeps the previous reference when a solve fails or runs
//! out of its time budget (the paper's rule).
//!
//! Recovery: when the factors jump (the off-board plan was made with the nominal model and
//! RLS identifies a large bias), the optimum can move far — under the Table 3 bias t_f grows
//! from 132 s to about 285 s — and a warm solve from the old plan stalls in the flat valley
//! between the two (the trust region stays small and the augmented Hessian is indefinite on
//! the way). A failed warm solve is then retried as a continuation from the old plan's
//! factors and predicted state to the new ones ([`ContinuationSettings`]), each step warm
//! from the last; if that fails too, the same once more with the shifted solution moved
//! onto a fresh uniform mesh over the remaining horizon (this rescued the regenerations
//! whose QPs Clarabel could not solve on the shifted mesh). The cost is bounded by
//! iteration counts only, so that lockstep sessions stay deterministic.
//!
//! Terminal-phase rule: close to t_f the horizon collapses and the problem loses its
//! freedom; under a bias the tracker can leave errors that the short horizon cannot absorb
//! within the rate limits, and (5) can no longer be met exactly (this SQP and Ipopt both
//! find such late problems infeasible: `examples/ipopt_compare.rs state …`). Once
//! t_f − t_k < `terminal_phase_s`, a failed warm solve is retried with the terminal
//! conditions as exact L1 penalties (`Ocp::terminal_penalty`), which yields the plan that
//! misses the target least (its planned miss is in the status message). If that miss is
//! within the `terminal_accept_*` figures the plan is taken at once; otherwise the hard
//! problem's continuation runs first (the L1 form has local optima that trade a velocity
//! miss for a shorter flight, where the continuation can still find the hard optimum) and
//! the least-miss plan is taken only if it fails too — never a stale reference when a plan
//! exists. No regeneration is attempted once t_f − t_k < `min_remaining_s`; the last
//! reference then flies the vehicle to the end.

use crate::guess::ColdGuess;
use crate::mesh::{FirstInterval, Mesh, MeshError};
use crate::problem::{InitialState, Ocp, PlanningMargins, ProblemError};
use crate::solution::{interval_errors, Trajectory};
use crate::sqp::{solve, SolveStats, SolveStatus, SqpSettings};
use crate::transcription::{Convexify, Transcription, TIME_UNIT};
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

/// The budget of one regeneration: every solve of it (warm solve, continuation steps,
/// refinement) draws on it, and when it is spent the regeneration ends `TimeBudget` with
/// the plan in force kept (the paper's rule) and its progress carried into the next one
/// ([`RecedingPlanner::carried`]). Sessions set it to the regeneration period T_r, by
/// which the next one is due: realtime ones as wall time, lockstep and in-process ones as
/// the work T_r buys on the reference machine ([`Budget::work_for`]), which keeps them
/// deterministic. A plan that needs more than the delay d is late but still flown; a
/// lockstep session puts it in force when realtime would have it ([`in_force_from`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Budget {
    /// Wall time from the start of the regeneration [s].
    pub wall_s: Option<f64>,
    /// Clarabel interior-point iterations of all the regeneration's QPs.
    pub ip_iterations: Option<usize>,
}

/// QP interior-point iterations per second of a whole regeneration on the reference
/// machine (2-core Xeon VM): 550 in 1.07-1.22 s in the Table 3 closed loop's late
/// regenerations (97-99 nodes, the QPs about 90 % of the time), rounded down, so that a
/// lockstep session is if anything later than realtime on that machine.
pub const REFERENCE_IP_ITERATIONS_PER_S: f64 = 450.0;

/// When a regeneration planned from `t_r` with `delay_s` comes into force: t_r + d, or in a
/// session with a work budget (lockstep, in-process) later if its work would take longer
/// than d on the reference machine — the time realtime would have it.
pub fn in_force_from(settings: &PlannerSettings, t_r: f64, delay_s: f64, work: &SolveStats) -> f64 {
    let latency = match settings.budget.ip_iterations {
        Some(_) => work.ip_iterations as f64 / REFERENCE_IP_ITERATIONS_PER_S,
        None => 0.0,
    };
    t_r + delay_s.max(latency)
}

impl Budget {
    /// The work `seconds` buy on the reference machine.
    pub fn work_for(seconds: f64) -> Budget {
        Budget {
            wall_s: None,
            ip_iterations: Some((seconds.max(0.0) * REFERENCE_IP_ITERATIONS_PER_S) as usize),
        }
    }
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

/// P_k on the shifted mesh with its warm start (7)-(9): decision vector and constraint
/// multipliers (equality, inequality).
#[derive(Debug, Clone)]
pub struct WarmProblem {
    pub transcription: Transcription,
    pub w0: Vec<f64>,
    pub lambda0: Vec<f64>,
    pub mu0: Vec<f64>,
}

/// The stage of a regeneration that carried work stopped in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Jump,
    Continuation,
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
        if !r.stats.status.is_plan() {
            return Err(PlanError::not_converged(r.stats));
        }
        Ok(Plan::iterate(transcription, r, factors))
    }

    /// Any solve's iterate as a plan: a converged one, or work carried into the next
    /// regeneration (never flown).
    fn iterate(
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

pub struct RecedingPlanner {
    pub(crate) vehicle: Arc<Vehicle>,
    pub settings: PlannerSettings,
    pub(crate) current: Option<Plan>,
    /// The progress of a regeneration its deadline cut short — the jump solve's iterate, or
    /// the last continuation step (converged, or feasible to `carry_violation`) — and the
    /// stage it stopped in: a warm start for the next regeneration, never flown.
    carried: Option<(Plan, Stage)>,
    /// Set by the jump solve or the continuation while it runs; taken into `carried` at
    /// the end.
    carry: std::cell::RefCell<Option<(Plan, Stage)>>,
    /// The running regeneration's start and the QP work it has spent.
    started: std::cell::Cell<Option<std::time::Instant>>,
    spent_ip: std::cell::Cell<usize>,
}

impl RecedingPlanner {
    pub fn new(vehicle: Arc<Vehicle>, settings: PlannerSettings) -> Self {
        RecedingPlanner {
            vehicle,
            settings,
            current: None,
            carried: None,
            carry: std::cell::RefCell::new(None),
            started: std::cell::Cell::new(None),
            spent_ip: std::cell::Cell::new(0),
        }
    }

    pub fn current(&self) -> Option<&Plan> {
        self.current.as_ref()
    }

    /// The factors a regeneration plans with: the estimator's when it has identified them
    /// (`ModelFactors::converged`), else those of the plan in force (nominal before any).
    pub fn planning_factors(&self, published: ScaleFactors, identified: bool) -> ScaleFactors {
        match (identified, self.current.as_ref()) {
            (true, _) => published,
            (false, Some(p)) => p.factors,
            (false, None) => ScaleFactors::NOMINAL,
        }
    }

    /// The work a late regeneration carried over (see [`Budget`]).
    pub fn carried(&self) -> Option<&Plan> {
        self.carried.as_ref().map(|(p, _)| p)
    }

    /// The plan a regeneration starts from: the carried work, else the plan in force.
    fn source(&self) -> Option<&Plan> {
        self.carried().or(self.current.as_ref())
    }

    /// Whether the running regeneration's deadline has passed.
    fn out_of_time(&self) -> bool {
        let d = self.settings.budget;
        let wall = match (d.wall_s, self.started.get()) {
            (Some(w), Some(t0)) => t0.elapsed().as_secs_f64() >= w,
            _ => false,
        };
        wall || d.ip_iterations.is_some_and(|m| self.spent_ip.get() >= m)
    }

    /// One SQP solve within what is left of the regeneration's deadline (a solve that
    /// cannot start ends `TimeBudget` at once, with the start point as its iterate).
    fn solve_within(
        &self,
        tr: &mut Transcription,
        w0: &[f64],
        multipliers: Option<(&[f64], &[f64])>,
        base: &SqpSettings,
    ) -> crate::sqp::SqpResult {
        let d = self.settings.budget;
        let mut s = *base;
        if let (Some(w), Some(t0)) = (d.wall_s, self.started.get()) {
            let left = w - t0.elapsed().as_secs_f64();
            s.time_budget_s = Some(s.time_budget_s.map_or(left, |b| b.min(left)).max(0.0));
        }
        if let Some(m) = d.ip_iterations {
            let left = m.saturating_sub(self.spent_ip.get());
            s.max_ip_iterations = Some(s.max_ip_iterations.map_or(left, |b| b.min(left)));
        }
        let r = if self.out_of_time() {
            let mut stats = SolveStats::not_run(SolveStatus::TimeBudget, "deadline passed");
            stats.penalty = s.penalty;
            let n = tr.n_var;
            crate::sqp::SqpResult {
                w: w0.to_vec(),
                lambda: multipliers
                    .map(|m| m.0.to_vec())
                    .unwrap_or(vec![0.0; tr.n_eq]),
                mu: multipliers
                    .map(|m| m.1.to_vec())
                    .unwrap_or(vec![0.0; tr.n_ineq]),
                nu_lo: vec![0.0; n],
                nu_hi: vec![0.0; n],
                stats,
            }
        } else {
            solve(tr, w0, multipliers, &s)
        };
        self.spent_ip
            .set(self.spent_ip.get() + r.stats.ip_iterations);
        r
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

    /// Regenerate from `state` (its t0 is t_k) with the current scale factors, within
    /// `settings.budget`. A regeneration that misses its deadline keeps the plan in
    /// force and says so (`TimeBudget`); its progress (jump solve or continuation) is
    /// carried into the next regeneration, which starts from it.
    pub fn regenerate(&mut self, state: InitialState, factors: ScaleFactors) -> Regeneration {
        self.started.set(Some(std::time::Instant::now()));
        self.spent_ip.set(0);
        self.carry.replace(None);
        let r = self.regenerate_inner(state, factors);
        let late = self.out_of_time();
        let carry = self.carry.replace(None);
        match &r {
            Regeneration::Updated(_) | Regeneration::Skipped(_) => self.carried = None,
            Regeneration::Kept(_) if late => {
                if carry.is_some() {
                    self.carried = carry;
                }
            }
            Regeneration::Kept(_) => self.carried = None,
        }
        self.started.set(None);
        match r {
            Regeneration::Kept(PlanError::NotConverged { mut stats, .. }) if late => {
                stats.status = SolveStatus::TimeBudget;
                stats.message = format!(
                    "budget spent ({}); the plan in force stays{}: {}",
                    self.budget_words(),
                    if self.carried.is_some() {
                        ", its progress is carried into the next regeneration"
                    } else {
                        ""
                    },
                    stats.message
                );
                Regeneration::Kept(PlanError::not_converged(*stats))
            }
            r => r,
        }
    }

    fn budget_words(&self) -> String {
        let d = self.settings.budget;
        match (d.wall_s, d.ip_iterations) {
            (Some(w), Some(m)) => {
                format!("{w:.3} s of wall time or {m} QP interior-point iterations")
            }
            (Some(w), None) => format!("{w:.3} s of wall time"),
            (None, Some(m)) => format!("{m} QP interior-point iterations"),
            (None, None) => "none".into(),
        }
    }

    fn regenerate_inner(&mut self, state: InitialState, factors: ScaleFactors) -> Regeneration {
        let Some(prev) = self.current.as_ref() else {
            return Regeneration::Kept(PlanError::NoPlan);
        };
        // The request itself first: implausible factors, a non-finite state or one outside
        // the envelope are refused before any work (the plan in force stays).
        let mut target = prev.transcription.ocp.clone();
        target.initial = clamp_command(&target.limits, state);
        target.factors = factors;
        if let Err(e) = target.validate() {
            return Regeneration::Kept(PlanError::Problem(e));
        }
        let t_prevf = prev.tf_s();
        if t_prevf - state.t0_s < self.settings.min_remaining_s {
            return Regeneration::Skipped(Skip::TerminalPhase {
                remaining_s: t_prevf - state.t0_s,
                min_remaining_s: self.settings.min_remaining_s,
            });
        }
        if tracing::enabled!(tracing::Level::DEBUG) {
            // The vehicle's offset from the plan in force at t_k.
            let q = self.predicted_state(state);
            tracing::debug!(
                "offset at {:.1} s: h {:+.2} m, v {:+.3} m/s, θ {:+.4}°, m {:+.1} kg",
                state.t0_s,
                state.h_m - q.h_m,
                state.v_mps - q.v_mps,
                (state.theta_rad - q.theta_rad).to_degrees(),
                state.m_kg - q.m_kg
            );
        }
        let continuation = self.settings.continuation.enabled;
        let cap = self.settings.continuation.max_total_iterations;
        let terminal = self.settings.terminal_penalty > 0.0
            && t_prevf - state.t0_s < self.settings.terminal_phase_s;
        // The terminal phase's least-miss plan, kept while the hard problem is retried.
        let mut least_miss: Option<Plan> = None;
        // A warm plan that left the branch of the plan in force: kept while the
        // continuation looks for the branch's optimum.
        let mut off_branch: Option<Plan> = None;
        // A factor jump: the plain warm solve would fail (see `direct_factor_change`).
        let jump = self
            .source()
            .map_or(0.0, |p| factor_change(p.factors, factors));
        let resume_jump = matches!(self.carried, Some((_, Stage::Jump)));
        let direct = continuation
            && (resume_jump
                || self.settings.continuation.direct_factor_change > 0.0
                    && jump > self.settings.continuation.direct_factor_change);
        let warm = if direct {
            self.jump_solve(state, factors).map_err(|e| match e {
                PlanError::NotConverged { mut stats, .. } => {
                    stats.message = format!(
                        "a factor moved by {:.0} % from the plan's; the stretched solve: {}",
                        100.0 * jump,
                        stats.message
                    );
                    PlanError::not_converged(*stats)
                }
                other => other,
            })
        } else {
            self.warm_solve(state, factors)
        };
        let warm = match warm {
            Ok(p) if continuation && self.left_the_branch(&p, state, factors) => {
                let mut stats = p.stats.clone();
                stats.message = format!(
                    "the warm solve left the branch of the plan in force (final mass {:.0} kg)",
                    p.trajectory.final_mass_kg()
                );
                off_branch = Some(p);
                Err(PlanError::not_converged(stats))
            }
            other => other,
        };
        if let Err(e) = &warm {
            tracing::debug!("warm solve at {:.1} s: {e}", state.t0_s);
        }
        let result = match warm {
            Err(PlanError::NotConverged { stats, .. }) if off_branch.is_some() => {
                self.continuations(state, factors, *stats, cap)
            }
            Err(PlanError::NotConverged { stats, .. }) if terminal || continuation => {
                if terminal {
                    match self.warm_solve_form(state, factors, true) {
                        Ok(p) if self.miss_acceptable(&p) || !continuation => {
                            return self.accept(p);
                        }
                        Ok(p) => least_miss = Some(p),
                        Err(_) => {}
                    }
                }
                if !continuation {
                    return Regeneration::Kept(PlanError::not_converged(*stats));
                }
                self.continuations(state, factors, *stats, cap)
            }
            other => other,
        };
        let result = match (result, off_branch) {
            (Err(_), Some(mut p)) => {
                p.stats.message = format!(
                    "{}; the continuation failed, so it is taken",
                    p.stats.message
                );
                Ok(p)
            }
            (r, _) => r,
        };
        let result = match (result, least_miss) {
            (Err(_), Some(p)) if self.miss_below_deviation(&p, state) => Ok(p),
            (Err(PlanError::NotConverged { mut stats, .. }), Some(p)) => {
                let [dh, dv, dth] = planned_miss(&p);
                stats.message = format!(
                    "{}; least-miss plan refused: its planned miss (Δh {dh:+.1} m, Δv {dv:+.2} m/s, Δθ {dth:+.3} deg) exceeds the deviation from the plan in force",
                    stats.message
                );
                Err(PlanError::not_converged(*stats))
            }
            (r, _) => r,
        };
        match result {
            Ok(plan) => {
                let plan = self.refined(plan);
                self.accept(plan)
            }
            Err(e) => Regeneration::Kept(e),
        }
    }

    /// `plan` re-solved on hp-refined meshes ([`crate::refine::next_mesh`], at most
    /// `REFINE_PASSES` times) while an interval's re-integration error exceeds
    /// `refine_tolerance`; the tracker flies the
    /// collocation polynomials, so an inaccurate interval is a reference the vehicle cannot
    /// fly. When t_f moves far the shifted mesh stretches with it: under Table 5 (+,+,−)
    /// the plan made at t = 1 s (t_f 126 → 274 s) had its first interval over
    /// [1.0, 16.1] s with N = 6 across the pull-up, a relative error of 0.1, and the
    /// vehicle that flew it looped through the vertical. A re-solve that fails keeps the
    /// last converged plan. (`refine::solve_refined` is the same loop for a cold solve; here
    /// the first solve is already done.)
    fn refined(&self, plan: Plan) -> Plan {
        let tol = self.settings.refine_tolerance;
        if tol <= 0.0 {
            return plan;
        }
        // A large error splits the interval (degree ≤ 8): across the pull-up raising the
        // degree 6 → 9 left 3e-2 of the 0.1 above.
        let rs = crate::refine::RefineSettings {
            tolerance: tol,
            max_degree: 8,
            ..Default::default()
        };
        let n0 = plan.transcription.n_nodes;
        let first = plan.stats.message.clone();
        let mut stats = plan.stats.clone();
        let mut plan = plan;
        let mut worst_before = None;
        for _ in 0..REFINE_PASSES {
            let errors = interval_errors(&plan.transcription, &plan.trajectory, rs.substeps);
            let worst = errors.iter().cloned().fold(0.0, f64::max);
            worst_before.get_or_insert(worst);
            let Ok(Some(mesh)) = crate::refine::next_mesh(plan.mesh(), &errors, &rs) else {
                break;
            };
            let mut tr = Transcription::new(plan.transcription.ocp.clone(), mesh);
            let w0 = crate::refine::transfer(&plan.transcription, &plan.w, &tr);
            let (l0, m0) = crate::refine::transfer_multipliers(
                &plan.transcription,
                &plan.lambda,
                &plan.mu,
                &tr,
            );
            let r = self.solve_within(&mut tr, &w0, Some((&l0, &m0)), &self.settings.warm);
            tracing::debug!(
                "refinement at {:.1} s: worst interval error {worst:.1e}, {} → {} nodes, re-solve {:?} in {} iterations",
                plan.t0_s(),
                plan.transcription.n_nodes,
                tr.n_nodes,
                r.stats.status,
                r.stats.iterations
            );
            add_work(&mut stats, &r.stats);
            if !r.stats.status.is_plan() {
                break;
            }
            let factors = plan.factors;
            let mut s = r.stats.clone();
            s.message = first.clone();
            match Plan::from_solve(tr, crate::sqp::SqpResult { stats: s, ..r }, factors) {
                Ok(p) => plan = p,
                Err(_) => break,
            }
        }
        if plan.transcription.n_nodes != n0 {
            let work = stats;
            stats = plan.stats.clone();
            set_work(&mut stats, &work);
            stats.message = format!(
                "{first}{}refined (worst interval error {:.1e}, {n0} → {} nodes)",
                if first.is_empty() { "" } else { "; " },
                worst_before.unwrap_or(0.0),
                plan.transcription.n_nodes
            );
            plan.stats = stats;
        }
        plan
    }

    /// The continuation on the shifted mesh and, if it fails, the same on a fresh uniform
    /// mesh over the remaining horizon with what is left of the `cap` iterations; `first`
    /// is the failed warm solve.
    fn continuations(
        &self,
        state: InitialState,
        factors: ScaleFactors,
        first: SolveStats,
        cap: usize,
    ) -> Result<Plan, PlanError> {
        let before = first.iterations;
        match self.continuation(state, factors, first, false, cap) {
            Err(PlanError::NotConverged { stats, .. }) => {
                let left = cap.saturating_sub(stats.iterations - before);
                self.continuation(state, factors, *stats, true, left)
            }
            other => other,
        }
    }

    /// Make `plan` the current one (a terminal-phase plan says its planned miss).
    fn accept(&mut self, mut plan: Plan) -> Regeneration {
        if plan.transcription.ocp.terminal_penalty.is_some() {
            let [dh, dv, dth] = planned_miss(&plan);
            plan.stats.message = format!(
                "{LEAST_MISS_MESSAGE}: planned miss Δh {dh:+.3} m, Δv {dv:+.3} m/s, Δθ {dth:+.4} deg; {}",
                plan.stats.message
            );
        }
        // The soft path-angle bound: say when the plan needs it (a feasible problem's optimum
        // keeps the bound; a vehicle that cannot keep it gets the plan that overshoots least).
        let excess = plan.transcription.path_angle_excess(&plan.w);
        if plan.transcription.ocp.path_angle_penalty.is_some() && excess > PATH_ANGLE_REPORT_RAD {
            plan.stats.message = format!(
                "path-angle bound exceeded by {:.3} deg (soft bound); {}",
                excess.to_degrees(),
                plan.stats.message
            );
        }
        let stats = plan.stats.clone();
        self.current = Some(plan);
        Regeneration::Updated(stats)
    }

    /// Solve P_k warm from the current plan without replacing it.
    pub fn warm_solve(
        &self,
        state: InitialState,
        factors: ScaleFactors,
    ) -> Result<Plan, PlanError> {
        self.warm_solve_form(state, factors, false)
    }

    /// [`RecedingPlanner::warm_solve`] of the hard problem, or with `l1_terminal` of its
    /// terminal-phase form (`Ocp::terminal_penalty`).
    pub fn warm_solve_form(
        &self,
        state: InitialState,
        factors: ScaleFactors,
        l1_terminal: bool,
    ) -> Result<Plan, PlanError> {
        let (mut tr, w0, lambda0, mu0) = self.warm_start(state, factors, false, l1_terminal)?;
        // A share of the budget only: a warm solve that needs more is stuck, and the
        // continuation then needs the rest.
        let b = self.settings.budget;
        let warm = SqpSettings {
            max_ip_iterations: b
                .ip_iterations
                .map(|m| (m as f64 * WARM_BUDGET_SHARE) as usize),
            time_budget_s: b.wall_s.map(|w| w * WARM_BUDGET_SHARE),
            ..self.settings.warm
        };
        let r = self.solve_within(&mut tr, &w0, Some((&lambda0, &mu0)), &warm);
        let r = if self.on_its_way(&r) {
            // Nearly feasible at its share: it goes on with the rest of the budget.
            let mut rest = self.solve_within(&mut tr, &r.w, Some((&r.lambda, &r.mu)), &self.settings.warm);
            let mut total = r.stats;
            add_work(&mut total, &rest.stats);
            set_work(&mut rest.stats, &total);
            rest
        } else {
            r
        };
        Plan::from_solve(tr, r, factors)
    }

    /// Whether a solve cut short by its share of the budget is close enough to a plan to
    /// go on with the rest: nearly feasible (`carry_violation`), and budget left.
    fn on_its_way(&self, r: &crate::sqp::SqpResult) -> bool {
        r.stats.status == SolveStatus::TimeBudget
            && r.stats.iterations > 0
            && r.stats.max_violation <= self.settings.continuation.carry_violation
            && r.w.iter().all(|v| v.is_finite())
            && !self.out_of_time()
    }

    /// P_k after a factor jump, solved at once: the plan in force on a fresh uniform mesh,
    /// stretched to the horizon [`crate::jump::energy_rate_horizon`] predicts, with the
    /// continuation's SQP settings (made for starts far from the optimum).
    fn jump_solve(&self, state: InitialState, factors: ScaleFactors) -> Result<Plan, PlanError> {
        let prev = self.source().ok_or(PlanError::NoPlan)?;
        let (mut tr, mut w0, _, _) = self.warm_start(state, factors, true, false)?;
        let horizon = crate::jump::energy_rate_horizon(
            &self.vehicle,
            &prev.trajectory,
            state.t0_s,
            prev.factors,
            factors,
        );
        if let Some(h) = horizon {
            let l = &tr.ocp.limits;
            w0[tr.t()] = h.clamp(l.horizon_min_s, l.horizon_max_s) / TIME_UNIT;
        }
        let r = self.solve_within(&mut tr, &w0, None, &self.settings.continuation.sqp);
        let cut_short = r.stats.status == SolveStatus::TimeBudget
            && r.stats.iterations > 0
            && r.w.iter().all(|v| v.is_finite());
        if cut_short {
            // The next regeneration resumes this solve from its iterate.
            let stats = r.stats.clone();
            self.carry
                .replace(Some((Plan::iterate(tr, r, factors), Stage::Jump)));
            return Err(PlanError::not_converged(stats));
        }
        Plan::from_solve(tr, r, factors)
    }

    /// Whether `plan`'s planned miss is smaller than the vehicle's deviation at `state`
    /// from the plan in force, both in the L1 penalty's units (1 km, a(h_f), 10°). The
    /// deviation is what keeping that plan (the paper's rule) starts from; a least-miss
    /// plan of a nearly feasible problem can be a poor local optimum of the L1 form (a
    /// Table 4 case at 85 s: deviation 18 m, 0.7 m/s, 0.2°; least-miss plan −683 m).
    fn miss_below_deviation(&self, plan: &Plan, state: InitialState) -> bool {
        let Some(prev) = self.current.as_ref() else {
            return true;
        };
        let x = self.predicted_state(state);
        let a_f = terminal_speed_of_sound(&prev.transcription);
        let scaled = |dh: f64, dv: f64, dth_deg: f64| {
            use crate::transcription::{TERMINAL_ALTITUDE_UNIT, TERMINAL_ANGLE_UNIT};
            dh.abs() / TERMINAL_ALTITUDE_UNIT
                + dv.abs() / a_f
                + dth_deg.to_radians().abs() / TERMINAL_ANGLE_UNIT
        };
        let deviation = scaled(
            state.h_m - x.h_m,
            state.v_mps - x.v_mps,
            (state.theta_rad - x.theta_rad).to_degrees(),
        );
        let [dh, dv, dth] = planned_miss(plan);
        scaled(dh, dv, dth) <= deviation
    }

    /// Whether the converged warm `plan` left the branch of the plan in force
    /// ([`PlannerSettings::branch_mass_drop`]).
    pub fn left_the_branch(&self, plan: &Plan, state: InitialState, factors: ScaleFactors) -> bool {
        let Some(prev) = self.current.as_ref() else {
            return false;
        };
        let drop = self.settings.branch_mass_drop;
        if drop <= 0.0 || factor_change(prev.factors, factors) > self.settings.branch_factor_change
        {
            return false;
        }
        let offset = state.m_kg - self.predicted_state(state).m_kg;
        let expected = prev.trajectory.final_mass_kg() + offset;
        plan.trajectory.final_mass_kg() < expected - drop * state.m_kg
    }

    /// Whether `plan`'s planned terminal miss is within the terminal-phase acceptance.
    fn miss_acceptable(&self, plan: &Plan) -> bool {
        let [dh, dv, dth] = planned_miss(plan);
        dh.abs() <= self.settings.terminal_accept_altitude_m
            && dv.abs() <= self.settings.terminal_accept_velocity_mps
            && dth.abs() <= self.settings.terminal_accept_path_angle_deg
    }

    /// The problem a warm regeneration from `state` with `factors` solves — P_k on the
    /// shifted mesh — and its warm start (7)-(9), for solving it with another solver.
    pub fn warm_problem(
        &self,
        state: InitialState,
        factors: ScaleFactors,
    ) -> Result<WarmProblem, PlanError> {
        let (transcription, w0, lambda0, mu0) = self.warm_start(state, factors, false, false)?;
        Ok(WarmProblem {
            transcription,
            w0,
            lambda0,
            mu0,
        })
    }

    /// The transcription of P_k on the shifted mesh with its warm start (7)-(9): decision
    /// vector and multipliers. With `remesh`, the shifted solution is moved on to a uniform
    /// mesh of the off-board size over the remaining horizon (multipliers from zero): late
    /// in the flight (8) has dropped most intervals and the first one may be a fragment.
    #[allow(clippy::type_complexity)]
    fn warm_start(
        &self,
        state: InitialState,
        factors: ScaleFactors,
        remesh: bool,
        l1_terminal: bool,
    ) -> Result<(Transcription, Vec<f64>, Vec<f64>, Vec<f64>), PlanError> {
        let prev = self.source().ok_or(PlanError::NoPlan)?;
        let shifted = prev.mesh().shift_with(
            prev.t0_s(),
            prev.tf_s(),
            state.t0_s,
            self.settings.shift_first_interval,
        )?;
        let mut ocp = prev.transcription.ocp.clone();
        ocp.initial = clamp_command(&ocp.limits, state);
        ocp.factors = factors;
        ocp.terminal_penalty = l1_terminal.then_some(self.settings.terminal_penalty);
        ocp.path_angle_penalty =
            (self.settings.path_angle_penalty > 0.0).then_some(self.settings.path_angle_penalty);
        ocp.validate()?;
        let tr = Transcription::new(ocp, shifted.mesh.clone());
        let w0 = warm_vector(prev, &shifted, &tr);
        if remesh {
            let mesh = Mesh::uniform(self.settings.mesh_intervals, self.settings.mesh_degree)?;
            let fresh = Transcription::new(tr.ocp.clone(), mesh);
            let w = crate::refine::transfer(&tr, &w0, &fresh);
            let (lambda0, mu0) = (vec![0.0; fresh.n_eq], vec![0.0; fresh.n_ineq]);
            return Ok((fresh, w, lambda0, mu0));
        }
        let (lambda0, mu0) = warm_multipliers(prev, &shifted, &tr);
        Ok((tr, w0, lambda0, mu0))
    }

    /// The continuation of [`ContinuationSettings`] from the current plan to `state` and
    /// `factors`; `first` is the failed plain warm solve (its figures are added in).
    fn continuation(
        &self,
        state: InitialState,
        factors: ScaleFactors,
        first: SolveStats,
        remesh: bool,
        max_iterations: usize,
    ) -> Result<Plan, PlanError> {
        let cs = self.settings.continuation;
        let prev = self.source().ok_or(PlanError::NoPlan)?;
        // a = 0: the current plan's own factors and its state at t_k (where the warm start
        // is exact but for the mesh shift).
        let (from_factors, from_state) = (prev.factors, predicted_state(prev, state));
        let limits = prev.transcription.ocp.limits;
        let (from_state, state) = (
            clamp_command(&limits, from_state),
            clamp_command(&limits, state),
        );
        tracing::debug!("continuation from {from_state:?}\n          to {state:?}");
        let (tr0, mut w, mut lambda, mut mu) =
            self.warm_start(from_state, from_factors, remesh, false)?;
        // `total` adds the failed warm solve for the record; the cap counts the
        // continuation's own iterations only (the warm solve may have stopped on wall time).
        let mut total = first.clone();
        let (mut a, mut step, mut steps, mut iterations) = (0.0f64, cs.first_step, 0usize, 0usize);
        let mut last = first;
        let mut multipliers_reset = false;
        let (mut failures_at_start, mut failures) = (0, 0);
        // The last step handed on (a > 0): what a deadline carries into the next regeneration.
        let mut handed_on: Option<Transcription> = None;
        while iterations < max_iterations && step >= cs.min_step && !self.out_of_time() {
            let a_try = (a + step).min(1.0);
            let mut ocp = tr0.ocp.clone();
            ocp.factors = blend_factors(from_factors, factors, a_try);
            ocp.initial = blended_initial(&limits, &from_state, &state, a_try);
            ocp.validate()?;
            let mut tr = Transcription::new(ocp, tr0.mesh.clone());
            // w's first node still holds the previous step's state: put this step's there.
            let w0 = with_first_node(&tr, &w);
            let sqp = SqpSettings {
                max_iterations: cs.sqp.max_iterations.min(max_iterations - iterations),
                ..cs.sqp
            };
            let r = self.solve_within(&mut tr, &w0, Some((&lambda, &mu)), &sqp);
            steps += 1;
            iterations += r.stats.iterations;
            tracing::debug!(
                "continuation a {a_try:.4}: {:?} {} it, t_f {:.1} s, violation {:.1e}, stationarity {:.1e}: {}",
                r.stats.status,
                r.stats.iterations,
                tr.ocp.initial.t0_s + r.w[tr.t()] * TIME_UNIT,
                r.stats.max_violation,
                r.stats.stationarity,
                r.stats.message
            );
            add_work(&mut total, &r.stats);
            let converged = r.stats.status == SolveStatus::Converged;
            let carried = converged
                || (matches!(
                    r.stats.status,
                    SolveStatus::IterationLimit | SolveStatus::TimeBudget | SolveStatus::Acceptable
                ) && r.stats.iterations > 0
                    && r.stats.max_violation <= cs.carry_violation
                    && r.w.iter().all(|v| v.is_finite()));
            // At a = 1 the step's problem is P_k itself: an acceptable iterate is its plan.
            if r.stats.status.is_plan() && a_try >= 1.0 {
                let mut stats = r.stats.clone();
                set_work(&mut stats, &total);
                stats.message = format!(
                    "continuation{}: {steps} steps after the warm solve failed",
                    if remesh { " on a fresh mesh" } else { "" }
                );
                return Plan::from_solve(tr, crate::sqp::SqpResult { stats, ..r }, factors);
            }
            last = r.stats.clone();
            if carried {
                handed_on = Some(tr);
                (w, lambda, mu) = (r.w, r.lambda, r.mu);
                a = a_try;
                step = if converged {
                    (2.0 * step).min(cs.max_step)
                } else {
                    step.min(cs.carried_step)
                };
            } else if a >= 1.0 {
                // A retry from the same iterate with the same data would end the same way;
                // once, the multipliers (and so the Hessian) are dropped instead.
                if multipliers_reset {
                    break;
                }
                multipliers_reset = true;
                lambda
                    .iter_mut()
                    .chain(mu.iter_mut())
                    .for_each(|v| *v = 0.0);
            } else {
                if a == 0.0 {
                    failures_at_start += 1;
                    if failures_at_start >= cs.max_failures_at_start {
                        break;
                    }
                }
                failures += 1;
                if failures >= cs.max_failures {
                    break;
                }
                step *= 0.5;
            }
        }
        if let (Some(tr), true) = (handed_on, self.out_of_time()) {
            // The deadline cut the continuation short: its last step (data blended at a)
            // is the next regeneration's start.
            let trajectory = Trajectory::from_vector(&tr, &w);
            let factors = tr.ocp.factors;
            let plan = Plan {
                transcription: tr,
                w: w.clone(),
                lambda: lambda.clone(),
                mu: mu.clone(),
                trajectory,
                factors,
                stats: last.clone(),
            };
            self.carry.replace(Some((plan, Stage::Continuation)));
        }
        last.iterations = total.iterations;
        last.qp_solves = total.qp_solves;
        last.times = total.times;
        last.message = format!(
            "continuation{} stopped at a = {a:.3} after {steps} steps: {}",
            if remesh { " on a fresh mesh" } else { "" },
            last.message
        );
        Err(PlanError::not_converged(last))
    }

    /// The current plan's state and command at `state.t0_s` (interpolated), with the
    /// command fixed where `state` fixes it.
    fn predicted_state(&self, state: InitialState) -> InitialState {
        match self.current.as_ref() {
            Some(p) => predicted_state(p, state),
            None => state,
        }
    }
}

/// `p`'s state and command at `state.t0_s` (interpolated), with the command fixed where
/// `state` fixes it.
fn predicted_state(p: &Plan, state: InitialState) -> InitialState {
    let s = ((state.t0_s - p.t0_s()) / (p.tf_s() - p.t0_s())).clamp(0.0, 1.0);
    let x = &p.trajectory;
    let at = |v: &[f64]| p.mesh().interpolate(v, s);
    InitialState {
        t0_s: state.t0_s,
        h_m: at(&x.h_m),
        s_m: at(&x.s_m),
        v_mps: at(&x.v_mps),
        theta_rad: at(&x.theta_rad),
        m_kg: at(&x.m_kg),
        throttle: state.throttle.map(|_| at(&x.throttle)),
        alpha_rad: state.alpha_rad.map(|_| at(&x.alpha_rad)),
    }
}

/// The largest relative change of any scale factor from `from` to `to`.
fn factor_change(from: ScaleFactors, to: ScaleFactors) -> f64 {
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    rel(to.thrust, from.thrust)
        .max(rel(to.drag, from.drag))
        .max(rel(to.lift, from.lift))
}

/// The share of a regeneration's budget its plain warm solve may spend. Converging warm
/// solves take 3-6 iterations (about 100 QP interior-point iterations, 4 % of the 2250 a
/// T_r of 5 s buys); under Table 5 (+,−,+) at t = 10 s and 15 s one ran 53 iterations into
/// the whole budget, and the continuation that would have found the plan never started.
const WARM_BUDGET_SHARE: f64 = 0.3;

/// Most re-solves of one regeneration's hp refinement ([`PlannerSettings::refine_tolerance`]).
const REFINE_PASSES: usize = 3;

/// An overshoot of the soft path-angle bound below this [rad] is the solver's tolerance.
const PATH_ANGLE_REPORT_RAD: f64 = 1e-5;

/// How the status message of a regeneration that took the terminal phase's least-miss plan
/// begins (the plan is in force, but it plans to miss the target).
pub const LEAST_MISS_MESSAGE: &str =
    "terminal phase (L1 terminal conditions, after the hard warm solve failed)";

/// The planned terminal miss of `plan` [m, m/s, deg] (zero for a plan of the hard form).
pub fn planned_miss(plan: &Plan) -> [f64; 3] {
    let tr = &plan.transcription;
    let [dh, dv, dth] = tr.terminal_miss(&plan.w);
    [
        dh * crate::transcription::TERMINAL_ALTITUDE_UNIT,
        dv * terminal_speed_of_sound(tr),
        (dth * crate::transcription::TERMINAL_ANGLE_UNIT).to_degrees(),
    ]
}

/// a(h_f), the unit of the terminal velocity condition.
fn terminal_speed_of_sound(tr: &Transcription) -> f64 {
    tr.ocp
        .vehicle
        .atmosphere
        .speed_of_sound(tr.ocp.terminal.h_m)
}

/// The command in force may lie outside the plan's margins (the tracker may use the full
/// Table 2 throttle): the plan starts from it clamped into its own limits.
fn clamp_command(l: &crate::problem::PlanLimits, state: InitialState) -> InitialState {
    InitialState {
        throttle: state
            .throttle
            .map(|p| p.clamp(l.throttle_min, l.throttle_max)),
        alpha_rad: state
            .alpha_rad
            .map(|a| a.clamp(l.alpha_min_rad, l.alpha_max_rad)),
        ..state
    }
}

fn blend_factors(a0: ScaleFactors, a1: ScaleFactors, a: f64) -> ScaleFactors {
    let l = |x: f64, y: f64| x + a * (y - x);
    ScaleFactors {
        thrust: l(a0.thrust, a1.thrust),
        drag: l(a0.drag, a1.drag),
        lift: l(a0.lift, a1.lift),
    }
}

/// The continuation's first node at `a`: the blend, clamped again, because the blend of two
/// commands can land one rounding step outside the bound one of them is on (α became
/// −0.052359877559829904 < −0.05235987755982989 in a Table 4 case, and the continuation
/// ended with a problem error).
fn blended_initial(
    limits: &crate::problem::PlanLimits,
    x0: &InitialState,
    x1: &InitialState,
    a: f64,
) -> InitialState {
    clamp_command(limits, blend_state(x0, x1, a))
}

/// The first node blended; a command fixed in `x1` stays fixed (the plan's limits clamp
/// both ends alike, so the blend is inside them).
fn blend_state(x0: &InitialState, x1: &InitialState, a: f64) -> InitialState {
    let l = |x: f64, y: f64| x + a * (y - x);
    let lo = |x: Option<f64>, y: Option<f64>| match (x, y) {
        (Some(x), Some(y)) => Some(l(x, y)),
        (_, y) => y,
    };
    InitialState {
        t0_s: x1.t0_s,
        h_m: l(x0.h_m, x1.h_m),
        s_m: l(x0.s_m, x1.s_m),
        v_mps: l(x0.v_mps, x1.v_mps),
        theta_rad: l(x0.theta_rad, x1.theta_rad),
        m_kg: l(x0.m_kg, x1.m_kg),
        throttle: lo(x0.throttle, x1.throttle),
        alpha_rad: lo(x0.alpha_rad, x1.alpha_rad),
    }
}

/// `w` with its first node set to the problem's initial state (the fixed values).
fn with_first_node(tr: &Transcription, w: &[f64]) -> Vec<f64> {
    let (lb, ub) = tr.bounds();
    let mut w = w.to_vec();
    for r in 0..7 {
        let i = tr.x(0, r);
        if lb[i] == ub[i] {
            w[i] = lb[i];
        }
    }
    w
}

/// `stats` with the work counters of `work` (the sum over several solves).
fn set_work(stats: &mut SolveStats, work: &SolveStats) {
    stats.iterations = work.iterations;
    stats.qp_solves = work.qp_solves;
    stats.ip_iterations = work.ip_iterations;
    stats.second_order_corrections = work.second_order_corrections;
    stats.rejected_steps = work.rejected_steps;
    stats.hessian_fallbacks = work.hessian_fallbacks;
    stats.times = work.times;
}

fn add_work(total: &mut SolveStats, s: &SolveStats) {
    total.iterations += s.iterations;
    total.qp_solves += s.qp_solves;
    total.ip_iterations += s.ip_iterations;
    total.second_order_corrections += s.second_order_corrections;
    total.rejected_steps += s.rejected_steps;
    total.hessian_fallbacks += s.hessian_fallbacks;
    total.times.evaluate_s += s.times.evaluate_s;
    total.times.derivatives_s += s.times.derivatives_s;
    total.times.qp_s += s.times.qp_s;
    total.times.total_s += s.times.total_s;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::PlanLimits;

    #[test]
    fn the_blended_first_node_stays_within_the_plan_limits() {
        let limits = PlanLimits::new(&Vehicle::default_vehicle(), &PlanningMargins::default());
        let x = |alpha: f64| InitialState {
            t0_s: 85.0,
            h_m: 43_000.0,
            s_m: 200_000.0,
            v_mps: 2_500.0,
            theta_rad: 0.05,
            m_kg: 111_000.0,
            throttle: Some(1.5),
            alpha_rad: Some(alpha),
        };
        // From α = 0.1267... to α on its lower bound, at a = 1: x + a (y − x) rounds one
        // step below y.
        let (x0, x1) = (x(0.12672284152060076), x(limits.alpha_min_rad));
        let raw = blend_state(&x0, &x1, 1.0).alpha_rad.unwrap();
        assert!(
            raw < limits.alpha_min_rad,
            "the case no longer rounds outside: {raw:e}"
        );
        let s = blended_initial(&limits, &x0, &x1, 1.0);
        assert_eq!(s.alpha_rad, Some(limits.alpha_min_rad));
        for k in 0..=64 {
            let a = k as f64 / 64.0;
            let al = blended_initial(&limits, &x0, &x1, a).alpha_rad.unwrap();
            assert!(
                (limits.alpha_min_rad..=limits.alpha_max_rad).contains(&al),
                "a = {a}: {al:e}"
            );
        }
    }
}
