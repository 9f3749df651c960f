//! Options for the hard regeneration of Table 3 at t = 1 s (factors nominal → (0.665, 0.91,
//! 0.91), t_f 126 → 284 s), each timed: the receding planner's regeneration, Ipopt from
//! the same warm start (with `--features ipopt`), and single SQP solves from the plan in
//! force stretched to the predicted and to fixed horizons, on the shifted or a fresh mesh,
//! with the continuation's and the cold solve's settings.
//! `cargo run --release -p ascent-planner [--features ipopt] --example jump [-- ladder]`;
//! `LADDER_ONLY=1` stops after the ladder (its solves listed), `COARSE=K,N` sets the jump
//! solve's first-stage mesh (`0,0`: none), `QP_REFINE=k` Clarabel's refinement steps.
mod common;

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::cases::{TABLE3_AT_1S, TABLE3_FACTORS, TABLE3_MARGINS};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner, Regeneration};
use ascent_planner::problem::InitialState;
use ascent_planner::sqp::{self, SqpSettings};
use ascent_planner::transcription::{Transcription, TIME_UNIT};
use std::sync::Arc;

fn main() {
    common::init_logging();
    let mut settings = PlannerSettings {
        margins: TABLE3_MARGINS,
        ..Default::default()
    };
    if let Ok(k) = std::env::var("QP_REFINE") {
        let k: u32 = k.parse().expect("QP_REFINE=k");
        settings.continuation.sqp.qp.refinement_max_iter = k;
        settings.warm.qp.refinement_max_iter = k;
    }
    // COARSE=K,N: the jump solve's first-stage mesh (0,0: none).
    if let Ok(c) = std::env::var("COARSE") {
        let v: Vec<usize> = c
            .split(',')
            .map(|x| x.parse().expect("COARSE=K,N"))
            .collect();
        settings.continuation.jump_coarse_intervals = v[0];
        settings.continuation.jump_coarse_degree = v[1];
    }
    let (at1, k) = (TABLE3_AT_1S, TABLE3_FACTORS);
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let fresh = || {
        let mut p = RecedingPlanner::new(vehicle.clone(), settings);
        p.cold_start(ScaleFactors::NOMINAL).unwrap();
        p
    };
    let mut p = fresh();
    let r = p.regenerate(at1, k);
    match &r {
        Regeneration::Updated(s) => println!(
            "ladder: {} it {} qp {} ip {:.0} ms m_f {:.1} t_f {:.1}",
            s.iterations,
            s.qp_solves,
            s.ip_iterations,
            s.times.total_s * 1e3,
            p.current().unwrap().trajectory.final_mass_kg(),
            p.current().unwrap().tf_s()
        ),
        other => println!("ladder: {other:?}"),
    }
    for a in p.attempts() {
        println!(
            "  {:?} {:?}: it {} ip {} work {:.0} {:.0} ms m_f {:.1}",
            a.stage,
            a.status,
            a.iterations,
            a.ip_iterations,
            a.work.unwrap_or(f64::NAN),
            a.time_s * 1e3,
            a.final_mass_kg
        );
    }
    if std::env::var("LADDER_ONLY").is_ok() {
        return;
    }
    #[cfg(feature = "ipopt")]
    {
        use ascent_planner::ipopt::{solve, IpoptSettings};
        let p = fresh();
        let wp = p.warm_problem(at1, k).unwrap();
        for (name, s, mult) in [
            ("default", IpoptSettings::default(), false),
            (
                "mu 1e-4",
                IpoptSettings {
                    mu_init: 1e-4,
                    ..Default::default()
                },
                false,
            ),
            ("warm", IpoptSettings::warm(), true),
        ] {
            let mut tr = wp.transcription.clone();
            let m = mult.then_some((&wp.lambda0[..], &wp.mu0[..]));
            let r = solve(&mut tr, &wp.w0, m, &s).unwrap();
            println!(
                "ipopt {name}: {} it {} {:.0} ms m_f {:.1} t_f {:.1}",
                r.status.name(),
                r.iterations,
                r.seconds * 1e3,
                r.w[tr.x(tr.n_nodes - 1, 4)] * tr.state_units()[4],
                at1.t0_s + r.w[tr.t()] * TIME_UNIT
            );
        }
    }
    if std::env::args().nth(1).as_deref() == Some("ladder") {
        return;
    }
    if std::env::args().nth(1).as_deref() == Some("coarse") {
        coarse_then_fine(&fresh(), &vehicle, &settings);
        return;
    }
    let p = fresh();
    let cold = SqpSettings::default();
    let variants: Vec<(&str, SqpSettings)> = vec![
        (
            "cont",
            SqpSettings {
                max_iterations: 200,
                ..settings.continuation.sqp
            },
        ),
        (
            "cold",
            SqpSettings {
                max_iterations: 200,
                ..cold
            },
        ),
    ];
    let predicted = energy_rate_horizon(&vehicle, p.current().unwrap(), at1, k);
    println!("energy-rate prediction: t_f {:.1}", at1.t0_s + predicted);
    for horizon in [at1.t0_s + predicted, 126.0, 200.0, 284.0, 320.0] {
        for remesh in [false, true] {
            let wp = p.warm_problem(at1, k).unwrap();
            let (tr0, mut w0) = (wp.transcription, wp.w0);
            let t = tr0.t();
            w0[t] = (horizon - at1.t0_s) / TIME_UNIT;
            let (tr0, w0) = if remesh {
                let fresh = Transcription::new(
                    tr0.ocp.clone(),
                    ascent_planner::mesh::Mesh::uniform(16, 6).unwrap(),
                );
                let w = ascent_planner::refine::transfer(&tr0, &w0, &fresh);
                (fresh, w)
            } else {
                (tr0, w0)
            };
            for (name, s) in &variants {
                let mut tr = tr0.clone();
                let r = sqp::solve(&mut tr, &w0, None, s);
                println!(
                    "stretch {horizon:.0} remesh {remesh} {name}: {:?} it {} qp {} ip {} {:.0} ms m_f {:.1} t_f {:.1}",
                    r.stats.status, r.stats.iterations, r.stats.qp_solves, r.stats.ip_iterations,
                    r.stats.times.total_s * 1e3,
                    r.w[tr.x(tr.n_nodes - 1, 4)] * tr.state_units()[4],
                    at1.t0_s + r.w[tr.t()] * TIME_UNIT
                );
            }
        }
    }
}

/// Mesh sequencing: the jump solved on coarse uniform meshes in turn, each solution moved
/// with its multipliers onto the next mesh, the last one 16 × 6.
fn coarse_then_fine(p: &RecedingPlanner, vehicle: &Vehicle, settings: &PlannerSettings) {
    use ascent_planner::mesh::Mesh;
    use ascent_planner::refine::{transfer, transfer_multipliers};
    let (at1, k) = (TABLE3_AT_1S, TABLE3_FACTORS);
    let s = SqpSettings {
        max_iterations: 200,
        ..settings.continuation.sqp
    };
    let predicted = energy_rate_horizon(vehicle, p.current().unwrap(), at1, k);
    for chain in mesh_list() {
        let wp = p.warm_problem(at1, k).unwrap();
        let (mut tr, mut w) = (wp.transcription, wp.w0);
        w[tr.t()] = predicted / TIME_UNIT;
        let mut mult: Option<(Vec<f64>, Vec<f64>)> = None;
        let mut line = String::new();
        let mut total = 0.0;
        for &(m, n) in chain.iter().chain(std::iter::once(&(16, 6))) {
            let mut next = Transcription::new(tr.ocp.clone(), Mesh::uniform(m, n).unwrap());
            let wn = transfer(&tr, &w, &next);
            let mn = mult
                .as_ref()
                .map(|(l, mu)| transfer_multipliers(&tr, l, mu, &next));
            let r = sqp::solve(
                &mut next,
                &wn,
                mn.as_ref().map(|(l, m)| (&l[..], &m[..])),
                &s,
            );
            total += r.stats.times.total_s;
            line += &format!(
                "{m}x{n}: {:?} it {} ip {} {:.0} ms t_f {:.1} m_f {:.1} | ",
                r.stats.status,
                r.stats.iterations,
                r.stats.ip_iterations,
                r.stats.times.total_s * 1e3,
                at1.t0_s + r.w[next.t()] * TIME_UNIT,
                r.w[next.x(next.n_nodes - 1, 4)] * next.state_units()[4],
            );
            mult = Some((r.lambda.clone(), r.mu.clone()));
            w = r.w;
            tr = next;
        }
        println!("{line}total {:.0} ms", total * 1e3);
    }
}

/// The planner's own prediction of the horizon after the jump (`jump::energy_rate_horizon`).
fn energy_rate_horizon(
    vehicle: &Vehicle,
    plan: &ascent_planner::horizon::Plan,
    at: InitialState,
    k: ScaleFactors,
) -> f64 {
    ascent_planner::jump::energy_rate_horizon(vehicle, &plan.trajectory, at.t0_s, plan.factors, k)
        .expect("the biased model gains energy along the nominal plan")
}

fn mesh_list() -> Vec<Vec<(usize, usize)>> {
    let parse = |p: &str| {
        let (a, b) = p.split_once('x').unwrap();
        (a.parse().unwrap(), b.parse().unwrap())
    };
    let spec = std::env::var("MESHES").unwrap_or_else(|_| "4x6,8x6,4x6>8x6,4x4>8x6".into());
    spec.split(',')
        .map(|c| c.split('>').filter(|p| !p.is_empty()).map(parse).collect())
        .collect()
}
