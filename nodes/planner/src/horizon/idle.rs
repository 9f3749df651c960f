//! Carried work advanced in the planner's idle time: a regeneration its budget cut short
//! leaves the planner idle from its deadline to the next one's due time (T_r − d). That
//! time goes on the same work, within [`PlannerSettings::idle_budget`], for the state the
//! next regeneration will start from, so that it starts near its optimum instead of
//! resuming the cut solve with a budget of d again (the continuation spread over cycles;
//! `docs/numerics.md`). Its plan is never flown, only carried: the next regeneration plans
//! from the state the vehicle is really in.

use super::{PlanError, PlannerSettings, RecedingPlanner, Regeneration, Stage};
use crate::problem::InitialState;
use crate::sqp::{SolveStats, SolveStatus};
use ascent_model::ScaleFactors;

/// The request a regeneration was cut short on, kept for the idle time after it.
#[derive(Debug, Clone, Copy)]
pub(super) struct CutRequest {
    pub state: InitialState,
    pub factors: ScaleFactors,
}

/// What the idle time did with the carried work.
#[derive(Debug, Clone, PartialEq)]
pub enum Advance {
    /// The plan for the predicted start converged (or is acceptable); the next
    /// regeneration starts from it.
    Converged(SolveStats),
    /// The idle budget ran out too; the progress is carried.
    Carried(SolveStats),
    /// The ladder failed within the idle budget; the carried work stays as it was.
    Failed(SolveStats),
}

impl Advance {
    /// The outcome in a word, for logs.
    pub fn outcome(&self) -> &'static str {
        match self {
            Advance::Converged(_) => "converged",
            Advance::Carried(_) => "carried",
            Advance::Failed(_) => "failed",
        }
    }

    pub fn stats(&self) -> &SolveStats {
        match self {
            Advance::Converged(s) | Advance::Carried(s) | Advance::Failed(s) => s,
        }
    }
}

impl RecedingPlanner {
    /// Whether there is carried work for the idle time to advance.
    pub fn has_idle_work(&self) -> bool {
        self.cut.is_some() && self.carried.is_some() && self.settings.idle_budget.is_some()
    }

    /// Advance the carried work within the idle budget, towards the next regeneration, due
    /// at `next_request_s`: the same ladder as a regeneration, from the work it carried, for
    /// the cut request's state carried on to the next one's plan start (t_next + d) the way
    /// the delay prediction carries it over d ([`RecedingPlanner::delayed_request`]: the
    /// request's factors, the command of the plan in force with the tracker's offset held).
    /// Until then the vehicle flies the plan in force, so the cut request's own start is
    /// behind it by the time the next regeneration begins. `None` when there is nothing to
    /// advance. The plan in force and the deviation window are left as they were.
    pub fn advance_carried(&mut self, next_request_s: f64) -> Option<Advance> {
        if !self.has_idle_work() {
            return None;
        }
        let (cut, idle) = (self.cut?, self.settings.idle_budget?);
        let in_force = self.current.clone();
        let deviations = self.deviations.clone();
        let carried_before = self.carried.clone();
        let (budget, delay) = (self.settings.budget, self.settings.delay_prediction_s);
        self.settings.budget = idle;
        self.settings.delay_prediction_s = delay + (next_request_s - cut.state.t0_s).max(0.0);
        self.idle = true;
        let r = self.regenerate(cut.state, cut.factors);
        self.idle = false;
        self.settings.budget = budget;
        self.settings.delay_prediction_s = delay;
        self.deviations = deviations;
        let not_run = |why: String| SolveStats::not_run(SolveStatus::Diverged, why);
        let advance = match r {
            Regeneration::Updated(stats) => {
                let plan = std::mem::replace(&mut self.current, in_force).expect("updated");
                self.carried = Some((plan, Stage::Continuation));
                Advance::Converged(stats)
            }
            Regeneration::Kept(PlanError::NotConverged { stats, .. }) if self.carried.is_some() => {
                Advance::Carried(*stats)
            }
            Regeneration::Kept(PlanError::NotConverged { stats, .. }) => Advance::Failed(*stats),
            Regeneration::Kept(e) => Advance::Failed(not_run(e.to_string())),
            Regeneration::Skipped(s) => Advance::Failed(not_run(s.to_string())),
        };
        if let Advance::Failed(_) = advance {
            // The ladder failed within the idle budget (or was refused): the work stays.
            self.carried = carried_before;
        }
        // A converged plan is the next regeneration's start; other work stays the cut
        // request's.
        self.cut = (!matches!(advance, Advance::Converged(_))).then_some(cut);
        Some(traced(advance, cut.state.t0_s))
    }
}

/// `advance` after an info event with its outcome and work (the planner node's log).
fn traced(advance: Advance, t_r: f64) -> Advance {
    let s = advance.stats();
    tracing::info!(
        t_r,
        work = s.work,
        iterations = s.iterations,
        "carried work advanced in the idle time: {} ({})",
        advance.outcome(),
        s.message
    );
    advance
}

/// The idle budget of a schedule: the time from a regeneration's budget to the next one's
/// due time, less `margin_s` (the last QP is not interrupted, and the next request must
/// find the planner free), in the form of `budget` (wall time, or work at its rate). `None`
/// when no time is left or the regeneration has no budget.
pub fn idle_budget(
    settings: &PlannerSettings,
    period_s: f64,
    budget_s: f64,
    speed: f64,
    margin_s: f64,
) -> Option<super::Budget> {
    let idle_s = period_s - budget_s - margin_s;
    let b = settings.budget;
    if idle_s <= 0.0 || (b.wall_s.is_none() && b.work.is_none()) {
        return None;
    }
    Some(match b.work {
        Some(_) => super::Budget::work_for(idle_s, b.work_per_s),
        None => super::Budget {
            wall_s: Some(idle_s / speed),
            ..b
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::horizon::Budget;

    /// T_r 5 s, a budget of 1 s and a margin of 0.5 s leave 3.5 s: work at the budget's rate
    /// (lockstep), wall time at the session's speed (realtime); none without a budget or
    /// time.
    #[test]
    fn the_idle_budget_is_what_the_period_leaves_in_the_form_of_the_budget() {
        let with = |budget| PlannerSettings {
            budget,
            ..PlannerSettings::default()
        };
        let work = with(Budget::work_for(1.0, 450.0));
        assert_eq!(
            idle_budget(&work, 5.0, 1.0, 1.0, 0.5).and_then(|b| b.work),
            Some(3.5 * 450.0)
        );
        let wall = with(Budget {
            wall_s: Some(0.45),
            ..Budget::default()
        });
        let b = idle_budget(&wall, 5.0, 1.0, 2.0, 0.5).expect("idle time");
        assert_eq!((b.wall_s, b.work), (Some(1.75), None));
        assert_eq!(
            idle_budget(&with(Budget::default()), 5.0, 1.0, 1.0, 0.5),
            None
        );
        assert_eq!(idle_budget(&work, 1.5, 1.0, 1.0, 0.5), None);
    }
}
