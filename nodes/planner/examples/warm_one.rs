//! One warm regeneration at t = 5 s, 3 m high and 0.5 m/s slow (as tests/planner_over_bus.rs).
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::problem::InitialState;
use std::sync::Arc;
fn main() {
    let t: f64 = std::env::args()
        .nth(1)
        .map(|a| a.parse().unwrap())
        .unwrap_or(5.0);
    let mut p = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings::default(),
    );
    let plan = p.cold_start(ScaleFactors::NOMINAL).unwrap().clone();
    let tr = &plan.transcription;
    let s = t / plan.tf_s();
    let at = |v: &[f64]| tr.mesh.interpolate(v, s);
    let x = &plan.trajectory;
    let st = InitialState {
        t0_s: t,
        h_m: at(&x.h_m) + 3.0,
        s_m: at(&x.s_m),
        v_mps: at(&x.v_mps) - 0.5,
        theta_rad: at(&x.theta_rad),
        m_kg: at(&x.m_kg),
        throttle: Some(at(&x.throttle).min(2.0)),
        alpha_rad: Some(at(&x.alpha_rad).clamp(-3f64.to_radians(), 21f64.to_radians())),
    };
    match p.warm_solve(st, ScaleFactors::NOMINAL) {
        Ok(w) => println!(
            "ok: {:?} {} it {} qp {:.0} ms m_f {:.1} {:?}",
            w.stats.status,
            w.stats.iterations,
            w.stats.qp_solves,
            w.stats.times.total_s * 1e3,
            w.trajectory.final_mass_kg(),
            w.stats.times
        ),
        Err(e) => println!("failed: {e}"),
    }
}
