//! The acceptance rules of a regeneration's plans: the terminal phase's least-miss plan and
//! its planned miss, and the check that a warm plan left the branch of the plan in force.

use super::{factor_change, Plan, RecedingPlanner};
use crate::problem::InitialState;
use crate::transcription::Transcription;
use ascent_model::ScaleFactors;

impl RecedingPlanner {
    /// Whether `plan`'s planned miss is smaller than the vehicle's deviation at `state`
    /// from the plan in force, both in the L1 penalty's units (1 km, a(h_f), 10°). The
    /// deviation is what keeping that plan (the paper's rule) starts from; a least-miss
    /// plan of a nearly feasible problem can be a poor local optimum of the L1 form (a
    /// Table 4 case at 85 s: deviation 18 m, 0.7 m/s, 0.2°; least-miss plan −683 m).
    pub(super) fn miss_below_deviation(&self, plan: &Plan, state: InitialState) -> bool {
        let Some(prev) = self.current.as_ref() else {
            return true;
        };
        let x = self.predicted_state(state);
        let a_f = terminal_speed_of_sound(&prev.transcription);
        let scaled = |dh: f64, dv: f64, dth_deg: f64| {
            use crate::transcription::{TERMINAL_ALTITUDE_UNIT, TERMINAL_ANGLE_UNIT};
            dh.abs() / TERMINAL_ALTITUDE_UNIT
                + dv.abs() / a_f
                + dth_deg.to_radians().abs() / TERMINAL_ANGLE_UNIT
        };
        let deviation = scaled(
            state.h_m - x.h_m,
            state.v_mps - x.v_mps,
            (state.theta_rad - x.theta_rad).to_degrees(),
        );
        let [dh, dv, dth] = planned_miss(plan);
        scaled(dh, dv, dth) <= deviation
    }

    /// Whether the converged warm `plan` left the branch of the plan in force
    /// ([`PlannerSettings::branch_mass_drop`](super::PlannerSettings::branch_mass_drop)).
    pub fn left_the_branch(&self, plan: &Plan, state: InitialState, factors: ScaleFactors) -> bool {
        let Some(prev) = self.current.as_ref() else {
            return false;
        };
        let drop = self.settings.branch_mass_drop;
        if drop <= 0.0 || factor_change(prev.factors, factors) > self.settings.branch_factor_change
        {
            return false;
        }
        let offset = state.m_kg - self.predicted_state(state).m_kg;
        let expected = prev.trajectory.final_mass_kg() + offset;
        plan.trajectory.final_mass_kg() < expected - drop * state.m_kg
    }

    /// Whether `plan`'s planned terminal miss is within the terminal-phase acceptance.
    pub(super) fn miss_acceptable(&self, plan: &Plan) -> bool {
        let [dh, dv, dth] = planned_miss(plan);
        dh.abs() <= self.settings.terminal_accept_altitude_m
            && dv.abs() <= self.settings.terminal_accept_velocity_mps
            && dth.abs() <= self.settings.terminal_accept_path_angle_deg
    }
}

/// How the status message of a regeneration that took the terminal phase's least-miss plan
/// begins (the plan is in force, but it plans to miss the target).
pub const LEAST_MISS_MESSAGE: &str =
    "terminal phase (L1 terminal conditions, after the hard warm solve failed)";

/// The planned terminal miss of `plan` [m, m/s, deg] (zero for a plan of the hard form).
pub fn planned_miss(plan: &Plan) -> [f64; 3] {
    let tr = &plan.transcription;
    let [dh, dv, dth] = tr.terminal_miss(&plan.w);
    [
        dh * crate::transcription::TERMINAL_ALTITUDE_UNIT,
        dv * terminal_speed_of_sound(tr),
        (dth * crate::transcription::TERMINAL_ANGLE_UNIT).to_degrees(),
    ]
}

/// a(h_f), the unit of the terminal velocity condition.
fn terminal_speed_of_sound(tr: &Transcription) -> f64 {
    tr.ocp
        .vehicle
        .atmosphere
        .speed_of_sound(tr.ocp.terminal.h_m)
}
