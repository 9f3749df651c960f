//! The state a regeneration plans from when its plan comes into force a delay d after t_r.
//! Over [t_r, t_r + d] the vehicle still flies the plan in force, so a plan whose command
//! moves freely from t_r on describes a second that is never flown. After a factor jump that
//! second differs most: under Table 5 (+,−,−) the new plan raised α at its rate bound from
//! 1 s while the vehicle, on the old plan, lowered it, and at 2 s the tracker was 1.8° of α
//! behind with only the 20 % of the rate limits the plan leaves it (`docs/numerics.md`).
//!
//! The prediction carries the state at t_r to t_r + d with the reference model (16) at the
//! request's factors, under the command at t_r moved as the plan in force moves its own
//! (the tracker's offset from the plan held), clamped to the plan's limits.

use super::RecedingPlanner;
use crate::problem::InitialState;
use ascent_model::dynamics::{Control, State};
use ascent_model::integrator::rk4_step;
use ascent_model::{ModelParams, ScaleFactors};

/// Step of the prediction's RK4 [s]: the plant's own.
const STEP_S: f64 = 0.01;

impl RecedingPlanner {
    /// `state` at t_r carried to t_r + `delay_prediction_s` (a setting; 0 leaves it at t_r).
    /// Unchanged without a plan in force or a command in the request (the off-board solve).
    pub fn delayed_request(&self, state: InitialState, factors: ScaleFactors) -> InitialState {
        let d = self.settings.delay_prediction_s;
        let (Some(plan), Some(phi0), Some(alpha0), true) = (
            self.current.as_ref(),
            state.throttle,
            state.alpha_rad,
            d > 0.0,
        ) else {
            return state;
        };
        let x = &plan.trajectory;
        let plan_command = |t: f64| Control {
            throttle: plan.value_at(&x.throttle, t),
            alpha: plan.value_at(&x.alpha_rad, t),
        };
        let limits = plan.transcription.ocp.limits;
        let at_request = plan_command(state.t0_s);
        let command = |t: f64| {
            let p = plan_command(t);
            Control {
                throttle: (phi0 + p.throttle - at_request.throttle)
                    .clamp(limits.throttle_min, limits.throttle_max),
                alpha: (alpha0 + p.alpha - at_request.alpha)
                    .clamp(limits.alpha_min_rad, limits.alpha_max_rad),
            }
        };
        let params = ModelParams::reference(factors);
        let steps = (d / STEP_S).ceil().max(1.0) as usize;
        let dt = d / steps as f64;
        let mut s = State {
            h: state.h_m,
            s: state.s_m,
            v: state.v_mps,
            theta: state.theta_rad,
            m: state.m_kg,
        };
        for k in 0..steps {
            // The command held over each step, as the plant holds the tracker's.
            s = rk4_step(
                &self.vehicle,
                &params,
                &s,
                &command(state.t0_s + k as f64 * dt),
                dt,
            );
        }
        let t = state.t0_s + d;
        let u = command(t);
        InitialState {
            t0_s: t,
            h_m: s.h,
            s_m: s.s,
            v_mps: s.v,
            theta_rad: s.theta,
            m_kg: s.m,
            throttle: Some(u.throttle),
            alpha_rad: Some(u.alpha),
        }
    }
}
