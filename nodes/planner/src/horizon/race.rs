//! The jump solve raced beside the warm solve. A warm solve from a state off its plan can
//! crawl along t_f for hundreds of reference iterations, to an optimum the jump solve (the
//! plan in force on a fresh uniform mesh, coarse first) reaches in a third of them, while on
//! most requests the warm solve needs a tenth of the jump solve's work (docs/numerics.md,
//! "The jump solve raced beside the warm solve"). Neither is known in advance, so where the
//! first rung is the warm solve both ladders run, each on its own thread with the whole
//! budget, and the one that comes into force first — the least work — is taken, the
//! regeneration on this thread on a tie. Each stops once the other has finished with less
//! work than it has spent, so the outcome is that of the two run apart: deterministic in
//! lockstep, and in realtime the one that would have been flown first.

use super::{InitialState, RecedingPlanner, Regeneration};
use crate::ceiling::SharedLimit;
use ascent_model::ScaleFactors;
use std::sync::Arc;

impl RecedingPlanner {
    /// Whether this request is raced: the setting is on, the first rung is the warm solve,
    /// the plan in force is not in its terminal phase (where the warm solve's fallback is
    /// the least-miss form, which the jump solve lacks), and the plan's start is off the
    /// plan in force by more than `race_offset` (where warm solves crawl; nearer, the warm
    /// solve needs a tenth of the jump solve's work, and racing it only costs wall time).
    pub(super) fn races(&self, request: InitialState, factors: ScaleFactors) -> bool {
        let c = &self.settings.continuation;
        let terminal = self.in_terminal_phase(request.t0_s);
        if self.current.is_none()
            || !c.enabled
            || !c.jump_beside_warm
            || terminal
            || self.jump_first_rung(factors)
        {
            return false;
        }
        let start = self.delayed_request(request, factors);
        c.race_offset.exceeded(start, self.predicted_state(start))
    }

    /// The regeneration raced by its rival (the same planner with the jump solve as the
    /// first rung) on a second thread; the planner of the one taken goes on.
    pub(super) fn regenerate_raced(
        &mut self,
        state: InitialState,
        factors: ScaleFactors,
    ) -> Regeneration {
        let race = SharedLimit::new();
        let mut rival = self.rival(race.clone());
        self.race = Some(race);
        let (mine, (theirs, rival)) = std::thread::scope(|s| {
            let other = s.spawn(move || {
                let r = rival.regenerate_alone(state, factors);
                (r, rival)
            });
            let mine = self.regenerate_alone(state, factors);
            let theirs = other
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (mine, theirs)
        });
        self.race = None;
        // A coarse answer is taken only where the other ladder has no plan.
        let work = |r: &Regeneration, p: &RecedingPlanner| match r {
            Regeneration::Updated(_) if p.answered_coarse.get() => f64::MAX,
            Regeneration::Updated(_) => p.spent_work.get(),
            _ => f64::INFINITY,
        };
        let (w_mine, w_theirs) = (work(&mine, self), work(&theirs, &rival));
        tracing::debug!(
            t_r = state.t0_s,
            warm_work = w_mine,
            jump_work = w_theirs,
            "race of the warm solve and the jump solve: the {} is taken",
            if w_theirs < w_mine {
                "jump solve"
            } else {
                "warm solve"
            }
        );
        if w_theirs < w_mine {
            *self = RecedingPlanner {
                race: None,
                jump_first: false,
                ..rival
            };
            match theirs {
                Regeneration::Updated(mut stats) => {
                    stats.message = format!(
                        "the jump solve raced beside the warm solve finished first; {}",
                        stats.message
                    );
                    Regeneration::Updated(stats)
                }
                other => other,
            }
        } else {
            mine
        }
    }

    /// This planner's copy for the other thread: the same plans, carried work and deviation
    /// window, the jump solve as its first rung, in `race`.
    fn rival(&self, race: Arc<SharedLimit>) -> RecedingPlanner {
        RecedingPlanner {
            current: self.current.clone(),
            carried: self.carried.clone(),
            cut: self.cut,
            deviations: self.deviations.clone(),
            race: Some(race),
            jump_first: true,
            idle: self.idle,
            ..RecedingPlanner::new(self.vehicle.clone(), self.settings)
        }
    }
}
