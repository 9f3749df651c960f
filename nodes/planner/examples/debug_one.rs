use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::sqp::{solve, SqpSettings};
use ascent_planner::transcription::Transcription;
use std::sync::Arc;
fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(
        veh.clone(),
        ScaleFactors::NOMINAL,
        &PlanningMargins::default(),
    )
    .unwrap();
    let mut tr = Transcription::new(ocp, Mesh::uniform(16, 6).unwrap());
    let w0 = ColdGuess {
        horizon_s: a[0],
        throttle: a[1],
        alpha_deg: a[2],
        ..Default::default()
    }
    .vector(&tr);
    let r = solve(&mut tr, &w0, None, &SqpSettings::default());
    println!("{:?} {}", r.stats.status, r.stats.message);
    tr.jacobians(&r.w);
    let mut g = tr.objective_gradient();
    tr.jac_eq.mul_t_add(&r.lambda, &mut g);
    tr.jac_ineq.mul_t_add(&r.mu, &mut g);
    let (lb, ub) = tr.bounds();
    let res: Vec<f64> = (0..g.len())
        .map(|i| {
            if lb[i] == ub[i] {
                0.0
            } else {
                g[i] - r.nu_lo[i] + r.nu_hi[i]
            }
        })
        .collect();
    let mut idx: Vec<usize> = (0..g.len()).collect();
    idx.sort_by(|&x, &y| res[y].abs().partial_cmp(&res[x].abs()).unwrap());
    for &i in idx.iter().take(6) {
        let kind = if i < 7 * tr.n_nodes {
            format!("x node {} r {}", i / 7, i % 7)
        } else if i < tr.n_var - 1 {
            format!(
                "u coll {} c {}",
                (i - 7 * tr.n_nodes) / 2,
                (i - 7 * tr.n_nodes) % 2
            )
        } else {
            "T".into()
        };
        println!("  {kind}: res {:+.3e} gradL {:+.3e} nu_lo {:.2e} nu_hi {:.2e} w {:.6} lb {:.4} ub {:.4}", res[i], g[i], r.nu_lo[i], r.nu_hi[i], r.w[i], lb[i], ub[i]);
    }
}
