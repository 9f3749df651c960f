//! An independent NLP solver on the same transcribed problem: Ipopt (interior point,
//! MUMPS, exact Hessian) evaluates the transcription's own objective, constraints,
//! Jacobians and exact Lagrangian Hessian through its C interface. Used to check the SQP's
//! optima (`examples/ipopt_compare.rs`) and to time it beside the SQP (`ascent bench plan`
//! built with `--features ipopt`).
//!
//! Needs Ipopt's C library (Debian: `apt-get install coinor-libipopt-dev`), hence the
//! feature. The FFI is the few functions of `IpStdCInterface.h` used here, written by hand:
//! the `ipopt` crate's build script wants CMake and a source build of Ipopt.

use crate::transcription::Transcription;
use std::ffi::{c_char, c_int, c_void, CString};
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
    pub type Intermediate = extern "C" fn(
        c_int,
        c_int,
        f64,
        f64,
        f64,
        f64,
        f64,
        f64,
        f64,
        f64,
        c_int,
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
        pub fn SetIntermediateCallback(p: Problem, cb: Intermediate) -> c_int;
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
    iterations: usize,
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

extern "C" fn intermediate(
    _alg_mod: c_int,
    iter: c_int,
    _obj: f64,
    _inf_pr: f64,
    _inf_du: f64,
    _mu: f64,
    _d_norm: f64,
    _reg: f64,
    _alpha_du: f64,
    _alpha_pr: f64,
    _ls: c_int,
    u: *mut c_void,
) -> c_int {
    nlp(u).iterations = iter as usize;
    1
}

/// Ipopt's return status (`ApplicationReturnStatus`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IpoptStatus(pub i32);

impl IpoptStatus {
    /// Solved, or solved to Ipopt's acceptable level.
    pub fn converged(self) -> bool {
        self.0 == 0 || self.0 == 1
    }

    pub fn name(self) -> &'static str {
        match self.0 {
            0 => "Solve_Succeeded",
            1 => "Solved_To_Acceptable_Level",
            2 => "Infeasible_Problem_Detected",
            3 => "Search_Direction_Becomes_Too_Small",
            4 => "Diverging_Iterates",
            -1 => "Maximum_Iterations_Exceeded",
            -2 => "Restoration_Failed",
            -3 => "Error_In_Step_Computation",
            -4 => "Maximum_CpuTime_Exceeded",
            -13 => "Invalid_Number_Detected",
            _ => "other",
        }
    }
}

/// How Ipopt is started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IpoptSettings {
    /// Convergence and constraint-violation tolerance (on the scaled problem).
    pub tol: f64,
    pub max_iter: i32,
    /// Initial barrier parameter: Ipopt's default is 0.1; a warm start near the optimum
    /// wants a small one so that the first iterates are not pushed into the interior.
    pub mu_init: f64,
    /// Start from the given constraint multipliers (`warm_start_init_point`).
    pub warm_start: bool,
    /// Wall-time limit [s] (`max_cpu_time`).
    pub max_seconds: Option<f64>,
}

impl Default for IpoptSettings {
    fn default() -> Self {
        IpoptSettings {
            tol: 1e-8,
            max_iter: 3000,
            mu_init: 0.1,
            warm_start: false,
            max_seconds: None,
        }
    }
}

impl IpoptSettings {
    /// The settings of a warm regeneration: from the previous solution and its
    /// multipliers, with a small barrier parameter.
    pub fn warm() -> Self {
        IpoptSettings {
            mu_init: 1e-4,
            warm_start: true,
            ..Default::default()
        }
    }
}

/// What Ipopt returned.
#[derive(Debug, Clone)]
pub struct IpoptOutcome {
    pub status: IpoptStatus,
    pub w: Vec<f64>,
    pub seconds: f64,
    pub iterations: usize,
    pub evaluations: usize,
}

/// Ipopt refused the problem definition.
#[derive(Debug, thiserror::Error)]
#[error("Ipopt refused the problem definition ({n} variables, {m} constraints)")]
pub struct IpoptRefused {
    pub n: usize,
    pub m: usize,
}

/// Solve `tr` with Ipopt from `w0`, with the constraint multipliers `multipliers` (equality,
/// inequality) where `settings.warm_start` is set.
pub fn solve(
    tr: &mut Transcription,
    w0: &[f64],
    multipliers: Option<(&[f64], &[f64])>,
    settings: &IpoptSettings,
) -> Result<IpoptOutcome, IpoptRefused> {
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
        if p.is_null() {
            return Err(IpoptRefused { n, m });
        }
        let key = |s: &str| CString::new(s).expect("option names have no NUL");
        let num = |k: &str, v: f64| ffi::AddIpoptNumOption(p, key(k).as_ptr(), v);
        let int = |k: &str, v: c_int| ffi::AddIpoptIntOption(p, key(k).as_ptr(), v);
        let text = |k: &str, v: &str| {
            ffi::AddIpoptStrOption(p, key(k).as_ptr(), key(v).as_ptr() as *const c_char)
        };
        num("tol", settings.tol);
        num("constr_viol_tol", settings.tol);
        int("max_iter", settings.max_iter);
        int("print_level", 0);
        text("sb", "yes");
        text("mu_strategy", "adaptive");
        num("mu_init", settings.mu_init);
        if let Some(s) = settings.max_seconds {
            num("max_cpu_time", s);
        }
        let mut mult_g = vec![0.0; m];
        if let (true, Some((l, mu))) = (settings.warm_start, multipliers) {
            text("warm_start_init_point", "yes");
            mult_g[..tr.n_eq].copy_from_slice(l);
            mult_g[tr.n_eq..].copy_from_slice(mu);
        }
        ffi::SetIntermediateCallback(p, intermediate);
        let mut x = w0.to_vec();
        let mut g = vec![0.0; m];
        let mut obj = 0.0;
        let mut zl = vec![0.0; n];
        let mut zu = vec![0.0; n];
        let mut data = Nlp {
            tr,
            evaluations: 0,
            iterations: 0,
        };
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
        let (evaluations, iterations) = (data.evaluations, data.iterations);
        ffi::FreeIpoptProblem(p);
        Ok(IpoptOutcome {
            status: IpoptStatus(status),
            w: x,
            seconds: t.elapsed().as_secs_f64(),
            iterations,
            evaluations,
        })
    }
}
