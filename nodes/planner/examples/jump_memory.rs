//! The Table 3 jump solve (the stretched plan in force on a fresh mesh, the continuation's
//! SQP settings) with other nonmonotone memories.
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::cases::{TABLE3_AT_1S, TABLE3_FACTORS, TABLE3_MARGINS};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::sqp::{self, SqpSettings};
use ascent_planner::transcription::{Transcription, TIME_UNIT};
use std::sync::Arc;

fn main() {
    let settings = PlannerSettings {
        margins: TABLE3_MARGINS,
        ..Default::default()
    };
    let (at1, k) = (TABLE3_AT_1S, TABLE3_FACTORS);
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let mut p = RecedingPlanner::new(vehicle.clone(), settings);
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let plan = p.current().unwrap();
    let h = ascent_planner::jump::energy_rate_horizon(
        &vehicle,
        &plan.trajectory,
        at1.t0_s,
        plan.factors,
        k,
    )
    .unwrap();
    let wp = p.warm_problem(at1, k).unwrap();
    let (tr0, mut w0) = (wp.transcription, wp.w0);
    w0[tr0.t()] = h / TIME_UNIT;
    let fresh = Transcription::new(
        tr0.ocp.clone(),
        ascent_planner::mesh::Mesh::uniform(16, 6).unwrap(),
    );
    let w = ascent_planner::refine::transfer(&tr0, &w0, &fresh);
    let shifted = std::env::var("SHIFTED").is_ok();
    let (fresh, w) = if shifted {
        (tr0.clone(), w0.clone())
    } else {
        (fresh, w)
    };
    println!(
        "mesh: {} intervals, {} nodes",
        fresh.mesh.interval_count(),
        fresh.n_nodes
    );
    for mem in std::env::args()
        .skip(1)
        .map(|a| a.parse::<usize>().unwrap())
    {
        let s = SqpSettings {
            max_iterations: 200,
            nonmonotone_memory: mem,
            penalty: std::env::var("RHO")
                .map_or(settings.continuation.sqp.penalty, |v| v.parse().unwrap()),
            trust_radius: std::env::var("RADIUS")
                .map_or(settings.continuation.sqp.trust_radius, |v| {
                    v.parse().unwrap()
                }),
            ..settings.continuation.sqp
        };
        let mut tr = fresh.clone();
        let r = sqp::solve(&mut tr, &w, None, &s);
        println!(
            "memory {mem} rho {} radius {}: {:?} it {} ip {} {:.0} ms m_f {:.1} t_f {:.1}",
            s.penalty,
            s.trust_radius,
            r.stats.status,
            r.stats.iterations,
            r.stats.ip_iterations,
            r.stats.times.total_s * 1e3,
            r.w[tr.x(tr.n_nodes - 1, 4)] * tr.state_units()[4],
            at1.t0_s + r.w[tr.t()] * TIME_UNIT
        );
        let traj = ascent_planner::solution::Trajectory::from_vector(&tr, &r.w);
        let e = ascent_planner::solution::interval_errors(&tr, &traj, 20);
        let worst = e.iter().cloned().fold(0.0, f64::max);
        let over = e.iter().filter(|&&x| x > settings.refine_tolerance).count();
        println!(
            "  worst interval error {worst:.1e}, {over} intervals over {:.0e}",
            settings.refine_tolerance
        );
    }
}
