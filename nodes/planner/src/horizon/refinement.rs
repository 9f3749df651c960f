//! The hp refinement of a regenerated plan: re-solved on refined meshes while an interval's
//! re-integration error is too large.

use super::budget::{add_work, set_work};
use super::{AttemptStage, Plan, PlanError, RecedingPlanner};
use crate::mesh::Mesh;
use crate::solution::interval_errors;
use crate::sqp::{SolveStats, SolveStatus};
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
        let rs = self.refine_settings();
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
            let (r, solved) = self.resolve_on(&plan, mesh);
            add_work(&mut stats, &r);
            match solved {
                Some(mut p) => {
                    p.stats.message = first.clone();
                    plan = p;
                }
                None => break,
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

    /// A jump plan solved to loosened tolerances (`jump_fine_loosening`) brought to the
    /// warm solve's: re-solved on the refined mesh where an interval's error needs it (the
    /// refinement's first pass), else on its own mesh. When that re-solve does not end in a
    /// plan (the budget), the loose plan stands, `Acceptable`: it is an optimum at the fine
    /// stage's tolerances, and the plan in force was made for factors the jump has left
    /// behind (Table 6, T_r = 15 s: carrying it left the nominal plan in force for 16 s
    /// with the thrust 33 % short, the tracker saturated, and the flight was lost).
    pub(super) fn polished(&self, plan: Plan) -> Result<Plan, PlanError> {
        let rs = self.refine_settings();
        let refined_mesh = (rs.tolerance > 0.0)
            .then(|| {
                let errors = interval_errors(&plan.transcription, &plan.trajectory, rs.substeps);
                crate::refine::next_mesh(plan.mesh(), &errors, &rs)
                    .ok()
                    .flatten()
            })
            .flatten();
        let mesh = refined_mesh.unwrap_or_else(|| plan.mesh().clone());
        let (r, solved) = self.resolve_on(&plan, mesh);
        let mut stats = plan.stats.clone();
        add_work(&mut stats, &r);
        if let Some(mut p) = solved {
            let work = stats;
            stats = p.stats.clone();
            set_work(&mut stats, &work);
            stats.message = plan.stats.message.clone();
            p.stats = stats;
            return Ok(p);
        }
        let mut plan = plan;
        stats.status = SolveStatus::Acceptable;
        stats.message = format!(
            "{}{}at the jump's loosened tolerances (the re-solve to the full ones ran out of budget)",
            plan.stats.message,
            if plan.stats.message.is_empty() { "" } else { "; " }
        );
        plan.stats = stats;
        Ok(plan)
    }

    /// How a regenerated plan's mesh is refined. An interval over the tolerance is split,
    /// its pieces at the mesh's degree: across the pull-up the error is a kink's, which more
    /// points barely reduce (Table 3 at t = 1 s: 1.8e-2 at N = 6 and at N = 7; halved at
    /// N = 6, within 5e-3 in one pass).
    fn refine_settings(&self) -> crate::refine::RefineSettings {
        let n = self.settings.mesh_degree;
        crate::refine::RefineSettings {
            tolerance: self.settings.refine_tolerance,
            min_degree: n,
            max_degree: n,
            ..Default::default()
        }
    }

    /// The substeps of the re-integration that judges an interval's error.
    pub(super) fn refine_substeps(&self) -> usize {
        self.refine_settings().substeps
    }

    /// `plan` re-solved on `mesh` with the warm solve's settings, from its solution and
    /// multipliers moved there: the re-solve's statistics, and the new plan if it is one.
    fn resolve_on(&self, plan: &Plan, mesh: Mesh) -> (SolveStats, Option<Plan>) {
        let mut tr = Transcription::new(plan.transcription.ocp.clone(), mesh);
        let w0 = crate::refine::transfer(&plan.transcription, &plan.w, &tr);
        let (l0, m0) =
            crate::refine::transfer_multipliers(&plan.transcription, &plan.lambda, &plan.mu, &tr);
        let r = self.solve_within(
            (AttemptStage::Refinement, 1.0),
            &mut tr,
            &w0,
            Some((&l0, &m0)),
            &self.settings.warm,
        );
        tracing::debug!(
            "refinement at {:.1} s: {} → {} nodes, re-solve {:?} in {} iterations",
            plan.t0_s(),
            plan.transcription.n_nodes,
            tr.n_nodes,
            r.stats.status,
            r.stats.iterations
        );
        let stats = r.stats.clone();
        (stats, Plan::from_solve(tr, r, plan.factors).ok())
    }
}

/// Most re-solves of one regeneration's hp refinement
/// ([`PlannerSettings::refine_tolerance`](super::PlannerSettings::refine_tolerance)).
const REFINE_PASSES: usize = 3;
