//! Sequential quadratic programming with the exact (convexified) Lagrangian Hessian, an
//! L1 exact-penalty merit function, a box trust region and a second-order correction
//! (Fletcher's Sℓ1QP). Every QP is solved by Clarabel.
//!
//! One iteration: evaluate c, J, ∇²L at w; solve the elastic QP of [`crate::qp`];
//! compare the actual decrease of φ(w) = f(w) + ρ (‖c_E‖₁ + ‖max(0, c_I)‖₁) with the QP
//! model's prediction; accept, or try the second-order correction (the same QP with
//! right-hand side c(w+d) − J d: only b changes), or shrink the trust region.
//! Acceptance is nonmonotone (the reference merit is the worst of the last few accepted
//! iterates), and ρ is raised by steering when a QP step keeps its linearised violation.
//! Termination requires feasibility (max scaled violation ≤ tol) and stationarity of the
//! Lagrangian projected on the bounds, not a small step.
//!
//! [`solve`] is the loop; the solver state `Sqp` and its steps are in `iteration.rs`,
//! the budget in `budget.rs`, the helpers on steps and evaluations in `step.rs` and the
//! per-iteration trace (`ASCENT_LOG=ascent_planner::sqp=trace`) in `trace.rs`.

mod budget;
mod iteration;
mod settings;
mod stats;
mod step;
mod trace;

pub use settings::SqpSettings;
pub use stats::{PhaseTimes, SolveStats, SolveStatus};

use crate::ceiling::Ceiling;
use crate::qp::QpWorkspace;
use crate::transcription::{Convexify, Evaluation, Transcription};
use budget::Clock;

/// The result: the last accepted iterate with its multipliers.
#[derive(Debug, Clone)]
pub struct SqpResult {
    pub w: Vec<f64>,
    pub lambda: Vec<f64>,
    pub mu: Vec<f64>,
    /// Bound multipliers (lower, upper) of the last QP.
    pub nu_lo: Vec<f64>,
    pub nu_hi: Vec<f64>,
    pub stats: SolveStats,
}

/// Solve the transcribed problem from `w0` (projected onto the bounds first), with
/// optional initial multipliers.
pub fn solve(
    tr: &mut Transcription,
    w0: &[f64],
    lambda0: Option<(&[f64], &[f64])>,
    settings: &SqpSettings,
) -> SqpResult {
    solve_until(tr, w0, lambda0, settings, None)
}

/// [`solve`], ended `TimeBudget` once its work reaches `ceiling`, a limit that can fall
/// while it runs (a regeneration raced by another that finished first, `horizon::race`).
pub fn solve_until(
    tr: &mut Transcription,
    w0: &[f64],
    lambda0: Option<(&[f64], &[f64])>,
    settings: &SqpSettings,
    ceiling: Option<&Ceiling>,
) -> SqpResult {
    let mut sqp = Sqp::new(tr, w0, lambda0, settings, ceiling);
    if !step::finite(&sqp.ev) {
        return sqp.refuse("the initial guess gives non-finite constraint values");
    }
    sqp.trace_start();
    for iter in 0..settings.max_iterations {
        if let Err(stop) = sqp.iteration(iter) {
            sqp.stats.status = stop.status;
            sqp.stats.message = stop.message;
            break;
        }
    }
    sqp.finish()
}

/// The end of a solve before its iteration limit: how it ended, and why.
struct Stop {
    status: SolveStatus,
    message: String,
}

/// The solver state: the problem, the iterate with its multipliers, the globalisation
/// (penalty, trust region, nonmonotone memory), the linearisation in force with its QP
/// workspaces, and the accounting.
struct Sqp<'a> {
    tr: &'a mut Transcription,
    settings: &'a SqpSettings,
    /// A work limit that can fall while the solve runs ([`solve_until`]).
    ceiling: Option<&'a Ceiling>,
    /// Variable bounds, the fixed variables (lb = ub) and the (constant) objective gradient.
    lb: Vec<f64>,
    ub: Vec<f64>,
    fixed: Vec<usize>,
    g: Vec<f64>,

    /// The iterate, its evaluation and its multipliers.
    w: Vec<f64>,
    ev: Evaluation,
    mult: Multipliers,

    /// L1 penalty weight ρ of the merit.
    rho: f64,
    /// Trust-region radius (∞-norm).
    radius: f64,
    /// Penalty raises by steering since the last derivatives.
    steering: usize,
    /// (objective, L1 violation) of the latest accepted iterates, for the nonmonotone test.
    history: Vec<(f64, f64)>,

    /// The iterate changed since the derivatives were last evaluated.
    need_derivatives: bool,
    /// σ of the augmented Hessian in force: the QP's equality multipliers λ' are then those
    /// of its augmented objective, and λ' + σ (c_E + J_E d) are the Lagrangian's own.
    sigma: f64,
    /// Variables on a bound at w (their steps get the σ term of the augmented Hessian).
    active: Vec<bool>,
    /// g + σ J_Eᵀ c_E: with P = H + σ J_EᵀJ_E the QP objective carries ½σ|c_E + J_E d|²,
    /// which vanishes where the linearised equalities hold (the QP step is then the exact-
    /// Hessian one) and, unlike ½σ|J_E d|², never resists a step towards feasibility.
    g_aug: Vec<f64>,
    qps: Workspaces,

    /// Scratch: the QP's box (bounds ∩ trust region) in d, the linearised constraints
    /// c + J d and H d.
    lo: Vec<f64>,
    hi: Vec<f64>,
    d_lin_eq: Vec<f64>,
    d_lin_in: Vec<f64>,
    hd: Vec<f64>,

    stats: SolveStats,
    clock: Clock,
}

/// The QP workspaces, built with the first derivatives. The plain QP (no slacks: about
/// half the size) is tried first when `plain_qp_first`; when its linearised constraints
/// cannot be met inside the trust region, the elastic one takes over.
#[derive(Default)]
struct Workspaces {
    elastic: Option<QpWorkspace>,
    plain: Option<QpWorkspace>,
}

impl Workspaces {
    /// The elastic or the plain workspace.
    fn get(&mut self, elastic: bool) -> &mut QpWorkspace {
        if elastic {
            self.elastic.as_mut()
        } else {
            self.plain.as_mut()
        }
        .expect("built with the derivatives")
    }

    /// Interior-point iterations of the elastic or the plain workspace's last solve.
    fn last_ip_iterations(&self, elastic: bool) -> u32 {
        if elastic { &self.elastic } else { &self.plain }
            .as_ref()
            .map_or(0, |ws| ws.last_ip_iterations)
    }
}

impl<'a> Sqp<'a> {
    /// The state at `w0` projected on the bounds (slacks completed), with the given
    /// multipliers (or zeros), the initial radius and a penalty above the multipliers.
    fn new(
        tr: &'a mut Transcription,
        w0: &[f64],
        lambda0: Option<(&[f64], &[f64])>,
        settings: &'a SqpSettings,
        ceiling: Option<&'a Ceiling>,
    ) -> Self {
        let mut clock = Clock::start(settings);
        let (lb, ub) = tr.bounds();
        let n = tr.n_var;
        let mut w: Vec<f64> = (0..n).map(|i| w0[i].clamp(lb[i], ub[i])).collect();
        tr.complete_slacks(&mut w);
        // The QP's P keeps one pattern for the whole solve.
        tr.use_augmented_pattern(settings.convexify == Convexify::Augmented);
        let fixed: Vec<usize> = (0..n).filter(|&i| lb[i] == ub[i]).collect();
        let g = tr.objective_gradient();
        let mult = match lambda0 {
            Some((l, m)) if l.len() == tr.n_eq && m.len() == tr.n_ineq => Multipliers {
                lambda: l.to_vec(),
                mu: m.to_vec(),
                ..Default::default()
            },
            _ => Multipliers {
                lambda: vec![0.0; tr.n_eq],
                mu: vec![0.0; tr.n_ineq],
                ..Default::default()
            },
        };
        let mut stats = SolveStats::not_run(SolveStatus::IterationLimit, "");
        stats.penalty = settings.penalty;
        stats.trust_radius = settings.trust_radius;
        let ev = clock.evaluate(tr, &w);
        // The L1 merit is exact only for ρ above the multipliers: start above the given ones,
        // or the first QP (solved with a too small ρ) trades feasibility for objective.
        let rho = settings.penalty.max(1.5 * mult.largest());
        let (n_eq, n_ineq) = (tr.n_eq, tr.n_ineq);
        clock.begin_iterations();
        Sqp {
            tr,
            settings,
            ceiling,
            g_aug: g.clone(),
            lb,
            ub,
            fixed,
            g,
            w,
            ev,
            mult,
            rho,
            radius: settings.trust_radius,
            steering: 0,
            history: Vec::new(),
            need_derivatives: true,
            sigma: 0.0,
            active: vec![false; n],
            qps: Workspaces::default(),
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            d_lin_eq: vec![0.0; n_eq],
            d_lin_in: vec![0.0; n_ineq],
            hd: vec![0.0; n],
            stats,
            clock,
        }
    }

    /// The result of a solve refused at its start (`Diverged`, with this message).
    fn refuse(self, message: &str) -> SqpResult {
        let n = self.w.len();
        let mut stats = self.stats;
        stats.status = SolveStatus::Diverged;
        stats.message = message.into();
        SqpResult {
            w: self.w,
            lambda: self.mult.lambda,
            mu: self.mult.mu,
            nu_lo: vec![0.0; n],
            nu_hi: vec![0.0; n],
            stats,
        }
    }

    /// The result: the iterate, its multipliers and the figures of the solve.
    fn finish(self) -> SqpResult {
        self.trace_end();
        let n = self.w.len();
        let mut stats = self.stats;
        stats.penalty = self.rho;
        stats.trust_radius = self.radius;
        stats.max_violation = step::max_violation(&self.ev);
        stats.objective = self.ev.objective;
        stats.times = self.clock.finish();
        if stats.status == SolveStatus::IterationLimit && stats.message.is_empty() {
            stats.message = format!("{} iterations", stats.iterations);
        }
        let (nu_lo, nu_hi) = if self.mult.nu_lo.len() == n {
            (self.mult.nu_lo, self.mult.nu_hi)
        } else {
            (vec![0.0; n], vec![0.0; n])
        };
        SqpResult {
            w: self.w,
            lambda: self.mult.lambda,
            mu: self.mult.mu,
            nu_lo,
            nu_hi,
            stats,
        }
    }
}

/// ∞-norm of the Lagrangian gradient ∇f + J_Eᵀλ + J_Iᵀμ − ν_lo + ν_hi with the bound
/// multipliers ν of the QP that produced w (fixed variables excluded), together with the
/// complementarity of those bounds, max ν·(distance to the bound).
pub fn stationarity(
    tr: &Transcription,
    w: &[f64],
    g: &[f64],
    m: &Multipliers,
    lb: &[f64],
    ub: &[f64],
) -> f64 {
    let mut r = g.to_vec();
    tr.jac_eq.mul_t_add(&m.lambda, &mut r);
    tr.jac_ineq.mul_t_add(&m.mu, &mut r);
    let mut worst = 0.0f64;
    for i in 0..w.len() {
        if lb[i] == ub[i] {
            continue;
        }
        let (lo, hi) = (
            m.nu_lo.get(i).copied().unwrap_or(0.0),
            m.nu_hi.get(i).copied().unwrap_or(0.0),
        );
        let v = r[i] - lo + hi;
        let comp = (lo * (w[i] - lb[i]).min(1.0))
            .abs()
            .max((hi * (ub[i] - w[i]).min(1.0)).abs());
        worst = worst.max(v.abs()).max(comp);
    }
    worst
}

/// The multipliers of an iterate: equalities λ, inequalities μ ≥ 0, bounds ν ≥ 0.
#[derive(Debug, Clone, Default)]
pub struct Multipliers {
    pub lambda: Vec<f64>,
    pub mu: Vec<f64>,
    pub nu_lo: Vec<f64>,
    pub nu_hi: Vec<f64>,
}

impl Multipliers {
    /// 1 + max |λ, μ|: the scale the stationarity tolerance is relative to.
    pub fn scale(&self) -> f64 {
        1.0 + self.largest()
    }

    /// max |λ, μ|.
    fn largest(&self) -> f64 {
        self.lambda
            .iter()
            .chain(self.mu.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()))
    }
}
