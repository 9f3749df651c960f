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

/// Multipliers for `new` from those of a solution on `old` (the same problem, a refined
/// mesh). The differential-form Radau defect multipliers are the costate times the LGR
/// weight of the interval's reference points (Garg et al. 2010, Λ_i = w_i p(τ_i)), so the
/// costate density Λ/w is interpolated in each old interval and multiplied by the new
/// point's weight; an interval the refinement left alone keeps its multipliers exactly.
/// The dynamic-pressure rows of an unchanged interval keep theirs, the others start at 0,
/// and the terminal rows carry over. Without them the re-solve starts as a linear program
/// whose first trust-region step leaves the converged point (measured under Table 3 at
/// t = 1 s: a 97 → 98 node re-solve ran 60 iterations to its budget).
pub fn transfer_multipliers(
    old: &Transcription,
    lambda: &[f64],
    mu: &[f64],
    new: &Transcription,
) -> (Vec<f64>, Vec<f64>) {
    let mut l_new = vec![0.0; new.n_eq];
    let mut m_new = vec![0.0; new.n_ineq];
    if lambda.len() != old.n_eq || mu.len() != old.n_ineq {
        return (l_new, m_new);
    }
    let (om, nm) = (&old.mesh, &new.mesh);
    for k in 0..nm.interval_count() {
        let (a, b) = nm.interval_bounds(k);
        let table = nm.lgr(k);
        let o = nm.offset(k);
        let (ko, _) = om.locate(0.5 * (a + b));
        let same = om.degrees()[ko] == nm.degrees()[k] && {
            let (oa, ob) = om.interval_bounds(ko);
            (oa - a).abs() < 1e-12 && (ob - b).abs() < 1e-12
        };
        let oo = om.offset(ko);
        if same {
            for j in 0..nm.degrees()[k] {
                l_new[7 * (o + j)..7 * (o + j) + 7]
                    .copy_from_slice(&lambda[7 * (oo + j)..7 * (oo + j) + 7]);
                m_new[o + j] = mu[oo + j];
            }
            continue;
        }
        for (j, &tau) in table.points.iter().enumerate() {
            let s = a + 0.5 * (tau + 1.0) * (b - a);
            let (ki, tau_old) = om.locate(s);
            let ot = om.lgr(ki);
            let oi = om.offset(ki);
            for r in 0..7 {
                // The density at the old support points (the end point repeats the last).
                let mut p: Vec<f64> = (0..ot.n)
                    .map(|i| lambda[7 * (oi + i) + r] / ot.weights[i])
                    .collect();
                p.push(*p.last().unwrap_or(&0.0));
                l_new[7 * (o + j) + r] = ot.interpolate(&p, tau_old) * table.weights[j];
            }
        }
    }
    let (te_old, te_new) = (7 * old.n_coll, 7 * new.n_coll);
    l_new[te_new..te_new + 3].copy_from_slice(&lambda[te_old..te_old + 3]);
    m_new[new.n_nodes - 1] = mu[old.n_nodes - 1];
    (l_new, m_new)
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
        let (l0, m0) = transfer_multipliers(&tr, &r.lambda, &r.mu, &new_tr);
        tr = new_tr;
        r = solve(&mut tr, &w, Some((&l0, &m0)), sqp);
    }
    Ok((tr, r.w, r.stats, passes))
}
