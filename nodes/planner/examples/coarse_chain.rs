//! After a coarse answer: the next regeneration, from the state on the coarse plan at
//! `NEXT` s (default 5), as the flight runs it (the idle time, then the regeneration) and
//! as a warm solve from the coarse plan alone, bounded and unbounded. `LINE` is the
//! request's line in the cases file (from 0, as `tail_work` numbers them).
//! `cargo run --release -p ascent-planner --example coarse_chain -- CASES.jsonl LINE [NEXT]`.
mod common;

use ascent_model::Vehicle;
use ascent_planner::horizon::{Budget, PlannerSettings, RecedingPlanner, Regeneration};
use std::sync::Arc;

fn report(what: &str, p: &RecedingPlanner, r: &Regeneration) {
    let ladder: Vec<String> = p
        .attempts()
        .iter()
        .map(|a| {
            format!(
                "{:?}:{:?}:{}it:{:.0}",
                a.stage,
                a.status,
                a.iterations,
                a.work.unwrap_or(0.0)
            )
        })
        .collect();
    let (status, m, tf, nodes) = match r {
        Regeneration::Updated(s) => {
            let c = p.current().unwrap();
            (
                format!("{:?}", s.status),
                c.trajectory.final_mass_kg(),
                c.tf_s(),
                c.transcription.n_nodes,
            )
        }
        Regeneration::Kept(e) => (format!("kept: {e}"), f64::NAN, f64::NAN, 0),
        Regeneration::Skipped(s) => (format!("skipped: {s}"), f64::NAN, f64::NAN, 0),
    };
    println!(
        "{what}: {status} m_f {m:.1} t_f {tf:.1} nodes {nodes} | {}",
        ladder.join(" ")
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    common::init_logging();
    let args: Vec<String> = std::env::args().collect();
    let [_, file, line, rest @ ..] = &args[..] else {
        return Err("usage: coarse_chain CASES.jsonl LINE [NEXT]".into());
    };
    let line: usize = line.parse()?;
    let next: f64 = rest.first().map_or(Ok(5.0), |s| s.parse())?;
    let case = ascent_planner::replay::read_cases(std::path::Path::new(file))?
        .into_iter()
        .nth(line)
        .ok_or("no such line")?;
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let settings = |work: Option<f64>| PlannerSettings {
        budget: Budget {
            wall_s: None,
            work,
            ..Budget::default()
        },
        ..case.settings
    };
    let mut p = RecedingPlanner::new(vehicle.clone(), settings(Some(450.0)));
    p.restore_case(&case)?;
    let r = p.regenerate(case.state, case.factors);
    report("the cut request", &p, &r);
    let coarse = p.snapshot().ok_or("no plan")?;
    let at = p.current().unwrap().state_at(next);

    let advance = p.advance_carried(next);
    println!("idle: {:?}", advance.map(|a| a.outcome()));
    let r = p.regenerate(at, case.factors);
    report("next, as flown", &p, &r);

    let mut q = RecedingPlanner::new(vehicle.clone(), settings(Some(450.0)));
    q.restore(&coarse)?;
    let r = q.regenerate(at, case.factors);
    report("next, warm from the coarse plan", &q, &r);
    if let Some(c) = q.current() {
        let e = ascent_planner::solution::interval_errors(&c.transcription, &c.trajectory, 40);
        let starts: Vec<String> = (0..c.mesh().interval_count())
            .map(|k| format!("{:.1}:{:.1e}", c.trajectory.t_s[c.mesh().offset(k)], e[k]))
            .collect();
        println!("  its intervals (start: error): {}", starts.join(" "));
    }

    let mut u = RecedingPlanner::new(vehicle, settings(None));
    u.restore(&coarse)?;
    let r = u.regenerate(at, case.factors);
    report("next, unbounded from the coarse plan", &u, &r);
    Ok(())
}
