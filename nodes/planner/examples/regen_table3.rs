//! The first regeneration of the Table 3 closed loop (in-process run, T_r = 5 s, planning
//! margins φ ≤ 1.9 and rates × 0.8): the state the estimator gave at t = 5 s, the factors
//! RLS identified (the Table 3 bias), warm from the off-board plan made with the nominal
//! model. `cargo run --release -p ascent-planner --example regen_table3`
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::cases::{TABLE3_AT_1S, TABLE3_AT_5S, TABLE3_FACTORS, TABLE3_MARGINS};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::problem::InitialState;
use std::sync::Arc;
fn main() {
    let settings = PlannerSettings {
        margins: TABLE3_MARGINS,
        ..Default::default()
    };
    let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let (at1, at5, k) = (TABLE3_AT_1S, TABLE3_AT_5S, TABLE3_FACTORS);
    let arg = std::env::args().nth(1);
    let st = match arg.as_deref() {
        Some("1") => at1,
        Some("0") => InitialState {
            t0_s: 0.0,
            h_m: 0.0,
            s_m: 0.0,
            v_mps: 80.0,
            theta_rad: 0.0,
            m_kg: 128000.0,
            throttle: None,
            alpha_rad: None,
        },
        _ => at5,
    };
    // Homotopy on the factors: K from nominal to identified in steps, each warm from the last.
    if let Ok(n) = std::env::var("HOMOTOPY").map(|s| s.parse::<usize>().unwrap()) {
        for i in 1..=n {
            let a = i as f64 / n as f64;
            let ki = ScaleFactors {
                thrust: 1.0 + a * (k.thrust - 1.0),
                drag: 1.0 + a * (k.drag - 1.0),
                lift: 1.0 + a * (k.lift - 1.0),
            };
            let r = p.regenerate(st, ki);
            println!(
                "homotopy {i}/{n} K_T {:.3}: {:?}",
                ki.thrust,
                match &r {
                    ascent_planner::horizon::Regeneration::Updated(s) => format!(
                        "ok {} it {:.0} ms t_f {:.1}",
                        s.iterations,
                        s.times.total_s * 1e3,
                        p.current().unwrap().tf_s()
                    ),
                    other => format!("{other:?}").chars().take(120).collect(),
                }
            );
        }
    }
    match p.warm_solve(st, k) {
        Ok(w) => println!(
            "ok: {:?} {} it {} qp {:.0} ms m_f {:.1} t_f {:.1}",
            w.stats.status,
            w.stats.iterations,
            w.stats.qp_solves,
            w.stats.times.total_s * 1e3,
            w.trajectory.final_mass_kg(),
            w.tf_s()
        ),
        Err(e) => println!("failed: {e}"),
    }
    for horizon in [150.0, 250.0, 300.0] {
        let mut ocp = p.current().unwrap().transcription.ocp.clone();
        ocp.initial = st;
        ocp.factors = k;
        let mut tr = ascent_planner::transcription::Transcription::new(
            ocp,
            ascent_planner::mesh::Mesh::uniform(16, 6).unwrap(),
        );
        let g = ascent_planner::guess::ColdGuess {
            horizon_s: horizon,
            throttle: 1.9,
            ..Default::default()
        };
        let w0 = g.vector(&tr);
        let r = ascent_planner::sqp::solve(
            &mut tr,
            &w0,
            None,
            &ascent_planner::sqp::SqpSettings::default(),
        );
        println!(
            "cold {horizon}: {:?} it {} {:.0} ms m_f {:.1} t_f {:.1}",
            r.stats.status,
            r.stats.iterations,
            r.stats.times.total_s * 1e3,
            r.w[tr.x(tr.n_nodes - 1, 4)] * 128000.0,
            st.t0_s + r.w[tr.t()] * 100.0
        );
    }
}

/// Also: the same problem solved cold (the default guess with a 250 s horizon).
#[allow(dead_code)]
fn cold_too() {}
