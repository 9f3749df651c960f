//! hp mesh refinement (after Patterson, Hager & Rao 2015, the paper's ref. [25]): estimate
//! each interval's error by re-integrating the dynamics across it
//! ([`crate::solution::interval_errors`]); where it exceeds the tolerance, raise the
//! interval's degree by the number of points its error asks for (error ∝ N^−p), or split it
//! when that would pass the largest degree; re-solve warm from the solution interpolated
//! onto the new mesh; repeat.

use crate::mesh::{Mesh, MeshError};
use crate::problem::Ocp;
use crate::solution::{interval_errors, Trajectory};
use crate::sqp::{solve, SolveStats, SolveStatus, SqpSettings};
use crate::transcription::Transcription;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineSettings {
    /// Largest relative interval error accepted.
    pub tolerance: f64,
    pub max_passes: usize,
    /// Degree limits of an interval.
    pub min_degree: usize,
    pub max_degree: usize,
    /// RK4 sub-steps between neighbouring nodes for the error estimate.
    pub substeps: usize,
}

impl Default for RefineSettings {
    fn default() -> Self {
        RefineSettings {
            tolerance: 1e-6,
            max_passes: 12,
            min_degree: 4,
            max_degree: 12,
            substeps: 40,
        }
    }
}

/// One pass of the refinement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PassReport {
    pub intervals: usize,
    pub nodes: usize,
    pub max_error: f64,
    pub status: SolveStatus,
    pub iterations: usize,
    pub qp_solves: usize,
    pub final_mass_kg: f64,
    pub final_time_s: f64,
    pub solve_s: f64,
}

/// The next mesh, or `None` when every interval meets the tolerance.
pub fn next_mesh(
    mesh: &Mesh,
    errors: &[f64],
    s: &RefineSettings,
) -> Result<Option<Mesh>, MeshError> {
    if errors.iter().all(|&e| e <= s.tolerance) {
        return Ok(None);
    }
    let mut fractions = Vec::new();
    let mut degrees = Vec::new();
    for (k, &e) in errors.iter().enumerate() {
        let n = mesh.degrees()[k];
        let f = mesh.fractions()[k];
        if e <= s.tolerance {
            fractions.push(f);
            degrees.push(n);
            continue;
        }
        // Points needed if the error falls like N^-(points): log_N(e/tol) more of them.
        let extra = ((e / s.tolerance).ln() / (n.max(2) as f64).ln())
            .ceil()
            .max(1.0) as usize;
        if n + extra <= s.max_degree {
            fractions.push(f);
            degrees.push(n + extra);
        } else {
            // Split into as many pieces as the excess asks for (at least two).
            let pieces = ((n + extra) as f64 / s.min_degree as f64)
                .ceil()
                .clamp(2.0, 8.0) as usize;
            for _ in 0..pieces {
                fractions.push(f / pieces as f64);
                degrees.push(s.min_degree);
            }
        }
    }
    Mesh::new(fractions, degrees).map(Some)
}

/// The decision vector of `new` interpolated from a solution `w` of `old` (the old
/// polynomials evaluated at the new nodes; rates at the new collocation nodes).
pub fn transfer(old: &Transcription, w: &[f64], new: &Transcription) -> Vec<f64> {
    let s_new = new.mesh.node_positions();
    let mut out = vec![0.0; new.n_var];
    for r in 0..7 {
        let vals: Vec<f64> = (0..old.n_nodes).map(|j| w[old.x(j, r)]).collect();
        for (j, &s) in s_new.iter().enumerate() {
            out[new.x(j, r)] = old.mesh.interpolate(&vals, s);
        }
    }
    for c in 0..2 {
        let mut vals: Vec<f64> = (0..old.n_coll).map(|i| w[old.u(i, c)]).collect();
        vals.push(*vals.last().unwrap_or(&0.0));
        for i in 0..new.n_coll {
            out[new.u(i, c)] = old.mesh.interpolate(&vals, s_new[i]);
        }
    }
    out[new.t()] = w[old.t()];
    out
}

/// Solve `ocp` on `mesh` from `w0`, then refine until the interval errors meet the
/// tolerance (or the passes run out). Returns the last transcription, its solution, the
/// stats of the last solve and a report per pass.
pub fn solve_refined(
    ocp: Ocp,
    mesh: Mesh,
    w0: &[f64],
    sqp: &SqpSettings,
    s: &RefineSettings,
) -> Result<(Transcription, Vec<f64>, SolveStats, Vec<PassReport>), MeshError> {
    let mut tr = Transcription::new(ocp.clone(), mesh);
    let mut r = solve(&mut tr, w0, None, sqp);
    let mut passes = Vec::new();
    loop {
        let traj = Trajectory::from_vector(&tr, &r.w);
        let errors = interval_errors(&tr, &traj, s.substeps);
        let max_error = errors.iter().cloned().fold(0.0, f64::max);
        passes.push(PassReport {
            intervals: tr.mesh.interval_count(),
            nodes: tr.n_nodes,
            max_error,
            status: r.stats.status,
            iterations: r.stats.iterations,
            qp_solves: r.stats.qp_solves,
            final_mass_kg: traj.final_mass_kg(),
            final_time_s: traj.final_time_s(),
            solve_s: r.stats.times.total_s,
        });
        if r.stats.status != SolveStatus::Converged || passes.len() > s.max_passes {
            break;
        }
        let Some(mesh) = next_mesh(&tr.mesh, &errors, s)? else {
            break;
        };
        let new_tr = Transcription::new(ocp.clone(), mesh);
        let w = transfer(&tr, &r.w, &new_tr);
        tr = new_tr;
        r = solve(&mut tr, &w, None, sqp);
    }
    Ok((tr, r.w, r.stats, passes))
}
