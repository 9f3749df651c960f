//! One recorded regeneration request solved again, without a budget, with each solve of its
//! ladder listed: to look into a late or failed regeneration of a flight.
//!
//! `ascent bench plan --flights F --campaign-flights 0 --cases-file R.jsonl` records the
//! requests of the launch file F; then
//! `cargo run --release -p ascent-planner --example replay_request -- R.jsonl REQUEST`
//! prints the request's state beside the plan in force there, and the regeneration's solves
//! (stage, outcome, iterations, QP interior-point iterations, work in reference iterations,
//! violation, final mass, wall time). `ASCENT_LOG=ascent_planner=debug` adds the planner's
//! trace; `QP_INEXACT=JUMP[,WARM]` sets the QPs' inexactness (`replay::set_qp_inexact`).
mod common;

use ascent_model::Vehicle;
use ascent_planner::horizon::{Budget, PlannerSettings, RecedingPlanner, Regeneration};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    common::init_logging();
    let args: Vec<String> = std::env::args().collect();
    let [_, file, request] = &args[..] else {
        return Err("usage: replay_request REQUESTS.jsonl REQUEST".into());
    };
    let request: u64 = request.parse()?;
    let c = ascent_planner::replay::read_case(std::path::Path::new(file), request)?;
    let mut settings = PlannerSettings {
        budget: Budget::default(),
        ..c.settings
    };
    if let Ok(v) = std::env::var("QP_INEXACT") {
        ascent_planner::replay::set_qp_inexact(&mut settings, &v)?;
    }
    let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
    p.restore_case(&c)?;
    let plan = p.current().ok_or("no plan restored")?;
    let (x, s, t) = (&plan.trajectory, &c.state, c.state.t0_s);
    let at = |v: &[f64]| plan.value_at(v, t);
    println!("{} request {request} at t = {t:.1} s", c.flight);
    println!(
        "  state:   h {:.1} m, v {:.2} m/s, θ {:.3}°, m {:.1} kg",
        s.h_m,
        s.v_mps,
        s.theta_rad.to_degrees(),
        s.m_kg
    );
    println!(
        "  plan in force there: h {:.1} m, v {:.2} m/s, θ {:.3}°, m {:.1} kg (from t = {:.1} s, t_f {:.1} s)",
        at(&x.h_m),
        at(&x.v_mps),
        at(&x.theta_rad).to_degrees(),
        at(&x.m_kg),
        plan.t0_s(),
        plan.tf_s()
    );
    let old = plan.clone();
    let started = std::time::Instant::now();
    let r = p.regenerate(c.state, c.factors);
    let ms = started.elapsed().as_secs_f64() * 1e3;
    match &r {
        Regeneration::Updated(st) => {
            let new = p.current().ok_or("no plan")?;
            println!(
                "  updated in {ms:.0} ms: {} iterations, {} QP iterations, work {:.0}; t_f {:.1} s, final mass {:.1} kg {}",
                st.iterations,
                st.ip_iterations,
                st.work,
                new.tf_s(),
                new.trajectory.final_mass_kg(),
                st.message
            );
        }
        other => println!("  {other:?} after {ms:.0} ms"),
    }
    if let (Ok(times), Some(new)) = (std::env::var("PLAN_AT"), p.current()) {
        // The plan in force and the new one side by side at the given times [s].
        for t in times.split(',').filter_map(|t| t.parse::<f64>().ok()) {
            let row = |q: &ascent_planner::horizon::Plan| {
                let x = &q.trajectory;
                format!(
                    "v {:7.2} θ {:6.2} φ {:.3} α {:5.2} φ' {:+.3} α' {:+.2}",
                    q.value_at(&x.v_mps, t),
                    q.value_at(&x.theta_rad, t).to_degrees(),
                    q.value_at(&x.throttle, t),
                    q.value_at(&x.alpha_rad, t).to_degrees(),
                    q.value_at(&x.throttle_rate_per_s, t),
                    q.value_at(&x.alpha_rate_rad_s, t).to_degrees()
                )
            };
            println!("  t {t:5.2}  in force: {}  new: {}", row(&old), row(new));
        }
    }
    for a in p.attempts() {
        println!(
            "    {:?} {:?} at a = {}: {} iterations, {} QP iterations, work {:.0}, violation {:.1e}, final mass {:.1} kg, {:.0} ms",
            a.stage,
            a.status,
            a.blend,
            a.iterations,
            a.ip_iterations,
            a.work.unwrap_or(f64::NAN),
            a.max_violation,
            a.final_mass_kg,
            a.time_s * 1e3
        );
    }
    Ok(())
}
