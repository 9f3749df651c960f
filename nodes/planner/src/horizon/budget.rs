//! The budget of one regeneration, the time its plan comes into force, and the bookkeeping
//! of the work its solves spend.

use super::{Attempt, AttemptStage, Carry, Plan, PlannerSettings, RecedingPlanner, Stage};
use crate::ceiling::Ceiling;
use crate::sqp::{solve_until, SolveStats, SolveStatus, SqpSettings};
use crate::transcription::Transcription;
use serde::{Deserialize, Serialize};

/// The budget of one regeneration: every solve of it (warm solve, continuation steps,
/// refinement) draws on it, and when it is spent the regeneration ends `TimeBudget` with
/// the plan in force kept (the paper's rule) and its progress carried into the next one
/// ([`RecedingPlanner::carried`]). Sessions set it to the regeneration period T_r, by
/// which the next one is due: realtime ones as wall time, lockstep and in-process ones as
/// the work it buys on the reference machine ([`Budget::work_for`]), which keeps them
/// deterministic. A plan that needs more than the delay d is late but still flown; a
/// lockstep session puts it in force when realtime would have it ([`in_force_from`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Budget {
    /// Wall time from the start of the regeneration [s].
    pub wall_s: Option<f64>,
    /// QP work of all the regeneration's solves, in reference iterations
    /// ([`crate::qp::work_weight`]).
    pub work: Option<f64>,
    /// Reference QP iterations per second of the flight computer that a work budget stands
    /// for: when a plan's work would have delivered it ([`in_force_from`]). Default
    /// [`REFERENCE_WORK_PER_S`]; `ascent bench plan` measures a machine's.
    pub work_per_s: f64,
}

impl Default for Budget {
    fn default() -> Self {
        Budget {
            wall_s: None,
            work: None,
            work_per_s: REFERENCE_WORK_PER_S,
        }
    }
}

/// Reference QP iterations per second of a whole regeneration on the reference machine.
/// First calibrated on a 2-core Xeon VM (550 iterations of 97-99-node plain QPs in
/// 1.07-1.22 s, the QPs about 90 % of the time); on the 2-core AMD EPYC the project now runs
/// on, a reference iteration costs 1.7-1.9 ms with another build at low priority (530-600
/// per second). Rounded down, so that a lockstep session is if anything later than realtime.
pub const REFERENCE_WORK_PER_S: f64 = 450.0;

/// When a regeneration planned from `t_r` with `delay_s` comes into force: t_r + d, or in a
/// session with a work budget (lockstep, in-process) later if its work would take longer
/// than d at the budget's `work_per_s` — the time realtime would have it.
pub fn in_force_from(settings: &PlannerSettings, t_r: f64, delay_s: f64, work: &SolveStats) -> f64 {
    let b = settings.budget;
    let latency = match b.work {
        Some(_) => work.work / b.work_per_s,
        None => 0.0,
    };
    t_r + delay_s.max(latency)
}

impl Budget {
    /// The work `seconds` buy on a machine of `work_per_s` reference QP iterations a second.
    pub fn work_for(seconds: f64, work_per_s: f64) -> Budget {
        Budget {
            wall_s: None,
            work: Some(seconds.max(0.0) * work_per_s),
            work_per_s,
        }
    }
}

impl RecedingPlanner {
    /// Whether the running regeneration's deadline has passed.
    pub(super) fn out_of_time(&self) -> bool {
        let d = self.settings.budget;
        let wall = match (d.wall_s, self.started.get()) {
            (Some(w), Some(t0)) => t0.elapsed().as_secs_f64() >= w,
            _ => false,
        };
        wall || d.work.is_some_and(|m| self.spent_work.get() >= m) || self.lost_the_race()
    }

    /// Whether a race's rival has finished with no more work than this regeneration has
    /// spent ([`super::race`]): it can no longer be the one taken.
    fn lost_the_race(&self) -> bool {
        self.ceiling().is_some_and(|c| c.reached(0.0))
    }

    /// The race's limit on this regeneration's work, if it is raced.
    fn ceiling(&self) -> Option<Ceiling> {
        let race = self.race.as_ref()?;
        Some(Ceiling::new(race.clone(), self.spent_work.get()))
    }

    /// One SQP solve, the `stage` rung of the ladder (at blend a, 1 outside the
    /// continuation), within what is left of the regeneration's deadline (a solve that
    /// cannot start ends `TimeBudget` at once, with the start point as its iterate). It is
    /// recorded in [`RecedingPlanner::attempts`].
    pub(super) fn solve_within(
        &self,
        (stage, blend): (AttemptStage, f64),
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
        if let Some(m) = d.work {
            let left = (m - self.spent_work.get()).max(0.0);
            s.max_work = Some(s.max_work.map_or(left, |b| b.min(left)));
        }
        let r = if self.out_of_time() || !self.room_for_an_iteration() {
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
            solve_until(tr, w0, multipliers, &s, self.ceiling().as_ref())
        };
        self.spent_work.set(self.spent_work.get() + r.stats.work);
        let final_mass_kg = final_mass_kg(tr, &r.w);
        self.attempts
            .borrow_mut()
            .push(Attempt::new(stage, blend, &r.stats, final_mass_kg));
        r
    }

    /// Whether the budget has ended the running regeneration: spent, or what is left of it
    /// too small for another SQP iteration.
    pub(super) fn budget_spent(&self) -> bool {
        self.out_of_time() || !self.room_for_an_iteration()
    }

    /// Offer `plan` (blended at `blend`, see [`super::Carry`]) as the work to carry if the
    /// budget ends this regeneration; the offer nearest the request stays.
    pub(super) fn offer_carry(&self, plan: Plan, stage: Stage, blend: f64) {
        let mut carry = self.carry.borrow_mut();
        if carry.as_ref().is_none_or(|c| blend >= c.blend) {
            *carry = Some(Carry { plan, stage, blend });
        }
    }

    /// Whether what is left of the budget buys one more SQP iteration at the rate of this
    /// regeneration's last solve (the SQP's own look-ahead, `sqp::budget_spent`, across
    /// solves): a solve that could not finish its first iteration would only overrun.
    fn room_for_an_iteration(&self) -> bool {
        let attempts = self.attempts.borrow();
        let Some(last) = attempts.iter().rev().find(|a| a.iterations > 0) else {
            return true;
        };
        let d = self.settings.budget;
        let per_iteration = |total: f64| total / last.iterations as f64;
        let work_left = d
            .work
            .is_none_or(|m| m - self.spent_work.get() >= per_iteration(last.work.unwrap_or(0.0)));
        let time_left = match (d.wall_s, self.started.get()) {
            (Some(w), Some(t0)) => w - t0.elapsed().as_secs_f64() >= per_iteration(last.time_s),
            _ => true,
        };
        work_left && time_left
    }

    pub(super) fn budget_words(&self) -> String {
        let d = self.settings.budget;
        match (d.wall_s, d.work) {
            (Some(w), Some(m)) => {
                format!("{w:.3} s of wall time or {m:.0} reference QP iterations")
            }
            (Some(w), None) => format!("{w:.3} s of wall time"),
            (None, Some(m)) => format!("{m:.0} reference QP iterations"),
            (None, None) => "none".into(),
        }
    }
}

/// m(t_f) of the iterate `w` of `tr` [kg].
fn final_mass_kg(tr: &Transcription, w: &[f64]) -> f64 {
    const MASS: usize = 4; // the state order h, s, v, θ, m (`Transcription::state_units`)
    w.get(tr.x(tr.n_nodes - 1, MASS))
        .map_or(f64::NAN, |m| m * tr.state_units()[MASS])
}

/// `stats` with the work counters of `work` (the sum over several solves).
pub(super) fn set_work(stats: &mut SolveStats, work: &SolveStats) {
    stats.iterations = work.iterations;
    stats.qp_solves = work.qp_solves;
    stats.ip_iterations = work.ip_iterations;
    stats.work = work.work;
    stats.second_order_corrections = work.second_order_corrections;
    stats.rejected_steps = work.rejected_steps;
    stats.hessian_fallbacks = work.hessian_fallbacks;
    stats.times = work.times;
}

pub(super) fn add_work(total: &mut SolveStats, s: &SolveStats) {
    total.iterations += s.iterations;
    total.qp_solves += s.qp_solves;
    total.ip_iterations += s.ip_iterations;
    total.work += s.work;
    total.second_order_corrections += s.second_order_corrections;
    total.rejected_steps += s.rejected_steps;
    total.hessian_fallbacks += s.hessian_fallbacks;
    total.times.evaluate_s += s.times.evaluate_s;
    total.times.derivatives_s += s.times.derivatives_s;
    total.times.qp_s += s.times.qp_s;
    total.times.total_s += s.times.total_s;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plan whose work takes longer than d at the budget's rate comes into force when
    /// that work would have delivered it; at twice the rate, at t_r + d.
    #[test]
    fn a_plan_comes_into_force_when_its_work_would_have_delivered_it() {
        let work = SolveStats {
            work: 900.0,
            ..SolveStats::not_run(SolveStatus::Converged, "")
        };
        let at = |work_per_s| PlannerSettings {
            budget: Budget::work_for(5.0, work_per_s),
            ..PlannerSettings::default()
        };
        assert_eq!(in_force_from(&at(450.0), 10.0, 1.0, &work), 12.0);
        assert_eq!(in_force_from(&at(900.0), 10.0, 1.0, &work), 11.0);
        assert_eq!(Budget::work_for(2.0, 300.0).work, Some(600.0));
        // Wall-time budgets (realtime) put every plan in force at t_r + d.
        let realtime = PlannerSettings {
            budget: Budget {
                wall_s: Some(0.95),
                ..Budget::default()
            },
            ..PlannerSettings::default()
        };
        assert_eq!(in_force_from(&realtime, 10.0, 1.0, &work), 11.0);
    }
}
