//! Bit-for-bit fingerprint of recorded regenerations under a work budget (as `tail_work`):
//! per request the outcome, SQP/QP/IP iterations, the figures of the solve as f64 bits and
//! the final mass and a hash of the plan's w, λ, μ. Two builds that print the same file
//! plan the same, bit for bit.
//! `cargo run --release -p ascent-planner --example sqp_bits -- <cases.jsonl> [budget] [stride]`
use ascent_model::Vehicle;
use ascent_planner::horizon::{Budget, PlanError, RecedingPlanner, Regeneration};
use ascent_planner::replay::RegenerationCase;
use ascent_planner::sqp::SolveStats;
use std::io::BufRead;
use std::sync::Arc;

fn hash(v: &[f64]) -> u64 {
    v.iter().fold(0xcbf29ce484222325u64, |h, x| {
        (h ^ x.to_bits()).wrapping_mul(0x100000001b3)
    })
}

fn figures(s: &SolveStats) -> String {
    format!(
        "{:?} it {} qp {} ip {} soc {} rej {} fb {} viol {:#x} stat {:#x} f {:#x} rho {:#x} radius {:#x} msg {:?}",
        s.status,
        s.iterations,
        s.qp_solves,
        s.ip_iterations,
        s.second_order_corrections,
        s.rejected_steps,
        s.hessian_fallbacks,
        s.max_violation.to_bits(),
        s.stationarity.to_bits(),
        s.objective.to_bits(),
        s.penalty.to_bits(),
        s.trust_radius.to_bits(),
        s.message
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .map_or("runs/bench/regenerations.jsonl", |s| s.as_str());
    let budget: usize = args.get(2).map_or(450, |s| s.parse().expect("budget"));
    let stride: usize = args.get(3).map_or(1, |s| s.parse().expect("stride"));
    let file = std::io::BufReader::new(std::fs::File::open(path).expect("cases file"));
    let vehicle = Arc::new(Vehicle::default_vehicle());
    for (i, line) in file.lines().enumerate() {
        if i % stride != 0 {
            continue;
        }
        let c: RegenerationCase = serde_json::from_str(&line.expect("line")).expect("case");
        let settings = ascent_planner::horizon::PlannerSettings {
            budget: Budget {
                wall_s: None,
                work: (budget > 0).then_some(budget as f64),
                ..Budget::default()
            },
            ..c.settings
        };
        let mut planner = RecedingPlanner::new(vehicle.clone(), settings);
        planner.restore_case(&c).expect("restore");
        let r = planner.regenerate(c.state, c.factors);
        let line = match &r {
            Regeneration::Updated(s) => {
                let p = planner.current().expect("plan");
                let m = p.trajectory.final_mass_kg();
                format!(
                    "updated {} m_f {m:?} ({:#x}) w {:#x} lambda {:#x} mu {:#x}",
                    figures(s),
                    m.to_bits(),
                    hash(&p.w),
                    hash(&p.lambda),
                    hash(&p.mu)
                )
            }
            Regeneration::Kept(PlanError::NotConverged { stats, .. }) => {
                format!("kept {}", figures(stats))
            }
            Regeneration::Kept(e) => format!("kept: {e}"),
            Regeneration::Skipped(s) => format!("skipped: {s}"),
        };
        println!("{i:5} {} #{} {line}", c.flight, c.request);
    }
}
