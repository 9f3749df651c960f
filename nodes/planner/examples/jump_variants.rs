//! The Table 3 jump (t = 1 s, nominal → (0.665, 0.91, 0.91)) solved alone, without the
//! refinement, from the plan in force stretched to the energy-rate horizon (`jump.rs`):
//!
//! - `fixed H…`: with t_f held at each horizon H [s], then freed from there with the fixed
//!   solve's multipliers (does the jump get easier when t_f cannot move?);
//! - `globalisation M…`: with nonmonotone memory M (and `RHO`, `RADIUS` from the
//!   environment for the penalty and the first trust radius; `SHIFTED=1` for the shifted
//!   mesh instead of a fresh uniform one), with the worst interval error of the result;
//! - `coarse K N`: first on a uniform K × N mesh, then on the 16 × 6 one from there.
//!
//! `docs/history.md` has what they gave (neither makes the jump reliably cheaper).
//! `cargo run --release -p ascent-planner --example jump_variants -- fixed 237 260 284 300`
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::cases::{TABLE3_AT_1S, TABLE3_FACTORS, TABLE3_MARGINS};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::mesh::Mesh;
use ascent_planner::solution::{interval_errors, Trajectory};
use ascent_planner::sqp::{self, SqpResult, SqpSettings};
use ascent_planner::transcription::{Transcription, TIME_UNIT};
use std::sync::Arc;

fn main() {
    let settings = PlannerSettings {
        margins: TABLE3_MARGINS,
        ..Default::default()
    };
    let mut args = std::env::args().skip(1);
    let mode = args.next().unwrap_or_default();
    let values: Vec<f64> = args.map(|a| a.parse().expect("numbers")).collect();
    let base = SqpSettings {
        max_iterations: 200,
        plain_qp_first: std::env::var("PLAIN").is_ok(),
        ..settings.continuation.sqp
    };
    match mode.as_str() {
        "fixed" => fixed_horizons(&settings, &base, &values),
        "globalisation" => globalisation(&settings, &base, &values),
        "coarse" => coarse_first(&settings, &base, &values),
        _ => eprintln!("usage: jump_variants fixed H… | globalisation M… | coarse K N"),
    }
}

/// The jump problem on a fresh 16 × 6 mesh (or the shifted one) and its start point, the
/// plan in force stretched to `horizon_s` (default: the energy-rate prediction).
fn jump_problem(
    settings: &PlannerSettings,
    horizon_s: Option<f64>,
    shifted: bool,
) -> (Transcription, Vec<f64>) {
    let (at1, k) = (TABLE3_AT_1S, TABLE3_FACTORS);
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let mut p = RecedingPlanner::new(vehicle.clone(), *settings);
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let plan = p.current().unwrap();
    let predicted = || {
        ascent_planner::jump::energy_rate_horizon(
            &vehicle,
            &plan.trajectory,
            at1.t0_s,
            plan.factors,
            k,
        )
        .unwrap()
    };
    let h = horizon_s.map_or_else(predicted, |t| t - at1.t0_s);
    let wp = p.warm_problem(at1, k).unwrap();
    let (tr0, mut w0) = (wp.transcription, wp.w0);
    w0[tr0.t()] = h / TIME_UNIT;
    if shifted {
        return (tr0, w0);
    }
    let fresh = Transcription::new(tr0.ocp.clone(), Mesh::uniform(16, 6).unwrap());
    let w = ascent_planner::refine::transfer(&tr0, &w0, &fresh);
    (fresh, w)
}

fn line(tr: &Transcription, r: &SqpResult) -> String {
    format!(
        "{:?} it {} qp {} ip {} {:.0} ms (qp {:.0}, derivatives {:.0}, evaluate {:.0}) m_f {:.1} t_f {:.1}",
        r.stats.status,
        r.stats.iterations,
        r.stats.qp_solves,
        r.stats.ip_iterations,
        r.stats.times.total_s * 1e3,
        r.stats.times.qp_s * 1e3,
        r.stats.times.derivatives_s * 1e3,
        r.stats.times.evaluate_s * 1e3,
        r.w[tr.x(tr.n_nodes - 1, 4)] * tr.state_units()[4],
        TABLE3_AT_1S.t0_s + r.w[tr.t()] * TIME_UNIT
    )
}

fn fixed_horizons(settings: &PlannerSettings, s: &SqpSettings, horizons: &[f64]) {
    for &h in horizons {
        let (mut tr, w) = jump_problem(settings, Some(h), false);
        let free = tr.ocp.limits;
        let span = h - TABLE3_AT_1S.t0_s;
        (tr.ocp.limits.horizon_min_s, tr.ocp.limits.horizon_max_s) = (span, span);
        let r = sqp::solve(&mut tr, &w, None, s);
        println!("fixed {h:.0}: {}", line(&tr, &r));
        tr.ocp.limits = free;
        let r2 = sqp::solve(&mut tr, &r.w, Some((&r.lambda, &r.mu)), s);
        println!("  then free: {}", line(&tr, &r2));
    }
}

fn globalisation(settings: &PlannerSettings, base: &SqpSettings, memories: &[f64]) {
    let env = |name: &str, default: f64| {
        std::env::var(name).map_or(default, |v| v.parse().expect("a number"))
    };
    let (tr0, w) = jump_problem(settings, None, std::env::var("SHIFTED").is_ok());
    println!(
        "mesh: {} intervals, {} nodes",
        tr0.mesh.interval_count(),
        tr0.n_nodes
    );
    for &m in memories {
        let s = SqpSettings {
            nonmonotone_memory: m as usize,
            penalty: env("RHO", base.penalty),
            trust_radius: env("RADIUS", base.trust_radius),
            ..*base
        };
        let mut tr = tr0.clone();
        let r = sqp::solve(&mut tr, &w, None, &s);
        let errors = interval_errors(&tr, &Trajectory::from_vector(&tr, &r.w), 20);
        let worst = errors.iter().cloned().fold(0.0, f64::max);
        let over = errors
            .iter()
            .filter(|&&e| e > settings.refine_tolerance)
            .count();
        println!(
            "memory {m} rho {} radius {}: {}; worst interval error {worst:.1e}, {over} over {:.0e}",
            s.penalty,
            s.trust_radius,
            line(&tr, &r),
            settings.refine_tolerance
        );
    }
}

/// The jump solved first on a coarse uniform mesh of `K` intervals × `N` points, then moved
/// to the 16 × 6 mesh and solved again from there (with the coarse solve's multipliers
/// dropped): is the jump's work cheaper where each QP is smaller?
fn coarse_first(settings: &PlannerSettings, s: &SqpSettings, values: &[f64]) {
    let (k, n) = (values[0] as usize, values[1] as usize);
    let (fine, w) = jump_problem(settings, None, false);
    let coarse_tr = Transcription::new(fine.ocp.clone(), Mesh::uniform(k, n).unwrap());
    let mut coarse = coarse_tr.clone();
    let wc = ascent_planner::refine::transfer(&fine, &w, &coarse);
    let r = sqp::solve(&mut coarse, &wc, None, s);
    println!(
        "coarse {k} x {n} ({} variables): {}",
        coarse.n_var,
        line(&coarse, &r)
    );
    let mut tr = fine.clone();
    let wf = ascent_planner::refine::transfer(&coarse, &r.w, &tr);
    let r2 = sqp::solve(&mut tr, &wf, None, s);
    println!("  then 16 x 6 ({} variables): {}", tr.n_var, line(&tr, &r2));
    let mut direct = fine;
    let r3 = sqp::solve(&mut direct, &w, None, s);
    println!("direct 16 x 6: {}", line(&direct, &r3));
}
