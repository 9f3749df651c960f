//! The hp refinement of a regenerated plan: re-solved on refined meshes while an interval's
//! re-integration error is too large.

use super::budget::{add_work, set_work};
use super::{AttemptStage, Plan, RecedingPlanner};
use crate::solution::interval_errors;
use crate::transcription::Transcription;

impl RecedingPlanner {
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
    pub(super) fn refined(&self, plan: Plan) -> Plan {
        let tol = self.settings.refine_tolerance;
        if tol <= 0.0 {
            return plan;
        }
        // An interval over the tolerance is split, its pieces at the mesh's degree: across
        // the pull-up the error is a kink's, which more points barely reduce (Table 3 at
        // t = 1 s: 1.8e-2 at N = 6 and at N = 7; halved at N = 6, within 5e-3 in one pass).
        let n = self.settings.mesh_degree;
        let rs = crate::refine::RefineSettings {
            tolerance: tol,
            min_degree: n,
            max_degree: n,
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
            let r = self.solve_within(
                (AttemptStage::Refinement, 1.0),
                &mut tr,
                &w0,
                Some((&l0, &m0)),
                &self.settings.warm,
            );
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
}

/// Most re-solves of one regeneration's hp refinement
/// ([`PlannerSettings::refine_tolerance`](super::PlannerSettings::refine_tolerance)).
const REFINE_PASSES: usize = 3;
