//! A factor jump started from a library plan: the measurement behind the trajectory
//! database option of issue 17 (`docs/numerics.md`, the factor jump).
//!
//! For each share `d`, a plan is cold-solved from the mission's initial state with the
//! request's factors moved the share `d` toward nominal (the nearest point of a precomputed
//! grid of factors), and the recorded request is then regenerated from that plan, without a
//! budget; printed are the cold solve's and the regeneration's work, t_f and final mass,
//! and each solve of the regeneration's ladder.
//!
//! `ascent bench plan --flights F --campaign-flights 0 --cases-file R.jsonl` records the
//! requests; then
//! `cargo run --release -p ascent-planner --example library_start -- R.jsonl REQUEST 0,0.1,0.2`.
mod common;

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::horizon::{Budget, PlannerSettings, RecedingPlanner, Regeneration};
use std::sync::Arc;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    common::init_logging();
    let args: Vec<String> = std::env::args().collect();
    let [_, file, request, shares] = &args[..] else {
        return Err("usage: library_start CASES.jsonl REQUEST SHARES (e.g. 0,0.1,0.2)".into());
    };
    let request: u64 = request.parse()?;
    let shares = shares
        .split(',')
        .map(str::parse)
        .collect::<Result<Vec<f64>, _>>()?;
    let case = ascent_planner::replay::read_case(std::path::Path::new(file), request)?;
    // The library plan replaces the plan in force: no race against a jump solve from it.
    let mut settings = PlannerSettings {
        budget: Budget::default(),
        ..case.settings
    };
    settings.continuation.jump_beside_warm = false;
    let f = case.factors;
    println!(
        "request {request} at {:.1} s, factors {f:?}",
        case.state.t0_s
    );
    let vehicle = Arc::new(Vehicle::default_vehicle());
    for d in shares {
        let toward_nominal = |x: f64| x - d * (x - 1.0);
        let g = ScaleFactors {
            thrust: toward_nominal(f.thrust),
            drag: toward_nominal(f.drag),
            lift: toward_nominal(f.lift),
        };
        let mut p = RecedingPlanner::new(vehicle.clone(), settings.clone());
        let t = Instant::now();
        let cold = match p.cold_start(g) {
            Ok(plan) => plan.stats.clone(),
            Err(e) => {
                println!("d {d:.2}: the library plan failed: {e}");
                continue;
            }
        };
        let cold_ms = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let r = p.regenerate(case.state, case.factors);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let outcome = match (&r, p.current()) {
            (Regeneration::Updated(s), Some(plan)) => format!(
                "work {:.0}, {} iterations, t_f {:.1} s, m_f {:.1} kg",
                s.work,
                s.iterations,
                plan.tf_s(),
                plan.trajectory.final_mass_kg()
            ),
            (other, _) => format!("{other:?}"),
        };
        println!(
            "d {d:.2}, factors ({:.3}, {:.3}, {:.3}): library plan work {:.0} in {cold_ms:.0} ms | regeneration {ms:.0} ms, {outcome}",
            g.thrust, g.drag, g.lift, cold.work
        );
        for a in p.attempts() {
            println!(
                "    {:?} {:?}: work {:.0}, {} iterations",
                a.stage,
                a.status,
                a.work.unwrap_or(f64::NAN),
                a.iterations
            );
        }
    }
    Ok(())
}
