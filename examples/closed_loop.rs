//! The in-process closed loop (no bus): `cargo run --release --example closed_loop -- <case>`
//! with case one of nominal, margin, table3, table3-regen, noise.
use ascent_launch::session::in_process::{run, LoopConfig, Regen};
use ascent_model::{Bias, Vehicle};
use ascent_planner::horizon::PlannerSettings;
use ascent_plant::{PlantConfig, SensorNoise};
use std::sync::Arc;

fn main() -> anyhow::Result<()> {
    let case = std::env::args().nth(1).unwrap_or_else(|| "nominal".into());
    let veh = Arc::new(Vehicle::default_vehicle());
    let mut cfg = LoopConfig {
        plant: PlantConfig {
            duration_s: 400.0,
            ..Default::default()
        },
        estimator: Default::default(),
        tracker: Default::default(),
        planner: PlannerSettings::default(),
        regeneration: None,
    };
    let margin = ascent_planner::cases::TABLE3_MARGINS;
    if let Ok(b) = std::env::var("BUDGET") {
        cfg.planner.warm.time_budget_s = b.parse().ok();
    }
    if let Ok(b) = std::env::var("ITERS") {
        cfg.planner.warm.max_iterations = b.parse().unwrap();
    }
    if let Ok(b) = std::env::var("TAU") {
        cfg.tracker.accel_filter_s = b.parse().unwrap();
    }
    match case.as_str() {
        "nominal" => {}
        "margin" => cfg.planner.margins = margin,
        "table3" => cfg.plant.bias = Bias::TABLE3,
        "table3-regen" => {
            cfg.plant.bias = Bias::TABLE3;
            cfg.planner.margins = margin;
            cfg.regeneration = Some(Regen {
                period_s: 5.0,
                delay_s: 1.0,
                first_s: std::env::var("FIRST").ok().map(|f| f.parse().unwrap()),
            });
        }
        "nominal-regen" => {
            cfg.regeneration = Some(Regen {
                period_s: 5.0,
                delay_s: 1.0,
                first_s: std::env::var("FIRST").ok().map(|f| f.parse().unwrap()),
            });
        }
        "noise" => {
            cfg.plant.noise = SensorNoise {
                altitude_m: 1.0,
                velocity_mps: 0.1,
                ..Default::default()
            };
            cfg.plant.seed = 7;
        }
        "noise-margin" => {
            cfg.plant.noise = SensorNoise {
                altitude_m: 1.0,
                velocity_mps: 0.1,
                ..Default::default()
            };
            cfg.plant.seed = 7;
            cfg.planner.margins = margin;
        }
        other => anyhow::bail!("unknown case {other}"),
    }
    let t0 = std::time::Instant::now();
    let r = run(veh, &cfg, |_| {})?;
    let mut worst_h: f64 = 0.0;
    let mut worst_t: f64 = 0.0;
    for row in r.rows.iter().filter(|r| r.t_s >= 1.0) {
        worst_h = worst_h.max((row.est_h_m - row.h_m).abs());
        worst_t = worst_t.max((row.est_theta_deg - row.theta_deg).abs());
    }
    println!(
        "case {case}: {} ({:.1} s wall)",
        r.ended,
        t0.elapsed().as_secs_f64()
    );
    println!("  t_f {:.2} s, terminal dh {:+.3} m, dv {:+.3} m/s, dtheta {:+.4} deg, m_f {:.1} kg, q_max {:.0} Pa",
        r.final_time_s, r.terminal_error.altitude_m, r.terminal_error.velocity_mps, r.terminal_error.path_angle_deg,
        r.final_mass_kg, r.max_dynamic_pressure_pa);
    println!("  ESO worst after 1 s: h {worst_h:.4} m, theta {worst_t:.4} deg; alpha rate-limited {:.1} %, throttle saturated {:.1} %",
        100.0 * r.alpha_rate_limited_share, 100.0 * r.throttle_saturated_share);
    let last = r.rows.last().unwrap();
    println!("  last row: t {:.2} h {:.1} ref_h {:.1} v {:.1} ref_v {:.1} th {:.2} ref_th {:.2} K {:.3} {:.3} {:.3} tracker {}",
        last.t_s, last.h_m, last.ref_h_m, last.v_mps, last.ref_v_mps, last.theta_deg, last.ref_theta_deg, last.k_thrust, last.k_drag, last.k_lift, last.tracker);
    let failed = r
        .regenerations
        .iter()
        .filter(|g| !g.status.published())
        .count();
    println!(
        "  regenerations {} (not converged {failed})",
        r.regenerations.len()
    );
    for g in r.regenerations.iter().filter(|g| !g.status.published()) {
        println!("    {:?}", g);
    }
    // Solve figures of the converged regenerations (request 0 is the off-board solve).
    let mut ms: Vec<f64> = r
        .regenerations
        .iter()
        .filter(|g| g.request > 0 && g.status.published())
        .map(|g| g.solve_ms)
        .collect();
    let mut its: Vec<usize> = r
        .regenerations
        .iter()
        .filter(|g| g.request > 0 && g.status.published())
        .map(|g| g.iterations)
        .collect();
    ms.sort_by(f64::total_cmp);
    its.sort();
    if !ms.is_empty() {
        println!("  converged regenerations {}: solve ms median {:.0} max {:.0}; iterations median {} max {}",
            ms.len(), ms[ms.len() / 2], ms[ms.len() - 1], its[its.len() / 2], its[its.len() - 1]);
    }
    if std::env::var_os("VERBOSE").is_some() {
        for g in &r.regenerations {
            println!(
                "    {:>3} t {:6.1} {:<10} {:>4} it {:>4} qp {:>8.0} ms t_f {:7.2} m_f {:8.1} {}",
                g.request,
                g.t_s,
                g.status,
                g.iterations,
                g.qp_solves,
                g.solve_ms,
                g.final_time_s,
                g.final_mass_kg,
                g.message
            );
        }
    }
    Ok(())
}
