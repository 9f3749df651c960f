//! A regeneration's answer on the wire: the `Reference` (when one was planned), then the
//! `PlannerStatus`.

use crate::horizon::{in_force_from, PlanError, RecedingPlanner, Regeneration};
use crate::sqp::{SolveStats, SolveStatus};
use crate::wire::{reference_msg, status_msg};
use ascent_msgs::{PlanOutcome, PlannerStatus, Reference};
use ascent_runtime::Outbox;

use super::{PlannerNode, Solve, StepError};

impl PlannerNode {
    /// A solve is back from its thread: the planner is the node's again, and its answer is
    /// published.
    pub(super) fn solved(
        &mut self,
        (planner, solve): (RecedingPlanner, Solve),
        out: &mut Outbox,
    ) -> Result<(), StepError> {
        let (answer, idle_until) = match solve {
            Solve::Offboard(r) => {
                let a = r
                    .map(|()| offboard(&planner))
                    .map_err(StepError::Offboard)?;
                (a, None)
            }
            Solve::Regeneration {
                request,
                t,
                regeneration,
            } => {
                let a = answer(&planner, request, t, self.delay_s, regeneration);
                (a, self.next_due.filter(|_| planner.has_idle_work()))
            }
            // Its outcome is in the planner's log (`RecedingPlanner::advance_carried`).
            Solve::Advance => {
                self.planner = Some(planner);
                return Ok(());
            }
        };
        self.planner = Some(planner);
        self.publish(answer, out)?;
        // The idle time up to the next regeneration goes on with the carried work; the
        // estimates that arrive meanwhile wait, as they do during a regeneration.
        if let Some(next) = idle_until {
            self.solve(move |p| {
                p.advance_carried(next);
                Solve::Advance
            })?;
        }
        Ok(())
    }

    fn publish(&mut self, a: Answer, out: &mut Outbox) -> Result<(), StepError> {
        if let Some(r) = a.reference {
            out.put(&self.references, r)?;
        }
        out.put(&self.statuses, a.status)?;
        if a.skipped {
            self.next_due = None;
        }
        Ok(())
    }
}

/// What request `request`, planned at `t`, answers (`reference`, `status`); whether the
/// schedule is over (the terminal phase skipped it).
pub struct Answer {
    pub reference: Option<Reference>,
    pub status: PlannerStatus,
    pub skipped: bool,
}

pub fn answer(
    planner: &RecedingPlanner,
    request: u64,
    t: f64,
    delay_s: f64,
    regeneration: Regeneration,
) -> Answer {
    let (mut reference, mut skipped) = (None, false);
    let status = match regeneration {
        Regeneration::Updated(stats) => {
            let plan = planner.current().expect("updated");
            // From t_r + d at the earliest (realtime: when it arrives); under a work budget
            // (lockstep), when realtime would have it.
            let from = in_force_from(&planner.settings, t, delay_s, &stats);
            reference = Some(reference_msg(plan, request, t, from));
            status_msg(
                request,
                t,
                &stats,
                (plan.trajectory.final_mass_kg(), plan.tf_s()),
                &planner.attempts(),
            )
        }
        Regeneration::Kept(PlanError::Problem(why)) => {
            tracing::warn!(t, %why, "regeneration refused; the previous reference stands");
            let refused = SolveStats::not_run(SolveStatus::Diverged, format!("refused: {why}"));
            let mut st = status_msg(request, t, &refused, (f64::NAN, f64::NAN), &[]);
            st.outcome = PlanOutcome::Refused;
            st
        }
        Regeneration::Kept(err) => {
            tracing::warn!(t, %err, "regeneration failed; the previous reference stands");
            let stats = match &err {
                PlanError::NotConverged { stats, .. } => (**stats).clone(),
                _ => SolveStats::not_run(SolveStatus::Diverged, err.to_string()),
            };
            status_msg(
                request,
                t,
                &stats,
                (f64::NAN, f64::NAN),
                &planner.attempts(),
            )
        }
        Regeneration::Skipped(reason) => {
            let skip = SolveStats::not_run(SolveStatus::Converged, reason.to_string());
            let mut st = status_msg(request, t, &skip, (f64::NAN, f64::NAN), &[]);
            st.outcome = PlanOutcome::Skipped;
            skipped = true;
            st
        }
    };
    Answer {
        reference,
        status,
        skipped,
    }
}

/// Request 0: the off-board reference from the launch state.
pub fn offboard(planner: &RecedingPlanner) -> Answer {
    let plan = planner.current().expect("solved");
    Answer {
        reference: Some(reference_msg(plan, 0, 0.0, 0.0)),
        status: status_msg(
            0,
            0.0,
            &plan.stats,
            (plan.trajectory.final_mass_kg(), plan.tf_s()),
            &[],
        ),
        skipped: false,
    }
}
