//! The solver settings.

use crate::qp::QpSettings;
use crate::transcription::Convexify;
use ascent_model::SettingError;
use serde::{Deserialize, Serialize};

/// Solver settings: one flat struct with documented defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SqpSettings {
    /// Most SQP iterations (accepted or rejected steps, penalty re-solves); 200.
    pub max_iterations: usize,
    /// Feasibility tolerance: max |scaled defect| and max scaled path/terminal violation;
    /// 1e-6.
    pub feasibility_tol: f64,
    /// Stationarity tolerance on the projected Lagrangian gradient (scaled variables),
    /// relative to 1 + max |λ, μ|; 1e-5.
    pub stationarity_tol: f64,
    /// Initial trust-region radius (∞-norm, scaled variables); 1.
    pub trust_radius: f64,
    /// Largest trust-region radius, that successful steps double the radius up to; 10.
    pub trust_radius_max: f64,
    /// Below this radius the iteration has stalled (the solve ends); 1e-10.
    pub trust_radius_min: f64,
    /// Initial L1 penalty weight ρ: the merit is exact only for ρ above the multipliers,
    /// so ρ is raised as needed (and starts above the given multipliers); 1.
    pub penalty: f64,
    /// Eigenvalue modification of the Hessian blocks (augmented exact Hessian by default).
    pub convexify: Convexify,
    /// Relative eigenvalue floor of the modified blocks; 1e-6.
    pub eigen_floor: f64,
    /// Try the second-order correction (c(w+d) − J d as the QP's right-hand side) on a
    /// rejected step before shrinking the trust region: it saves the steps the constraints'
    /// curvature spoils (Maratos effect). On.
    pub second_order_correction: bool,
    /// Wall-time budget; running out of it is a status (`TimeBudget`), not an error.
    pub time_budget_s: Option<f64>,
    /// Work budget: the interior-point iterations of all the solve's QPs, each weighted by
    /// its QP's size, in reference iterations ([`crate::qp::work_weight`]). Running out of
    /// it is the same status; unlike wall time it does not depend on the machine or its
    /// load, so a lockstep session with a deadline stays deterministic.
    pub max_work: Option<f64>,
    /// When no σ makes the augmented Hessian positive definite, shift its diagonal by
    /// τ = 1e-4, 1e-3, … (inertia correction) before falling back to clipped blocks. On.
    pub inertia_shift: bool,
    /// Try the QP without elastic slacks first (half the size), the elastic one only when
    /// it is infeasible. Off.
    pub plain_qp_first: bool,
    /// Accepted iterates the nonmonotone acceptance test looks back on (0: monotone); 5,
    /// so that full steps far from the solution may raise the merit for a while.
    pub nonmonotone_memory: usize,
    /// Largest weight κ of the proximal term ½ min(κ, stationarity) |d_u|² on the rate
    /// steps (augmented mode); 1e-2, 0: off. The rates φ̇, α̇ have no curvature of their
    /// own: where φ sits on its bound their steps are undetermined and run to the trust
    /// region; the weight vanishes with the stationarity, so fast local convergence stays.
    pub rate_proximal: f64,
    /// Objective-gap tolerance, relative to max(1, |f|): a feasible iterate whose QP
    /// predicts less decrease than this (trust region inactive) and whose stationarity is
    /// within ten times `stationarity_tol` has converged. 1e-6 (f is −m_f/m0: 0.13 kg of
    /// the default vehicle's final mass); 0: off.
    pub objective_gap_tol: f64,
    /// Stationarity (relative, as `stationarity_tol`) that makes a feasible iterate
    /// acceptable when the budget runs out: the solve then ends `Acceptable` instead of
    /// `TimeBudget`. Feasibility is never relaxed. 1e-4; 0: off.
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
            max_work: None,
            plain_qp_first: false,
            inertia_shift: true,
            nonmonotone_memory: 5,
            rate_proximal: 1e-2,
            objective_gap_tol: 1e-6,
            // 10 × stationarity_tol: the largest that accepted no plan far short of its
            // optimum on the recorded regenerations (docs/history.md).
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
        if let Some(w) = self.max_work {
            pos("max_work", w)?;
        }
        Ok(())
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
