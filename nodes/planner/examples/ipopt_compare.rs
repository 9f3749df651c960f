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
//! [-- CASES]`. The FFI below is the ten lines of Ipopt's C interface used here
//! (`IpStdCInterface.h`), written by hand: the `ipopt` crate's build script wants CMake and
//! a source build of Ipopt.

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::sqp::{solve, SqpSettings};
use ascent_planner::sweep;
use ascent_planner::transcription::Transcription;
use std::ffi::{c_char, c_int, c_void, CString};
use std::sync::Arc;
use std::time::Instant;

mod ffi {
    use std::ffi::{c_char, c_int, c_void};
    pub type Problem = *mut c_void;
    pub type EvalF = extern "C" fn(c_int, *const f64, c_int, *mut f64, *mut c_void) -> c_int;
    pub type EvalGradF = extern "C" fn(c_int, *const f64, c_int, *mut f64, *mut c_void) -> c_int;
    pub type EvalG = extern "C" fn(c_int, *const f64, c_int, c_int, *mut f64, *mut c_void) -> c_int;
    pub type EvalJacG = extern "C" fn(
        c_int,
        *const f64,
        c_int,
        c_int,
        c_int,
        *mut c_int,
        *mut c_int,
        *mut f64,
        *mut c_void,
    ) -> c_int;
    pub type EvalH = extern "C" fn(
        c_int,
        *const f64,
        c_int,
        f64,
        c_int,
        *const f64,
        c_int,
        c_int,
        *mut c_int,
        *mut c_int,
        *mut f64,
        *mut c_void,
    ) -> c_int;
    #[link(name = "ipopt")]
    extern "C" {
        #[allow(clippy::too_many_arguments)]
        pub fn CreateIpoptProblem(
            n: c_int,
            x_l: *const f64,
            x_u: *const f64,
            m: c_int,
            g_l: *const f64,
            g_u: *const f64,
            nele_jac: c_int,
            nele_hess: c_int,
            index_style: c_int,
            eval_f: EvalF,
            eval_g: EvalG,
            eval_grad_f: EvalGradF,
            eval_jac_g: EvalJacG,
            eval_h: EvalH,
        ) -> Problem;
        pub fn FreeIpoptProblem(p: Problem);
        pub fn AddIpoptStrOption(p: Problem, key: *const c_char, val: *const c_char) -> c_int;
        pub fn AddIpoptNumOption(p: Problem, key: *const c_char, val: f64) -> c_int;
        pub fn AddIpoptIntOption(p: Problem, key: *const c_char, val: c_int) -> c_int;
        #[allow(clippy::too_many_arguments)]
        pub fn IpoptSolve(
            p: Problem,
            x: *mut f64,
            g: *mut f64,
            obj_val: *mut f64,
            mult_g: *mut f64,
            mult_x_l: *mut f64,
            mult_x_u: *mut f64,
            user_data: *mut c_void,
        ) -> c_int;
    }
}

/// The transcription Ipopt evaluates through the callbacks.
struct Nlp<'a> {
    tr: &'a mut Transcription,
    evaluations: usize,
}

fn nlp<'a>(user: *mut c_void) -> &'a mut Nlp<'a> {
    // SAFETY: `user` is the `&mut Nlp` handed to IpoptSolve, alive for the whole solve,
    // and Ipopt calls back on the solving thread only.
    unsafe { &mut *(user as *mut Nlp) }
}

fn slice<'a>(p: *const f64, n: c_int) -> &'a [f64] {
    // SAFETY: Ipopt passes arrays of the advertised length.
    unsafe { std::slice::from_raw_parts(p, n as usize) }
}

fn slice_mut<'a, T>(p: *mut T, n: c_int) -> &'a mut [T] {
    // SAFETY: as above; Ipopt owns the output arrays for the duration of the call.
    unsafe { std::slice::from_raw_parts_mut(p, n as usize) }
}

extern "C" fn eval_f(n: c_int, x: *const f64, _new: c_int, obj: *mut f64, u: *mut c_void) -> c_int {
    let e = nlp(u).tr.evaluate(slice(x, n));
    unsafe { *obj = e.objective };
    e.objective.is_finite() as c_int
}

extern "C" fn eval_grad_f(
    n: c_int,
    _x: *const f64,
    _new: c_int,
    g: *mut f64,
    u: *mut c_void,
) -> c_int {
    slice_mut(g, n).copy_from_slice(&nlp(u).tr.objective_gradient());
    1
}

extern "C" fn eval_g(
    n: c_int,
    x: *const f64,
    _new: c_int,
    m: c_int,
    g: *mut f64,
    u: *mut c_void,
) -> c_int {
    let p = nlp(u);
    p.evaluations += 1;
    let e = p.tr.evaluate(slice(x, n));
    let out = slice_mut(g, m);
    out[..e.c_eq.len()].copy_from_slice(&e.c_eq);
    out[e.c_eq.len()..].copy_from_slice(&e.c_ineq);
    out.iter().all(|v| v.is_finite()) as c_int
}

/// (row, col) of every stored entry of a CSC matrix, in storage order.
fn csc_entries(m: &clarabel::algebra::CscMatrix<f64>) -> Vec<(usize, usize)> {
    let mut v = Vec::with_capacity(m.nzval.len());
    for c in 0..m.n {
        for k in m.colptr[c]..m.colptr[c + 1] {
            v.push((m.rowval[k], c));
        }
    }
    v
}

#[allow(clippy::too_many_arguments)]
extern "C" fn eval_jac_g(
    n: c_int,
    x: *const f64,
    _new: c_int,
    _m: c_int,
    nele: c_int,
    irow: *mut c_int,
    jcol: *mut c_int,
    vals: *mut f64,
    u: *mut c_void,
) -> c_int {
    let p = nlp(u);
    if vals.is_null() {
        let (ir, jc) = (slice_mut(irow, nele), slice_mut(jcol, nele));
        let n_eq = p.tr.n_eq;
        let entries = csc_entries(&p.tr.jac_eq.csc).into_iter().chain(
            csc_entries(&p.tr.jac_ineq.csc)
                .into_iter()
                .map(|(r, c)| (r + n_eq, c)),
        );
        for (k, (r, c)) in entries.enumerate() {
            ir[k] = r as c_int;
            jc[k] = c as c_int;
        }
    } else {
        p.tr.jacobians(slice(x, n));
        let v = slice_mut(vals, nele);
        let ne = p.tr.jac_eq.csc.nzval.len();
        v[..ne].copy_from_slice(&p.tr.jac_eq.csc.nzval);
        v[ne..].copy_from_slice(&p.tr.jac_ineq.csc.nzval);
    }
    1
}

#[allow(clippy::too_many_arguments)]
extern "C" fn eval_h(
    n: c_int,
    x: *const f64,
    _new: c_int,
    _obj_factor: f64,
    m: c_int,
    lambda: *const f64,
    _new_l: c_int,
    nele: c_int,
    irow: *mut c_int,
    jcol: *mut c_int,
    vals: *mut f64,
    u: *mut c_void,
) -> c_int {
    let p = nlp(u);
    if vals.is_null() {
        let (ir, jc) = (slice_mut(irow, nele), slice_mut(jcol, nele));
        for (k, (r, c)) in csc_entries(&p.tr.hess.csc).into_iter().enumerate() {
            ir[k] = r as c_int;
            jc[k] = c as c_int;
        }
    } else {
        // The objective −m(t_f)/m0 is linear: the Hessian is Σ λ_i ∇²g_i alone, which is
        // what the transcription's exact Hessian of L = f + λᵀc_E + μᵀc_I computes.
        let l = slice(lambda, m);
        let n_eq = p.tr.n_eq;
        p.tr.exact_hessian(slice(x, n), &l[..n_eq], &l[n_eq..]);
        slice_mut(vals, nele).copy_from_slice(&p.tr.hess.csc.nzval);
    }
    1
}

/// What Ipopt returned.
struct IpoptResult {
    status: c_int,
    w: Vec<f64>,
    seconds: f64,
    evaluations: usize,
}

impl IpoptResult {
    fn converged(&self) -> bool {
        self.status == 0 || self.status == 1
    }
}

fn status_name(s: c_int) -> &'static str {
    match s {
        0 => "Solve_Succeeded",
        1 => "Solved_To_Acceptable_Level",
        2 => "Infeasible_Problem_Detected",
        3 => "Search_Direction_Becomes_Too_Small",
        4 => "Diverging_Iterates",
        -1 => "Maximum_Iterations_Exceeded",
        -2 => "Restoration_Failed",
        -3 => "Error_In_Step_Computation",
        -13 => "Invalid_Number_Detected",
        _ => "other",
    }
}

/// Solve `tr` with Ipopt from `w0`: tolerance 1e-8 (scaled problem), exact Hessian.
fn ipopt(tr: &mut Transcription, w0: &[f64]) -> IpoptResult {
    let n = tr.n_var;
    let m = tr.n_eq + tr.n_ineq;
    let big = |v: f64| v.clamp(-1e20, 1e20);
    let (lb, ub) = tr.bounds();
    let (lb, ub): (Vec<f64>, Vec<f64>) = (
        lb.into_iter().map(big).collect(),
        ub.into_iter().map(big).collect(),
    );
    let g_l: Vec<f64> = (0..m)
        .map(|i| if i < tr.n_eq { 0.0 } else { -1e20 })
        .collect();
    let g_u = vec![0.0; m];
    let nele_jac = tr.jac_eq.csc.nzval.len() + tr.jac_ineq.csc.nzval.len();
    let nele_hess = tr.hess.csc.nzval.len();
    let t = Instant::now();
    // SAFETY: the arrays outlive the calls; the problem is freed below; `data` outlives
    // IpoptSolve, the only caller of the callbacks.
    unsafe {
        let p = ffi::CreateIpoptProblem(
            n as c_int,
            lb.as_ptr(),
            ub.as_ptr(),
            m as c_int,
            g_l.as_ptr(),
            g_u.as_ptr(),
            nele_jac as c_int,
            nele_hess as c_int,
            0,
            eval_f,
            eval_g,
            eval_grad_f,
            eval_jac_g,
            eval_h,
        );
        assert!(!p.is_null(), "Ipopt refused the problem definition");
        let key = |s: &str| CString::new(s).unwrap();
        let num = |k: &str, v: f64| ffi::AddIpoptNumOption(p, key(k).as_ptr(), v);
        let int = |k: &str, v: c_int| ffi::AddIpoptIntOption(p, key(k).as_ptr(), v);
        let text = |k: &str, v: &str| {
            ffi::AddIpoptStrOption(p, key(k).as_ptr(), key(v).as_ptr() as *const c_char)
        };
        num("tol", 1e-8);
        num("constr_viol_tol", 1e-8);
        int("max_iter", 3000);
        int("print_level", 0);
        text("sb", "yes");
        text("mu_strategy", "adaptive");
        let mut x = w0.to_vec();
        let mut g = vec![0.0; m];
        let mut obj = 0.0;
        let mut mult_g = vec![0.0; m];
        let mut zl = vec![0.0; n];
        let mut zu = vec![0.0; n];
        let mut data = Nlp { tr, evaluations: 0 };
        let status = ffi::IpoptSolve(
            p,
            x.as_mut_ptr(),
            g.as_mut_ptr(),
            &mut obj,
            mult_g.as_mut_ptr(),
            zl.as_mut_ptr(),
            zu.as_mut_ptr(),
            &mut data as *mut Nlp as *mut c_void,
        );
        let evaluations = data.evaluations;
        ffi::FreeIpoptProblem(p);
        IpoptResult {
            status,
            w: x,
            seconds: t.elapsed().as_secs_f64(),
            evaluations,
        }
    }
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
            status_name(ip.status),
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
            status_name(ip.status),
            ip.seconds,
            if sqp_ok && ip.converged() { format!("{:+.4}", 100.0 * (m_sqp - m_ip) / m_ip) } else { "-".into() }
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
            let (mut tr, w0) = planner.warm_problem(c.state, c.factors).unwrap();
            let ip = ipopt(&mut tr, &w0);
            ipopt_times.push(ip.seconds);
            let m_ip = final_mass_kg(&tr, &ip.w);
            match (&sqp, ip.converged()) {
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
                        status_name(ip.status)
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
                        status_name(ip.status)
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
