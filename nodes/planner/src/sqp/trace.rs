//! The per-iteration trace: `tracing` events at TRACE level with the target of the module
//! (`ASCENT_LOG=ascent_planner::sqp=trace`). Each is built only when enabled.

use super::iteration::Step;
use super::step::max_violation;
use super::Sqp;
use crate::qp::QpError;
use crate::transcription::{HessianInfo, Transcription};

/// The target of the SQP's events, the module's (the events are emitted from here).
const TARGET: &str = "ascent_planner::sqp";

/// Whether the per-iteration trace is on.
fn on() -> bool {
    tracing::enabled!(target: TARGET, tracing::Level::TRACE)
}

impl Sqp<'_> {
    pub(super) fn trace_start(&self) {
        if on() {
            let (rho, lam0_max) = (self.rho, self.mult.largest());
            tracing::trace!(
                target: TARGET,
                "sqp start: rho {rho:.2} (initial multipliers up to {lam0_max:.2e})"
            );
        }
    }

    pub(super) fn trace_hessian(info: &HessianInfo) {
        if on() {
            tracing::trace!(
                target: TARGET,
                "sqp hessian: sigma {:.1e} tau {:.1e} fallback {} modified blocks {}",
                info.sigma,
                info.tau,
                info.fallback,
                info.modified_blocks
            );
        }
    }

    pub(super) fn trace_qp_failed(&self, iter: usize, e: &QpError) {
        if on() {
            let (radius, rho) = (self.radius, self.rho);
            tracing::trace!(
                target: TARGET,
                "sqp {iter:>3}: {e} (radius {radius:.2e}, rho {rho:.2})"
            );
        }
    }

    /// The step's largest component, and its T̃ component.
    pub(super) fn trace_step(tr: &Transcription, d: &[f64]) {
        if on() {
            let k = (0..d.len())
                .max_by(|&a, &b| d[a].abs().total_cmp(&d[b].abs()))
                .unwrap_or(0);
            tracing::trace!(
                target: TARGET,
                "sqp step: largest component {}: {:+.3e}; dT {:+.3e}",
                tr.variable(k),
                d[k],
                d[tr.t()]
            );
        }
    }

    pub(super) fn trace_steering(&self, iter: usize, step: &Step) {
        if on() {
            let (rho, viol_lin, viol0) = (self.rho, step.viol_lin, step.viol0);
            tracing::trace!(
                target: TARGET,
                "sqp {iter:>3}: steering, rho -> {rho:.1e} (linearised violation {viol_lin:.2e} of {viol0:.2e})"
            );
        }
    }

    /// The QP's outcome and the terms of the model.
    pub(super) fn trace_qp(&self, step: &Step) {
        if on() {
            let Step {
                sol,
                elastic,
                gd,
                dhd,
                viol0,
                viol_lin,
                lam_max,
                ..
            } = step;
            tracing::trace!(
                target: TARGET,
                "sqp qp: {:?} elastic {elastic} gd {gd:.3e} dHd {dhd:.3e} viol0 {viol0:.3e} viol_lin {viol_lin:.3e} lam_max {lam_max:.2e} obj {:.4e} model {:.4e} res {:?} ip {}",
                sol.status,
                sol.objective,
                gd + 0.5 * dhd + self.rho * viol_lin,
                sol.residuals,
                self.qps.last_ip_iterations(*elastic)
            );
        }
    }

    /// One iteration's line: the iterate, the globalisation, the step and its fate.
    pub(super) fn trace_iteration(
        &self,
        iter: usize,
        step: &Step,
        pred: f64,
        ratio: f64,
        accepted: bool,
    ) {
        if on() {
            let (rho, radius, d_norm) = (self.rho, self.radius, step.d_norm);
            tracing::trace!(
                target: TARGET,
                "sqp {iter:>3}: f {:+.8} viol {:.2e} stat {:.2e} rho {rho:.2} radius {radius:.2e} |d| {d_norm:.2e} pred {pred:.2e} ratio {ratio:+.3} {}",
                self.ev.objective,
                max_violation(&self.ev),
                self.stats.stationarity,
                if accepted { "accept" } else { "reject" }
            );
        }
    }

    /// The largest violations at the returned point.
    pub(super) fn trace_end(&self) {
        if on() {
            let (tr, ev) = (&*self.tr, &self.ev);
            let k = (0..tr.n_eq).max_by(|&a, &b| ev.c_eq[a].abs().total_cmp(&ev.c_eq[b].abs()));
            let j = (0..tr.n_ineq).max_by(|&a, &b| ev.c_ineq[a].total_cmp(&ev.c_ineq[b]));
            if let (Some(k), Some(j)) = (k, j) {
                tracing::trace!(
                    target: TARGET,
                    "sqp end: largest equality violation {:.2e} ({}), largest q violation {:.2e} at node {j}; T {:.3}",
                    ev.c_eq[k].abs(),
                    tr.equality_row(k),
                    ev.c_ineq[j],
                    self.w[tr.t()]
                );
            }
        }
    }
}
