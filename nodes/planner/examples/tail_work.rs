//! The work of recorded regenerations under a work budget: each request of a
//! `ascent bench plan` cases file (JSON lines) replayed with at most `budget` QP
//! interior-point iterations, printing the share in force by the deadline and the requests
//! that were not. Load-independent, so usable while the machine is busy.
//! `cargo run --release -p ascent-planner --example tail_work -- <cases.jsonl> [budget] [stride]`
//! (budget 0: unbounded). `ONLY=24,27` solves those lines only and prints each plan's t_f
//! and final mass; `ACCEPT=` sets the acceptable stationarity, `PATH_ANGLE_PENALTY=` the
//! soft path-angle bound's weight (`[planner] path_angle_penalty`), `PATH_ANGLE_FUNNEL=` the
//! share of the horizon a start above that bound is let down over (`path_angle_funnel`),
//! `QP_INEXACT=JUMP[,WARM]` the QPs' inexactness (`replay::set_qp_inexact`), and
//! `SET='continuation.jump_coarse_degree=5;warm.max_iterations=40'` any setting (a dotted key
//! and a JSON value), `PER_REQUEST=1` prints each request's work, SQP iterations and the stages
//! its ladder ran, `NO_CARRIED=1` replays each from its plan in force alone.
mod common;

use ascent_model::Vehicle;
use ascent_planner::horizon::{Budget, PlanError, RecedingPlanner, Regeneration};
use ascent_planner::replay::RegenerationCase;
use std::io::BufRead;
use std::sync::Arc;

fn main() {
    common::init_logging();
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .map_or("runs/bench/regenerations.jsonl", |s| s.as_str());
    let budget: usize = args.get(2).map_or(450, |s| s.parse().expect("budget"));
    let stride: usize = args.get(3).map_or(1, |s| s.parse().expect("stride"));
    // ONLY=24,27: just these requests (line numbers from 0).
    let only: Option<Vec<usize>> = std::env::var("ONLY")
        .ok()
        .map(|s| s.split(',').map(|x| x.parse().expect("ONLY")).collect());
    let file = std::io::BufReader::new(std::fs::File::open(path).expect("cases file"));
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let (mut ips, mut late, mut total_ms) = (Vec::new(), Vec::new(), 0.0);
    let mut accepted: Vec<String> = Vec::new();
    for (i, line) in file.lines().enumerate() {
        if i % stride != 0 || only.as_ref().is_some_and(|o| !o.contains(&i)) {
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
        let mut settings = settings;
        if let Ok(v) = std::env::var("ACCEPT") {
            let v: f64 = v.parse().expect("accept");
            settings.warm.acceptable_stationarity_tol = v;
            settings.continuation.sqp.acceptable_stationarity_tol = v;
        }
        if let Ok(v) = std::env::var("QP_INEXACT") {
            ascent_planner::replay::set_qp_inexact(&mut settings, &v).expect("QP_INEXACT");
        }
        if let Ok(v) = std::env::var("PATH_ANGLE_PENALTY") {
            settings.path_angle_penalty = v.parse().expect("PATH_ANGLE_PENALTY");
        }
        if let Ok(v) = std::env::var("PATH_ANGLE_FUNNEL") {
            settings.path_angle_funnel = v.parse().expect("PATH_ANGLE_FUNNEL");
        }
        if let Ok(v) = std::env::var("SET") {
            settings = patched(settings, &v);
        }
        let mut planner = RecedingPlanner::new(vehicle.clone(), settings);
        if std::env::var_os("NO_CARRIED").is_some() {
            planner.restore(&c.plan).expect("restore");
        } else {
            planner.restore_case(&c).expect("restore");
        }
        let t = std::time::Instant::now();
        let r = planner.regenerate(c.state, c.factors);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        total_ms += ms;
        if std::env::var_os("PER_REQUEST").is_some() {
            // One line a request: its work, SQP iterations and the ladder's stages.
            let stages: Vec<String> = planner
                .attempts()
                .iter()
                .map(|a| format!("{:?}:{:?}:{:.0}", a.stage, a.status, a.work.unwrap_or(0.0)))
                .collect();
            let m_f = match &r {
                Regeneration::Updated(_) => planner.current().map(|p| p.trajectory.final_mass_kg()),
                _ => None,
            };
            println!(
                "req {i} {} #{} t {:.1} ms {ms:.0} work {:.0} its {} {} m_f {}",
                c.flight,
                c.request,
                c.state.t0_s,
                planner
                    .attempts()
                    .iter()
                    .filter_map(|a| a.work)
                    .sum::<f64>(),
                planner
                    .attempts()
                    .iter()
                    .map(|a| a.iterations)
                    .sum::<usize>(),
                stages.join(" "),
                m_f.map_or("-".into(), |m| format!("{m:.1}"))
            );
        }
        let (ok, ip, what) = match &r {
            Regeneration::Updated(s) => {
                if only.is_some() {
                    let plan = planner.current().unwrap();
                    let m_f = plan.trajectory.final_mass_kg();
                    println!("{i}: t_f {:.1} m_f {m_f:.1}", plan.tf_s());
                    println!("{i}: {s:?}");
                }
                (true, s.ip_iterations, "converged".to_string())
            }
            Regeneration::Kept(PlanError::NotConverged { status, stats, .. }) => {
                (false, stats.ip_iterations, format!("{status:?}"))
            }
            Regeneration::Kept(e) => (false, 0, format!("kept: {e}")),
            Regeneration::Skipped(_) => continue,
        };
        if let Regeneration::Updated(s) = &r {
            if s.status == ascent_planner::sqp::SolveStatus::Acceptable {
                let m_acc = planner.current().unwrap().trajectory.final_mass_kg();
                let full_settings = ascent_planner::horizon::PlannerSettings {
                    budget: Budget::default(),
                    ..settings
                };
                let mut full = RecedingPlanner::new(vehicle.clone(), full_settings);
                full.restore_case(&c).expect("restore");
                let r = full.regenerate(c.state, c.factors);
                let m_full = matches!(r, Regeneration::Updated(_))
                    .then(|| full.current().unwrap().trajectory.final_mass_kg());
                accepted.push(format!(
                    "{i:5} {} #{} t {:.1} ip {ip}: acceptable m_f {m_acc:.1} kg, unbounded {} ({})",
                    c.flight,
                    c.request,
                    c.state.t0_s,
                    m_full.map_or("-".into(), |m| format!(
                        "{m:.1} kg, Δ {:+.2} kg = {:+.4} %",
                        m_acc - m,
                        100.0 * (m_acc - m) / m
                    )),
                    s.message
                ));
            }
        }
        ips.push(ip);
        if !ok {
            late.push(format!(
                "{i:5} {} #{} t {:.1} ip {ip} {what}",
                c.flight, c.request, c.state.t0_s
            ));
        }
    }
    ips.sort_unstable();
    let q = |p: f64| ips[((ips.len() - 1) as f64 * p).round() as usize];
    println!(
        "{} requests, budget {budget}: {} not in force ({:.2} % on time); IP p50 {} p90 {} p99 {} max {}; sum {} ; {:.0} ms",
        ips.len(),
        late.len(),
        100.0 * (1.0 - late.len() as f64 / ips.len() as f64),
        q(0.5),
        q(0.9),
        q(0.99),
        ips[ips.len() - 1],
        ips.iter().sum::<usize>(),
        total_ms
    );
    for l in &late {
        println!("  {l}");
    }
    println!("{} accepted at the deadline:", accepted.len());
    for l in &accepted {
        println!("  {l}");
    }
}

/// `settings` with `key=json;…` set (dotted keys into the settings' JSON form).
fn patched(
    settings: ascent_planner::horizon::PlannerSettings,
    set: &str,
) -> ascent_planner::horizon::PlannerSettings {
    let mut v = serde_json::to_value(settings).expect("settings to JSON");
    for kv in set.split(';').filter(|s| !s.is_empty()) {
        let (key, value) = kv.split_once('=').expect("SET: key=value");
        let mut at = &mut v;
        for k in key.split('.') {
            at = at
                .get_mut(k)
                .unwrap_or_else(|| panic!("SET: no setting {key}"));
        }
        *at = serde_json::from_str(value).expect("SET: a JSON value");
    }
    serde_json::from_value(v).expect("SET: settings from JSON")
}
