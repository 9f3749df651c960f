//! The Table 3 jump (t = 1 s, nominal → (0.665, 0.91, 0.91)) solved with t_f held at each
//! given horizon, then freed from there with the fixed solve's multipliers: does the jump
//! get easier when t_f cannot move? (`docs/history.md` has the answer: no.)
//! `cargo run --release -p ascent-planner --example jump_fixed_horizon -- 237 260 284 300`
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
    let s = SqpSettings {
        max_iterations: 200,
        ..settings.continuation.sqp
    };
    let hs: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    for h in hs {
        let wp = p.warm_problem(at1, k).unwrap();
        let (tr0, mut w0) = (wp.transcription, wp.w0);
        w0[tr0.t()] = (h - at1.t0_s) / TIME_UNIT;
        let mut tr = Transcription::new(
            tr0.ocp.clone(),
            ascent_planner::mesh::Mesh::uniform(16, 6).unwrap(),
        );
        let w = ascent_planner::refine::transfer(&tr0, &w0, &tr);
        let free = tr.ocp.limits;
        tr.ocp.limits.horizon_min_s = h - at1.t0_s;
        tr.ocp.limits.horizon_max_s = h - at1.t0_s;
        let r = sqp::solve(&mut tr, &w, None, &s);
        let mf = |tr: &Transcription, w: &[f64]| w[tr.x(tr.n_nodes - 1, 4)] * tr.state_units()[4];
        println!(
            "fixed {h:.0}: {:?} it {} ip {} {:.0} ms m_f {:.1}",
            r.stats.status,
            r.stats.iterations,
            r.stats.ip_iterations,
            r.stats.times.total_s * 1e3,
            mf(&tr, &r.w)
        );
        tr.ocp.limits = free;
        let r2 = sqp::solve(&mut tr, &r.w, Some((&r.lambda, &r.mu)), &s);
        println!(
            "  then free: {:?} it {} ip {} {:.0} ms m_f {:.1} t_f {:.1}",
            r2.stats.status,
            r2.stats.iterations,
            r2.stats.ip_iterations,
            r2.stats.times.total_s * 1e3,
            mf(&tr, &r2.w),
            at1.t0_s + r2.w[tr.t()] * TIME_UNIT
        );
    }
}
