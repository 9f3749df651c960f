//! Cost of one QP at the nominal optimum, elastic and plain, best of 10 (robust to a busy
//! machine): `cargo run --release -p ascent-planner --example qp_cost`.
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::qp::QpWorkspace;
use ascent_planner::sqp::{solve, SqpSettings};
use ascent_planner::transcription::Transcription;
use std::sync::Arc;

fn main() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(veh, ScaleFactors::NOMINAL, &PlanningMargins::default()).unwrap();
    let mut tr = Transcription::new(ocp, Mesh::uniform(16, 6).unwrap());
    let w0 = ColdGuess::default().vector(&tr);
    let r = solve(&mut tr, &w0, None, &SqpSettings::default());
    let (lb, ub) = tr.bounds();
    let n = tr.n_var;
    let fixed: Vec<usize> = (0..n).filter(|&i| lb[i] == ub[i]).collect();
    let active: Vec<bool> = (0..n)
        .map(|i| r.w[i] - lb[i] <= 1e-6 || ub[i] - r.w[i] <= 1e-6)
        .collect();
    tr.jacobians(&r.w);
    let info = tr.hessian(
        &r.w,
        &r.lambda,
        &r.mu,
        ascent_planner::transcription::Convexify::Augmented,
        1e-6,
        &active,
        false,
        0.0,
    );
    let ev = tr.evaluate(&r.w);
    // A perturbed right-hand side, as in a regeneration.
    let c_eq: Vec<f64> = ev
        .c_eq
        .iter()
        .enumerate()
        .map(|(i, c)| c + 1e-3 * ((i % 7) as f64 - 3.0))
        .collect();
    let lo: Vec<f64> = (0..n).map(|i| (lb[i] - r.w[i]).max(-1.0)).collect();
    let hi: Vec<f64> = (0..n).map(|i| (ub[i] - r.w[i]).min(1.0)).collect();
    let g = tr.objective_gradient();
    println!(
        "sigma {:.1e}; nnz: P {}, J_E {}",
        info.sigma,
        tr.hess.csc.nzval.len(),
        tr.jac_eq.csc.nzval.len()
    );
    for elastic in [true, false] {
        let mut ws = QpWorkspace::new(
            n,
            &tr.jac_eq,
            &tr.jac_ineq,
            &tr.hess,
            fixed.clone(),
            elastic,
            Default::default(),
        );
        ws.set_matrices(&tr.hess, &tr.jac_eq, &tr.jac_ineq, &g, 4.0);
        ws.set_rhs(&c_eq, &ev.c_ineq, &lo, &hi);
        let mut best = f64::INFINITY;
        let mut ok = String::new();
        for _ in 0..10 {
            let t = std::time::Instant::now();
            let s = ws.solve(ascent_planner::qp::EXACT_TOLERANCE, None);
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
            ok = match s {
                Ok(s) => format!("{:?}", s.status),
                Err(e) => e.to_string(),
            };
        }
        println!(
            "elastic {elastic}: size {:?}, best {best:.1} ms, {} IP iterations, {ok}",
            ws.size(),
            ws.last_ip_iterations
        );
    }
}
