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

mod budget;
mod continuation;
mod delay;
mod deviation;
mod idle;
mod plan;
mod race;
mod refinement;
mod report;
mod settings;
mod terminal;
mod warm;

pub use budget::{in_force_from, Budget, REFERENCE_WORK_PER_S};
pub use idle::{idle_budget, Advance};
pub use plan::{Plan, PlanError, Regeneration, Skip};
pub use report::{Attempt, AttemptStage};
pub use settings::{ContinuationSettings, PlannerSettings, RaceOffset};
pub use terminal::{planned_miss, LEAST_MISS_MESSAGE};
pub use warm::{warm_multipliers, warm_vector, WarmProblem};

use crate::mesh::Mesh;
use crate::problem::{InitialState, Ocp};
use crate::sqp::{solve, SolveStatus};
use crate::transcription::Transcription;
use ascent_model::{ScaleFactors, Vehicle};
use std::sync::Arc;

/// The stage of a regeneration that carried work stopped in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// The jump solve on the planner's mesh: the next regeneration resumes it.
    Jump,
    /// The jump solve's first stage, on its coarse mesh: the next regeneration resumes it,
    /// then moves on to the planner's mesh.
    JumpCoarse,
    /// A warm solve or a continuation step: the next regeneration warm-starts from it.
    Continuation,
}

/// Work on offer for the next regeneration, should this one end at its budget: a plan of
/// the problem blended at `blend` from the source's factors and state to the request's
/// (1 for an iterate of the requested problem itself).
struct Carry {
    plan: Plan,
    stage: Stage,
    blend: f64,
}

pub struct RecedingPlanner {
    pub(crate) vehicle: Arc<Vehicle>,
    pub settings: PlannerSettings,
    pub(crate) current: Option<Plan>,
    /// The progress of a regeneration its deadline cut short — the jump solve's iterate, or
    /// the last continuation step (converged, or feasible to `carry_violation`) — and the
    /// stage it stopped in: a warm start for the next regeneration, never flown.
    pub(crate) carried: Option<(Plan, Stage)>,
    /// The request the carried work is for, while there is any ([`Self::advance_carried`]).
    cut: Option<idle::CutRequest>,
    /// Offered by the jump solve, the warm solve and the continuation while they run (the
    /// offer nearest the request stays); taken into `carried` if the budget ends the
    /// regeneration without a plan.
    carry: std::cell::RefCell<Option<Carry>>,
    /// The running regeneration's start and the QP work it has spent.
    started: std::cell::Cell<Option<std::time::Instant>>,
    spent_work: std::cell::Cell<f64>,
    /// The solves of the running regeneration, in order; then those of the last one.
    attempts: std::cell::RefCell<Vec<Attempt>>,
    /// The estimates' deviations from the plan in force (`observe`, `request_state`).
    deviations: deviation::DeviationWindow,
    /// The race the running regeneration is in, if any ([`race`]).
    race: Option<std::sync::Arc<crate::ceiling::SharedLimit>>,
    /// The jump solve is the first rung whatever the factors did (the rival of a race).
    jump_first: bool,
    /// The running regeneration's plan is the jump's coarse answer, whose fine stage is
    /// carried (`RecedingPlanner::coarse_answer`).
    answered_coarse: std::cell::Cell<bool>,
    /// The running regeneration is the idle time's ([`RecedingPlanner::advance_carried`]).
    idle: bool,
}

impl RecedingPlanner {
    pub fn new(vehicle: Arc<Vehicle>, settings: PlannerSettings) -> Self {
        RecedingPlanner {
            vehicle,
            settings,
            current: None,
            carried: None,
            cut: None,
            carry: std::cell::RefCell::new(None),
            started: std::cell::Cell::new(None),
            spent_work: std::cell::Cell::new(0.0),
            attempts: std::cell::RefCell::new(Vec::new()),
            deviations: deviation::DeviationWindow::default(),
            race: None,
            jump_first: false,
            answered_coarse: std::cell::Cell::new(false),
            idle: false,
        }
    }

    /// The solves the last regeneration ran, in order; empty if it was
    /// refused or skipped before any solve.
    pub fn attempts(&self) -> Vec<Attempt> {
        self.attempts.borrow().clone()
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

    /// The off-board solve from the mission's initial state (Table 1).
    pub fn cold_start(&mut self, factors: ScaleFactors) -> Result<&Plan, PlanError> {
        let ocp = Ocp::from_mission(self.vehicle.clone(), factors, &self.settings.margins)?;
        let mesh = Mesh::uniform(self.settings.mesh_intervals, self.settings.mesh_degree)?;
        let mut tr = Transcription::new(ocp, mesh);
        let w0 = self.settings.guess.vector(&tr);
        let r = solve(&mut tr, &w0, None, &self.settings.cold);
        self.current = Some(Plan::from_solve(tr, r, factors)?);
        self.clear_deviations();
        Ok(self.current.as_ref().expect("just set"))
    }

    /// Regenerate from `state` (its t0 is t_k) with the current scale factors, within
    /// `settings.budget`. A regeneration that misses its deadline keeps the plan in
    /// force and says so (`TimeBudget`); its progress (jump solve or continuation) is
    /// carried into the next regeneration, which starts from it.
    /// Where the first rung is the warm solve, the jump solve runs beside it on a second
    /// thread, and the one in force first is taken ([`race`]).
    pub fn regenerate(&mut self, state: InitialState, factors: ScaleFactors) -> Regeneration {
        if self.races(state, factors) {
            self.regenerate_raced(state, factors)
        } else {
            self.regenerate_alone(state, factors)
        }
    }

    /// [`RecedingPlanner::regenerate`] on this thread alone.
    fn regenerate_alone(&mut self, state: InitialState, factors: ScaleFactors) -> Regeneration {
        self.started.set(Some(std::time::Instant::now()));
        self.spent_work.set(0.0);
        self.attempts.borrow_mut().clear();
        self.carry.replace(None);
        self.answered_coarse.set(false);
        let r = self.regenerate_inner(state, factors);
        // Out of budget: spent, or its last solve stopped because the next iteration would
        // have overrun it.
        let late = self.budget_spent()
            || self
                .attempts
                .borrow()
                .last()
                .is_some_and(|a| a.status == SolveStatus::TimeBudget);
        // Ended by the budget without a plan: the work done is carried (the offer nearest
        // the request), or, with nothing to offer, the work it was given. A ladder that
        // failed within its budget carries nothing. A coarse answer carries its fine stage.
        let carry = self.carry.replace(None);
        match (&r, carry) {
            (Regeneration::Updated(_), Some(c)) if self.answered_coarse.get() => {
                self.carried = Some((c.plan, c.stage))
            }
            (Regeneration::Updated(_) | Regeneration::Skipped(_), _) => self.carried = None,
            (Regeneration::Kept(_), Some(c)) if late => self.carried = Some((c.plan, c.stage)),
            (Regeneration::Kept(_), None) if late => {}
            (Regeneration::Kept(_), _) => self.carried = None,
        }
        // The idle time plans for the state the plan in force flies to; a coarse answer is
        // in force from its own start (t_r + d), which the request's state is behind.
        let from = match self.current.as_ref() {
            Some(p) if self.answered_coarse.get() => p.transcription.ocp.initial,
            _ => state,
        };
        self.cut = self.carried.as_ref().map(|_| idle::CutRequest {
            state: from,
            factors,
        });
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
            r => {
                // A coarse answer does not stop the rival: a fine plan with more work is better.
                if let (Regeneration::Updated(_), Some(race)) = (&r, &self.race) {
                    if !self.answered_coarse.get() {
                        race.lower(self.spent_work.get());
                    }
                }
                r
            }
        }
    }

    /// The ladder: the plan's start (the delay prediction), refuse or skip the request, the
    /// first rung (the jump solve after a factor jump, else the warm solve) and its branch
    /// check, the fallbacks (the least-miss form near t_f, the continuation), then what to
    /// take when they fail.
    fn regenerate_inner(&mut self, request: InitialState, factors: ScaleFactors) -> Regeneration {
        let state = self.delayed_request(request, factors);
        if let Some(stop) = self.refused_or_skipped(request.t0_s, state, factors) {
            return stop;
        }
        self.trace_offset(state);
        let (first, direct) = self.first_rung(state, factors);
        // Only a jump solve cut short offers work during a direct first rung.
        let jump_cut_short = direct && self.carry.borrow().is_some();
        if jump_cut_short {
            // The budget cut the jump solve short: its iterate is carried into the next
            // regeneration, and the rest of this one's budget is too small for anything else.
            return match first {
                Err(e) => Regeneration::Kept(e),
                Ok(p) => self.accept(p),
            };
        }
        let (first, off_branch) = self.branch_check(first, state, factors);
        if let Err(e) = &first {
            tracing::debug!("warm solve at {:.1} s: {e}", state.t0_s);
        }
        let (result, least_miss) = match self.fallbacks(first, off_branch.is_some(), state, factors)
        {
            Fallback::Done(r) => return r,
            Fallback::Go { result, least_miss } => (result, least_miss),
        };
        let result = off_branch_if_failed(result, off_branch);
        let result = self.least_miss_if_failed(result, least_miss, state);
        match result {
            Ok(plan) => {
                let plan = self.refined(plan);
                self.accept(plan)
            }
            Err(e) => Regeneration::Kept(e),
        }
    }

    /// The request itself first: implausible factors, a non-finite state or one outside the
    /// envelope are refused before any work (the plan in force stays); within
    /// `min_remaining_s` of t_f none is attempted.
    fn refused_or_skipped(
        &self,
        request_t_s: f64,
        state: InitialState,
        factors: ScaleFactors,
    ) -> Option<Regeneration> {
        let Some(prev) = self.current.as_ref() else {
            return Some(Regeneration::Kept(PlanError::NoPlan));
        };
        let mut target = prev.transcription.ocp.clone();
        target.initial = clamp_command(&target.limits, state);
        target.factors = factors;
        if let Err(e) = target.validate() {
            return Some(Regeneration::Kept(PlanError::Problem(e)));
        }
        // Judged at the request's t_r, whatever the plan's start: the delay prediction must
        // not cost a flight its last regeneration.
        let remaining_s = prev.tf_s() - request_t_s;
        (remaining_s < self.settings.min_remaining_s).then_some(Regeneration::Skipped(
            Skip::TerminalPhase {
                remaining_s,
                min_remaining_s: self.settings.min_remaining_s,
            },
        ))
    }

    /// The vehicle's offset from the plan in force at t_k (a debug trace).
    fn trace_offset(&self, state: InitialState) {
        if tracing::enabled!(tracing::Level::DEBUG) {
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
    }

    /// The jump solve after a factor jump (the plain warm solve would fail, see
    /// `direct_factor_change`), when resuming a carried one or as a race's rival, else the
    /// warm solve; and whether it was the jump solve.
    fn first_rung(
        &self,
        state: InitialState,
        factors: ScaleFactors,
    ) -> (Result<Plan, PlanError>, bool) {
        if !self.jump_first_rung(factors) {
            return (self.warm_solve(state, factors), false);
        }
        let jump = self.factor_jump(factors);
        let r = self.jump_solve(state, factors).map_err(|e| match e {
            PlanError::NotConverged { mut stats, .. } => {
                stats.message = format!(
                    "a factor moved by {:.0} % from the plan's; the stretched solve: {}",
                    100.0 * jump,
                    stats.message
                );
                PlanError::not_converged(*stats)
            }
            other => other,
        });
        (r, true)
    }

    /// Whether the first rung is the jump solve: after a factor jump of more than
    /// `direct_factor_change` from the plan the solve starts from, when resuming a carried
    /// jump solve, or as the rival of a race.
    fn jump_first_rung(&self, factors: ScaleFactors) -> bool {
        let c = &self.settings.continuation;
        let resume_jump = matches!(self.carried, Some((_, Stage::Jump | Stage::JumpCoarse)));
        let jumped =
            c.direct_factor_change > 0.0 && self.factor_jump(factors) > c.direct_factor_change;
        c.enabled && (self.jump_first || resume_jump || jumped)
    }

    /// The largest relative change of a factor from the plan the solve starts from.
    fn factor_jump(&self, factors: ScaleFactors) -> f64 {
        self.source()
            .map_or(0.0, |p| factor_change(p.factors, factors))
    }

    /// A warm plan that left the branch of the plan in force is held back (the second
    /// value) while the continuation looks for the branch's optimum.
    fn branch_check(
        &self,
        first: Result<Plan, PlanError>,
        state: InitialState,
        factors: ScaleFactors,
    ) -> (Result<Plan, PlanError>, Option<Plan>) {
        match first {
            Ok(p)
                if self.settings.continuation.enabled
                    && self.left_the_branch(&p, state, factors) =>
            {
                let mut stats = p.stats.clone();
                stats.message = format!(
                    "the warm solve left the branch of the plan in force (final mass {:.0} kg)",
                    p.trajectory.final_mass_kg()
                );
                (Err(PlanError::not_converged(stats)), Some(p))
            }
            other => (other, None),
        }
    }

    /// After a failed first rung: near t_f the least-miss form (taken at once when its miss
    /// is acceptable, else kept for later), then the continuation.
    fn fallbacks(
        &mut self,
        first: Result<Plan, PlanError>,
        off_branch: bool,
        state: InitialState,
        factors: ScaleFactors,
    ) -> Fallback {
        let continuation = self.settings.continuation.enabled;
        let cap = self.settings.continuation.max_total_iterations;
        let terminal = self.in_terminal_phase(state.t0_s);
        let mut least_miss = None;
        let result = match first {
            Err(PlanError::NotConverged { stats, .. }) if off_branch => {
                self.continuations(state, factors, *stats, cap)
            }
            Err(PlanError::NotConverged { stats, .. }) if terminal || continuation => {
                if terminal {
                    match self.warm_solve_form(state, factors, true) {
                        Ok(p) if self.miss_acceptable(&p) || !continuation => {
                            return Fallback::Done(self.accept(p));
                        }
                        Ok(p) => least_miss = Some(p),
                        Err(_) => {}
                    }
                }
                if !continuation {
                    return Fallback::Done(Regeneration::Kept(PlanError::not_converged(*stats)));
                }
                self.jump_then_continuations(state, factors, *stats, cap)
            }
            other => other,
        };
        Fallback::Go { result, least_miss }
    }

    /// Whether a plan starting at `t0_s` is in the terminal phase of the plan in force, where
    /// a failed warm solve falls back on the least-miss form (`terminal_phase_s`, on while
    /// `terminal_penalty` > 0).
    fn in_terminal_phase(&self, t0_s: f64) -> bool {
        self.settings.terminal_penalty > 0.0
            && self
                .current
                .as_ref()
                .is_some_and(|p| p.tf_s() - t0_s < self.settings.terminal_phase_s)
    }

    /// The least-miss plan when everything else failed, if it misses by less than the
    /// vehicle deviates from the plan in force.
    fn least_miss_if_failed(
        &self,
        result: Result<Plan, PlanError>,
        least_miss: Option<Plan>,
        state: InitialState,
    ) -> Result<Plan, PlanError> {
        match (result, least_miss) {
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
        self.clear_deviations();
        Regeneration::Updated(stats)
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

/// What the fallbacks of a failed first rung came to: the regeneration's end, or a result
/// to go on with and the least-miss plan kept for the case that it failed.
enum Fallback {
    Done(Regeneration),
    Go {
        result: Result<Plan, PlanError>,
        least_miss: Option<Plan>,
    },
}

/// The off-branch warm plan when the continuation failed too: a plan, if not the branch's.
fn off_branch_if_failed(
    result: Result<Plan, PlanError>,
    off_branch: Option<Plan>,
) -> Result<Plan, PlanError> {
    match (result, off_branch) {
        (Err(_), Some(mut p)) => {
            p.stats.message = format!(
                "{}; the continuation failed, so it is taken",
                p.stats.message
            );
            Ok(p)
        }
        (r, _) => r,
    }
}

/// `p`'s state and command at `state.t0_s` (interpolated), with the command fixed where
/// `state` fixes it.
fn predicted_state(p: &Plan, state: InitialState) -> InitialState {
    let on = p.state_at(state.t0_s);
    InitialState {
        throttle: state.throttle.and(on.throttle),
        alpha_rad: state.alpha_rad.and(on.alpha_rad),
        ..on
    }
}

/// The largest relative change of any scale factor from `from` to `to`: what decides a
/// factor jump (`ContinuationSettings::direct_factor_change`).
pub fn factor_change(from: ScaleFactors, to: ScaleFactors) -> f64 {
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    rel(to.thrust, from.thrust)
        .max(rel(to.drag, from.drag))
        .max(rel(to.lift, from.lift))
}

/// An overshoot of the soft path-angle bound below this [rad] is the solver's tolerance.
const PATH_ANGLE_REPORT_RAD: f64 = 1e-5;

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
