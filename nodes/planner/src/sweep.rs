//! The warm-regeneration sweeps of the planner benchmark: mid-flight states drawn on the
//! off-board reference at random times and perturbed (altitude, velocity, path angle),
//! with scale factors drawn in a range. One definition, used by `ascent bench plan` and by
//! the comparison with an independent NLP solver (`examples/ipopt_compare.rs`), so both
//! see the same cases for the same seed.

use crate::horizon::Plan;
use crate::problem::InitialState;
use ascent_model::ScaleFactors;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Spread of the perturbations of one sweep.
#[derive(Debug, Clone, Copy)]
pub struct Sweep {
    pub name: &'static str,
    /// ± altitude [m], ± relative velocity, ± path angle [deg].
    pub altitude_m: f64,
    pub velocity_frac: f64,
    pub path_angle_deg: f64,
    /// Each factor K_T, K_D, K_L is drawn uniformly in [lo, hi].
    pub factor_lo: f64,
    pub factor_hi: f64,
}

impl Sweep {
    /// As a regeneration happens in flight: the errors a tracker leaves, factors near 1.
    pub const IN_FLIGHT: Sweep = Sweep {
        name: "in flight (tracker-size errors: 50 m, 1 %, 0.2 deg, factors 0.95-1.05)",
        altitude_m: 50.0,
        velocity_frac: 0.01,
        path_angle_deg: 0.2,
        factor_lo: 0.95,
        factor_hi: 1.05,
    };
    /// The planner issue's harder sweep.
    pub const HARD: Sweep = Sweep {
        name: "hard (2 km, 5 %, 1 deg, factors 0.7-1.3)",
        altitude_m: 2000.0,
        velocity_frac: 0.05,
        path_angle_deg: 1.0,
        factor_lo: 0.7,
        factor_hi: 1.3,
    };
}

/// One warm regeneration to solve: the state at `state.t0_s` and the factors.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    pub state: InitialState,
    pub factors: ScaleFactors,
}

/// `n` cases of `sweep` around `plan` (the off-board reference), drawn from `rng`: a time
/// in [5 s, t_f − 20 s], the reference's state there perturbed, its command clamped into
/// Table 2.
pub fn draw(plan: &Plan, sweep: &Sweep, n: usize, rng: &mut ChaCha8Rng) -> Vec<Case> {
    (0..n).map(|_| draw_one(plan, sweep, rng)).collect()
}

/// The in-flight sweep then the hard one, `n` cases each, from one seeded stream (the order
/// `ascent bench plan` has always drawn them in).
pub fn standard(plan: &Plan, n: usize, seed: u64) -> Vec<(Sweep, Vec<Case>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    [Sweep::IN_FLIGHT, Sweep::HARD]
        .into_iter()
        .map(|s| (s, draw(plan, &s, n, &mut rng)))
        .collect()
}

fn draw_one(plan: &Plan, sweep: &Sweep, rng: &mut ChaCha8Rng) -> Case {
    let t_k = rng.random_range(5.0..plan.tf_s() - 20.0);
    let tr = &plan.transcription;
    let s = (t_k - plan.t0_s()) / (plan.tf_s() - plan.t0_s());
    let at = |vals: &[f64]| tr.mesh.interpolate(vals, s);
    let traj = &plan.trajectory;
    let h = (at(&traj.h_m) + rng.random_range(-sweep.altitude_m..sweep.altitude_m)).max(0.0);
    let state = InitialState {
        t0_s: t_k,
        h_m: h,
        s_m: at(&traj.s_m),
        v_mps: at(&traj.v_mps)
            * (1.0 + rng.random_range(-sweep.velocity_frac..sweep.velocity_frac)),
        theta_rad: at(&traj.theta_rad)
            + rng
                .random_range(-sweep.path_angle_deg..sweep.path_angle_deg)
                .to_radians(),
        m_kg: at(&traj.m_kg),
        throttle: Some(at(&traj.throttle).clamp(0.0, 2.0)),
        alpha_rad: Some(at(&traj.alpha_rad).clamp(-3f64.to_radians(), 21f64.to_radians())),
    };
    let mut f = || rng.random_range(sweep.factor_lo..sweep.factor_hi);
    let factors = ScaleFactors {
        thrust: f(),
        drag: f(),
        lift: f(),
    };
    Case { state, factors }
}
