//! Cold solves of the nominal problem from ten different guesses (t_f 60-400 s, throttle
//! and angle-of-attack guesses): `cargo run --release -p ascent-planner --example cold`.
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::sqp::{solve, SqpSettings};
use ascent_planner::transcription::Transcription;
use std::sync::Arc;

fn main() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(
        veh.clone(),
        ScaleFactors::NOMINAL,
        &PlanningMargins::default(),
    )
    .unwrap();
    let guesses = ColdGuess::ROBUSTNESS_SET;
    println!(
        "{:>8} {:>6} {:>6} | {:>12} {:>6} {:>6} {:>12} {:>10} {:>8}",
        "tf_guess", "phi", "alpha", "status", "iters", "QPs", "m_f [kg]", "t_f [s]", "time [s]"
    );
    // `-- 4` runs the fifth guess only.
    let only: Option<usize> = std::env::args().nth(1).map(|a| a.parse().unwrap());
    for (k, &(tf, phi, alpha)) in guesses.iter().enumerate() {
        if only.is_some_and(|o| o != k) {
            continue;
        }
        let mut tr = Transcription::new(ocp.clone(), Mesh::uniform(16, 6).unwrap());
        let guess = ColdGuess {
            horizon_s: tf,
            throttle: phi,
            alpha_deg: alpha,
            ..Default::default()
        };
        let w0 = guess.vector(&tr);
        let r = solve(&mut tr, &w0, None, &SqpSettings::default());
        let last = tr.n_nodes - 1;
        println!(
            "{tf:>8.0} {phi:>6.2} {alpha:>6.1} | {:>12} {:>6} {:>6} {:>12.1} {:>10.2} {:>8.3}",
            format!("{:?}", r.stats.status),
            r.stats.iterations,
            r.stats.qp_solves,
            r.w[tr.x(last, 4)] * veh.m0,
            r.w[tr.t()] * 100.0,
            r.stats.times.total_s
        );
        println!(
            "         {} (violation {:.1e}, stationarity {:.1e}, fallbacks {}, rho {:.1e}, rejected {}, qp {:.2} s)",
            r.stats.message,
            r.stats.max_violation,
            r.stats.stationarity,
            r.stats.hessian_fallbacks,
            r.stats.penalty,
            r.stats.rejected_steps,
            r.stats.times.qp_s
        );
    }
}
