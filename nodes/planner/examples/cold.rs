use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::sqp::{solve, SqpSettings};
use ascent_planner::transcription::Transcription;
use std::sync::Arc;

fn main() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(veh.clone(), ScaleFactors::NOMINAL, &PlanningMargins::default()).unwrap();
    let mesh = Mesh::uniform(16, 6).unwrap();
    let mut tr = Transcription::new(ocp, mesh);
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let guess = ColdGuess { horizon_s: *args.first().unwrap_or(&150.0), ..Default::default() };
    let w0 = guess.vector(&tr);
    let settings = SqpSettings { max_iterations: 300, ..Default::default() };
    let r = solve(&mut tr, &w0, None, &settings);
    let last = tr.n_nodes - 1;
    println!("{:?}", r.stats);
    println!("m_f = {:.1} kg, t_f = {:.2} s", r.w[tr.x(last, 4)] * veh.m0, r.w[tr.t()] * 100.0);
    tr.jacobians(&r.w);
    let mut g = tr.objective_gradient();
    tr.jac_eq.mul_t_add(&r.lambda, &mut g);
    tr.jac_ineq.mul_t_add(&r.mu, &mut g);
    let (lb, ub) = tr.bounds();
    let mut idx: Vec<usize> = (0..g.len()).filter(|&i| lb[i] != ub[i]).collect();
    let proj = |i: usize| { let tol = 1e-9 * (1.0 + r.w[i].abs()); if r.w[i] - lb[i] <= tol { (-g[i]).max(0.0) } else if ub[i] - r.w[i] <= tol { g[i].max(0.0) } else { g[i].abs() } };
    idx.sort_by(|&a, &b| proj(b).partial_cmp(&proj(a)).unwrap());
    for &i in idx.iter().take(8) {
        let kind = if i < 7 * tr.n_nodes { format!("x node {} r {}", i / 7, i % 7) } else if i < tr.n_var - 1 { format!("u coll {} c {}", (i - 7 * tr.n_nodes) / 2, (i - 7 * tr.n_nodes) % 2) } else { "T".into() };
        println!("  {kind}: grad L {:+.3e}  w {:.6} lb {:.4} ub {:.4}", g[i], r.w[i], lb[i], ub[i]);
    }
}

#[allow(dead_code)]
fn _unused() {}
