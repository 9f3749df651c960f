//! The warm start (7)-(9) on the shifted mesh, the warm solve from it, and the jump solve
//! that follows a factor jump at once.

use super::budget::{add_work, set_work};
use super::{clamp_command, AttemptStage, Plan, PlanError, RecedingPlanner, Stage};
use crate::mesh::Mesh;
use crate::problem::InitialState;
use crate::sqp::{SolveStatus, SqpSettings};
use crate::transcription::{Transcription, TIME_UNIT};
use ascent_model::ScaleFactors;

/// P_k on the shifted mesh with its warm start (7)-(9): decision vector and constraint
/// multipliers (equality, inequality).
#[derive(Debug, Clone)]
pub struct WarmProblem {
    pub transcription: Transcription,
    pub w0: Vec<f64>,
    pub lambda0: Vec<f64>,
    pub mu0: Vec<f64>,
}

impl RecedingPlanner {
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
            max_work: b.work.map(|m| m * WARM_BUDGET_SHARE),
            time_budget_s: b.wall_s.map(|w| w * WARM_BUDGET_SHARE),
            ..self.settings.warm
        };
        let stage = if l1_terminal {
            AttemptStage::LeastMiss
        } else {
            AttemptStage::Warm
        };
        let r = self.solve_within((stage, 1.0), &mut tr, &w0, Some((&lambda0, &mu0)), &warm);
        let r = if self.on_its_way(&r) {
            // Nearly feasible at its share: it goes on with the rest of the budget.
            let mut rest = self.solve_within(
                (AttemptStage::WarmContinued, 1.0),
                &mut tr,
                &r.w,
                Some((&r.lambda, &r.mu)),
                &self.settings.warm,
            );
            let mut total = r.stats;
            add_work(&mut total, &rest.stats);
            set_work(&mut rest.stats, &total);
            rest
        } else {
            r
        };
        if !l1_terminal && self.on_its_way_when_spent(&r) {
            // Nearly feasible when the budget ran out: the next regeneration goes on from it.
            self.offer_carry(
                Plan::iterate(tr.clone(), r.clone(), factors),
                Stage::Continuation,
                1.0,
            );
        }
        Plan::from_solve(tr, r, factors)
    }

    /// Whether a warm solve that the budget stopped had come close to a plan.
    fn on_its_way_when_spent(&self, r: &crate::sqp::SqpResult) -> bool {
        r.stats.status == SolveStatus::TimeBudget
            && r.stats.iterations > 0
            && r.stats.max_violation <= self.settings.continuation.carry_violation
            && r.w.iter().all(|v| v.is_finite())
    }

    /// Whether a solve cut short by its share of the budget is close enough to a plan to
    /// go on with the rest: nearly feasible (`carry_violation`), and budget left.
    fn on_its_way(&self, r: &crate::sqp::SqpResult) -> bool {
        self.on_its_way_when_spent(r) && !self.out_of_time()
    }

    /// P_k after a factor jump, solved at once: the plan in force on a fresh uniform mesh,
    /// stretched to the horizon [`crate::jump::energy_rate_horizon`] predicts, with the
    /// continuation's SQP settings (made for starts far from the optimum). It is solved
    /// first on the coarse mesh of `jump_coarse_*`, then from that optimum (with its
    /// multipliers) on the planner's mesh. A jump solve carried from the last regeneration
    /// resumes its stage from its iterate and multipliers, shifted to the new state, with
    /// its own horizon.
    pub(super) fn jump_solve(
        &self,
        state: InitialState,
        factors: ScaleFactors,
    ) -> Result<Plan, PlanError> {
        let prev = self.source().ok_or(PlanError::NoPlan)?;
        let resumed = match self.carried {
            Some((_, s @ (Stage::Jump | Stage::JumpCoarse))) => Some(s),
            _ => None,
        };
        let (mut fine, mut w0, lambda0, mu0) =
            self.warm_start(state, factors, resumed.is_none(), false)?;
        let horizon = crate::jump::energy_rate_horizon(
            &self.vehicle,
            &prev.trajectory,
            state.t0_s,
            prev.factors,
            factors,
        );
        if let (Some(h), None) = (horizon, resumed) {
            let l = &fine.ocp.limits;
            let h = h.clamp(l.horizon_min_s, l.horizon_max_s);
            w0[fine.t()] = h / TIME_UNIT;
            fine.ocp.full_rate_share = self.full_rate_share(h);
        }
        let coarse_mesh = self.jump_coarse_mesh(w0[fine.t()] * TIME_UNIT)?;
        // The first stage: resumed as carried, else on the coarse mesh (if set).
        let (stage, mut tr, w, multipliers) = match (resumed, coarse_mesh) {
            (Some(stage), _) => (stage, fine, w0, Some((lambda0, mu0))),
            (None, Some(mesh)) => {
                let coarse = Transcription::new(fine.ocp.clone(), mesh);
                let w = crate::refine::transfer(&fine, &w0, &coarse);
                (Stage::JumpCoarse, coarse, w, None)
            }
            (None, None) => (Stage::Jump, fine, w0, None),
        };
        let multipliers = multipliers.as_ref().map(|(l, m)| (&l[..], &m[..]));
        // Resuming the fine stage under a coarse answer: that plan re-solved first, the
        // answer if the budget cuts the fine stage again.
        let rewarmed = match resumed {
            Some(Stage::Jump) => self.coarse_rewarmed(state, factors),
            _ => None,
        };
        let r = match self.jump_stage(stage, &mut tr, &w, multipliers, factors) {
            Ok(r) => r,
            Err(cut) => return self.rewarmed_answer(rewarmed, cut),
        };
        let (tr, r) = if stage == Stage::JumpCoarse && r.stats.status.is_plan() {
            self.resolved_lead(tr, r, factors)?
        } else {
            (tr, r)
        };
        let fine_plan = if stage == Stage::Jump || !r.stats.status.is_plan() {
            Plan::from_solve(tr, r, factors)?
        } else {
            match self.fine_stage(&tr, &r, factors) {
                Ok(p) => p,
                Err(cut) => return self.coarse_answer(tr, r, factors, cut),
            }
        };
        // The fine stage ended at loosened tolerances: the full ones before it is a plan.
        if self.settings.continuation.jump_fine_loosening > 1.0 {
            self.polished(fine_plan)
        } else {
            Ok(fine_plan)
        }
    }

    /// The second stage of the jump solve: the coarse optimum `r` (on `coarse`) moved onto
    /// the planner's mesh and solved there; its work counts both stages, whether it ends in
    /// a plan or is cut short (Table 5 (+,+,−) in realtime had reported 0.40 s of 0.94 s).
    fn fine_stage(
        &self,
        coarse: &Transcription,
        r: &crate::sqp::SqpResult,
        factors: ScaleFactors,
    ) -> Result<Plan, PlanError> {
        let mesh = Mesh::uniform(self.settings.mesh_intervals, self.settings.mesh_degree)?;
        let mut fine = Transcription::new(coarse.ocp.clone(), mesh);
        let w = crate::refine::transfer(coarse, &r.w, &fine);
        let (l, m) = crate::refine::transfer_multipliers(coarse, &r.lambda, &r.mu, &fine);
        let both_stages = |fine: &mut crate::sqp::SolveStats| {
            let mut total = r.stats.clone();
            add_work(&mut total, fine);
            set_work(fine, &total);
        };
        let mut r2 = match self.jump_stage(Stage::Jump, &mut fine, &w, Some((&l, &m)), factors) {
            Ok(r2) => r2,
            Err(PlanError::NotConverged { mut stats, .. }) => {
                both_stages(&mut stats);
                return Err(PlanError::not_converged(*stats));
            }
            Err(e) => return Err(e),
        };
        both_stages(&mut r2.stats);
        Plan::from_solve(fine, r2, factors)
    }

    /// The answer at the deadline when the budget cut the fine stage short: the coarse
    /// optimum `r` (on `coarse`), if every interval that begins within
    /// `jump_coarse_answer_s` of its start — the part flown until the next regeneration's
    /// plan — re-integrates within `refine_tolerance`; it is `Acceptable` with the work of
    /// both stages, and the fine stage's iterate (already offered) stays carried. Otherwise,
    /// or when the fine stage failed within the budget, its error `cut` stands.
    fn coarse_answer(
        &self,
        coarse: Transcription,
        r: crate::sqp::SqpResult,
        factors: ScaleFactors,
        cut: PlanError,
    ) -> Result<Plan, PlanError> {
        let (span_s, tol) = (
            self.settings.continuation.jump_coarse_answer_s,
            self.settings.refine_tolerance,
        );
        let PlanError::NotConverged { stats, .. } = &cut else {
            return Err(cut);
        };
        let cut_by_budget = stats.status == SolveStatus::TimeBudget || self.budget_spent();
        if span_s <= 0.0 || tol <= 0.0 || !cut_by_budget || self.carry.borrow().is_none() {
            return Err(cut);
        }
        let worst = self
            .flown_errors(&coarse, &r.w)
            .into_iter()
            .fold(0.0, f64::max);
        if worst > tol {
            tracing::debug!(
                t0 = coarse.ocp.initial.t0_s,
                worst,
                "the coarse optimum is not taken: an interval flown before the next plan is not resolved"
            );
            return Err(cut);
        }
        // Its own figures, with the work of both stages.
        let mut answer = r;
        set_work(&mut answer.stats, stats);
        answer.stats.status = SolveStatus::Acceptable;
        answer.stats.message = format!(
            "the jump's coarse-mesh optimum at the deadline (worst error {worst:.1e} over its first {span_s:.0} s); the fine stage is carried"
        );
        self.answered_coarse.set(true);
        Plan::from_solve(coarse, answer, factors)
    }

    /// Whether the plan in force is a coarse answer: every interval of the coarse degree
    /// (`jump_coarse_degree`, where it differs from the planner's `mesh_degree`).
    fn coarse_in_force(&self) -> bool {
        let n = self.settings.continuation.jump_coarse_degree;
        n != self.settings.mesh_degree
            && self
                .current
                .as_ref()
                .is_some_and(|p| p.mesh().degrees().iter().all(|&d| d == n))
    }

    /// The coarse answer in force re-solved warm for `state` on its own shifted mesh, while
    /// the fine stage is carried: a plan to answer with if the budget cuts the resumed fine
    /// stage again, when the part of it flown until the next plan re-integrates within
    /// `refine_tolerance` (the rule of [`RecedingPlanner::coarse_answer`]). Its work counts
    /// in the regeneration's budget, the fine stage gets the rest.
    fn coarse_rewarmed(&self, state: InitialState, factors: ScaleFactors) -> Option<Plan> {
        let tol = self.settings.refine_tolerance;
        // The idle time finishes the fine stage: its plan is carried, never flown.
        if self.idle
            || !self.coarse_in_force()
            || self.settings.continuation.jump_coarse_answer_s <= 0.0
        {
            return None;
        }
        let prev = self.current.as_ref()?;
        let (mut tr, w0, l0, m0) = self
            .warm_start_from(prev, state, factors, false, false)
            .ok()?;
        // The whole budget if it needs it (not the warm solve's share): a fine stage resumed
        // from a carried one has needed more than a budget, and this plan is the answer then
        // ((+,+,−) at 5 s in flight: 323 of 450 reference iterations, the fine stage 122).
        let mut r = self.solve_within(
            (AttemptStage::Warm, 1.0),
            &mut tr,
            &w0,
            Some((&l0, &m0)),
            &self.settings.warm,
        );
        if !r.stats.status.is_plan() {
            return None;
        }
        let worst = self.flown_errors(&tr, &r.w).into_iter().fold(0.0, f64::max);
        tracing::debug!(
            t0 = state.t0_s,
            worst,
            "the coarse answer in force re-solved: {:?} in {} iterations",
            r.stats.status,
            r.stats.iterations
        );
        if worst > tol {
            return None;
        }
        r.stats.status = SolveStatus::Acceptable;
        r.stats.message = format!(
            "the coarse answer in force re-solved (worst error {worst:.1e} over its first {:.0} s); the fine stage is carried",
            self.settings.continuation.jump_coarse_answer_s
        );
        Plan::from_solve(tr, r, factors).ok()
    }

    /// The answer when the resumed fine stage ended without a plan (`cut`): the re-solved
    /// coarse answer if there is one and the budget cut the fine stage (whose iterate is
    /// then carried), with the work of both solves; else the cut.
    fn rewarmed_answer(&self, rewarmed: Option<Plan>, cut: PlanError) -> Result<Plan, PlanError> {
        let (Some(mut plan), PlanError::NotConverged { stats, .. }) = (rewarmed, &cut) else {
            return Err(cut);
        };
        if stats.status != SolveStatus::TimeBudget {
            return Err(cut);
        }
        let mut total = plan.stats.clone();
        add_work(&mut total, stats);
        set_work(&mut plan.stats, &total);
        self.answered_coarse.set(true);
        Ok(plan)
    }

    /// The re-integration errors of the intervals of `tr` (at its solution `w`) that begin
    /// within `jump_coarse_answer_s` of its start: the part a coarse answer flies.
    fn flown_errors(&self, tr: &Transcription, w: &[f64]) -> Vec<f64> {
        let span_s = self.settings.continuation.jump_coarse_answer_s;
        let traj = crate::solution::Trajectory::from_vector(tr, w);
        let errors = crate::solution::interval_errors(tr, &traj, self.refine_substeps());
        let t0 = tr.ocp.initial.t0_s;
        (0..tr.mesh.interval_count())
            .take_while(|&k| traj.t_s[tr.mesh.offset(k)] < t0 + span_s)
            .map(|k| errors[k])
            .collect()
    }

    /// The coarse optimum `r` (on `coarse`) with the intervals a coarse answer would fly
    /// resolved: where one of them re-integrates outside `refine_tolerance`, those
    /// intervals are refined once (`refine::next_mesh`) and the coarse stage re-solved there
    /// from its optimum and multipliers. The fine stage then starts from it, and if the
    /// budget cuts that stage it can be the answer. Its work includes the first solve's.
    fn resolved_lead(
        &self,
        coarse: Transcription,
        r: crate::sqp::SqpResult,
        factors: ScaleFactors,
    ) -> Result<(Transcription, crate::sqp::SqpResult), PlanError> {
        let (span_s, tol) = (
            self.settings.continuation.jump_coarse_answer_s,
            self.settings.refine_tolerance,
        );
        if span_s <= 0.0 || tol <= 0.0 {
            return Ok((coarse, r));
        }
        let mut errors = self.flown_errors(&coarse, &r.w);
        if errors.iter().all(|&e| e <= tol) {
            return Ok((coarse, r));
        }
        errors.resize(coarse.mesh.interval_count(), 0.0);
        let n = self.settings.continuation.jump_coarse_degree;
        let settings = crate::refine::RefineSettings {
            tolerance: tol,
            min_degree: n,
            max_degree: n,
            ..Default::default()
        };
        let Some(mesh) = crate::refine::next_mesh(&coarse.mesh, &errors, &settings)? else {
            return Ok((coarse, r));
        };
        let mut tr = Transcription::new(coarse.ocp.clone(), mesh);
        let w = crate::refine::transfer(&coarse, &r.w, &tr);
        let (l, m) = crate::refine::transfer_multipliers(&coarse, &r.lambda, &r.mu, &tr);
        let mut r2 = self.jump_stage(Stage::JumpCoarse, &mut tr, &w, Some((&l, &m)), factors)?;
        tracing::debug!(
            t0 = coarse.ocp.initial.t0_s,
            worst = errors.iter().cloned().fold(0.0, f64::max),
            "the coarse optimum's lead re-solved: {} → {} nodes, {:?} in {} iterations",
            coarse.n_nodes,
            tr.n_nodes,
            r2.stats.status,
            r2.stats.iterations
        );
        let mut total = r.stats.clone();
        add_work(&mut total, &r2.stats);
        if !r2.stats.status.is_plan() {
            // The fine stage starts from the first optimum, as without the re-solve.
            let mut r = r;
            set_work(&mut r.stats, &total);
            return Ok((coarse, r));
        }
        set_work(&mut r2.stats, &total);
        Ok((tr, r2))
    }

    /// One stage of the jump solve; cut short by the budget, its iterate is offered for
    /// the next regeneration to resume and the stage ends in an error.
    fn jump_stage(
        &self,
        stage: Stage,
        tr: &mut Transcription,
        w0: &[f64],
        multipliers: Option<(&[f64], &[f64])>,
        factors: ScaleFactors,
    ) -> Result<crate::sqp::SqpResult, PlanError> {
        // Far from any optimum the plain QP is infeasible and trying it first wastes the
        // iteration (the Table 3 jump's coarse stage: 41 iterations against 25). The fine
        // stage starts from an optimum with its multipliers, where the plain QP (half the
        // rows) is nearly always feasible: 7 % less work over 32 in-flight jumps
        // (docs/numerics.md, the factor jump).
        let near_optimum = stage == Stage::Jump && multipliers.is_some();
        let c = &self.settings.continuation;
        let loosening = match stage {
            Stage::JumpCoarse => c.jump_coarse_loosening,
            _ => c.jump_fine_loosening,
        };
        let settings = loosened(
            SqpSettings {
                plain_qp_first: near_optimum,
                ..c.sqp
            },
            loosening,
        );
        let r = self.solve_within((AttemptStage::Jump, 1.0), tr, w0, multipliers, &settings);
        let cut_short = r.stats.status == SolveStatus::TimeBudget
            && r.stats.iterations > 0
            && r.w.iter().all(|v| v.is_finite());
        if cut_short {
            // Nearly feasible on the planner's mesh, it is as good as a plan cut short: the
            // next regeneration goes on with the warm solve (a resumed jump solve restarts
            // the continuation's globalisation, and stalled at 7e-9 under Table 3 at 1 s).
            let near = stage == Stage::Jump
                && r.stats.max_violation <= self.settings.continuation.carry_violation;
            let carried = if near { Stage::Continuation } else { stage };
            let stats = r.stats.clone();
            self.offer_carry(Plan::iterate(tr.clone(), r, factors), carried, 1.0);
            return Err(PlanError::not_converged(stats));
        }
        Ok(r)
    }

    /// The first stage's mesh of the jump solve (`jump_coarse_*`) over a horizon of
    /// `horizon_s`, if set: its lead intervals share the first `jump_coarse_lead_s` (at most
    /// half the horizon), the others the rest.
    fn jump_coarse_mesh(&self, horizon_s: f64) -> Result<Option<Mesh>, PlanError> {
        let c = &self.settings.continuation;
        let (m, n) = (c.jump_coarse_intervals, c.jump_coarse_degree);
        if m == 0 || n == 0 {
            return Ok(None);
        }
        let k = c.jump_coarse_lead_intervals.min(m - 1);
        let lead = (c.jump_coarse_lead_s / horizon_s.max(f64::MIN_POSITIVE)).min(0.5);
        if k == 0 || lead <= 0.0 {
            return Ok(Some(Mesh::uniform(m, n)?));
        }
        let fractions = (0..m)
            .map(|i| {
                if i < k {
                    lead / k as f64
                } else {
                    (1.0 - lead) / (m - k) as f64
                }
            })
            .collect();
        Ok(Some(Mesh::new(fractions, vec![n; m])?))
    }

    /// The share of a horizon of `horizon_s` over which a regeneration's plan may use the
    /// full rates (`PlanningMargins::full_rate_s`).
    fn full_rate_share(&self, horizon_s: f64) -> f64 {
        (self.settings.margins.full_rate_s / horizon_s.max(f64::MIN_POSITIVE)).min(1.0)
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
    pub(super) fn warm_start(
        &self,
        state: InitialState,
        factors: ScaleFactors,
        remesh: bool,
        l1_terminal: bool,
    ) -> Result<(Transcription, Vec<f64>, Vec<f64>, Vec<f64>), PlanError> {
        let prev = self.source().ok_or(PlanError::NoPlan)?;
        self.warm_start_from(prev, state, factors, remesh, l1_terminal)
    }

    /// [`RecedingPlanner::warm_start`] from the plan `prev`.
    #[allow(clippy::type_complexity)]
    fn warm_start_from(
        &self,
        prev: &Plan,
        state: InitialState,
        factors: ScaleFactors,
        remesh: bool,
        l1_terminal: bool,
    ) -> Result<(Transcription, Vec<f64>, Vec<f64>, Vec<f64>), PlanError> {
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
        ocp.path_angle_funnel = self.settings.path_angle_funnel;
        ocp.full_rate_share = self.full_rate_share(prev.tf_s() - state.t0_s);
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
}

/// The share of a regeneration's budget its plain warm solve may spend. Converging warm
/// solves take 3-6 iterations (about 100 QP interior-point iterations, 4 % of the 2250 a
/// T_r of 5 s buys); under Table 5 (+,−,+) at t = 10 s and 15 s one ran 53 iterations into
/// the whole budget, and the continuation that would have found the plan never started.
const WARM_BUDGET_SHARE: f64 = 0.3;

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
        lambda[tr.terminal_row(r)] = prev.lambda[old.terminal_row(r)];
    }
    (lambda, mu)
}

/// `s` with its feasibility, stationarity and objective-gap tolerances `k` times looser.
fn loosened(s: SqpSettings, k: f64) -> SqpSettings {
    SqpSettings {
        feasibility_tol: s.feasibility_tol * k,
        stationarity_tol: s.stationarity_tol * k,
        objective_gap_tol: s.objective_gap_tol * k,
        ..s
    }
}
