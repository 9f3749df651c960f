//! Cold solve with hp mesh refinement to 1e-6 interval error:
//! `cargo run --release -p ascent-planner --example refine`.
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::refine::{solve_refined, RefineSettings};
use ascent_planner::solution::{open_loop_drift, Trajectory};
use ascent_planner::sqp::SqpSettings;
use ascent_planner::transcription::Transcription;
use std::sync::Arc;
fn main() {
    let tol: f64 = std::env::args()
        .nth(1)
        .map(|a| a.parse().unwrap())
        .unwrap_or(1e-6);
    let veh = Arc::new(Vehicle::default_vehicle());
    let ocp = Ocp::from_mission(veh, ScaleFactors::NOMINAL, &PlanningMargins::default()).unwrap();
    let mesh = Mesh::uniform(16, 6).unwrap();
    let w0 = ColdGuess::default().vector(&Transcription::new(ocp.clone(), mesh.clone()));
    let settings = RefineSettings {
        tolerance: tol,
        ..Default::default()
    };
    let (tr, w, stats, passes) =
        solve_refined(ocp, mesh, &w0, &SqpSettings::default(), &settings).unwrap();
    for p in &passes {
        println!("{:>3} intervals {:>4} nodes: max interval error {:.2e}, {:?} in {} iterations / {} QPs ({:.2} s), m_f {:.1} kg, t_f {:.2} s",
            p.intervals, p.nodes, p.max_error, p.status, p.iterations, p.qp_solves, p.solve_s, p.final_mass_kg, p.final_time_s);
    }
    let traj = Trajectory::from_vector(&tr, &w);
    let d = open_loop_drift(&tr, &traj, 40);
    println!("message: {}", stats.message);
    println!(
        "final: {:?}; open-loop drift h {:.0} m, v {:.1} m/s, theta {:.2} deg",
        stats.status,
        d[0],
        d[2],
        d[3].to_degrees()
    );
    println!("degrees: {:?}", tr.mesh.degrees());
}
