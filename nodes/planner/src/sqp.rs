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

use crate::qp::{QpError, QpSettings, QpWorkspace};
use crate::transcription::{Convexify, Evaluation, Transcription};
use ascent_model::SettingError;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Solver settings: one flat struct with documented defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SqpSettings {
    /// Most SQP iterations (accepted or rejected steps).
    pub max_iterations: usize,
    /// Feasibility tolerance: max |scaled defect| and max scaled path/terminal violation.
    pub feasibility_tol: f64,
    /// Stationarity tolerance on the projected Lagrangian gradient (scaled variables).
    pub stationarity_tol: f64,
    /// Initial and largest trust-region radius (∞-norm, scaled variables).
    pub trust_radius: f64,
    pub trust_radius_max: f64,
    /// Below this radius the iteration has stalled.
    pub trust_radius_min: f64,
    /// Initial L1 penalty weight (it must exceed the largest multiplier; raised as needed).
    pub penalty: f64,
    /// Eigenvalue modification of the Hessian blocks.
    pub convexify: Convexify,
    /// Relative eigenvalue floor of the modified blocks.
    pub eigen_floor: f64,
    /// Use the second-order correction on rejected steps.
    pub second_order_correction: bool,
    /// Wall-time budget; running out of it is a status (`TimeBudget`), not an error.
    pub time_budget_s: Option<f64>,
    /// Work budget: Clarabel interior-point iterations of all the solve's QPs. Running out
    /// of it is the same status; unlike wall time it does not depend on the machine or its
    /// load, so a lockstep session with a deadline stays deterministic.
    pub max_ip_iterations: Option<usize>,
    /// When no σ makes the augmented Hessian positive definite, shift its diagonal by
    /// τ = 1e-4, 1e-3, … (inertia correction) before falling back to clipped blocks.
    pub inertia_shift: bool,
    /// Try the QP without elastic slacks first (half the size), the elastic one only when
    /// it is infeasible.
    pub plain_qp_first: bool,
    /// Accepted iterates the nonmonotone acceptance test looks back on (0: monotone).
    pub nonmonotone_memory: usize,
    /// Largest weight κ of the proximal term ½ min(κ, stationarity) |d_u|² on the rate
    /// steps (augmented mode). The rates φ̇, α̇ enter the defects linearly and have no
    /// curvature of their own: where φ sits on its bound (the optimum) their steps are
    /// undetermined and run to the trust region, and the SQP crawls. The weight vanishes
    /// with the stationarity measure, so the fast local convergence is kept. 0: off.
    pub rate_proximal: f64,
    /// Objective-gap tolerance, relative to max(1, |f|): a feasible iterate whose QP
    /// predicts less decrease than this (trust region inactive) and whose stationarity is
    /// within ten times `stationarity_tol` has converged. f is −m_f/m0, so 1e-6 is 0.13 kg
    /// of the default vehicle's final mass. 0: off.
    pub objective_gap_tol: f64,
    /// Stationarity (relative, as `stationarity_tol`) that makes a feasible iterate
    /// acceptable when the budget runs out: the solve then ends `Acceptable` instead of
    /// `TimeBudget`. Feasibility is never relaxed. 0: off.
    pub acceptable_stationarity_tol: f64,
    /// The QP solver's own settings.
    pub qp: QpSettings,
}

impl Default for SqpSettings {
    fn default() -> Self {
        SqpSettings {
            max_iterations: 200,
            feasibility_tol: 1e-6,
            stationarity_tol: 1e-5,
            trust_radius: 1.0,
            trust_radius_max: 10.0,
            trust_radius_min: 1e-10,
            penalty: 1.0,
            convexify: Convexify::Augmented,
            eigen_floor: 1e-6,
            second_order_correction: true,
            time_budget_s: None,
            max_ip_iterations: None,
            plain_qp_first: false,
            inertia_shift: true,
            nonmonotone_memory: 5,
            rate_proximal: 1e-2,
            objective_gap_tol: 1e-6,
            // 10 × stationarity_tol. Measured on the 1055 recorded in-flight regenerations
            // (`examples/tail_work.rs`): the 16 accepted below 1e-4 are within 0.1 kg of
            // their unbounded optimum; one at 1.0e-3 was 340 kg short.
            acceptable_stationarity_tol: 1e-4,
            qp: QpSettings::default(),
        }
    }
}

impl SqpSettings {
    /// The error carries the field's key (as in a launch file's `[planner.cold]`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let pos = crate::settings::positive;
        pos("feasibility_tol", self.feasibility_tol)?;
        pos("stationarity_tol", self.stationarity_tol)?;
        pos("trust_radius", self.trust_radius)?;
        pos("trust_radius_max", self.trust_radius_max)?;
        pos("trust_radius_min", self.trust_radius_min)?;
        pos("penalty", self.penalty)?;
        pos("eigen_floor", self.eigen_floor)?;
        for (key, v) in [
            ("rate_proximal", self.rate_proximal),
            ("objective_gap_tol", self.objective_gap_tol),
            (
                "acceptable_stationarity_tol",
                self.acceptable_stationarity_tol,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SettingError::new(
                    key,
                    format!("must be non-negative, found {v}"),
                ));
            }
        }
        if self.max_iterations == 0 {
            return Err(SettingError::new("max_iterations", "must be at least 1"));
        }
        if let Some(t) = self.time_budget_s {
            pos("time_budget_s", t)?;
        }
        Ok(())
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Feasible and stationary to the tolerances.
    Converged,
    IterationLimit,
    /// The constraints could not be satisfied: the violation stopped decreasing while the
    /// penalty grew, or the trust region collapsed at an infeasible point.
    Infeasible,
    /// A non-finite value, a QP the solver could not solve, or the trust region collapsing
    /// at a feasible but non-stationary point.
    Diverged,
    /// The budget ran out before the iterate met the tolerances (nor the acceptable ones).
    TimeBudget,
    /// The budget ran out at an iterate feasible to `feasibility_tol` and stationary to
    /// `acceptable_stationarity_tol`: a plan that meets every constraint, a little short
    /// of the optimum (Ipopt's "solved to acceptable level").
    Acceptable,
}

impl SolveStatus {
    /// Whether the solve's iterate is a plan: converged, or acceptable at its deadline.
    pub fn is_plan(self) -> bool {
        matches!(self, SolveStatus::Converged | SolveStatus::Acceptable)
    }
}

/// Wall time per phase [s].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    pub evaluate_s: f64,
    pub derivatives_s: f64,
    pub qp_s: f64,
    pub total_s: f64,
}

/// Figures of a solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    pub status: SolveStatus,
    pub iterations: usize,
    pub qp_solves: usize,
    /// Clarabel interior-point iterations of all QPs (a measure of the work that does not
    /// depend on the machine's load).
    #[serde(default)]
    pub ip_iterations: usize,
    pub second_order_corrections: usize,
    pub rejected_steps: usize,
    /// Iterations whose augmented Hessian was not positive definite for any σ (blocks clipped).
    pub hessian_fallbacks: usize,
    /// Max |scaled constraint violation| at the returned point.
    pub max_violation: f64,
    /// Projected Lagrangian gradient (∞-norm) at the returned point.
    pub stationarity: f64,
    pub objective: f64,
    pub penalty: f64,
    pub trust_radius: f64,
    pub times: PhaseTimes,
    pub message: String,
}

impl SolveStats {
    /// Figures of a solve that did not run (or was skipped), with its reason.
    pub fn not_run(status: SolveStatus, message: impl Into<String>) -> Self {
        SolveStats {
            status,
            iterations: 0,
            qp_solves: 0,
            ip_iterations: 0,
            second_order_corrections: 0,
            rejected_steps: 0,
            hessian_fallbacks: 0,
            max_violation: f64::INFINITY,
            stationarity: f64::INFINITY,
            objective: f64::NAN,
            penalty: 0.0,
            trust_radius: 0.0,
            times: PhaseTimes::default(),
            message: message.into(),
        }
    }
}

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

fn l1_violation(e: &Evaluation) -> f64 {
    e.c_eq.iter().map(|c| c.abs()).sum::<f64>() + e.c_ineq.iter().map(|c| c.max(0.0)).sum::<f64>()
}

fn max_violation(e: &Evaluation) -> f64 {
    let a = e.c_eq.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    e.c_ineq.iter().fold(a, |m, c| m.max(c.max(0.0)))
}

fn finite(e: &Evaluation) -> bool {
    e.objective.is_finite()
        && e.c_eq.iter().all(|v| v.is_finite())
        && e.c_ineq.iter().all(|v| v.is_finite())
}

/// Solve the transcribed problem from `w0` (projected onto the bounds first), with
/// optional initial multipliers.
pub fn solve(
    tr: &mut Transcription,
    w0: &[f64],
    lambda0: Option<(&[f64], &[f64])>,
    settings: &SqpSettings,
) -> SqpResult {
    let start = Instant::now();
    let mut times = PhaseTimes::default();
    let (lb, ub) = tr.bounds();
    let n = tr.n_var;
    let mut w: Vec<f64> = (0..n).map(|i| w0[i].clamp(lb[i], ub[i])).collect();
    tr.complete_slacks(&mut w);
    // The QP's P keeps one pattern for the whole solve.
    tr.use_augmented_pattern(settings.convexify == Convexify::Augmented);
    let fixed: Vec<usize> = (0..n).filter(|&i| lb[i] == ub[i]).collect();
    let g = tr.objective_gradient();
    let mut mult = match lambda0 {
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
    let budget = settings.time_budget_s.map(Duration::from_secs_f64);
    let mut stats = SolveStats::not_run(SolveStatus::IterationLimit, "");
    stats.penalty = settings.penalty;
    stats.trust_radius = settings.trust_radius;
    let t = Instant::now();
    let mut ev = tr.evaluate(&w);
    times.evaluate_s += t.elapsed().as_secs_f64();
    if !finite(&ev) {
        stats.status = SolveStatus::Diverged;
        stats.message = "the initial guess gives non-finite constraint values".into();
        return SqpResult {
            w,
            lambda: mult.lambda,
            mu: mult.mu,
            nu_lo: vec![0.0; n],
            nu_hi: vec![0.0; n],
            stats,
        };
    }
    // The plain QP (no slacks: about half the size) is tried first; when its linearised
    // constraints cannot be met inside the trust region, the elastic one takes over.
    let mut qp: Option<QpWorkspace> = None;
    let mut qp_plain: Option<QpWorkspace> = None;
    // The L1 merit is exact only for ρ above the multipliers: start above the given ones,
    // or the first QP (solved with a too small ρ) trades feasibility for objective.
    let lam0_max = mult
        .lambda
        .iter()
        .chain(mult.mu.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let mut rho = settings.penalty.max(1.5 * lam0_max);
    if trace() {
        tracing::trace!("sqp start: rho {rho:.2} (initial multipliers up to {lam0_max:.2e})");
    }
    let mut radius = settings.trust_radius;
    let mut need_derivatives = true;
    // Penalty raises by steering since the last derivatives.
    let mut steering = 0;
    // σ of the augmented Hessian in force: the QP's equality multipliers λ' are then those
    // of its augmented objective, and λ' + σ (c_E + J_E d) are the Lagrangian's own.
    let mut sigma = 0.0;
    let mut d_lin_eq = vec![0.0; tr.n_eq];
    let mut d_lin_in = vec![0.0; tr.n_ineq];
    let mut hd = vec![0.0; n];
    // (objective, L1 violation) of the latest accepted iterates, for the nonmonotone test.
    let mut history: Vec<(f64, f64)> = Vec::new();
    // Variables on a bound at w (their steps get the σ term of the augmented Hessian).
    let mut active = vec![false; n];
    // g + σ J_Eᵀ c_E: with P = H + σ J_EᵀJ_E the QP objective carries ½σ|c_E + J_E d|²,
    // which vanishes where the linearised equalities hold (the QP step is then the exact-
    // Hessian one) and, unlike ½σ|J_E d|², never resists a step towards feasibility.
    let mut g_aug = g.clone();
    let mut lo = vec![0.0; n];
    let mut hi = vec![0.0; n];

    // The work and time of the last iteration: the next one is not started unless as much
    // again is left, so that the solve ends by its budget rather than one QP past it.
    let mut mark = (0usize, Instant::now());
    for iter in 0..settings.max_iterations {
        stats.iterations = iter + 1;
        let step = (stats.ip_iterations - mark.0, mark.1.elapsed());
        mark = (stats.ip_iterations, Instant::now());
        let spent = budget_spent(settings, budget, start, stats.ip_iterations, step);
        if let (Some(message), false) = (&spent, need_derivatives) {
            // The iterate is the one last tested below (rejected steps leave it).
            stop_at_budget(settings, &mut stats, mult.scale(), message.clone());
            break;
        }
        if need_derivatives {
            let t = Instant::now();
            tr.jacobians(&w);
            let viol = max_violation(&ev);
            let stat = stationarity(tr, &w, &g, &mult, &lb, &ub);
            stats.max_violation = viol;
            stats.stationarity = stat;
            stats.objective = ev.objective;
            let scale = mult.scale();
            if viol <= settings.feasibility_tol
                && stat <= settings.stationarity_tol * scale
                && iter > 0
            {
                times.derivatives_s += t.elapsed().as_secs_f64();
                stats.status = SolveStatus::Converged;
                break;
            }
            if let Some(message) = spent {
                times.derivatives_s += t.elapsed().as_secs_f64();
                stop_at_budget(settings, &mut stats, scale, message);
                break;
            }
            active = (0..n)
                .map(|i| {
                    let tol = 1e-6 * (1.0 + w[i].abs());
                    w[i] - lb[i] <= tol || ub[i] - w[i] <= tol
                })
                .collect();
            let info = tr.hessian(
                &w,
                &mult.lambda,
                &mult.mu,
                settings.convexify,
                settings.eigen_floor,
                &active,
                settings.inertia_shift,
                settings.rate_proximal.min(stat),
            );
            if info.fallback {
                stats.hessian_fallbacks += 1;
            }
            sigma = info.sigma;
            g_aug = augmented_gradient(tr, &g, sigma, &ev.c_eq);
            if trace() {
                tracing::trace!(
                    "sqp hessian: sigma {:.1e} tau {:.1e} fallback {} modified blocks {}",
                    info.sigma,
                    info.tau,
                    info.fallback,
                    info.modified_blocks
                );
            }
            times.derivatives_s += t.elapsed().as_secs_f64();
            // The elastic QP's matrices are loaded just before it is solved (ρ may change).
            qp.get_or_insert_with(|| {
                QpWorkspace::new(
                    n,
                    &tr.jac_eq,
                    &tr.jac_ineq,
                    &tr.hess,
                    fixed.clone(),
                    true,
                    settings.qp,
                )
            });
            if settings.plain_qp_first {
                let wp = qp_plain.get_or_insert_with(|| {
                    QpWorkspace::new(
                        n,
                        &tr.jac_eq,
                        &tr.jac_ineq,
                        &tr.hess,
                        fixed.clone(),
                        false,
                        settings.qp,
                    )
                });
                wp.set_matrices(&tr.hess, &tr.jac_eq, &tr.jac_ineq, &g_aug, rho);
            }
            need_derivatives = false;
            steering = 0;
        }
        for i in 0..n {
            lo[i] = (lb[i] - w[i]).max(-radius);
            hi[i] = (ub[i] - w[i]).min(radius);
            if lo[i] > hi[i] {
                lo[i] = 0.0;
                hi[i] = 0.0;
            }
        }
        let t = Instant::now();
        // Unsolved until a QP is tried.
        let mut sol = Err(QpError::NotSolved(clarabel::solver::SolverStatus::Unsolved));
        if settings.plain_qp_first {
            let wp = qp_plain.as_mut().expect("built with the derivatives");
            wp.set_rhs(&ev.c_eq, &ev.c_ineq, &lo, &hi);
            sol = wp.solve();
            stats.ip_iterations += wp.last_ip_iterations as usize;
            stats.qp_solves += usize::from(sol.is_err());
        }
        let elastic = sol.is_err();
        let ws = if elastic {
            qp.as_mut()
        } else {
            qp_plain.as_mut()
        }
        .expect("built with the derivatives");
        if elastic {
            // ρ may have risen since its matrices were loaded.
            ws.set_matrices(&tr.hess, &tr.jac_eq, &tr.jac_ineq, &g_aug, rho);
            ws.set_rhs(&ev.c_eq, &ev.c_ineq, &lo, &hi);
            sol = ws.solve();
            stats.ip_iterations += ws.last_ip_iterations as usize;
        }
        times.qp_s += t.elapsed().as_secs_f64();
        stats.qp_solves += 1;
        let mut sol = match sol {
            Ok(s) => s,
            Err(e) => {
                if trace() {
                    tracing::trace!("sqp {iter:>3}: {e} (radius {radius:.2e}, rho {rho:.2})");
                }
                radius *= 0.25;
                stats.rejected_steps += 1;
                if radius < settings.trust_radius_min {
                    stats.status = SolveStatus::Diverged;
                    stats.message = e.to_string();
                    break;
                }
                continue;
            }
        };
        // Box-row multipliers count as bound multipliers only where the box side is the
        // variable's own bound; where it is the trust region they say nothing about KKT.
        for i in 0..n {
            if lb[i] - w[i] < -radius {
                sol.nu_lo[i] = 0.0;
            }
            if ub[i] - w[i] > radius {
                sol.nu_hi[i] = 0.0;
            }
        }
        let d = &sol.d;
        let d_norm = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if trace() {
            let k = (0..n)
                .max_by(|&a, &b| d[a].abs().total_cmp(&d[b].abs()))
                .unwrap_or(0);
            let what = if k == tr.t() {
                "T".to_string()
            } else if k >= tr.u(0, 0) {
                format!("u{} at {}", (k - tr.u(0, 0)) % 2, (k - tr.u(0, 0)) / 2)
            } else {
                format!("x{} at {}", k % 7, k / 7)
            };
            tracing::trace!(
                "sqp step: largest component {what}: {:+.3e}; dT {:+.3e}",
                d[k],
                d[tr.t()]
            );
        }
        // Predicted decrease of the merit function by the QP model.
        d_lin_eq.copy_from_slice(&ev.c_eq);
        tr.jac_eq.mul_add(d, &mut d_lin_eq);
        d_lin_in.copy_from_slice(&ev.c_ineq);
        tr.jac_ineq.mul_add(d, &mut d_lin_in);
        // The QP's multipliers λ' belong to its augmented objective: the Lagrangian's
        // own are λ = λ' + σ (c_E + J_E d).
        if sigma > 0.0 {
            for r in 0..tr.n_eq {
                sol.lambda[r] += sigma * d_lin_eq[r];
            }
        }
        hd.iter_mut().for_each(|v| *v = 0.0);
        sym_upper_mul_add(&tr.hess, d, &mut hd);
        let gd: f64 = g.iter().zip(d).map(|(a, b)| a * b).sum();
        // The model's curvature without the augmentation σ(|J_E d|² + Σ_active d_i²), which
        // is not part of the L1 merit: dᵀ(H + τI)d.
        let jd2: f64 = d_lin_eq
            .iter()
            .zip(&ev.c_eq)
            .map(|(a, c)| (a - c) * (a - c))
            .sum();
        let act2: f64 = (0..n).filter(|&i| active[i]).map(|i| d[i] * d[i]).sum();
        let dhd: f64 = d.iter().zip(&hd).map(|(a, b)| a * b).sum::<f64>() - sigma * (jd2 + act2);
        let viol0 = l1_violation(&ev);
        let viol_lin = d_lin_eq.iter().map(|c| c.abs()).sum::<f64>()
            + d_lin_in.iter().map(|c| c.max(0.0)).sum::<f64>();
        // Penalty: exceed the QP's multipliers (the L1 merit is exact then).
        let lam_max = sol
            .lambda
            .iter()
            .chain(sol.mu.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        // Where slacks are active their multipliers sit at ±ρ and the σ-correction of λ is
        // not a multiplier estimate: only a step that meets its linearisation updates ρ.
        let lin_feasible = viol_lin <= 1e-7 + 1e-6 * viol0;
        if lin_feasible && rho < 1.1 * lam_max {
            rho = (2.0 * rho).max(1.5 * lam_max);
            ws.set_matrices(&tr.hess, &tr.jac_eq, &tr.jac_ineq, &g_aug, rho);
        } else if !lin_feasible
            && viol_lin > 0.9 * viol0
            && steering < MAX_STEERING
            && rho < RHO_MAX
        {
            // Steering (Byrd, Nocedal & Waltz): a step that keeps (nearly) all of the
            // linearised violation was bought with objective because ρ is too small for the
            // L1 merit to be exact; raise ρ and solve again (only q changes).
            rho = (10.0 * rho).min(RHO_MAX);
            steering += 1;
            if trace() {
                tracing::trace!("sqp {iter:>3}: steering, rho -> {rho:.1e} (linearised violation {viol_lin:.2e} of {viol0:.2e})");
            }
            continue;
        }
        let pred = -(gd + 0.5 * dhd) + rho * (viol0 - viol_lin);
        if trace() {
            tracing::trace!(
                "sqp qp: {:?} elastic {elastic} gd {gd:.3e} dHd {dhd:.3e} viol0 {viol0:.3e} viol_lin {viol_lin:.3e} lam_max {lam_max:.2e} obj {:.4e} model {:.4e} res {:?} ip {}",
                sol.status, sol.objective, gd + 0.5 * dhd + rho * viol_lin, sol.residuals, ws.last_ip_iterations
            );
        }
        let merit0 = ev.objective + rho * viol0;
        // The objective gap: at a feasible point, with the trust region inactive, the convex
        // QP model's decrease bounds what a step can still gain. Below the tolerance the
        // iterate is an optimum to that accuracy when the stationarity measure agrees within
        // a factor of ten. (Under Table 3 the last continuation step at t = 1 s spent 37 of
        // its 49 iterations with violation 1e-8, stationarity 2.5-3.1e-5 against 1e-5 and
        // predicted gains of 1e-6 to 1e-7 of m0: an α̇ of one node, without curvature of its
        // own, crept by 0.02°/s per iteration for 0.1 kg of fuel.)
        if settings.objective_gap_tol > 0.0
            && pred <= settings.objective_gap_tol * ev.objective.abs().max(1.0)
            && max_violation(&ev) <= settings.feasibility_tol
            && d_norm < 0.5 * radius
        {
            let qp_mult = Multipliers {
                lambda: sol.lambda.clone(),
                mu: sol.mu.clone(),
                nu_lo: sol.nu_lo.clone(),
                nu_hi: sol.nu_hi.clone(),
            };
            let stat = stationarity(tr, &w, &g, &qp_mult, &lb, &ub);
            if stat <= 10.0 * settings.stationarity_tol * qp_mult.scale() {
                stats.stationarity = stat;
                stats.status = SolveStatus::Converged;
                stats.message = format!(
                    "objective gap: the QP predicts at most {pred:.1e} (stationarity {stat:.2e})"
                );
                mult = qp_mult;
                break;
            }
        }
        // pred ≥ 0 holds for the exact QP optimum (d = 0 is feasible for it); a tiny or
        // negative value means the QP cannot improve on d = 0 to its own accuracy.
        if pred <= 1e-12 * merit0.abs().max(1.0)
            && max_violation(&ev) <= settings.feasibility_tol
            && d_norm < 0.5 * radius
        {
            // No decrease is predicted: stationary for the merit function at this radius.
            if max_violation(&ev) <= settings.feasibility_tol {
                mult = Multipliers {
                    lambda: sol.lambda.clone(),
                    mu: sol.mu.clone(),
                    nu_lo: sol.nu_lo.clone(),
                    nu_hi: sol.nu_hi.clone(),
                };
                let stat = stationarity(tr, &w, &g, &mult, &lb, &ub);
                stats.stationarity = stat;
                let scale = mult.scale();
                // The QP model, with its trust region inactive or not, finds no descent at a
                // feasible point: d = 0 solves it, so its multipliers certify first-order
                // stationarity to the QP's accuracy. The measured residual is reported; it
                // must still be small (the interior-point QP's multipliers are accurate to
                // about 1e-8 relative, degenerate bounds amplify that).
                stats.status = if stat <= 100.0 * settings.stationarity_tol * scale {
                    SolveStatus::Converged
                } else {
                    SolveStatus::Diverged
                };
                stats.message =
                    format!("QP finds no descent at a feasible point (stationarity {stat:.2e})");
            } else {
                stats.status = SolveStatus::Infeasible;
                stats.message = format!(
                    "no decrease of the violation predicted (max violation {:.2e})",
                    max_violation(&ev)
                );
            }
            break;
        }
        let pred = if pred > 0.0 { pred } else { f64::MIN_POSITIVE };
        let trial = step_to(&w, d, &lb, &ub);
        let te = Instant::now();
        let ev_trial = tr.evaluate(&trial);
        times.evaluate_s += te.elapsed().as_secs_f64();
        // Nonmonotone acceptance (Toint): the reference is the largest merit of the last
        // accepted iterates (at today's ρ), so a step may raise the merit for a while; the
        // full steps far from the solution, spoilt by the constraints' curvature, then pass.
        let merit_ref = history
            .iter()
            .map(|(f, v)| f + rho * v)
            .fold(merit0, f64::max);
        let ratio_of = |e: &Evaluation| {
            let m = e.objective + rho * l1_violation(e);
            ((merit0 - m) / pred).max((merit_ref - m) / (merit_ref - merit0 + pred))
        };
        let ratio = if finite(&ev_trial) {
            ratio_of(&ev_trial)
        } else {
            f64::NEG_INFINITY
        };
        let mut accepted = None;
        let mut step_ratio = ratio;
        let mut step_norm = d_norm;
        if ratio >= 0.1 {
            accepted = Some((trial, ev_trial));
        } else if settings.second_order_correction && ratio.is_finite() {
            // Second-order correction: the same matrices, b from c(w+d) − J d.
            let mut c_eq = ev_trial.c_eq;
            let mut jd = vec![0.0; tr.n_eq];
            tr.jac_eq.mul_add(d, &mut jd);
            c_eq.iter_mut().zip(&jd).for_each(|(c, j)| *c -= j);
            let mut c_in = ev_trial.c_ineq;
            let mut jdi = vec![0.0; tr.n_ineq];
            tr.jac_ineq.mul_add(d, &mut jdi);
            c_in.iter_mut().zip(&jdi).for_each(|(c, j)| *c -= j);
            ws.set_rhs(&c_eq, &c_in, &lo, &hi);
            ws.set_gradient(&augmented_gradient(tr, &g, sigma, &c_eq), rho);
            let t = Instant::now();
            let soc = ws.solve();
            stats.ip_iterations += ws.last_ip_iterations as usize;
            ws.set_gradient(&g_aug, rho);
            times.qp_s += t.elapsed().as_secs_f64();
            stats.qp_solves += 1;
            stats.second_order_corrections += 1;
            if let Ok(soc) = soc {
                let trial2 = step_to(&w, &soc.d, &lb, &ub);
                let te = Instant::now();
                let ev2 = tr.evaluate(&trial2);
                times.evaluate_s += te.elapsed().as_secs_f64();
                if finite(&ev2) {
                    let ratio2 = ratio_of(&ev2);
                    if ratio2 >= 0.1 {
                        step_ratio = ratio2;
                        step_norm = soc.d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                        accepted = Some((trial2, ev2));
                    }
                }
            }
        }
        if trace() {
            tracing::trace!(
                "sqp {iter:>3}: f {:+.8} viol {:.2e} stat {:.2e} rho {rho:.2} radius {radius:.2e} |d| {d_norm:.2e} pred {pred:.2e} ratio {ratio:+.3} {}",
                ev.objective,
                max_violation(&ev),
                stats.stationarity,
                if accepted.is_some() { "accept" } else { "reject" }
            );
        }
        match accepted {
            Some((wn, en)) => {
                w = wn;
                ev = en;
                if settings.nonmonotone_memory > 0 {
                    if history.len() == settings.nonmonotone_memory {
                        history.remove(0);
                    }
                    history.push((ev.objective, l1_violation(&ev)));
                }
                mult = Multipliers {
                    lambda: sol.lambda,
                    mu: sol.mu,
                    nu_lo: sol.nu_lo,
                    nu_hi: sol.nu_hi,
                };
                need_derivatives = true;
                if step_ratio >= 0.5 && step_norm >= 0.8 * radius {
                    radius = (2.0 * radius).min(settings.trust_radius_max);
                } else if step_ratio < 0.25 {
                    radius = (0.5 * radius).max(settings.trust_radius_min);
                }
            }
            None => {
                stats.rejected_steps += 1;
                radius = 0.25 * d_norm.min(radius);
                if radius < settings.trust_radius_min {
                    let viol = max_violation(&ev);
                    stats.status = if viol > settings.feasibility_tol {
                        SolveStatus::Infeasible
                    } else {
                        SolveStatus::Diverged
                    };
                    stats.message = format!(
                        "trust region collapsed (radius {radius:.1e}, max violation {viol:.2e})"
                    );
                    break;
                }
            }
        }
    }
    if trace() {
        let k = (0..tr.n_eq).max_by(|&a, &b| ev.c_eq[a].abs().total_cmp(&ev.c_eq[b].abs()));
        let j = (0..tr.n_ineq).max_by(|&a, &b| ev.c_ineq[a].total_cmp(&ev.c_ineq[b]));
        if let (Some(k), Some(j)) = (k, j) {
            let what = if k >= 7 * tr.n_coll {
                format!("terminal row {}", k - 7 * tr.n_coll)
            } else {
                format!("defect of state {} at node {}", k % 7, k / 7)
            };
            tracing::trace!(
                "sqp end: largest equality violation {:.2e} ({what}), largest q violation {:.2e} at node {j}; T {:.3}",
                ev.c_eq[k].abs(),
                ev.c_ineq[j],
                w[tr.t()]
            );
        }
    }
    stats.penalty = rho;
    stats.trust_radius = radius;
    stats.max_violation = max_violation(&ev);
    stats.objective = ev.objective;
    times.total_s = start.elapsed().as_secs_f64();
    stats.times = times;
    if stats.status == SolveStatus::IterationLimit && stats.message.is_empty() {
        stats.message = format!("{} iterations", stats.iterations);
    }
    let (nu_lo, nu_hi) = if mult.nu_lo.len() == n {
        (mult.nu_lo, mult.nu_hi)
    } else {
        (vec![0.0; n], vec![0.0; n])
    };
    SqpResult {
        w,
        lambda: mult.lambda,
        mu: mult.mu,
        nu_lo,
        nu_hi,
        stats,
    }
}

/// Why the solve's budget is spent, if it is: wall time or QP interior-point iterations,
/// where another iteration like the last (`step`: its QP iterations and time) would
/// overrun it.
fn budget_spent(
    settings: &SqpSettings,
    wall: Option<Duration>,
    start: Instant,
    ip_iterations: usize,
    step: (usize, Duration),
) -> Option<String> {
    if let Some(b) = wall.filter(|b| start.elapsed() + step.1 > *b) {
        return Some(format!("time budget of {:.3} s exhausted", b.as_secs_f64()));
    }
    settings
        .max_ip_iterations
        .filter(|&m| ip_iterations + step.0.max(1) > m)
        .map(|m| format!("work budget of {m} QP interior-point iterations exhausted"))
}

/// End a solve stopped by its budget (`spent` says which) at an iterate with `stats`'
/// violation and stationarity (`scale` as in the convergence test): `Acceptable` if it is
/// feasible and within the acceptable stationarity, else `TimeBudget`.
fn stop_at_budget(settings: &SqpSettings, stats: &mut SolveStats, scale: f64, spent: String) {
    let acceptable = settings.acceptable_stationarity_tol > 0.0
        && stats.max_violation <= settings.feasibility_tol
        && stats.stationarity <= settings.acceptable_stationarity_tol * scale;
    (stats.status, stats.message) = if acceptable {
        (
            SolveStatus::Acceptable,
            format!(
                "{spent} at an acceptable iterate (violation {:.1e}, stationarity {:.1e})",
                stats.max_violation, stats.stationarity
            ),
        )
    } else {
        (SolveStatus::TimeBudget, spent)
    };
}

/// Most steering raises of ρ per linearisation, and the largest ρ they reach.
const MAX_STEERING: usize = 3;
const RHO_MAX: f64 = 1e4;

/// A variable this close to a bound (relative) counts as on it: the interior-point QP
/// approaches bounds without reaching them, so steps are snapped onto a bound within it.
const ACTIVE_BOUND_TOL: f64 = 1e-7;

/// w + d projected on the bounds. A component that the QP (an interior-point method)
/// brings within [`ACTIVE_BOUND_TOL`] of a bound is put on it — but only if that moves it
/// no more than its own step: the defects' differentiation matrix amplifies any unplanned
/// move by its large entries, and a snap larger than a tiny trust-region step would make
/// the merit rise where the model predicts a decrease.
fn step_to(w: &[f64], d: &[f64], lb: &[f64], ub: &[f64]) -> Vec<f64> {
    (0..w.len())
        .map(|i| {
            let v = (w[i] + d[i]).clamp(lb[i], ub[i]);
            let tol = (ACTIVE_BOUND_TOL * (1.0 + v.abs())).min(1e-3 * d[i].abs());
            if v - lb[i] <= tol {
                lb[i]
            } else if ub[i] - v <= tol {
                ub[i]
            } else {
                v
            }
        })
        .collect()
}

/// Whether the per-iteration trace is on (`ASCENT_LOG=ascent_planner::sqp=trace`).
fn trace() -> bool {
    tracing::enabled!(tracing::Level::TRACE)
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
        1.0 + self
            .lambda
            .iter()
            .chain(self.mu.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()))
    }
}

/// g + σ J_Eᵀ c_E.
fn augmented_gradient(tr: &Transcription, g: &[f64], sigma: f64, c_eq: &[f64]) -> Vec<f64> {
    let mut q = g.to_vec();
    if sigma > 0.0 {
        let sc: Vec<f64> = c_eq.iter().map(|c| sigma * c).collect();
        tr.jac_eq.mul_t_add(&sc, &mut q);
    }
    q
}

/// y += H d for H stored as its upper triangle.
fn sym_upper_mul_add(h: &crate::sparse::PatternMatrix, d: &[f64], y: &mut [f64]) {
    for c in 0..h.cols {
        for k in h.csc.colptr[c]..h.csc.colptr[c + 1] {
            let r = h.csc.rowval[k];
            let v = h.csc.nzval[k];
            y[r] += v * d[c];
            if r != c {
                y[c] += v * d[r];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_settings_error_carries_the_key() {
        assert_eq!(SqpSettings::default().validate(), Ok(()));
        let bad = SqpSettings {
            penalty: -1.0,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "penalty");
        let bad = SqpSettings {
            objective_gap_tol: f64::NAN,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "objective_gap_tol");
        let bad = SqpSettings {
            time_budget_s: Some(0.0),
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "time_budget_s");
    }
}
