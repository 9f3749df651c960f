//! The transcribed problem (6): exact derivatives, bad inputs, and the cold solve of the
//! nominal case against the numbers the prototypes found (≈ 112.0 t, t_f ≈ 126 s).

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::{Mesh, MeshError};
use ascent_planner::problem::{Ocp, PlanningMargins, ProblemError};
use ascent_planner::solution::{interval_errors, open_loop_drift, Trajectory};
use ascent_planner::sqp::{solve, SolveStatus, SqpSettings};
use ascent_planner::transcription::Transcription;
use std::sync::Arc;

/// A mid-flight problem: every node of the default guess lies inside the tables' range
/// (at h = 0 the atmosphere is clamped, where one-sided and central differences differ).
fn nominal() -> Transcription {
    let veh = Arc::new(Vehicle::default_vehicle());
    let mut ocp =
        Ocp::from_mission(veh, ScaleFactors::NOMINAL, &PlanningMargins::default()).unwrap();
    ocp.initial.h_m = 2_000.0;
    ocp.initial.v_mps = 400.0;
    ocp.initial.theta_rad = 0.2;
    Transcription::new(ocp, Mesh::uniform(8, 5).unwrap())
}

/// A guess with the throttle inside the Isp table (φ = 2 is its edge, where it is clamped).
fn interior_guess(tr: &Transcription) -> Vec<f64> {
    ColdGuess {
        throttle: 1.5,
        ..Default::default()
    }
    .vector(tr)
}

/// A deterministic pseudo-random sequence in [-1, 1] (no extra dependency).
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn dense_column(m: &ascent_planner::sparse::PatternMatrix, c: usize) -> Vec<f64> {
    let mut col = vec![0.0; m.rows];
    for k in m.csc.colptr[c]..m.csc.colptr[c + 1] {
        col[m.csc.rowval[k]] = m.csc.nzval[k];
    }
    col
}

/// `nominal()` in its soft forms: the terminal conditions and the path-angle bound as L1
/// penalties (their slacks side by side after T̃), every slack positive.
fn nominal_soft() -> (Transcription, Vec<f64>) {
    let mut ocp = nominal().ocp;
    ocp.terminal_penalty = Some(1.0);
    ocp.path_angle_penalty = Some(1.0);
    let tr = Transcription::new(ocp, Mesh::uniform(8, 5).unwrap());
    let mut w = interior_guess(&tr);
    let slacks = tr.t() + 1..tr.n_var;
    assert_eq!(
        slacks.len(),
        6 + tr.n_nodes - 1 + tr.n_coll,
        "terminal slacks, then path-angle slacks of the nodes and the midpoints"
    );
    for (k, i) in slacks.enumerate() {
        w[i] = 0.01 * (1 + k % 5) as f64;
    }
    (tr, w)
}

#[test]
fn constraint_jacobian_equals_central_differences() {
    let hard = nominal();
    let w_hard = interior_guess(&hard);
    for (mut tr, w) in [(hard, w_hard), nominal_soft()] {
        check_first_derivatives(&mut tr, &w);
    }
}

fn check_first_derivatives(tr: &mut Transcription, w: &[f64]) {
    let w = w.to_vec();
    tr.jacobians(&w);
    let g = tr.objective_gradient();
    let mut worst: f64 = 0.0;
    for c in 0..tr.n_var {
        let step = 1e-6 * (1.0 + w[c].abs());
        let mut wp = w.clone();
        wp[c] += step;
        let mut wm = w.clone();
        wm[c] -= step;
        let (ep, em) = (tr.evaluate(&wp), tr.evaluate(&wm));
        let fd_obj = (ep.objective - em.objective) / (2.0 * step);
        assert!(
            (g[c] - fd_obj).abs() < 1e-6,
            "df/dw[{c}]: {} vs {fd_obj}",
            g[c]
        );
        let col = dense_column(&tr.jac_eq, c);
        for r in 0..tr.n_eq {
            let fd = (ep.c_eq[r] - em.c_eq[r]) / (2.0 * step);
            let err = (col[r] - fd).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
            assert!(
                err < 1e-6,
                "dc_eq[{r}]/dw[{c}]: exact {} vs FD {fd}",
                col[r]
            );
        }
        let coli = dense_column(&tr.jac_ineq, c);
        for r in 0..tr.n_ineq {
            let fd = (ep.c_ineq[r] - em.c_ineq[r]) / (2.0 * step);
            assert!(
                (coli[r] - fd).abs() / (1.0 + fd.abs()) < 1e-6,
                "dc_in[{r}]/dw[{c}]: {} vs {fd}",
                coli[r]
            );
        }
    }
    println!(
        "equality Jacobian: worst relative error {worst:.2e} over {} columns",
        tr.n_var
    );
}

#[test]
fn lagrangian_hessian_equals_differences_of_the_lagrangian_gradient() {
    let mut tr = nominal();
    let w = interior_guess(&tr);
    let mut seed = 3;
    let lambda: Vec<f64> = (0..tr.n_eq).map(|_| lcg(&mut seed)).collect();
    let mu: Vec<f64> = (0..tr.n_ineq).map(|_| lcg(&mut seed).abs()).collect();
    let grad_l = |tr: &mut Transcription, w: &[f64]| {
        tr.jacobians(w);
        let mut g = tr.objective_gradient();
        tr.jac_eq.mul_t_add(&lambda, &mut g);
        tr.jac_ineq.mul_t_add(&mu, &mut g);
        g
    };
    tr.exact_hessian(&w, &lambda, &mu);
    let h = tr.hess.clone();
    for trial in 0..5 {
        let dir: Vec<f64> = (0..tr.n_var).map(|_| lcg(&mut seed)).collect();
        let eps = 1e-6;
        let wp: Vec<f64> = w.iter().zip(&dir).map(|(a, b)| a + eps * b).collect();
        let wm: Vec<f64> = w.iter().zip(&dir).map(|(a, b)| a - eps * b).collect();
        let (gp, gm) = (grad_l(&mut tr, &wp), grad_l(&mut tr, &wm));
        // H d from the upper triangle.
        let mut hd = vec![0.0; tr.n_var];
        for c in 0..h.cols {
            for k in h.csc.colptr[c]..h.csc.colptr[c + 1] {
                let r = h.csc.rowval[k];
                hd[r] += h.csc.nzval[k] * dir[c];
                if r != c {
                    hd[c] += h.csc.nzval[k] * dir[r];
                }
            }
        }
        let scale = hd.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
        for i in 0..tr.n_var {
            let fd = (gp[i] - gm[i]) / (2.0 * eps);
            assert!(
                (hd[i] - fd).abs() <= 1e-5 * scale,
                "trial {trial}, component {i}: H d = {} vs FD {fd}",
                hd[i]
            );
        }
    }
}

#[test]
fn bad_problems_give_typed_errors() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(
        veh.clone(),
        ScaleFactors::NOMINAL,
        &PlanningMargins::default(),
    )
    .unwrap();
    let mut bad = ocp.clone();
    bad.initial.v_mps = f64::NAN;
    assert!(matches!(
        bad.validate(),
        Err(ProblemError::NonFinite {
            what: "initial velocity",
            ..
        })
    ));
    let mut bad = ocp.clone();
    bad.initial.h_m = 150_000.0;
    assert!(matches!(
        bad.validate(),
        Err(ProblemError::OutOfEnvelope { .. })
    ));
    // A measured state may overshoot the plan's 85° path-angle bound (the vehicle did, to
    // 86.7°, under Table 3): it is a valid start. Only |θ| ≥ 90° is not.
    let mut steep = ocp.clone();
    steep.initial.theta_rad = 86.7f64.to_radians();
    assert!(steep.limits.path_angle_max_rad < steep.initial.theta_rad);
    assert!(steep.validate().is_ok(), "{:?}", steep.validate());
    steep.initial.theta_rad = 90.5f64.to_radians();
    assert!(matches!(
        steep.validate(),
        Err(ProblemError::OutOfEnvelope {
            what: "initial path angle [rad]",
            ..
        })
    ));
    let mut bad = ocp.clone();
    bad.factors.thrust = -1.0;
    assert!(matches!(
        bad.validate(),
        Err(ProblemError::BadFactor { what: "K_T", .. })
    ));
    for w in [0.0, -1.0, f64::NAN] {
        let mut bad = ocp.clone();
        bad.path_angle_penalty = Some(w);
        assert!(
            matches!(
                bad.validate(),
                Err(ProblemError::BadWeight {
                    what: "path-angle penalty weight",
                    ..
                })
            ),
            "W = {w}: {:?}",
            bad.validate()
        );
    }
    let mut bad = ocp.clone();
    bad.terminal.h_m = 2_000.0; // Mach 8 at 2 km: q far above q_max
    assert!(
        matches!(bad.validate(), Err(ProblemError::Infeasible(_))),
        "{:?}",
        bad.validate()
    );
    assert!(matches!(
        Mesh::new(vec![0.5, 0.4], vec![5, 5]),
        Err(MeshError::FractionSum { .. })
    ));
}

#[test]
fn cold_solve_of_the_nominal_case_reaches_the_known_optimum() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(veh, ScaleFactors::NOMINAL, &PlanningMargins::default()).unwrap();
    let mut tr = Transcription::new(ocp, Mesh::uniform(16, 6).unwrap());
    let w0 = ColdGuess::default().vector(&tr);
    let r = solve(&mut tr, &w0, None, &SqpSettings::default());
    let traj = Trajectory::from_vector(&tr, &r.w);
    println!("{:?}", r.stats);
    assert_eq!(
        r.stats.status,
        SolveStatus::Converged,
        "{}",
        r.stats.message
    );
    assert!(r.stats.max_violation <= 1e-6);
    let (mf, tf) = (traj.final_mass_kg(), traj.final_time_s());
    println!("final mass {mf:.1} kg, t_f {tf:.2} s");
    // The prototypes' optimum: 112.0 t at t_f ≈ 126 s (an independent interior-point solver).
    assert!((mf - 112_000.0).abs() < 112.0, "final mass {mf}");
    assert!((tf - 126.0).abs() < 3.0, "final time {tf}");
    // Path constraints and bounds hold at every node.
    assert!(traj
        .throttle
        .iter()
        .all(|&p| (0.0..=2.0 + 1e-9).contains(&p)));
    assert!(traj
        .alpha_rad
        .iter()
        .all(|&a| (-3.0001f64.to_radians()..=21.0001f64.to_radians()).contains(&a)));
    // Independent check: re-integrate each interval with its own control polynomial.
    let errors = interval_errors(&tr, &traj, 40);
    let worst = errors.iter().cloned().fold(0.0, f64::max);
    println!(
        "interval re-integration errors: {:?}",
        errors
            .iter()
            .map(|e| format!("{e:.1e}"))
            .collect::<Vec<_>>()
    );
    println!("worst interval error {worst:.2e} (16 x 6 mesh, not refined)");
    let drift = open_loop_drift(&tr, &traj, 40);
    println!(
        "open-loop drift at t_f: h {:.0} m, s {:.0} m, v {:.1} m/s, theta {:.2} deg, m {:.1} kg",
        drift[0],
        drift[1],
        drift[2],
        drift[3].to_degrees(),
        drift[4]
    );
}

#[test]
fn monotone_acceptance_and_settings_validation() {
    // nonmonotone_memory = 0 is the plain monotone test (it once indexed an empty history).
    let mut tr = nominal();
    let w0 = interior_guess(&tr);
    let settings = SqpSettings {
        nonmonotone_memory: 0,
        max_iterations: 5,
        ..SqpSettings::default()
    };
    let r = solve(&mut tr, &w0, None, &settings);
    assert!(r.stats.iterations >= 1 && r.w.iter().all(|v| v.is_finite()));
    let bad = SqpSettings {
        rate_proximal: -1.0,
        ..SqpSettings::default()
    };
    assert!(bad.validate().is_err());
    let bad = SqpSettings {
        objective_gap_tol: -1e-6,
        ..SqpSettings::default()
    };
    assert!(bad.validate().is_err());
    assert!(SqpSettings::default().validate().is_ok());
}

#[test]
fn cold_solves_from_guesses_that_used_to_fail_reach_the_optimum() {
    // (300 s, φ 2, α 5°) hit the iteration limit at 110.9 t and (150 s, φ 1.5, α 2°)
    // diverged before the globalisation work (centred augmentation, steering, nonmonotone
    // acceptance, rate proximal term).
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(veh, ScaleFactors::NOMINAL, &PlanningMargins::default()).unwrap();
    for (tf, phi, alpha) in [(300.0, 2.0, 5.0), (150.0, 1.5, 2.0)] {
        let mut tr = Transcription::new(ocp.clone(), Mesh::uniform(16, 6).unwrap());
        let guess = ColdGuess {
            horizon_s: tf,
            throttle: phi,
            alpha_deg: alpha,
            ..Default::default()
        };
        let w0 = guess.vector(&tr);
        let r = solve(&mut tr, &w0, None, &SqpSettings::default());
        let traj = Trajectory::from_vector(&tr, &r.w);
        println!("guess ({tf}, {phi}, {alpha}): {:?}", r.stats);
        assert_eq!(
            r.stats.status,
            SolveStatus::Converged,
            "{}",
            r.stats.message
        );
        let mf = traj.final_mass_kg();
        assert!((mf - 112_018.0).abs() < 112.0, "final mass {mf}");
    }
}

/// The soft path-angle rows hold θ at the nodes and at the midpoints between them, as the
/// interval's polynomial through its nodes: node values from a quadratic in the mesh
/// position give the quadratic itself at every midpoint (degree ≥ 2 reproduces it exactly),
/// so a bulge between nodes is seen.
#[test]
fn soft_path_angle_rows_bound_the_polynomial_between_nodes() {
    let (tr, mut w) = nominal_soft();
    let s = tr.mesh.node_positions();
    let bound = tr.ocp.limits.path_angle_max_rad;
    // A parabola peaking 0.02 rad above the bound at s = 0.03, between the first nodes.
    let q = |x: f64| bound + 0.02 - 4000.0 * (x - 0.03) * (x - 0.03);
    for (j, &x) in s.iter().enumerate() {
        w[tr.x(j, 3)] = q(x);
    }
    let nodes_only = s[1..]
        .iter()
        .map(|&x| q(x) - bound)
        .fold(f64::MIN, f64::max);
    let mut expected = nodes_only;
    for k in 0..tr.mesh.interval_count() {
        let o = tr.mesh.offset(k);
        for l in 0..tr.mesh.degrees()[k] {
            expected = expected.max(q(0.5 * (s[o + l] + s[o + l + 1])) - bound);
        }
    }
    assert!(expected > nodes_only + 1e-3, "the bulge lies between nodes");
    let excess = tr.path_angle_excess(&w);
    assert!((excess - expected).abs() < 1e-9, "{excess} vs {expected}");
    // And the rows' values themselves: c_ineq after the q rows is θ − e − θ_max.
    let mut w0 = w.clone();
    w0[tr.t() + 7..].iter_mut().for_each(|v| *v = 0.0);
    let ev = tr.evaluate(&w0);
    let worst_row = ev.c_ineq[tr.n_nodes..]
        .iter()
        .cloned()
        .fold(f64::MIN, f64::max);
    assert!(
        (worst_row - expected).abs() < 1e-9,
        "{worst_row} vs {expected}"
    );
}

/// A plan that starts above the path-angle bound has its soft rows let down to the bound
/// over the first `PATH_ANGLE_FUNNEL` of the horizon. Each node row's bound, read off its
/// constraint value at a flat θ with no slack, is θ_max + (θ_0 − θ_max)(1 − s/f)⁺ at the
/// node's mesh position s; a start under the bound keeps θ_max at every row.
#[test]
fn a_start_above_the_path_angle_bound_is_let_down_to_it() {
    use ascent_planner::transcription::PATH_ANGLE_FUNNEL;
    let bounds_at = |theta0_deg: f64| {
        let mut ocp = nominal().ocp;
        ocp.path_angle_penalty = Some(1.0);
        ocp.initial.theta_rad = theta0_deg.to_radians();
        // 20 intervals: several nodes fall inside the funnel (0.05 of the horizon).
        let mesh = Mesh::uniform(20, 5).unwrap();
        let s = mesh.node_positions();
        let tr = Transcription::new(ocp, mesh);
        let mut w = interior_guess(&tr);
        let flat = 0.5;
        for j in 0..tr.n_nodes {
            w[tr.x(j, 3)] = flat;
        }
        for r in 0..tr.n_nodes - 1 {
            w[tr.path_angle_slack(r).unwrap()] = 0.0;
        }
        let c = tr.evaluate(&w).c_ineq;
        let rows: Vec<(f64, f64)> = (1..tr.n_nodes)
            .map(|j| (s[j], flat - c[tr.n_nodes + j - 1]))
            .collect();
        (rows, tr.ocp.limits.path_angle_max_rad)
    };
    let (rows, max) = bounds_at(87.0);
    let over = 87f64.to_radians() - max;
    let mut inside = 0;
    for &(s, bound) in &rows {
        let expected = max + over * (1.0 - s / PATH_ANGLE_FUNNEL).max(0.0);
        assert!(
            (bound - expected).abs() < 1e-12,
            "s {s}: {bound} vs {expected}"
        );
        assert!(bound >= max - 1e-15 && bound < 87f64.to_radians());
        inside += usize::from(s < PATH_ANGLE_FUNNEL);
    }
    assert!(
        inside >= 2,
        "{inside} nodes inside the funnel: the test tests nothing"
    );
    let (rows, max) = bounds_at(80.0);
    assert!(rows.iter().all(|&(_, b)| (b - max).abs() < 1e-15));
}
