//! Which estimates the planner takes, which of them a regeneration is due at, and that
//! regeneration once its factors and command are there.

use super::StepError;
use super::{Input, PlannerNode, Solve};
use crate::horizon::RecedingPlanner;
use crate::problem::InitialState;
use crate::schedule::Schedule;
use ascent_model::ScaleFactors;
use ascent_msgs::{Estimate, EstimatorStatus, ModelFactors};
use ascent_runtime::Reaction;

impl PlannerNode {
    /// Keeps the factors of `f`'s time (and whether they are identified) for the
    /// regeneration of that step.
    pub(super) fn take_factors(&mut self, f: &ModelFactors) {
        let k = ScaleFactors {
            thrust: f.k_thrust,
            drag: f.k_drag,
            lift: f.k_lift,
        };
        self.factors_at
            .insert(f.header.sim_time_s.to_bits(), (k, f.converged));
    }

    /// `work` on the planner, on a thread of its own; its result comes back as an input.
    pub(super) fn solve(
        &mut self,
        work: impl FnOnce(&mut RecedingPlanner) -> Solve + Send + 'static,
    ) -> Result<(), StepError> {
        let mut planner = self.planner.take().expect("no solve running");
        let results = self.results.clone();
        std::thread::Builder::new()
            .name("planner-solve".into())
            .spawn(move || {
                let solve = work(&mut planner);
                results.send(Input::Solved(Box::new((planner, solve))));
            })
            .map_err(StepError::Thread)?;
        Ok(())
    }

    /// Take the estimates waiting, in order, while no solve runs: a due one waits for its
    /// factors and command, then is solved. `Stepped` once a due estimate is taken (the
    /// step timeout then bounds the wait for its inputs); `Repeat` for an estimate of a step
    /// already seen (lockstep retransmission: the answer it waits for may have been lost).
    pub(super) fn go_on(&mut self) -> Result<Reaction, StepError> {
        let mut reaction = Reaction::Ignored;
        while self.planner.is_some() {
            if self.due.is_some() {
                if !self.regenerate_if_ready()? {
                    break;
                }
                continue;
            }
            let Some(est) = self.next_estimate() else {
                break;
            };
            if !self.realtime && self.last_step.is_some_and(|s| est.step <= s) {
                if reaction == Reaction::Ignored {
                    reaction = Reaction::Repeat;
                }
                continue;
            }
            self.last_step = Some(est.step);
            self.observe(&est);
            if let Some(request) = self.due_request(&est) {
                self.due = Some((request, est));
                reaction = Reaction::Stepped;
            }
        }
        Ok(reaction)
    }

    /// The next estimate to take (realtime: the newest; the others still count in the
    /// deviation window).
    fn next_estimate(&mut self) -> Option<Estimate> {
        let mut est = self.backlog.pop_front()?;
        if self.realtime {
            while let Some(e) = self.backlog.pop_front() {
                self.observe(&est);
                est = e;
            }
        }
        Some(est)
    }

    /// The estimate's deviation from the plan in force (`RecedingPlanner::observe`).
    fn observe(&mut self, est: &Estimate) {
        if let (Some(p), EstimatorStatus::Ok | EstimatorStatus::Coasting) =
            (self.planner.as_mut(), est.status)
        {
            p.observe(
                est.header.sim_time_s,
                est.altitude_m,
                est.velocity_mps,
                est.path_angle_rad,
            );
        }
    }
    /// The request a regeneration due at this estimate answers (`None`: none is due; the
    /// samples of older steps are let go).
    fn due_request(&mut self, est: &Estimate) -> Option<u64> {
        let t = est.header.sim_time_s;
        if !self.joined {
            self.joined = true;
            if let Some(s) = &self.schedule {
                let step_s = if est.step > 0 {
                    t / est.step as f64
                } else {
                    0.0
                };
                let due = s.first_due_on_joining(t, step_s);
                tracing::info!(
                    t,
                    due,
                    request = s.request_of(due),
                    "joined: first estimate; first regeneration"
                );
                self.next_due = Some(due);
            }
        }
        let (Some(sched), Some(due)) = (self.schedule, self.next_due) else {
            self.factors_at.clear();
            self.commands_at.clear();
            return None;
        };
        if !Schedule::is_due(t, due) {
            // Keep those of this step and later, and the newest of each (realtime holds it).
            let (nf, nc) = (
                self.factors_at.keys().next_back().copied(),
                self.commands_at.keys().next_back().copied(),
            );
            self.factors_at
                .retain(|&bits, _| f64::from_bits(bits) >= t || Some(bits) == nf);
            self.commands_at
                .retain(|&k, _| k + 1 >= est.step || Some(k) == nc);
            return None;
        }
        self.next_due = Some(sched.next_after(Some(t)));
        Some(sched.request_of(due))
    }

    /// The due estimate's factors and command in force over the last step (realtime: the
    /// newest) once they are there; then its regeneration, on a thread of its own.
    fn regenerate_if_ready(&mut self) -> Result<bool, StepError> {
        let Some((_, est)) = &self.due else {
            return Ok(false);
        };
        let t = est.header.sim_time_s;
        let mut f = self.factors_at.get(&t.to_bits()).copied();
        let mut c = match est.step {
            0 => Some(None),
            k => self.commands_at.get(&(k - 1)).map(|c| Some(c.clone())),
        };
        if self.realtime {
            f = f
                .or(self.factors_at.values().next_back().copied())
                .or(Some((ScaleFactors::NOMINAL, false)));
            c = c.or(Some(self.commands_at.values().next_back().cloned()));
        }
        let (Some(factors), Some(command)) = (f, c) else {
            return Ok(false);
        };
        let (request, est) = self.due.take().expect("due");
        let state = InitialState {
            t0_s: t,
            h_m: est.altitude_m,
            s_m: est.range_m,
            v_mps: est.velocity_mps,
            theta_rad: est.path_angle_rad,
            m_kg: est.mass_kg,
            throttle: command.as_ref().map(|c| c.throttle),
            alpha_rad: command.as_ref().map(|c| c.alpha_rad),
        };
        self.solve(move |p| {
            let factors = p.planning_factors(factors.0, factors.1);
            let state = p.request_state(state);
            let regeneration = p.regenerate(state, factors);
            Solve::Regeneration {
                request,
                t,
                regeneration,
            }
        })?;
        Ok(true)
    }
}
