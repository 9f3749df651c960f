//! Warm regenerations like `ascent bench plan` (same spreads, an LCG instead of ChaCha, so
//! not the same cases), with the per-phase times: a development aid.
//! `cargo run --release -p ascent-planner --example sweep -- [cases]`
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::problem::InitialState;
use std::sync::Arc;

fn lcg(seed: &mut u64, lo: f64, hi: f64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    lo + (hi - lo) * ((*seed >> 11) as f64 / (1u64 << 53) as f64)
}

fn pct(v: &[f64], p: f64) -> f64 {
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let cases: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().unwrap())
        .unwrap_or(30);
    let mut p = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings::default(),
    );
    // Development overrides of the warm settings.
    if let Ok(v) = std::env::var("WARM_PENALTY") {
        p.settings.warm.penalty = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("WARM_RADIUS") {
        p.settings.warm.trust_radius = v.parse().unwrap();
    }
    if std::env::var_os("WARM_PLAIN").is_some() {
        p.settings.warm.plain_qp_first = true;
    }
    if let Ok(v) = std::env::var("WARM_PROX") {
        p.settings.warm.rate_proximal = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("WARM_NM") {
        p.settings.warm.nonmonotone_memory = v.parse().unwrap();
    }
    if std::env::var_os("WARM_CLIP").is_some() {
        p.settings.warm.convexify = ascent_planner::transcription::Convexify::Clip;
    }
    if std::env::var_os("WARM_SHIFT").is_some() {
        p.settings.warm.inertia_shift = true;
    }
    let t = std::time::Instant::now();
    let plan = p.cold_start(ScaleFactors::NOMINAL).unwrap().clone();
    println!(
        "cold: {:.0} ms, {} QPs, m_f {:.1}, {:?}",
        t.elapsed().as_secs_f64() * 1e3,
        plan.stats.qp_solves,
        plan.trajectory.final_mass_kg(),
        plan.stats.times
    );
    let mut seed = 7u64;
    for (name, dh, dv, dth, flo, fhi) in [
        ("in flight", 50.0, 0.01, 0.2, 0.95, 1.05),
        ("hard", 2000.0, 0.05, 1.0, 0.7, 1.3),
    ] {
        let (mut times, mut qps) = (Vec::new(), Vec::new());
        let (mut ok, mut ev, mut de, mut qp, mut nqp) = (0, 0.0, 0.0, 0.0, 0);
        for case in 0..cases {
            let t_k = lcg(&mut seed, 5.0, plan.tf_s() - 20.0);
            let tr = &plan.transcription;
            let s = (t_k - plan.t0_s()) / (plan.tf_s() - plan.t0_s());
            let at = |v: &[f64]| tr.mesh.interpolate(v, s);
            let x = &plan.trajectory;
            let st = InitialState {
                t0_s: t_k,
                h_m: (at(&x.h_m) + lcg(&mut seed, -dh, dh)).max(0.0),
                s_m: at(&x.s_m),
                v_mps: at(&x.v_mps) * (1.0 + lcg(&mut seed, -dv, dv)),
                theta_rad: at(&x.theta_rad) + lcg(&mut seed, -dth, dth).to_radians(),
                m_kg: at(&x.m_kg),
                throttle: Some(at(&x.throttle).clamp(0.0, 2.0)),
                alpha_rad: Some(at(&x.alpha_rad).clamp(-3f64.to_radians(), 21f64.to_radians())),
            };
            let f = ScaleFactors {
                thrust: lcg(&mut seed, flo, fhi),
                drag: lcg(&mut seed, flo, fhi),
                lift: lcg(&mut seed, flo, fhi),
            };
            // SWEEP_CASE=k: solve only case k of each sweep (the others still draw numbers).
            if std::env::var("SWEEP_CASE").is_ok_and(|k| k.parse::<usize>().unwrap() != case) {
                continue;
            }
            let t = std::time::Instant::now();
            let r = p.warm_solve(st, f);
            times.push(t.elapsed().as_secs_f64() * 1e3);
            match r {
                Ok(w) => {
                    if w.stats.qp_solves > 8 {
                        println!(
                            "  slow case {case}, t = {t_k:.1}: {} iterations, {} QPs, {} rejected",
                            w.stats.iterations, w.stats.qp_solves, w.stats.rejected_steps
                        );
                    }
                    ok += 1;
                    qps.push(w.stats.qp_solves as f64);
                    ev += w.stats.times.evaluate_s;
                    de += w.stats.times.derivatives_s;
                    qp += w.stats.times.qp_s;
                    nqp += w.stats.qp_solves;
                }
                Err(e) => println!("  failed case {case}, t = {t_k:.1}: {e}"),
            }
        }
        if times.is_empty() {
            continue;
        }
        times.sort_by(|a, b| a.total_cmp(b));
        qps.sort_by(|a, b| a.total_cmp(b));
        let n = qps.len().max(1) as f64;
        println!(
            "{name}: {ok}/{cases}; ms median {:.0} p90 {:.0} p99 {:.0}; QPs median {:.0} p90 {:.0}; per converged solve: eval {:.1} ms, deriv {:.1} ms, qp {:.1} ms ({:.1} ms per QP)",
            pct(&times, 0.5),
            pct(&times, 0.9),
            pct(&times, 0.99),
            if qps.is_empty() { f64::NAN } else { pct(&qps, 0.5) },
            if qps.is_empty() { f64::NAN } else { pct(&qps, 0.9) },
            1e3 * ev / n,
            1e3 * de / n,
            1e3 * qp / n,
            1e3 * qp / nqp.max(1) as f64
        );
    }
}
