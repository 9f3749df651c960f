//! Checks of the planner's settings before anything is solved. Every error names the
//! setting's key as a launch file's `[planner]` table spells it (`mesh_degree`,
//! `cold.penalty`, `continuation.sqp.max_iterations`), so that the launcher can point at
//! its line; the planner node refuses the same settings in its own configuration file.

use crate::guess::ColdGuess;
use crate::horizon::{Budget, ContinuationSettings, PlannerSettings};
use crate::lgr::{MAX_POINTS, MIN_POINTS};
use crate::problem::PlanningMargins;
use crate::qp::QpSettings;
use crate::sqp::SqpSettings;
use ascent_model::SettingError;

pub(crate) fn positive(key: &'static str, v: f64) -> Result<(), SettingError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SettingError::new(
            key,
            format!("must be positive, found {v}"),
        ))
    }
}

fn non_negative(key: &'static str, v: f64) -> Result<(), SettingError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SettingError::new(key, format!("must be ≥ 0, found {v}")))
    }
}

/// A factor on tolerances: 1 (as set) or looser.
fn at_least_one(key: &'static str, v: f64) -> Result<(), SettingError> {
    if v.is_finite() && v >= 1.0 {
        Ok(())
    } else {
        Err(SettingError::new(
            key,
            format!("must be ≥ 1 (1: the full tolerances), found {v}"),
        ))
    }
}

fn finite(key: &'static str, v: f64) -> Result<(), SettingError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SettingError::new(key, format!("must be finite, found {v}")))
    }
}

/// In (0, 1]: a share of something, such as a step of the continuation's parameter a.
fn share(key: &'static str, v: f64) -> Result<(), SettingError> {
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(SettingError::new(
            key,
            format!("must be in (0, 1], found {v}"),
        ))
    }
}

impl PlannerSettings {
    /// Every setting in its range; the error's key is relative to `[planner]`.
    pub fn validate(&self) -> Result<(), SettingError> {
        if self.mesh_intervals == 0 {
            return Err(SettingError::new("mesh_intervals", "must be at least 1"));
        }
        if !(MIN_POINTS..=MAX_POINTS).contains(&self.mesh_degree) {
            return Err(SettingError::new(
                "mesh_degree",
                format!(
                    "must be within {MIN_POINTS}..={MAX_POINTS}, found {}",
                    self.mesh_degree
                ),
            ));
        }
        self.margins.validate().map_err(|e| e.within("margins"))?;
        validate_sqp(&self.cold).map_err(|e| e.within("cold"))?;
        validate_sqp(&self.warm).map_err(|e| e.within("warm"))?;
        self.guess.validate().map_err(|e| e.within("guess"))?;
        non_negative("min_remaining_s", self.min_remaining_s)?;
        non_negative("terminal_phase_s", self.terminal_phase_s)?;
        non_negative("terminal_penalty", self.terminal_penalty)?;
        non_negative(
            "terminal_accept_altitude_m",
            self.terminal_accept_altitude_m,
        )?;
        non_negative(
            "terminal_accept_velocity_mps",
            self.terminal_accept_velocity_mps,
        )?;
        non_negative(
            "terminal_accept_path_angle_deg",
            self.terminal_accept_path_angle_deg,
        )?;
        self.continuation
            .validate()
            .map_err(|e| e.within("continuation"))?;
        non_negative("branch_mass_drop", self.branch_mass_drop)?;
        non_negative("branch_factor_change", self.branch_factor_change)?;
        let w = self.path_angle_penalty;
        if !(w.is_finite() && w >= 0.0) {
            return Err(SettingError::new(
                "path_angle_penalty",
                format!("must be a weight ≥ 0 (0: the hard bound), found {w}"),
            ));
        }
        let f = self.path_angle_funnel;
        if !(0.0..=1.0).contains(&f) {
            return Err(SettingError::new(
                "path_angle_funnel",
                format!("must be a share of the horizon in [0, 1], found {f}"),
            ));
        }
        non_negative("refine_tolerance", self.refine_tolerance)?;
        self.budget.validate().map_err(|e| e.within("budget"))?;
        if let Some(b) = &self.idle_budget {
            b.validate().map_err(|e| e.within("idle_budget"))?;
        }
        non_negative("estimate_window_s", self.estimate_window_s)?;
        non_negative("delay_prediction_s", self.delay_prediction_s)?;
        Ok(())
    }
}

/// An SQP's settings with those of its QP solver (`qp`), which `SqpSettings::validate`
/// leaves out.
fn validate_sqp(s: &SqpSettings) -> Result<(), SettingError> {
    s.validate()?;
    s.qp.validate().map_err(|e| e.within("qp"))
}

impl QpSettings {
    pub fn validate(&self) -> Result<(), SettingError> {
        positive("refinement_reltol", self.refinement_reltol)?;
        positive("refinement_abstol", self.refinement_abstol)?;
        if self.max_iter == 0 {
            return Err(SettingError::new("max_iter", "must be at least 1"));
        }
        if !(self.inexact.is_finite() && self.inexact >= 0.0) {
            return Err(SettingError::new(
                "inexact",
                "must be a finite number, 0 or more",
            ));
        }
        Ok(())
    }
}

impl PlanningMargins {
    pub fn validate(&self) -> Result<(), SettingError> {
        if let Some(t) = self.throttle_max {
            positive("throttle_max", t)?;
        }
        // A share of the vehicle's rate limits: more would plan rates the vehicle lacks.
        share("rate_fraction", self.rate_fraction)?;
        non_negative("full_rate_s", self.full_rate_s)
    }
}

impl ColdGuess {
    pub fn validate(&self) -> Result<(), SettingError> {
        positive("horizon_s", self.horizon_s)?;
        finite("throttle", self.throttle)?;
        finite("alpha_deg", self.alpha_deg)?;
        finite("path_angle_peak_deg", self.path_angle_peak_deg)?;
        share("final_mass_fraction", self.final_mass_fraction)
    }
}

impl ContinuationSettings {
    pub fn validate(&self) -> Result<(), SettingError> {
        share("first_step", self.first_step)?;
        share("max_step", self.max_step)?;
        share("carried_step", self.carried_step)?;
        share("min_step", self.min_step)?;
        non_negative("carry_violation", self.carry_violation)?;
        validate_sqp(&self.sqp).map_err(|e| e.within("sqp"))?;
        if self.max_total_iterations == 0 {
            return Err(SettingError::new(
                "max_total_iterations",
                "must be at least 1 (`enabled = false` turns the continuation off)",
            ));
        }
        non_negative("direct_factor_change", self.direct_factor_change)?;
        at_least_one("jump_coarse_loosening", self.jump_coarse_loosening)?;
        at_least_one("jump_fine_loosening", self.jump_fine_loosening)?;
        non_negative("jump_coarse_lead_s", self.jump_coarse_lead_s)?;
        non_negative("jump_coarse_answer_s", self.jump_coarse_answer_s)?;
        let coarse = self.jump_coarse_intervals > 0 && self.jump_coarse_degree > 0;
        if coarse && self.jump_coarse_lead_intervals >= self.jump_coarse_intervals {
            return Err(SettingError::new(
                "jump_coarse_lead_intervals",
                format!(
                    "must be fewer than jump_coarse_intervals ({}), found {}",
                    self.jump_coarse_intervals, self.jump_coarse_lead_intervals
                ),
            ));
        }
        if coarse && !(MIN_POINTS..=MAX_POINTS).contains(&self.jump_coarse_degree) {
            return Err(SettingError::new(
                "jump_coarse_degree",
                format!(
                    "must be 0 (off) or within {MIN_POINTS}..={MAX_POINTS}, found {}",
                    self.jump_coarse_degree
                ),
            ));
        }
        Ok(())
    }
}

impl Budget {
    pub fn validate(&self) -> Result<(), SettingError> {
        if let Some(w) = self.wall_s {
            positive("wall_s", w)?;
        }
        if let Some(w) = self.work {
            positive("work", w)?;
        }
        positive("work_per_s", self.work_per_s)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid() {
        assert_eq!(PlannerSettings::default().validate(), Ok(()));
    }

    #[test]
    fn a_nested_error_names_the_whole_key() {
        let d = PlannerSettings::default();
        let key = |s: PlannerSettings| s.validate().unwrap_err().key;
        assert_eq!(
            key(PlannerSettings {
                mesh_degree: 41,
                ..d
            }),
            "mesh_degree"
        );
        let mut s = d;
        s.warm.penalty = -1.0;
        assert_eq!(key(s), "warm.penalty");
        let mut s = d;
        s.continuation.sqp.qp.max_iter = 0;
        assert_eq!(key(s), "continuation.sqp.qp.max_iter");
        let mut s = d;
        s.warm.qp.inexact = f64::NAN;
        assert_eq!(key(s), "warm.qp.inexact");
        let mut s = d;
        s.margins.rate_fraction = 1.5;
        assert_eq!(key(s), "margins.rate_fraction");
        let mut s = d;
        s.margins.full_rate_s = -1.0;
        assert_eq!(key(s), "margins.full_rate_s");
        let mut s = d;
        s.budget.wall_s = Some(0.0);
        assert_eq!(key(s), "budget.wall_s");
        let mut s = d;
        s.continuation.jump_fine_loosening = 0.5;
        assert_eq!(key(s), "continuation.jump_fine_loosening");
        let mut s = d;
        s.continuation.jump_coarse_lead_intervals = s.continuation.jump_coarse_intervals;
        assert_eq!(key(s), "continuation.jump_coarse_lead_intervals");
        let mut s = d;
        s.continuation.jump_coarse_answer_s = f64::NAN;
        assert_eq!(key(s), "continuation.jump_coarse_answer_s");
    }
}
