//! Regeneration requests recorded from the Table 3 closed loop (in-process run, T_r = 5 s,
//! planning margins φ ≤ 1.9 and rates × 0.8), from the nominal off-board plan: the
//! examples' common inputs.

use crate::problem::{InitialState, PlanningMargins};
use ascent_model::ScaleFactors;

/// The factors RLS identifies under the Table 3 bias.
pub const TABLE3_FACTORS: ScaleFactors = ScaleFactors {
    thrust: 0.665,
    drag: 0.91,
    lift: 0.91,
};

/// The Table 3 launch file's planning margins.
pub const TABLE3_MARGINS: PlanningMargins = PlanningMargins {
    throttle_max: Some(1.9),
    rate_fraction: 0.8,
    full_rate_s: crate::problem::FULL_RATE_S,
};

/// The estimator's state at t = 1 s, when the factors had just been identified.
pub const TABLE3_AT_1S: InitialState = InitialState {
    t0_s: 1.0,
    h_m: 5.278462911909208,
    s_m: 120.66438277292625,
    v_mps: 159.7504005273395,
    theta_rad: 0.08414234028846763,
    m_kg: 127727.4639302001,
    throttle: Some(1.9),
    alpha_rad: Some(0.14644951502835885),
};

/// The estimator's state at t = 5 s.
pub const TABLE3_AT_5S: InitialState = InitialState {
    t0_s: 5.0,
    h_m: 350.2689917855411,
    s_m: 1083.3428714026904,
    v_mps: 326.4222789614794,
    theta_rad: 0.6016950951880315,
    m_kg: 127005.63052156597,
    throttle: Some(1.9),
    alpha_rad: Some(0.12140177268059492),
};
