//! The continuation ladder: the factors and the first node moved from the plan's to the
//! requested ones step by step, on the shifted mesh and then on a fresh one.

use super::budget::{add_work, set_work};
use super::{
    clamp_command, factor_change, predicted_state, AttemptStage, Plan, PlanError, RecedingPlanner,
    Stage,
};
use crate::problem::InitialState;
use crate::solution::Trajectory;
use crate::sqp::{SolveStats, SolveStatus, SqpSettings};
use crate::transcription::{Transcription, TIME_UNIT};
use ascent_model::ScaleFactors;

impl RecedingPlanner {
    /// After a failed warm solve on the branch of the plan in force: where only the state
    /// moved (the factors within `branch_factor_change` of the plan's), the jump solve first
    /// (`ContinuationSettings::jump_fallback`); then, if it failed within the budget, the
    /// continuations, which also follow the factors where they moved. `first` is the failed
    /// warm solve; a plan or an error counts its work.
    pub(super) fn jump_then_continuations(
        &self,
        state: InitialState,
        factors: ScaleFactors,
        first: SolveStats,
        cap: usize,
    ) -> Result<Plan, PlanError> {
        let factors_moved = self.source().is_some_and(|p| {
            factor_change(p.factors, factors) > self.settings.branch_factor_change
        });
        if !self.settings.continuation.jump_fallback || factors_moved {
            return self.continuations(state, factors, first, cap);
        }
        let mut total = first;
        match self.jump_solve(state, factors) {
            Ok(mut plan) => {
                add_work(&mut total, &plan.stats);
                set_work(&mut plan.stats, &total);
                return Ok(plan);
            }
            Err(PlanError::NotConverged { mut stats, .. }) => {
                add_work(&mut total, &stats);
                if self.budget_spent() {
                    stats.message =
                        format!("the jump solve after the warm solve: {}", stats.message);
                    set_work(&mut stats, &total);
                    return Err(PlanError::not_converged(*stats));
                }
                tracing::debug!("jump solve at {:.1} s: {}", state.t0_s, stats.message);
            }
            Err(e) => tracing::debug!("jump solve at {:.1} s: {e}", state.t0_s),
        }
        self.continuations(state, factors, total, cap)
    }

    /// The continuation on the shifted mesh and, if it fails, the same on a fresh uniform
    /// mesh over the remaining horizon with what is left of the `cap` iterations; `first`
    /// is the failed warm solve.
    pub(super) fn continuations(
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

    /// The continuation of [`ContinuationSettings`](super::ContinuationSettings) from the
    /// current plan to `state` and `factors`; `first` is the failed plain warm solve (its
    /// figures are added in).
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
            let stage = if remesh {
                AttemptStage::FreshMeshContinuation
            } else {
                AttemptStage::Continuation
            };
            let r = self.solve_within((stage, a_try), &mut tr, &w0, Some((&lambda, &mu)), &sqp);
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
        if let Some(tr) = handed_on {
            // Should the budget end the regeneration, the last step handed on (data
            // blended at a) is the next one's start.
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
            self.offer_carry(plan, Stage::Continuation, a);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::{PlanLimits, PlanningMargins};
    use ascent_model::Vehicle;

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
