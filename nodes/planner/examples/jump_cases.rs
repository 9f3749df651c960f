//! The factor jumps of recorded flights solved again without a budget: every request whose
//! factors moved by more than `direct_factor_change` from the plan in force's, one line each
//! (work per stage, iterations, final mass), then the work's median and max and how many fit
//! the budget of d. To compare jump-solve settings on the jumps flights make.
//!
//! `ascent bench plan --cases-file R.jsonl` records the requests; then
//! `cargo run --release -p ascent-planner --example jump_cases -- R.jsonl`.
//! `COARSE=K,N` sets the first stage's mesh (0,0: none), `LOOSEN=C,F` the two stages'
//! loosening of the tolerances, `QP_INEXACT=JUMP[,WARM]` the QPs' inexactness.
use ascent_model::Vehicle;
use ascent_planner::horizon::{
    factor_change, Budget, PlannerSettings, RecedingPlanner, Regeneration, REFERENCE_WORK_PER_S,
};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, file] = &args[..] else {
        return Err("usage: jump_cases REQUESTS.jsonl".into());
    };
    let mut works = Vec::new();
    let mut failed = 0;
    for c in ascent_planner::replay::read_cases(std::path::Path::new(file))? {
        let settings = overridden(PlannerSettings {
            budget: Budget::default(),
            ..c.settings
        })?;
        if factor_change(c.plan.factors, c.factors) <= settings.continuation.direct_factor_change {
            continue;
        }
        let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
        p.restore_case(&c)?;
        let started = std::time::Instant::now();
        let r = p.regenerate(c.state, c.factors);
        let ms = started.elapsed().as_secs_f64() * 1e3;
        let stages: Vec<String> = p
            .attempts()
            .iter()
            .map(|a| {
                format!(
                    "{:?} {} it {:.0}",
                    a.stage,
                    a.iterations,
                    a.work.unwrap_or(f64::NAN)
                )
            })
            .collect();
        match &r {
            Regeneration::Updated(st) => {
                let plan = p.current().ok_or("no plan")?;
                println!(
                    "{} #{} t {:.0} s: work {:.0}, {} it, {ms:.0} ms, t_f {:.1} s, m_f {:.1} kg [{}]",
                    c.flight,
                    c.request,
                    c.state.t0_s,
                    st.work,
                    st.iterations,
                    plan.tf_s(),
                    plan.trajectory.final_mass_kg(),
                    stages.join(", ")
                );
                works.push(st.work);
            }
            other => {
                failed += 1;
                println!(
                    "{} #{}: {other:?} [{}]",
                    c.flight,
                    c.request,
                    stages.join(", ")
                );
            }
        }
    }
    works.sort_by(f64::total_cmp);
    let budget = REFERENCE_WORK_PER_S; // d = 1 s
    if let (Some(max), false) = (works.last(), works.is_empty()) {
        println!(
            "{} jumps solved, {failed} not: work median {:.0}, max {max:.0}; within {budget:.0}: {}",
            works.len(),
            works[works.len() / 2],
            works.iter().filter(|w| **w <= budget).count()
        );
    }
    Ok(())
}

fn overridden(mut s: PlannerSettings) -> Result<PlannerSettings, Box<dyn std::error::Error>> {
    let pair = |name: &str| -> Result<Option<(f64, f64)>, Box<dyn std::error::Error>> {
        let Ok(v) = std::env::var(name) else {
            return Ok(None);
        };
        let (a, b) = v
            .split_once(',')
            .ok_or(format!("{name}={v}: expected A,B"))?;
        Ok(Some((a.parse()?, b.parse()?)))
    };
    if let Some((k, n)) = pair("COARSE")? {
        s.continuation.jump_coarse_intervals = k as usize;
        s.continuation.jump_coarse_degree = n as usize;
    }
    if let Some((c, f)) = pair("LOOSEN")? {
        s.continuation.jump_coarse_loosening = c;
        s.continuation.jump_fine_loosening = f;
    }
    if let Ok(v) = std::env::var("QP_INEXACT") {
        ascent_planner::replay::set_qp_inexact(&mut s, &v)?;
    }
    Ok(s)
}
