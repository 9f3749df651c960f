//! The steps of one SQP iteration, as methods of the solver state.

use super::budget::stop_at_budget;
use super::step::{
    augmented_gradient, finite, l1_violation, max_abs, max_violation, on_bounds, step_to,
    sym_upper_mul_add,
};
use super::{stationarity, Multipliers, SolveStatus, Sqp, Stop};
use crate::qp::{QpError, QpSolution, QpWorkspace};
use crate::transcription::Evaluation;
use std::time::Instant;

/// Most steering raises of ρ per linearisation, and the largest ρ they reach.
const MAX_STEERING: usize = 3;
/// Steering raises ρ when an elastic step keeps more than this share of the violation
/// (ε₁ = 0.5 of Byrd, Nocedal & Waltz, with the full reduction as what is achievable). At
/// 0.9 the jump solves of two pull-up regenerations (θ ≈ 78°) kept 1.4e-2 and 2e-2 of
/// linearised violation, multipliers at ρ = 4, for 9 and 18 iterations before ρ rose
/// (docs/history.md, session 35).
const STEERING_KEPT_SHARE: f64 = 0.5;
const RHO_MAX: f64 = 1e4;

/// A step is accepted when the merit's actual decrease is at least this share of the
/// predicted one.
const ACCEPT_RATIO: f64 = 0.1;

/// A QP step with the terms of its model of the merit.
pub(super) struct Step {
    pub(super) sol: QpSolution,
    /// Whether the elastic QP produced it (else the plain one).
    pub(super) elastic: bool,
    /// |d|∞.
    pub(super) d_norm: f64,
    /// gᵀd and the model's curvature dᵀ(H + τI)d (without the augmentation).
    pub(super) gd: f64,
    pub(super) dhd: f64,
    /// L1 violation at w and of the linearised constraints at w + d.
    pub(super) viol0: f64,
    pub(super) viol_lin: f64,
    /// Largest |λ, μ| of the QP.
    pub(super) lam_max: f64,
}

impl Step {
    /// The decrease of the merit with penalty ρ that the QP model predicts.
    fn predicted(&self, rho: f64) -> f64 {
        -(self.gd + 0.5 * self.dhd) + rho * (self.viol0 - self.viol_lin)
    }

    /// The QP's multipliers as the iterate's.
    fn multipliers(&self) -> Multipliers {
        Multipliers {
            lambda: self.sol.lambda.clone(),
            mu: self.sol.mu.clone(),
            nu_lo: self.sol.nu_lo.clone(),
            nu_hi: self.sol.nu_hi.clone(),
        }
    }
}

/// The nonmonotone acceptance test of a trial point (Toint).
struct Acceptance {
    rho: f64,
    /// Merit at w.
    merit0: f64,
    /// The largest merit of the last accepted iterates (at today's ρ), at least merit0.
    merit_ref: f64,
    /// Predicted decrease (positive).
    pred: f64,
}

impl Acceptance {
    /// Actual over predicted decrease, measured from w or from the reference, whichever
    /// is more favourable.
    fn ratio(&self, e: &Evaluation) -> f64 {
        let m = e.objective + self.rho * l1_violation(e);
        ((self.merit0 - m) / self.pred)
            .max((self.merit_ref - m) / (self.merit_ref - self.merit0 + self.pred))
    }
}

/// An accepted trial point with its ratio and step length (for the trust region).
struct Accepted {
    w: Vec<f64>,
    ev: Evaluation,
    ratio: f64,
    norm: f64,
}

impl Sqp<'_> {
    /// One iteration: Ok when it ends with a new iterate, a rejected step or a raised
    /// penalty; the solve's end otherwise.
    pub(super) fn iteration(&mut self, iter: usize) -> Result<(), Stop> {
        self.stats.iterations = iter + 1;
        if self.ceiling_reached() {
            return Err(raced_out());
        }
        let spent = self.clock.budget_spent(self.settings, self.stats.work);
        if self.need_derivatives {
            self.linearise(iter, spent)?;
        } else if let Some(spent) = spent {
            // The iterate is the one last tested by `linearise` (rejected steps leave it).
            return Err(stop_at_budget(
                self.settings,
                &self.stats,
                self.mult.scale(),
                spent,
            ));
        }
        let step = match self.solve_qp() {
            Ok((sol, elastic)) => self.model(sol, elastic),
            Err(_) if self.ceiling_reached() => return Err(raced_out()),
            Err(e) => return self.qp_failed(iter, e),
        };
        if self.update_penalty(iter, &step) {
            return Ok(());
        }
        let pred = step.predicted(self.rho);
        self.trace_qp(&step);
        let merit0 = self.ev.objective + self.rho * step.viol0;
        self.check_no_descent(&step, pred, merit0)?;
        self.try_step(iter, step, pred, merit0)
    }

    /// The derivatives at a new iterate, after [`Sqp::check_termination`] has found it
    /// neither converged nor out of budget; then the Hessian and the QPs' matrices.
    fn linearise(&mut self, iter: usize, spent: Option<String>) -> Result<(), Stop> {
        let t = Instant::now();
        self.tr.jacobians(&self.w);
        if let Err(stop) = self.check_termination(iter, spent) {
            self.clock.times.derivatives_s += t.elapsed().as_secs_f64();
            return Err(stop);
        }
        self.active = on_bounds(&self.w, &self.lb, &self.ub);
        let info = self.tr.hessian(
            &self.w,
            &self.mult.lambda,
            &self.mult.mu,
            self.settings.convexify,
            self.settings.eigen_floor,
            &self.active,
            self.settings.inertia_shift,
            self.settings.rate_proximal.min(self.stats.stationarity),
        );
        if info.fallback {
            self.stats.hessian_fallbacks += 1;
        }
        self.sigma = info.sigma;
        self.g_aug = augmented_gradient(self.tr, &self.g, self.sigma, &self.ev.c_eq);
        Self::trace_hessian(&info);
        self.clock.times.derivatives_s += t.elapsed().as_secs_f64();
        self.load_qps();
        self.need_derivatives = false;
        self.steering = 0;
        Ok(())
    }

    /// At a new iterate (Jacobians evaluated): record its violation and stationarity, and
    /// end the solve if it has converged (not at the initial guess) or its budget is spent
    /// (`Acceptable` or `TimeBudget`).
    fn check_termination(&mut self, iter: usize, spent: Option<String>) -> Result<(), Stop> {
        let viol = max_violation(&self.ev);
        let stat = stationarity(self.tr, &self.w, &self.g, &self.mult, &self.lb, &self.ub);
        self.stats.max_violation = viol;
        self.stats.stationarity = stat;
        self.stats.objective = self.ev.objective;
        let scale = self.mult.scale();
        if viol <= self.settings.feasibility_tol
            && stat <= self.settings.stationarity_tol * scale
            && iter > 0
        {
            return Err(Stop {
                status: SolveStatus::Converged,
                message: String::new(),
            });
        }
        match spent {
            Some(spent) => Err(stop_at_budget(self.settings, &self.stats, scale, spent)),
            None => Ok(()),
        }
    }

    /// Build the QP workspaces at the first linearisation, and load the plain QP's
    /// matrices. The elastic QP's matrices are loaded just before it is solved (ρ may
    /// change).
    fn load_qps(&mut self) {
        let (n, tr, settings) = (self.w.len(), &*self.tr, self.settings);
        let new = |elastic| {
            QpWorkspace::new(
                n,
                &tr.jac_eq,
                &tr.jac_ineq,
                &tr.hess,
                self.fixed.clone(),
                elastic,
                settings.qp,
            )
        };
        self.qps.elastic.get_or_insert_with(|| new(true));
        if settings.plain_qp_first {
            let wp = self.qps.plain.get_or_insert_with(|| new(false));
            wp.set_matrices(&tr.hess, &tr.jac_eq, &tr.jac_ineq, &self.g_aug, self.rho);
        }
    }

    /// The QPs' tolerance at this iterate ([`crate::qp::qp_tolerance`]) from its optimality
    /// error: the larger of its scaled violation and relative stationarity, as
    /// `check_termination` measured them.
    fn qp_tolerance(&self) -> f64 {
        let error = self
            .stats
            .max_violation
            .max(self.stats.stationarity / self.mult.scale());
        crate::qp::qp_tolerance(&self.settings.qp, error)
    }

    /// The QP step inside the trust region: the plain QP first (if so set), the elastic
    /// one if that fails. With it, whether it is the elastic one's.
    fn solve_qp(&mut self) -> Result<(QpSolution, bool), QpError> {
        let (w, lb, ub, radius) = (&self.w, &self.lb, &self.ub, self.radius);
        for i in 0..w.len() {
            self.lo[i] = (lb[i] - w[i]).max(-radius);
            self.hi[i] = (ub[i] - w[i]).min(radius);
            if self.lo[i] > self.hi[i] {
                self.lo[i] = 0.0;
                self.hi[i] = 0.0;
            }
        }
        let t = Instant::now();
        let tol = self.qp_tolerance();
        let ceiling = self.ceiling.map(|c| c.after(self.stats.work));
        // Unsolved until a QP is tried.
        let mut sol = Err(QpError::NotSolved(clarabel::solver::SolverStatus::Unsolved));
        if self.settings.plain_qp_first {
            let wp = self.qps.get(false);
            wp.set_rhs(&self.ev.c_eq, &self.ev.c_ineq, &self.lo, &self.hi);
            sol = wp.solve(tol, ceiling.as_ref());
            self.stats.ip_iterations += wp.last_ip_iterations as usize;
            self.stats.work += wp.last_work();
            self.stats.qp_solves += usize::from(sol.is_err());
        }
        let elastic = sol.is_err() && !self.ceiling_reached();
        if elastic {
            let ws = self.qps.get(true);
            // ρ may have risen since its matrices were loaded.
            let tr = &*self.tr;
            ws.set_matrices(&tr.hess, &tr.jac_eq, &tr.jac_ineq, &self.g_aug, self.rho);
            ws.set_rhs(&self.ev.c_eq, &self.ev.c_ineq, &self.lo, &self.hi);
            let ceiling = self.ceiling.map(|c| c.after(self.stats.work));
            sol = ws.solve(tol, ceiling.as_ref());
            self.stats.ip_iterations += ws.last_ip_iterations as usize;
            self.stats.work += ws.last_work();
        }
        self.clock.times.qp_s += t.elapsed().as_secs_f64();
        self.stats.qp_solves += 1;
        sol.map(|s| (s, elastic))
    }

    /// Whether the solve's work has reached its ceiling ([`super::solve_until`]).
    fn ceiling_reached(&self) -> bool {
        self.ceiling.is_some_and(|c| c.reached(self.stats.work))
    }

    /// A QP the solver could not solve: shrink the trust region, or end the solve
    /// (`Diverged`) when it has collapsed.
    fn qp_failed(&mut self, iter: usize, e: QpError) -> Result<(), Stop> {
        self.trace_qp_failed(iter, &e);
        self.radius *= 0.25;
        self.stats.rejected_steps += 1;
        if self.radius < self.settings.trust_radius_min {
            return Err(Stop {
                status: SolveStatus::Diverged,
                message: e.to_string(),
            });
        }
        Ok(())
    }

    /// The QP step's model of the merit: its linearised constraints, its curvature and
    /// the Lagrangian's multipliers (the QP's, less the trust region's bound multipliers
    /// and with the augmentation undone).
    fn model(&mut self, mut sol: QpSolution, elastic: bool) -> Step {
        self.drop_trust_region_multipliers(&mut sol);
        let (tr, n) = (&*self.tr, self.w.len());
        let d = &sol.d;
        let d_norm = max_abs(d);
        Self::trace_step(tr, d);
        // Predicted decrease of the merit function by the QP model.
        let ev = &self.ev;
        self.d_lin_eq.copy_from_slice(&ev.c_eq);
        tr.jac_eq.mul_add(d, &mut self.d_lin_eq);
        self.d_lin_in.copy_from_slice(&ev.c_ineq);
        tr.jac_ineq.mul_add(d, &mut self.d_lin_in);
        // The QP's multipliers λ' belong to its augmented objective: the Lagrangian's
        // own are λ = λ' + σ (c_E + J_E d).
        let sigma = self.sigma;
        if sigma > 0.0 {
            for r in 0..tr.n_eq {
                sol.lambda[r] += sigma * self.d_lin_eq[r];
            }
        }
        self.hd.iter_mut().for_each(|v| *v = 0.0);
        sym_upper_mul_add(&tr.hess, d, &mut self.hd);
        let gd: f64 = self.g.iter().zip(d).map(|(a, b)| a * b).sum();
        // The model's curvature without the augmentation σ(|J_E d|² + Σ_active d_i²), which
        // is not part of the L1 merit: dᵀ(H + τI)d.
        let jd2: f64 = self
            .d_lin_eq
            .iter()
            .zip(&ev.c_eq)
            .map(|(a, c)| (a - c) * (a - c))
            .sum();
        let act2: f64 = (0..n)
            .filter(|&i| self.active[i])
            .map(|i| d[i] * d[i])
            .sum();
        let dhd: f64 =
            d.iter().zip(&self.hd).map(|(a, b)| a * b).sum::<f64>() - sigma * (jd2 + act2);
        let viol0 = l1_violation(ev);
        let viol_lin = self.d_lin_eq.iter().map(|c| c.abs()).sum::<f64>()
            + self.d_lin_in.iter().map(|c| c.max(0.0)).sum::<f64>();
        // Penalty: exceed the QP's multipliers (the L1 merit is exact then).
        let lam_max = sol
            .lambda
            .iter()
            .chain(sol.mu.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        Step {
            sol,
            elastic,
            d_norm,
            gd,
            dhd,
            viol0,
            viol_lin,
            lam_max,
        }
    }

    /// Box-row multipliers count as bound multipliers only where the box side is the
    /// variable's own bound; where it is the trust region they say nothing about KKT.
    fn drop_trust_region_multipliers(&self, sol: &mut QpSolution) {
        let (w, lb, ub, radius) = (&self.w, &self.lb, &self.ub, self.radius);
        for i in 0..w.len() {
            if lb[i] - w[i] < -radius {
                sol.nu_lo[i] = 0.0;
            }
            if ub[i] - w[i] > radius {
                sol.nu_hi[i] = 0.0;
            }
        }
    }

    /// Raise ρ above the QP's multipliers where the step meets its linearisation, or by
    /// steering where it keeps its linearised violation. True when the QP is to be solved
    /// again with the new ρ (steering), before the step is tried.
    fn update_penalty(&mut self, iter: usize, step: &Step) -> bool {
        // Where slacks are active their multipliers sit at ±ρ and the σ-correction of λ is
        // not a multiplier estimate: only a step that meets its linearisation updates ρ.
        let lin_feasible = step.viol_lin <= 1e-7 + 1e-6 * step.viol0;
        if lin_feasible && self.rho < 1.1 * step.lam_max {
            self.rho = (2.0 * self.rho).max(1.5 * step.lam_max);
            let tr = &*self.tr;
            self.qps.get(step.elastic).set_matrices(
                &tr.hess,
                &tr.jac_eq,
                &tr.jac_ineq,
                &self.g_aug,
                self.rho,
            );
            false
        } else if !lin_feasible
            && step.viol_lin > STEERING_KEPT_SHARE * step.viol0
            && self.steering < MAX_STEERING
            && self.rho < RHO_MAX
        {
            // Steering (Byrd, Nocedal & Waltz): a step that keeps (nearly) all of the
            // linearised violation was bought with objective because ρ is too small for the
            // L1 merit to be exact; raise ρ and solve again (only q changes).
            self.rho = (10.0 * self.rho).min(RHO_MAX);
            self.steering += 1;
            self.trace_steering(iter, step);
            true
        } else {
            false
        }
    }

    /// End the solve where the QP finds (almost) no descent at a feasible point with its
    /// trust region inactive: by the objective gap (`objective_gap_tol`) with the QP's
    /// multipliers stationary to ten times the tolerance, or with `pred` ≈ 0 (`Converged`
    /// when stationary to a hundred times the tolerance, else `Diverged`).
    fn check_no_descent(&mut self, step: &Step, pred: f64, merit0: f64) -> Result<(), Stop> {
        let settings = self.settings;
        let candidate =
            max_violation(&self.ev) <= settings.feasibility_tol && step.d_norm < 0.5 * self.radius;
        // The objective gap: at a feasible point, with the trust region inactive, the convex
        // QP model's decrease bounds what a step can still gain. Below the tolerance the
        // iterate is an optimum to that accuracy when the stationarity measure agrees within
        // a factor of ten (docs/history.md: an α̇ without curvature of its own crept on for
        // 0.1 kg of fuel).
        if settings.objective_gap_tol > 0.0
            && pred <= settings.objective_gap_tol * self.ev.objective.abs().max(1.0)
            && candidate
        {
            let qp_mult = step.multipliers();
            let stat = stationarity(self.tr, &self.w, &self.g, &qp_mult, &self.lb, &self.ub);
            if stat <= 10.0 * settings.stationarity_tol * qp_mult.scale() {
                self.stats.stationarity = stat;
                self.mult = qp_mult;
                return Err(Stop {
                    status: SolveStatus::Converged,
                    message: format!(
                        "objective gap: the QP predicts at most {pred:.1e} (stationarity {stat:.2e})"
                    ),
                });
            }
        }
        // pred ≥ 0 holds for the exact QP optimum (d = 0 is feasible for it); a tiny or
        // negative value means the QP cannot improve on d = 0 to its own accuracy.
        if pred <= 1e-12 * merit0.abs().max(1.0) && candidate {
            // No decrease is predicted: stationary for the merit function at this radius.
            self.mult = step.multipliers();
            let stat = stationarity(self.tr, &self.w, &self.g, &self.mult, &self.lb, &self.ub);
            self.stats.stationarity = stat;
            let scale = self.mult.scale();
            // The QP model, with its trust region inactive or not, finds no descent at a
            // feasible point: d = 0 solves it, so its multipliers certify first-order
            // stationarity to the QP's accuracy. The measured residual is reported; it
            // must still be small (the interior-point QP's multipliers are accurate to
            // about 1e-8 relative, degenerate bounds amplify that).
            let status = if stat <= 100.0 * settings.stationarity_tol * scale {
                SolveStatus::Converged
            } else {
                SolveStatus::Diverged
            };
            return Err(Stop {
                status,
                message: format!(
                    "QP finds no descent at a feasible point (stationarity {stat:.2e})"
                ),
            });
        }
        Ok(())
    }

    /// Evaluate w + d and accept it by the nonmonotone test, or its second-order
    /// correction; else reject the step.
    fn try_step(&mut self, iter: usize, step: Step, pred: f64, merit0: f64) -> Result<(), Stop> {
        let pred = if pred > 0.0 { pred } else { f64::MIN_POSITIVE };
        let trial = step_to(&self.w, &step.sol.d, &self.lb, &self.ub);
        let ev_trial = self.clock.evaluate(self.tr, &trial);
        // Nonmonotone acceptance (Toint): the reference is the largest merit of the last
        // accepted iterates (at today's ρ), so a step may raise the merit for a while; the
        // full steps far from the solution, spoilt by the constraints' curvature, then pass.
        let rho = self.rho;
        let merit_ref = self
            .history
            .iter()
            .map(|(f, v)| f + rho * v)
            .fold(merit0, f64::max);
        let test = Acceptance {
            rho,
            merit0,
            merit_ref,
            pred,
        };
        let ratio = if finite(&ev_trial) {
            test.ratio(&ev_trial)
        } else {
            f64::NEG_INFINITY
        };
        let accepted = if ratio >= ACCEPT_RATIO {
            Some(Accepted {
                w: trial,
                ev: ev_trial,
                ratio,
                norm: step.d_norm,
            })
        } else if self.settings.second_order_correction && ratio.is_finite() {
            self.second_order_correction(&step, ev_trial, &test)
        } else {
            None
        };
        self.trace_iteration(iter, &step, pred, ratio, accepted.is_some());
        match accepted {
            Some(a) => {
                self.accept(a, step.sol);
                Ok(())
            }
            None => self.reject(step.d_norm),
        }
    }

    /// The second-order correction of a rejected step: the same QP with b from
    /// c(w+d) − J d; its point if the acceptance test passes it.
    fn second_order_correction(
        &mut self,
        step: &Step,
        ev_trial: Evaluation,
        test: &Acceptance,
    ) -> Option<Accepted> {
        let (tr, d) = (&*self.tr, &step.sol.d);
        let mut c_eq = ev_trial.c_eq;
        let mut jd = vec![0.0; tr.n_eq];
        tr.jac_eq.mul_add(d, &mut jd);
        c_eq.iter_mut().zip(&jd).for_each(|(c, j)| *c -= j);
        let mut c_in = ev_trial.c_ineq;
        let mut jdi = vec![0.0; tr.n_ineq];
        tr.jac_ineq.mul_add(d, &mut jdi);
        c_in.iter_mut().zip(&jdi).for_each(|(c, j)| *c -= j);
        let tol = self.qp_tolerance();
        let ws = self.qps.get(step.elastic);
        ws.set_rhs(&c_eq, &c_in, &self.lo, &self.hi);
        ws.set_gradient(
            &augmented_gradient(tr, &self.g, self.sigma, &c_eq),
            self.rho,
        );
        let t = Instant::now();
        let soc = ws.solve(tol, None);
        self.stats.ip_iterations += ws.last_ip_iterations as usize;
        self.stats.work += ws.last_work();
        ws.set_gradient(&self.g_aug, self.rho);
        self.clock.times.qp_s += t.elapsed().as_secs_f64();
        self.stats.qp_solves += 1;
        self.stats.second_order_corrections += 1;
        let soc = soc.ok()?;
        let trial = step_to(&self.w, &soc.d, &self.lb, &self.ub);
        let ev = self.clock.evaluate(self.tr, &trial);
        if !finite(&ev) {
            return None;
        }
        let ratio = test.ratio(&ev);
        (ratio >= ACCEPT_RATIO).then(|| Accepted {
            w: trial,
            ev,
            ratio,
            norm: max_abs(&soc.d),
        })
    }

    /// Move to the accepted point with the QP's multipliers; remember its merit terms for
    /// the nonmonotone test; adapt the trust region.
    fn accept(&mut self, a: Accepted, sol: QpSolution) {
        self.w = a.w;
        self.ev = a.ev;
        let memory = self.settings.nonmonotone_memory;
        if memory > 0 {
            if self.history.len() == memory {
                self.history.remove(0);
            }
            self.history
                .push((self.ev.objective, l1_violation(&self.ev)));
        }
        self.mult = Multipliers {
            lambda: sol.lambda,
            mu: sol.mu,
            nu_lo: sol.nu_lo,
            nu_hi: sol.nu_hi,
        };
        self.need_derivatives = true;
        self.update_radius(a.ratio, a.norm);
    }

    /// After an accepted step: double the radius on a good step that reached its edge,
    /// halve it on a poor one.
    fn update_radius(&mut self, ratio: f64, norm: f64) {
        let s = self.settings;
        if ratio >= 0.5 && norm >= 0.8 * self.radius {
            self.radius = (2.0 * self.radius).min(s.trust_radius_max);
        } else if ratio < 0.25 {
            self.radius = (0.5 * self.radius).max(s.trust_radius_min);
        }
    }

    /// After a rejected step: shrink the radius below the step, or end the solve when it
    /// has collapsed (`Infeasible` at an infeasible point, else `Diverged`).
    fn reject(&mut self, d_norm: f64) -> Result<(), Stop> {
        self.stats.rejected_steps += 1;
        self.radius = 0.25 * d_norm.min(self.radius);
        if self.radius < self.settings.trust_radius_min {
            let viol = max_violation(&self.ev);
            let status = if viol > self.settings.feasibility_tol {
                SolveStatus::Infeasible
            } else {
                SolveStatus::Diverged
            };
            return Err(Stop {
                status,
                message: format!(
                    "trust region collapsed (radius {:.1e}, max violation {viol:.2e})",
                    self.radius
                ),
            });
        }
        Ok(())
    }
}

/// The end of a solve whose ceiling was reached: a solve raced beside it finished first.
fn raced_out() -> Stop {
    Stop {
        status: SolveStatus::TimeBudget,
        message: "stopped: a solve raced beside it finished first".into(),
    }
}
