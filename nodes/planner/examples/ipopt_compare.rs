//! The planner's optimum checked against an independent NLP solver: Ipopt (interior point,
//! MUMPS, exact Hessian) solves the *same* transcribed problem — the same variables,
//! bounds, defects, terminal rows, dynamic-pressure rows and objective, evaluated by the
//! transcription's own functions, with the exact Lagrangian Hessian — and its final mass
//! and t_f are compared with the SQP's:
//!
//! 1. the off-board (cold) problem from the ten cold guesses of `examples/cold.rs`;
//! 2. the warm regenerations of `ascent bench plan` (same seed, same cases), each from the
//!    same (7)-(9) warm start: which cases each solver converges on, and whether the two
//!    optima agree (final mass within 0.1 %).
//!
//! Needs Ipopt's C library (Debian: `apt-get install coinor-libipopt-dev`), hence the
//! feature: `cargo run --release -p ascent-planner --features ipopt --example ipopt_compare
//! [-- CASES]` (the solver itself is `ascent_planner::ipopt`).

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::sqp::{solve, SqpSettings};
use ascent_planner::sweep;
use ascent_planner::transcription::Transcription;
use std::sync::Arc;
use std::time::Instant;

/// Ipopt from `w0` with its default start (barrier 0.1, no multipliers).
fn ipopt(tr: &mut Transcription, w0: &[f64]) -> ascent_planner::ipopt::IpoptOutcome {
    let s = ascent_planner::ipopt::IpoptSettings::default();
    ascent_planner::ipopt::solve(tr, w0, None, &s).expect("Ipopt accepts the transcription")
}

fn final_mass_kg(tr: &Transcription, w: &[f64]) -> f64 {
    w[tr.x(tr.n_nodes - 1, 4)] * tr.state_units()[4]
}

fn tf_s(tr: &Transcription, w: &[f64]) -> f64 {
    tr.ocp.initial.t0_s + w[tr.t()] * ascent_planner::transcription::TIME_UNIT
}

/// `state h,s,v,θ_deg,m,φ,α_deg,t kT,kD,kL [φ_max rate_fraction]`: one regeneration's problem
/// from a state of a closed-loop run (`run.csv`), on uniform meshes over a guessed horizon,
/// both solvers from the same straight-line guess — is it feasible at all?
fn one_state(args: &[String]) {
    let nums = |s: &str| -> Vec<f64> { s.split(',').map(|v| v.trim().parse().unwrap()).collect() };
    let x = nums(&args[0]);
    let k = nums(&args[1]);
    let margins = PlanningMargins {
        throttle_max: args.get(2).map(|v| v.parse().unwrap()),
        rate_fraction: args.get(3).map(|v| v.parse().unwrap()).unwrap_or(1.0),
        full_rate_s: 0.0,
    };
    let factors = ScaleFactors {
        thrust: k[0],
        drag: k[1],
        lift: k[2],
    };
    let veh = Arc::new(Vehicle::default_vehicle());
    let mut ocp = Ocp::from_mission(veh, factors, &margins).unwrap();
    ocp.initial.h_m = x[0];
    ocp.initial.s_m = x[1];
    ocp.initial.v_mps = x[2];
    ocp.initial.theta_rad = x[3].to_radians();
    ocp.initial.m_kg = x[4];
    ocp.initial.throttle = Some(x[5]);
    ocp.initial.alpha_rad = Some(x[6].to_radians());
    ocp.initial.t0_s = x[7];
    let cases = [
        (4, 20.0, None),
        (8, 25.0, None),
        (16, 25.0, None),
        (4, 20.0, Some(1.0)),
        (16, 25.0, Some(1.0)),
    ];
    for (intervals, horizon, penalty) in cases {
        let mut ocp = ocp.clone();
        ocp.terminal_penalty = penalty;
        let mut tr = Transcription::new(ocp, Mesh::uniform(intervals, 6).unwrap());
        let guess = ColdGuess {
            horizon_s: horizon,
            throttle: x[5],
            alpha_deg: x[6],
            path_angle_peak_deg: 0.0,
            final_mass_fraction: 0.97,
        };
        let w0 = guess.vector(&tr);
        let r = solve(&mut tr, &w0, None, &SqpSettings::default());
        let (m_sqp, tf_sqp) = (final_mass_kg(&tr, &r.w), tf_s(&tr, &r.w));
        let ip = ipopt(&mut tr, &w0);
        let miss = tr.terminal_miss(&r.w);
        println!(
            "{:>4} terminal, {intervals:>2} x 6, guess {horizon:.0} s | SQP miss (km, a_f, 10 deg) {:.1e}, {:.1e}, {:.1e} |",
            if penalty.is_some() { "L1" } else { "hard" },
            miss[0],
            miss[1],
            miss[2]
        );
        println!(
            "    SQP {:?} ({} it, violation {:.1e}) m_f {m_sqp:.1} t_f {tf_sqp:.2} | Ipopt {} m_f {:.1} t_f {:.2} ({:.2} s)",
            r.stats.status,
            r.stats.iterations,
            r.stats.max_violation,
            ip.status.name(),
            final_mass_kg(&tr, &ip.w),
            tf_s(&tr, &ip.w),
            ip.seconds
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("state") {
        return one_state(&args[1..]);
    }
    let cases: usize = args.first().map(|a| a.parse().unwrap()).unwrap_or(50);
    let veh = Arc::new(Vehicle::default_vehicle());

    println!("1. The off-board problem (16 x 6 LGR), ten cold guesses: SQP | Ipopt");
    let ocp = Ocp::from_mission(
        veh.clone(),
        ScaleFactors::NOMINAL,
        &PlanningMargins::default(),
    )
    .unwrap();
    let guesses = ColdGuess::ROBUSTNESS_SET;
    println!(
        "{:>8} {:>5} {:>5} | {:>12} {:>10} {:>8} | {:>26} {:>12} {:>10} {:>8} | {:>9}",
        "tf_guess",
        "phi",
        "alpha",
        "SQP m_f",
        "t_f",
        "s",
        "Ipopt status",
        "m_f",
        "t_f",
        "s",
        "Δm_f [%]"
    );
    for &(tf, phi, alpha) in &guesses {
        let mut tr = Transcription::new(ocp.clone(), Mesh::uniform(16, 6).unwrap());
        let guess = ColdGuess {
            horizon_s: tf,
            throttle: phi,
            alpha_deg: alpha,
            ..ColdGuess::default()
        };
        let w0 = guess.vector(&tr);
        let t = Instant::now();
        let r = solve(&mut tr, &w0, None, &SqpSettings::default());
        let sqp_s = t.elapsed().as_secs_f64();
        let sqp_ok = r.stats.status == ascent_planner::sqp::SolveStatus::Converged;
        let (m_sqp, tf_sqp) = (final_mass_kg(&tr, &r.w), tf_s(&tr, &r.w));
        let ip = ipopt(&mut tr, &w0);
        let (m_ip, tf_ip) = (final_mass_kg(&tr, &ip.w), tf_s(&tr, &ip.w));
        println!(
            "{tf:>8.0} {phi:>5.1} {alpha:>5.1} | {:>12} {:>10} {sqp_s:>8.2} | {:>26} {m_ip:>12.1} {tf_ip:>10.2} {:>8.2} | {}",
            if sqp_ok { format!("{m_sqp:.1}") } else { format!("{:?}", r.stats.status) },
            if sqp_ok { format!("{tf_sqp:.2}") } else { "-".into() },
            ip.status.name(),
            ip.seconds,
            if sqp_ok && ip.status.converged() { format!("{:+.4}", 100.0 * (m_sqp - m_ip) / m_ip) } else { "-".into() }
        );
    }

    println!("\n2. Warm regenerations of `ascent bench plan` (seed 1, {cases} per sweep), same warm start");
    // As `ascent bench plan`: convergence is counted without the wall-time budget, which
    // would make it depend on the machine's load.
    let mut settings = PlannerSettings::default();
    settings.warm.time_budget_s = None;
    let mut planner = RecedingPlanner::new(veh, settings);
    let plan = planner.cold_start(ScaleFactors::NOMINAL).unwrap().clone();
    for (sw, cases) in sweep::standard(&plan, cases, 1) {
        let (mut both, mut sqp_only, mut ipopt_only, mut neither, mut agree) = (0, 0, 0, 0, 0);
        let mut worst_dm: f64 = 0.0;
        let mut ipopt_times = Vec::new();
        let mut lines = Vec::new();
        for (k, c) in cases.iter().enumerate() {
            let sqp = planner.warm_solve(c.state, c.factors);
            let wp = planner.warm_problem(c.state, c.factors).unwrap();
            let (mut tr, w0) = (wp.transcription, wp.w0);
            let ip = ipopt(&mut tr, &w0);
            ipopt_times.push(ip.seconds);
            let m_ip = final_mass_kg(&tr, &ip.w);
            match (&sqp, ip.status.converged()) {
                (Ok(p), true) => {
                    both += 1;
                    let dm = (p.trajectory.final_mass_kg() - m_ip) / m_ip;
                    worst_dm = worst_dm.max(dm.abs());
                    if dm.abs() <= 1e-3 {
                        agree += 1;
                    } else {
                        lines.push(format!(
                            "  case {k} t = {:.1} s: different optima, SQP {:.1} kg, Ipopt {m_ip:.1} kg",
                            c.state.t0_s,
                            p.trajectory.final_mass_kg()
                        ));
                    }
                }
                (Ok(_), false) => {
                    sqp_only += 1;
                    lines.push(format!(
                        "  case {k} t = {:.1} s: SQP converged, Ipopt {}",
                        c.state.t0_s,
                        ip.status.name()
                    ));
                }
                (Err(e), true) => {
                    ipopt_only += 1;
                    lines.push(format!(
                        "  case {k} t = {:.1} s: Ipopt converged ({m_ip:.1} kg, {:.2} s), SQP: {e}",
                        c.state.t0_s, ip.seconds
                    ));
                }
                (Err(e), false) => {
                    neither += 1;
                    lines.push(format!(
                        "  case {k} t = {:.1} s: neither: Ipopt {}, SQP: {e}",
                        c.state.t0_s,
                        ip.status.name()
                    ));
                }
            }
            let _ = ip.evaluations;
        }
        ipopt_times.sort_by(|a, b| a.total_cmp(b));
        let med = ipopt_times[ipopt_times.len() / 2] * 1e3;
        let p99 = ipopt_times
            [((ipopt_times.len() as f64 * 0.99).ceil() as usize).min(ipopt_times.len()) - 1]
            * 1e3;
        println!("{}:", sw.name);
        println!(
            "  both converged {both} (same optimum within 0.1 %: {agree}; largest |Δm_f| {:.4} %), SQP only {sqp_only}, Ipopt only {ipopt_only}, neither {neither}",
            100.0 * worst_dm
        );
        println!(
            "  SQP converged to the independent optimum in {agree} of the {} cases Ipopt solved ({:.0} %); Ipopt wall time median {med:.0} ms, p99 {p99:.0} ms",
            both + ipopt_only,
            100.0 * agree as f64 / (both + ipopt_only).max(1) as f64
        );
        for l in lines {
            println!("{l}");
        }
    }
}
