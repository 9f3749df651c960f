//! The optimal control problem (6) the planner solves: maximise m(t_f) subject to the
//! extended dynamics of section II.B with the reference model (16), the boundary
//! conditions (5) of Table 1 and the path constraints (4) of Table 2.
//!
//! All in SI units with angles in radians; the transcription scales to order one.

use ascent_model::{ScaleFactors, Vehicle};
use std::sync::Arc;

/// Margins the planner keeps from the vehicle's limits so that the tracker has authority
/// left (the plant and tracker use the full limits).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanningMargins {
    /// Highest throttle the plan may use (Table 2 allows 2.0). `None`: the full limit.
    pub throttle_max: Option<f64>,
    /// Fraction of the Table 2 rate limits (φ̇, α̇) the plan may use.
    pub rate_fraction: f64,
    /// Seconds from a regeneration's start over which its plan may use the full Table 2
    /// rates: the tracker flies at them, and a state it reached so can be left only at them
    /// (`Ocp::full_rate_share`).
    pub full_rate_s: f64,
}

impl Default for PlanningMargins {
    /// No margin: the problem exactly as the paper states it.
    fn default() -> Self {
        PlanningMargins {
            throttle_max: None,
            rate_fraction: 1.0,
            full_rate_s: FULL_RATE_S,
        }
    }
}

/// The default of `PlanningMargins::full_rate_s` [s]. Under Table 5 (+,−,+) the state
/// at t = 6 s had α falling at 0.9°/s; held to 0.8°/s from there, θ overshoots its 87° cap
/// and the t = 5 s regeneration is infeasible. From 1 s on the warm solve converges
/// (`docs/numerics.md`, the planning margins).
pub const FULL_RATE_S: f64 = 2.0;

/// Largest |θ| of an initial state [rad], just under 90°.
pub const INITIAL_PATH_ANGLE_MAX_RAD: f64 = 89.9 * std::f64::consts::PI / 180.0;

/// The limits the plan obeys: Table 2 with the planning margins, plus the bounds that keep
/// every trial point inside the model's domain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanLimits {
    pub throttle_min: f64,
    pub throttle_max: f64,
    pub alpha_min_rad: f64,
    pub alpha_max_rad: f64,
    pub throttle_rate_min: f64,
    pub throttle_rate_max: f64,
    pub alpha_rate_min_rad_s: f64,
    pub alpha_rate_max_rad_s: f64,
    /// Dynamic-pressure bound q_max [Pa] (4).
    pub q_max_pa: f64,
    /// |θ| bound of the plan [rad]: the observer divides by cos θ (17).
    pub path_angle_max_rad: f64,
    /// Hard cap of θ in the soft form of that bound (`Ocp::path_angle_penalty`) [rad]: below
    /// the observer's 88° guard, so that a plan that must overshoot stays one the vehicle
    /// can be tracked along. Under Table 5 (+,+,−) the least overshoot from t = 5 s was
    /// 4.9°, up to the model's 89.9°, and the vehicle flying it looped through the vertical.
    pub path_angle_soft_cap_rad: f64,
    /// Lowest velocity a trial point may take [m/s] (θ̇ divides by v).
    pub velocity_min_mps: f64,
    pub velocity_max_mps: f64,
    pub altitude_min_m: f64,
    pub altitude_max_m: f64,
    /// Lowest mass [kg] (a guard; the optimum burns about 12 %).
    pub mass_min_kg: f64,
    /// Horizon length bounds [s].
    pub horizon_min_s: f64,
    pub horizon_max_s: f64,
}

impl PlanLimits {
    pub fn new(veh: &Vehicle, margins: &PlanningMargins) -> Self {
        let l = &veh.limits;
        let r = margins.rate_fraction;
        let (h_lo, h_hi) = veh.atmosphere.range_m();
        PlanLimits {
            throttle_min: l.throttle_min,
            throttle_max: margins
                .throttle_max
                .unwrap_or(l.throttle_max)
                .min(l.throttle_max),
            alpha_min_rad: l.alpha_min_rad,
            alpha_max_rad: l.alpha_max_rad,
            throttle_rate_min: l.throttle_rate_min_per_s * r,
            throttle_rate_max: l.throttle_rate_max_per_s * r,
            alpha_rate_min_rad_s: l.alpha_rate_min_rad_s * r,
            alpha_rate_max_rad_s: l.alpha_rate_max_rad_s * r,
            q_max_pa: l.q_max_pa,
            path_angle_max_rad: 85f64.to_radians(),
            path_angle_soft_cap_rad: 87f64.to_radians(),
            velocity_min_mps: 50.0,
            velocity_max_mps: 0.98 * l.mach_max * veh.atmosphere.speed_of_sound(h_hi.min(80_000.0)),
            altitude_min_m: h_lo,
            altitude_max_m: h_hi,
            mass_min_kg: 0.3 * veh.m0,
            horizon_min_s: 1.0,
            horizon_max_s: 2000.0,
        }
    }
}

/// Where the plan starts: time, point-mass state and (optionally fixed) current command.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InitialState {
    pub t0_s: f64,
    pub h_m: f64,
    pub s_m: f64,
    pub v_mps: f64,
    pub theta_rad: f64,
    pub m_kg: f64,
    /// The command in force at t0. `None`: free within the bounds (the off-board solve).
    pub throttle: Option<f64>,
    pub alpha_rad: Option<f64>,
}

/// Terminal conditions (5): h(t_f) = h_f, Ma(t_f) = Ma_f, θ(t_f) = θ_f.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerminalState {
    pub h_m: f64,
    pub mach: f64,
    pub theta_rad: f64,
}

/// Problem (6).
#[derive(Debug, Clone)]
pub struct Ocp {
    pub vehicle: Arc<Vehicle>,
    /// K_T, K_D, K_L of the reference model (16).
    pub factors: ScaleFactors,
    pub initial: InitialState,
    pub terminal: TerminalState,
    pub limits: PlanLimits,
    /// The terminal-phase form of the problem: with `Some(W)` the terminal conditions (5)
    /// become exact L1 penalties, W·Σ|c_f,i| added to the objective (scaled rows: h in km,
    /// v in units of a(h_f), θ in 10°), through elastic slacks p, n ≥ 0. Where (5) can be
    /// met and W exceeds their multipliers the optimum is the same; where it cannot — late
    /// in a biased flight — the solution is the plan that misses the target least, instead
    /// of no plan at all.
    pub terminal_penalty: Option<f64>,
    /// The soft form of the path-angle bound: with `Some(W)` the bound θ ≤ θ_max of every
    /// node after the first becomes θ_j − e_j ≤ θ_max with a slack e_j ≥ 0 [rad] and W·Σe_j
    /// added to the objective (an exact L1 penalty), while θ itself keeps only the hard cap
    /// `PlanLimits::path_angle_soft_cap_rad` (87°). The bound is of order two in the controls (α̇ → α → θ̇): a
    /// vehicle climbing towards it faster than the rate limits can stop may not be able to
    /// meet it at the next nodes, and the hard problem is then infeasible (under Table 3 at
    /// t = 10 s, 0.5° steeper than the plan at 76°, the warm solve stalled with a
    /// linearised violation of 2e-3). With W above the bound's multipliers the optimum of a
    /// feasible problem is the same; otherwise the plan overshoots least.
    pub path_angle_penalty: Option<f64>,
    /// In that soft form, the share of the horizon over which a plan that starts above
    /// θ_max is let down to it (`transcription::PATH_ANGLE_FUNNEL`); 0: θ_max from the
    /// first node on.
    pub path_angle_funnel: f64,
    /// The share of the horizon from its start over which the rates may use the vehicle's
    /// full Table 2 limits, not the planning margin (`PlanningMargins::rate_fraction`):
    /// `PlanningMargins::full_rate_s` over the horizon of the warm start. 0 for the
    /// off-board plan.
    pub full_rate_share: f64,
}

/// Why a problem cannot be posed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProblemError {
    #[error("{what} is not finite ({value})")]
    NonFinite { what: &'static str, value: f64 },
    #[error("{what} = {value} is outside [{min}, {max}]")]
    OutOfEnvelope {
        what: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("scale factor {what} = {value} is outside the plausible range [{}, {}]", ScaleFactors::PLAUSIBLE.0, ScaleFactors::PLAUSIBLE.1)]
    BadFactor { what: &'static str, value: f64 },
    #[error("{what} = {value} must be positive")]
    BadWeight { what: &'static str, value: f64 },
    #[error("infeasible boundary condition: {0}")]
    Infeasible(String),
}

impl Ocp {
    /// The paper's off-board problem from the mission of the vehicle file (Table 1).
    pub fn from_mission(
        vehicle: Arc<Vehicle>,
        factors: ScaleFactors,
        margins: &PlanningMargins,
    ) -> Result<Self, ProblemError> {
        let m = vehicle.mission;
        let initial = InitialState {
            t0_s: 0.0,
            h_m: m.h0_m,
            s_m: m.s0_m,
            v_mps: m.v0_mps,
            theta_rad: m.theta0_rad,
            m_kg: vehicle.m0,
            throttle: None,
            alpha_rad: None,
        };
        let terminal = TerminalState {
            h_m: m.hf_m,
            mach: m.mach_f,
            theta_rad: m.theta_f_rad,
        };
        let limits = PlanLimits::new(&vehicle, margins);
        let ocp = Ocp {
            vehicle,
            factors,
            initial,
            terminal,
            limits,
            terminal_penalty: None,
            path_angle_penalty: None,
            path_angle_funnel: crate::transcription::PATH_ANGLE_FUNNEL,
            full_rate_share: 0.0,
        };
        ocp.validate()?;
        Ok(ocp)
    }

    /// Terminal velocity v_f = Ma_f · a(h_f) from the model's US76 speed of sound.
    pub fn terminal_velocity_mps(&self) -> f64 {
        self.terminal.mach * self.vehicle.atmosphere.speed_of_sound(self.terminal.h_m)
    }

    /// Checks every input: finite, inside the model's envelope, consistent.
    pub fn validate(&self) -> Result<(), ProblemError> {
        let i = &self.initial;
        let t = &self.terminal;
        let l = &self.limits;
        let finite = |what: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(ProblemError::NonFinite { what, value })
            }
        };
        for (what, v) in [
            ("initial t0", i.t0_s),
            ("initial altitude", i.h_m),
            ("initial range", i.s_m),
            ("initial velocity", i.v_mps),
            ("initial path angle", i.theta_rad),
            ("initial mass", i.m_kg),
            ("terminal altitude", t.h_m),
            ("terminal Mach", t.mach),
            ("terminal path angle", t.theta_rad),
            ("K_T", self.factors.thrust),
            ("K_D", self.factors.drag),
            ("K_L", self.factors.lift),
        ] {
            finite(what, v)?;
        }
        if let Some(v) = i.throttle {
            finite("initial throttle", v)?;
        }
        if let Some(v) = i.alpha_rad {
            finite("initial angle of attack", v)?;
        }
        if let Some((what, value)) = self.factors.implausible() {
            return Err(ProblemError::BadFactor { what, value });
        }
        let within = |what: &'static str, value: f64, min: f64, max: f64| {
            if value >= min && value <= max {
                Ok(())
            } else {
                Err(ProblemError::OutOfEnvelope {
                    what,
                    value,
                    min,
                    max,
                })
            }
        };
        within(
            "initial altitude [m]",
            i.h_m,
            l.altitude_min_m,
            l.altitude_max_m,
        )?;
        within(
            "initial velocity [m/s]",
            i.v_mps,
            l.velocity_min_mps,
            l.velocity_max_mps,
        )?;
        // The measured state may overshoot the plan's path-angle bound (node 0 is fixed, the
        // bound holds from the next node on); the model itself only needs |θ| < 90°.
        within(
            "initial path angle [rad]",
            i.theta_rad,
            -INITIAL_PATH_ANGLE_MAX_RAD,
            INITIAL_PATH_ANGLE_MAX_RAD,
        )?;
        within(
            "initial mass [kg]",
            i.m_kg,
            l.mass_min_kg,
            self.vehicle.m0 * 1.5,
        )?;
        if let Some(v) = i.throttle {
            within("initial throttle", v, l.throttle_min, l.throttle_max)?;
        }
        if let Some(v) = i.alpha_rad {
            within(
                "initial angle of attack [rad]",
                v,
                l.alpha_min_rad,
                l.alpha_max_rad,
            )?;
        }
        within(
            "terminal altitude [m]",
            t.h_m,
            l.altitude_min_m,
            l.altitude_max_m,
        )?;
        within(
            "terminal path angle [rad]",
            t.theta_rad,
            -l.path_angle_max_rad,
            l.path_angle_max_rad,
        )?;
        let vf = self.terminal_velocity_mps();
        within(
            "terminal velocity [m/s]",
            vf,
            l.velocity_min_mps,
            l.velocity_max_mps,
        )?;
        for (what, w) in [
            ("terminal penalty weight", self.terminal_penalty),
            ("path-angle penalty weight", self.path_angle_penalty),
        ] {
            if let Some(w) = w {
                if !(w.is_finite() && w > 0.0) {
                    return Err(ProblemError::BadWeight { what, value: w });
                }
            }
        }
        if !(0.0..=1.0).contains(&self.path_angle_funnel) {
            return Err(ProblemError::BadWeight {
                what: "path-angle funnel (share of the horizon)",
                value: self.path_angle_funnel,
            });
        }
        if l.throttle_max <= l.throttle_min {
            return Err(ProblemError::Infeasible(format!(
                "planning throttle range [{}, {}] is empty",
                l.throttle_min, l.throttle_max
            )));
        }
        let q_f = 0.5 * self.vehicle.atmosphere.density(t.h_m) * vf * vf;
        if q_f > l.q_max_pa {
            return Err(ProblemError::Infeasible(format!(
                "the terminal condition has q = {:.0} Pa above q_max = {:.0} Pa",
                q_f, l.q_max_pa
            )));
        }
        Ok(())
    }
}
