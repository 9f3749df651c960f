//! Experiments on the Table 3 regeneration (not a test): cold solves of the state at
//! t = 0/1/5 s with the Table 3 factors from several guesses and meshes.
//! `STATE=1 MESH=16x6 HORIZONS=150,250 PHI=1.9 ALPHA=5 PEAK=30 MF=0.8 cargo run --release -p ascent-planner --example probe`
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::Ocp;
use ascent_planner::sqp::{solve, SqpSettings};
use ascent_planner::transcription::Transcription;
use std::sync::Arc;

fn env<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(d)
}

fn main() {
    let veh = Arc::new(Vehicle::default_vehicle());
    let margins = ascent_planner::cases::TABLE3_MARGINS;
    let k = ScaleFactors {
        thrust: env("KT", 0.665),
        drag: env("KD", 0.91),
        lift: env("KL", 0.91),
    };
    let mut ocp = Ocp::from_mission(veh.clone(), k, &margins).unwrap();
    let state: String = env("STATE", "1".to_string());
    ocp.initial = match state.as_str() {
        "1" => ascent_planner::cases::TABLE3_AT_1S,
        "5" => ascent_planner::cases::TABLE3_AT_5S,
        _ => ocp.initial,
    };
    let mesh: String = env("MESH", "16x6".to_string());
    let (m, n) = mesh.split_once('x').unwrap();
    let (m, n): (usize, usize) = (m.parse().unwrap(), n.parse().unwrap());
    let horizons: String = env("HORIZONS", "150,200,250,300".to_string());
    let convexify = match env("CONVEX", "aug".to_string()).as_str() {
        "clip" => ascent_planner::transcription::Convexify::Clip,
        "mirror" => ascent_planner::transcription::Convexify::Mirror,
        _ => ascent_planner::transcription::Convexify::Augmented,
    };
    let settings = SqpSettings {
        max_iterations: env("ITERS", 200),
        convexify,
        inertia_shift: env("INERTIA", 1) == 1,
        plain_qp_first: env("PLAIN", 0) == 1,
        eigen_floor: env("FLOOR", 1e-6),
        ..Default::default()
    };
    if std::env::var_os("REGEN").is_some() {
        // One regeneration of the planner as configured by default (margins as above).
        use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
        let mut p = RecedingPlanner::new(
            veh.clone(),
            PlannerSettings {
                margins,
                ..Default::default()
            },
        );
        p.cold_start(ScaleFactors::NOMINAL).unwrap();
        let t = std::time::Instant::now();
        let r = p.regenerate(ocp.initial, k);
        let c = p.current().unwrap();
        println!(
            "regen: {:.1} s wall, t_f {:.1} m_f {:.1}: {}",
            t.elapsed().as_secs_f64(),
            c.tf_s(),
            c.trajectory.final_mass_kg(),
            format!("{r:?}").chars().take(400).collect::<String>()
        );
        return;
    }
    if let Ok(steps) = std::env::var("HOMOTOPY") {
        // Continuation on the factors from the nominal off-board plan, each step warm from
        // the last converged one; STEPS lists the K_T fractions a in [0, 1].
        use ascent_planner::horizon::{PlannerSettings, RecedingPlanner, Regeneration};
        let ps = PlannerSettings {
            margins,
            mesh_intervals: m,
            mesh_degree: n,
            warm: SqpSettings {
                time_budget_s: None,
                inertia_shift: env("INERTIA", 0) == 1,
                ..settings
            },
            ..Default::default()
        };
        let mut p = RecedingPlanner::new(veh.clone(), ps);
        p.cold_start(ScaleFactors::NOMINAL).unwrap();
        for a in steps.split(',').map(|s| s.parse::<f64>().unwrap()) {
            let ki = ScaleFactors {
                thrust: 1.0 + a * (k.thrust - 1.0),
                drag: 1.0 + a * (k.drag - 1.0),
                lift: 1.0 + a * (k.lift - 1.0),
            };
            let r = p.regenerate(ocp.initial, ki);
            let c = p.current().unwrap();
            let hmax = c.trajectory.h_m.iter().cloned().fold(0.0, f64::max);
            match r {
                Regeneration::Updated(s) => {
                    println!(
                    "a {a:.3} K_T {:.3}: ok it {} qp {} {:.0} ms t_f {:.1} m_f {:.1} h_max {:.0}",
                    ki.thrust, s.iterations, s.qp_solves, s.times.total_s * 1e3, c.tf_s(),
                    c.trajectory.final_mass_kg(), hmax
                )
                }
                Regeneration::Kept(ascent_planner::horizon::PlanError::NotConverged {
                    stats,
                    ..
                }) => {
                    println!(
                        "a {a:.3} K_T {:.3}: FAIL {:?} it {} viol {:.1e} stat {:.1e} fb {} | {}",
                        ki.thrust,
                        stats.status,
                        stats.iterations,
                        stats.max_violation,
                        stats.stationarity,
                        stats.hessian_fallbacks,
                        stats.message
                    );
                    if let Ok(more) = std::env::var("MORE") {
                        // The same solve with more iterations: where does the iterate go?
                        let prev = p.current().unwrap();
                        let sh = prev
                            .mesh()
                            .shift(prev.t0_s(), prev.tf_s(), ocp.initial.t0_s)
                            .unwrap();
                        let mut o = prev.transcription.ocp.clone();
                        o.initial = ocp.initial;
                        o.factors = ki;
                        let mut tr = Transcription::new(o, sh.mesh.clone());
                        let w0 = ascent_planner::horizon::warm_vector(prev, &sh, &tr);
                        let (l0, m0) = ascent_planner::horizon::warm_multipliers(prev, &sh, &tr);
                        if more.parse::<usize>().unwrap() > 0 {
                            let st = SqpSettings {
                                max_iterations: 100,
                                ..p.settings.warm
                            };
                            let r = solve(&mut tr, &w0, Some((&l0, &m0)), &st);
                            println!(
                                "   {:?} it {} t_f {:.1} m_f {:.1} viol {:.1e} stat {:.1e}",
                                r.stats.status,
                                r.stats.iterations,
                                ocp.initial.t0_s + r.w[tr.t()] * 100.0,
                                r.w[tr.x(tr.n_nodes - 1, 4)] * veh.m0,
                                r.stats.max_violation,
                                r.stats.stationarity
                            );
                        }
                    }
                }
                other => println!("a {a:.3}: {other:?}"),
            }
        }
        if let Ok(seq) = std::env::var("SEQ") {
            // Steps a@T (factors fraction a, horizon fixed to T s from t0, or "free"), each
            // warm from the last converged one, on the current plan's mesh shifted to t0.
            let prev = p.current().unwrap();
            let sh = prev
                .mesh()
                .shift(prev.t0_s(), prev.tf_s(), ocp.initial.t0_s)
                .unwrap();
            let mut o = prev.transcription.ocp.clone();
            o.initial = ocp.initial;
            let tr0 = Transcription::new(o.clone(), sh.mesh.clone());
            let mut w = ascent_planner::horizon::warm_vector(prev, &sh, &tr0);
            let (mut l, mut mu) = ascent_planner::horizon::warm_multipliers(prev, &sh, &tr0);
            for item in seq.split(',') {
                let (a, t) = item.split_once('@').unwrap();
                let a: f64 = a.parse().unwrap();
                let mut oi = o.clone();
                oi.factors = ScaleFactors {
                    thrust: 1.0 + a * (k.thrust - 1.0),
                    drag: 1.0 + a * (k.drag - 1.0),
                    lift: 1.0 + a * (k.lift - 1.0),
                };
                let mut w0 = w.clone();
                if let Ok(t) = t.parse::<f64>() {
                    oi.limits.horizon_min_s = t;
                    oi.limits.horizon_max_s = t;
                    w0[tr0.t()] = t / 100.0;
                }
                let mut tr = Transcription::new(oi, sh.mesh.clone());
                let st = SqpSettings {
                    max_iterations: env("ITERS", 100),
                    ..p.settings.warm
                };
                let r = solve(&mut tr, &w0, Some((&l, &mu)), &st);
                println!(
                    "seq {item}: {:?} it {} qp {} fb {} {:.0} ms t_f {:.1} m_f {:.1} viol {:.1e} stat {:.1e} {}",
                    r.stats.status, r.stats.iterations, r.stats.qp_solves, r.stats.hessian_fallbacks,
                    r.stats.times.total_s * 1e3, ocp.initial.t0_s + r.w[tr.t()] * 100.0,
                    r.w[tr.x(tr.n_nodes - 1, 4)] * veh.m0, r.stats.max_violation, r.stats.stationarity,
                    r.stats.message
                );
                if r.stats.status == ascent_planner::sqp::SolveStatus::Converged
                    || std::env::var_os("KEEPGOING").is_some()
                {
                    w = r.w;
                    l = r.lambda;
                    mu = r.mu;
                }
            }
        }
        if std::env::var_os("PRINT").is_some() {
            let t = &p.current().unwrap().trajectory;
            for j in 0..t.t_s.len() {
                println!(
                    "{:7.2} h {:8.0} v {:7.1} th {:6.2} m {:8.0} phi {:.3} a {:6.2} dphi {:+.4} da {:+.3}",
                    t.t_s[j], t.h_m[j], t.v_mps[j], t.theta_rad[j].to_degrees(), t.m_kg[j],
                    t.throttle[j], t.alpha_rad[j].to_degrees(), t.throttle_rate_per_s[j],
                    t.alpha_rate_rad_s[j].to_degrees()
                );
            }
        }
        return;
    }
    for h in horizons.split(',').map(|s| s.parse::<f64>().unwrap()) {
        let mut tr = Transcription::new(ocp.clone(), Mesh::uniform(m, n).unwrap());
        let g = ColdGuess {
            horizon_s: h,
            throttle: env("PHI", 1.9),
            alpha_deg: env("ALPHA", 5.0),
            path_angle_peak_deg: env("PEAK", 30.0),
            final_mass_fraction: env("MF", 0.88),
        };
        let w0 = g.vector(&tr);
        let r = solve(&mut tr, &w0, None, &settings);
        println!(
            "cold {h}: {:?} it {} qp {} {:.0} ms m_f {:.1} t_f {:.1} viol {:.1e} stat {:.1e} fb {} | {}",
            r.stats.status,
            r.stats.iterations,
            r.stats.qp_solves,
            r.stats.times.total_s * 1e3,
            r.w[tr.x(tr.n_nodes - 1, 4)] * veh.m0,
            ocp.initial.t0_s + r.w[tr.t()] * 100.0,
            r.stats.max_violation,
            r.stats.stationarity,
            r.stats.hessian_fallbacks,
            r.stats.message
        );
    }
}
