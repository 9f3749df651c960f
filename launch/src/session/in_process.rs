//! In-process guidance: the plant, estimator, tracker and (optionally) planner libraries
//! stepped in one process with no bus, with the lockstep time model of docs/design.md:
//!
//! * step k: the plant's frame y_k (overloads under u_{k−1}) → [`Estimator::update`] gives
//!   the estimate at t_k → [`Tracker::step`] gives u_k → the plant holds u_k over [t_k, t_{k+1}];
//! * regeneration n (every T_r, from the first step at or after n·T_r): the planner solves from
//!   the estimate at t_r, the current factors and u_{k−1} as the first node, and the new
//!   reference takes effect at t_r + d (the tracker queues it); a failed solve keeps the
//!   previous reference (the paper's rule);
//! * the flight ends at the t_f of the reference in force (the final state is interpolated
//!   to it between the two bracketing steps), or at the plant's duration, whichever is first.
//!
//! Terminal errors are those of the true state at the end against Table 1: h − h_f,
//! v − Ma_f·a(h), θ − θ_f.

use ascent_estimator::{
    Estimator, EstimatorHealth, EstimatorOutput, EstimatorSettings, Measurement,
};
use ascent_model::dynamics::Control;
use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::horizon::{Attempt, Plan, PlannerSettings, RecedingPlanner, Regeneration};
use ascent_planner::problem::InitialState;
use ascent_planner::solution::interval_errors;
use ascent_plant::{Plant, PlantConfig, TruthFrame};
use ascent_tracker::{ReferenceTrajectory, Tracker, TrackerSettings, TrackerState};
use serde::Serialize;
use std::sync::Arc;

pub use ascent_planner::schedule::Schedule as Regen;

#[derive(Debug, Clone)]
pub struct LoopConfig {
    pub plant: PlantConfig,
    pub estimator: EstimatorSettings,
    pub tracker: TrackerSettings,
    pub planner: PlannerSettings,
    /// `None`: fly the off-board reference alone.
    pub regeneration: Option<Regen>,
}

/// One control step.
#[derive(Debug, Clone, Serialize)]
pub struct StepRow {
    pub t_s: f64,
    pub h_m: f64,
    pub s_m: f64,
    pub v_mps: f64,
    pub theta_deg: f64,
    pub m_kg: f64,
    pub mach: f64,
    pub q_pa: f64,
    /// The command flown over [t, t + step].
    pub throttle: f64,
    pub alpha_deg: f64,
    pub est_h_m: f64,
    pub est_v_mps: f64,
    pub est_theta_deg: f64,
    pub est_dist_v_mps2: f64,
    pub est_dist_theta_mps2: f64,
    pub k_thrust: f64,
    pub k_drag: f64,
    pub k_lift: f64,
    pub ref_id: i64,
    pub ref_h_m: f64,
    pub ref_v_mps: f64,
    pub ref_theta_deg: f64,
    pub tracker: String,
    /// α moved by its full rate limit over this step.
    pub alpha_rate_limited: bool,
}

/// How a regeneration ended, as a run folder records it (`regenerations.json`'s `status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RegenStatus {
    /// A new reference: the solve converged.
    Converged,
    /// A new reference: the iterate met every constraint and the acceptable stationarity
    /// when the budget ran out.
    Acceptable,
    IterationLimit,
    Infeasible,
    Diverged,
    /// The budget ran out; the plan in force stays.
    TimeBudget,
    /// Refused before any solve (the reason is in the message).
    Refused,
    /// Not attempted (the reason is in the message).
    Skipped,
    /// The planner could not pose the problem (the error is in the message).
    Error,
}

impl std::fmt::Display for RegenStatus {
    /// The name `regenerations.json` uses.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RegenStatus::Converged => "converged",
            RegenStatus::Acceptable => "acceptable",
            RegenStatus::IterationLimit => "iterationlimit",
            RegenStatus::Infeasible => "infeasible",
            RegenStatus::Diverged => "diverged",
            RegenStatus::TimeBudget => "timebudget",
            RegenStatus::Refused => "refused",
            RegenStatus::Skipped => "skipped",
            RegenStatus::Error => "error",
        })
    }
}

impl RegenStatus {
    /// Whether a new reference came out of it.
    pub fn published(self) -> bool {
        matches!(self, RegenStatus::Converged | RegenStatus::Acceptable)
    }

    pub fn of_solve(s: ascent_planner::sqp::SolveStatus) -> Self {
        use ascent_planner::sqp::SolveStatus as S;
        match s {
            S::Converged => RegenStatus::Converged,
            S::Acceptable => RegenStatus::Acceptable,
            S::IterationLimit => RegenStatus::IterationLimit,
            S::Infeasible => RegenStatus::Infeasible,
            S::Diverged => RegenStatus::Diverged,
            S::TimeBudget => RegenStatus::TimeBudget,
        }
    }

    pub fn of_outcome(o: ascent_msgs::PlanOutcome) -> Self {
        use ascent_msgs::PlanOutcome as O;
        match o {
            O::Converged => RegenStatus::Converged,
            O::Acceptable => RegenStatus::Acceptable,
            O::IterationLimit => RegenStatus::IterationLimit,
            O::Infeasible => RegenStatus::Infeasible,
            O::Diverged => RegenStatus::Diverged,
            O::TimeBudget => RegenStatus::TimeBudget,
            O::Refused => RegenStatus::Refused,
            O::Skipped => RegenStatus::Skipped,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RegenRecord {
    pub request: u64,
    /// t_r: the time planned from.
    pub t_s: f64,
    /// Simulated time at which the result reached the launcher (in process: t_r; lockstep:
    /// before t_r + d; realtime: t_r plus the solve's latency × speed).
    pub received_at_s: f64,
    /// When its reference came into force (NaN without one): t_r + d, or later in a
    /// deadline-faithful session whose work would have taken longer
    /// (`ascent_planner::horizon::in_force_from`).
    pub in_force_from_s: f64,
    pub status: RegenStatus,
    pub solve_ms: f64,
    pub iterations: usize,
    pub qp_solves: usize,
    pub final_time_s: f64,
    pub final_mass_kg: f64,
    pub message: String,
    /// The solves it ran, in order.
    pub attempts: Vec<Attempt>,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct TerminalError {
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub path_angle_deg: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct LoopResult {
    pub rows: Vec<StepRow>,
    pub regenerations: Vec<RegenRecord>,
    /// Why the flight ended.
    pub ended: String,
    /// Reached the t_f of the reference in force.
    pub completed: bool,
    pub final_time_s: f64,
    pub terminal_error: TerminalError,
    pub final_mass_kg: f64,
    pub max_dynamic_pressure_pa: f64,
    /// Share of steps at which α moved by its full rate limit.
    pub alpha_rate_limited_share: f64,
    /// Share of steps with the throttle at a bound (values or rates) in the inversion.
    pub throttle_saturated_share: f64,
}

/// A plan as the tracker holds it: through the same `Reference` message the planner node
/// publishes and the tracker node reads, so in-process and bus sessions share one conversion.
pub fn reference_of(plan: &Plan, id: u64, valid_from_s: f64) -> ReferenceTrajectory {
    let msg = ascent_planner::wire::reference_msg(plan, id, plan.t0_s(), valid_from_s);
    ascent_tracker::node::reference_from_msg(&msg).expect("a converged plan is a valid reference")
}

fn regen_record(
    request: u64,
    t: f64,
    r: &Regeneration,
    plan: Option<&Plan>,
    attempts: Vec<Attempt>,
) -> RegenRecord {
    use ascent_planner::horizon::PlanError;
    let (status, stats, why) = match r {
        Regeneration::Updated(s) => (RegenStatus::of_solve(s.status), Some(s.clone()), None),
        Regeneration::Kept(PlanError::NotConverged { stats, status, .. }) => (
            RegenStatus::of_solve(*status),
            Some((**stats).clone()),
            None,
        ),
        Regeneration::Kept(PlanError::Problem(why)) => (
            RegenStatus::Refused,
            Some(ascent_planner::sqp::SolveStats::not_run(
                ascent_planner::sqp::SolveStatus::Diverged,
                format!("refused: {why}"),
            )),
            None,
        ),
        Regeneration::Kept(e) => (RegenStatus::Error, None, Some(e.to_string())),
        Regeneration::Skipped(why) => (RegenStatus::Skipped, None, Some(why.to_string())),
    };
    RegenRecord {
        request,
        t_s: t,
        received_at_s: t,
        in_force_from_s: f64::NAN,
        status,
        solve_ms: stats.as_ref().map_or(0.0, |s| s.times.total_s * 1e3),
        iterations: stats.as_ref().map_or(0, |s| s.iterations),
        qp_solves: stats.as_ref().map_or(0, |s| s.qp_solves),
        final_time_s: plan.map_or(f64::NAN, |p| p.tf_s()),
        final_mass_kg: plan.map_or(f64::NAN, |p| p.trajectory.final_mass_kg()),
        message: stats.map(|s| s.message).or(why).unwrap_or_default(),
        attempts,
    }
}

pub fn terminal_error(veh: &Vehicle, h: f64, v: f64, theta: f64) -> TerminalError {
    let m = &veh.mission;
    TerminalError {
        altitude_m: h - m.hf_m,
        velocity_mps: v - m.mach_f * veh.atmosphere.speed_of_sound(h),
        path_angle_deg: (theta - m.theta_f_rad).to_degrees(),
    }
}

fn measurement(p: &mut Plant) -> Measurement {
    let s = p.sensors();
    Measurement {
        altitude_m: s.altitude_m,
        velocity_mps: s.velocity_mps,
        mass_kg: s.mass_kg,
        range_m: s.range_m,
        overload_x: s.overload_x,
        overload_y: s.overload_y,
    }
}

/// Fly one session in process. `on_step` sees every row as it is made (progress, records).
pub fn run(
    vehicle: Arc<Vehicle>,
    cfg: &LoopConfig,
    on_step: impl FnMut(&StepRow),
) -> anyhow::Result<LoopResult> {
    run_observed(vehicle, cfg, on_step, |_, _, _, _| {})
}

/// [`run`], calling `on_request(planner, request, state, factors)` before each
/// regeneration (`ascent bench plan` records them to solve again).
pub fn run_observed(
    vehicle: Arc<Vehicle>,
    cfg: &LoopConfig,
    mut on_step: impl FnMut(&StepRow),
    mut on_request: impl FnMut(&RecedingPlanner, u64, InitialState, ScaleFactors),
) -> anyhow::Result<LoopResult> {
    let veh = &*vehicle;
    let dt = cfg.plant.step_s;
    let mut plant = Plant::new(vehicle.clone(), cfg.plant.clone())?;
    let mut estimator = Estimator::new(cfg.estimator)?;
    let mut tracker = Tracker::new(TrackerSettings {
        step_s: dt,
        ..cfg.tracker
    })?;
    let mut planner = RecedingPlanner::new(vehicle.clone(), cfg.planner);
    let mut regenerations = vec![off_board(&mut planner, &mut tracker, cfg)?];
    let mut next_regen = cfg.regeneration.map(|r| r.next_after(None));
    let mut request = 0u64;
    let mut rows: Vec<StepRow> = Vec::new();
    let mut u_prev: Option<Control<f64>> = None;
    let mut last_truth: Option<TruthFrame> = None;
    let (mut max_q, mut rate_limited, mut throttle_sat) = (0.0f64, 0usize, 0usize);
    let alpha_rate = veh
        .limits
        .alpha_rate_max_rad_s
        .min(-veh.limits.alpha_rate_min_rad_s);
    let ended;
    let mut completed = false;
    let mut end_state = None;
    loop {
        let t = plant.time_s();
        let truth = plant.truth();
        // End at the t_f of the reference in force.
        let tf = planner.current().map(|p| p.tf_s()).unwrap_or(f64::INFINITY);
        if t >= tf - 1e-9 {
            let prev = last_truth.as_ref().unwrap_or(&truth);
            let w = if truth.t_s > prev.t_s {
                ((tf - prev.t_s) / (truth.t_s - prev.t_s)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let lerp = |a: f64, b: f64| a + w * (b - a);
            end_state = Some((
                tf,
                lerp(prev.state.h, truth.state.h),
                lerp(prev.state.v, truth.state.v),
                lerp(prev.state.theta, truth.state.theta),
                lerp(prev.state.m, truth.state.m),
            ));
            completed = true;
            ended = format!("reached the reference's final time {tf:.2} s");
            break;
        }
        if plant.finished() {
            ended = format!(
                "duration {} s flown before the reference's t_f",
                cfg.plant.duration_s
            );
            break;
        }
        max_q = max_q.max(truth.dynamic_pressure_pa);
        let y = measurement(&mut plant);
        let Some(est) = estimator.update(veh, Some(&y), u_prev.as_ref()) else {
            anyhow::bail!("estimator: no valid first frame at t = {t} s: {y:?}");
        };
        observe(&mut planner, t, &est);
        // Regeneration from the estimate at t_r.
        if let (Some(r), Some(tn)) = (cfg.regeneration, next_regen) {
            if Regen::is_due(t, tn) {
                request += 1;
                next_regen = Some(r.next_after(Some(t)));
                let state = initial_state(
                    t,
                    &est,
                    u_prev.unwrap_or(tracker.settings().initial_command),
                );
                tracing::debug!("regen {request}: {state:?} factors {:?}", est.factors);
                let factors = planner.planning_factors(est.factors, est.factors_converged);
                let state = planner.request_state(state);
                on_request(&planner, request, state, factors);
                let out = planner.regenerate(state, factors);
                let plan = matches!(out, Regeneration::Updated(_))
                    .then(|| planner.current())
                    .flatten();
                if let (Some(p), true) = (plan, tracing::enabled!(tracing::Level::DEBUG)) {
                    trace_interval_errors(request, p);
                }
                let mut record = regen_record(request, t, &out, plan, planner.attempts());
                match &out {
                    Regeneration::Updated(stats) => {
                        let from = ascent_planner::horizon::in_force_from(
                            &planner.settings,
                            t,
                            r.delay_s,
                            stats,
                        );
                        record.in_force_from_s = from;
                        tracker.offer(reference_of(plan.expect("updated"), request, from));
                    }
                    Regeneration::Skipped(_) => next_regen = None,
                    Regeneration::Kept(_) => {}
                }
                regenerations.push(record);
                if let Some(next) = next_regen {
                    // The idle time up to the next one: in process it runs at once, its work
                    // budget standing for the wall time it would take.
                    planner.advance_carried(next);
                }
            }
        }
        let out = tracker.step(veh, t, &est.estimate, est.mass_kg, &est.factors);
        if let TrackerState::Saturated { throttle: true, .. } = out.state {
            throttle_sat += 1;
        }
        let prev_alpha = u_prev.map(|u| u.alpha).unwrap_or(out.command.alpha);
        let limited = (out.command.alpha - prev_alpha).abs() >= alpha_rate * dt * (1.0 - 1e-9);
        rate_limited += limited as usize;
        let row = row(&truth, &est, &out, limited);
        on_step(&row);
        rows.push(row);
        plant.apply(out.command.throttle, out.command.alpha);
        u_prev = Some(plant.command());
        last_truth = Some(truth);
        if let Err(e) = plant.advance() {
            ended = e.to_string();
            break;
        }
    }
    let (final_time_s, h, v, theta, m) = end_state.unwrap_or_else(|| {
        let x = plant.state();
        (plant.time_s(), x.h, x.v, x.theta, x.m)
    });
    let n = rows.len().max(1) as f64;
    Ok(LoopResult {
        rows,
        regenerations,
        ended,
        completed,
        final_time_s,
        terminal_error: terminal_error(veh, h, v, theta),
        final_mass_kg: m,
        max_dynamic_pressure_pa: max_q,
        alpha_rate_limited_share: rate_limited as f64 / n,
        throttle_saturated_share: throttle_sat as f64 / n,
    })
}

/// The off-board solve (request 0), offered to the tracker from t = 0, and its record.
fn off_board(
    planner: &mut RecedingPlanner,
    tracker: &mut Tracker,
    cfg: &LoopConfig,
) -> anyhow::Result<RegenRecord> {
    let plan = planner
        .cold_start(cfg.estimator.rls.initial)
        .map_err(|e| anyhow::anyhow!("the off-board solve failed: {e}"))?;
    let rec = regen_record(
        0,
        0.0,
        &Regeneration::Updated(plan.stats.clone()),
        Some(plan),
        Vec::new(),
    );
    tracker.offer(reference_of(plan, 0, 0.0));
    Ok(rec)
}

/// Every estimate counts in the planner's deviation window, as the planner node's do.
fn observe(planner: &mut RecedingPlanner, t: f64, est: &EstimatorOutput) {
    if matches!(
        est.health,
        EstimatorHealth::Ok | EstimatorHealth::Coasting { .. }
    ) {
        let z = &est.estimate;
        planner.observe(t, z.h_m, z.v_mps, z.theta_rad);
    }
}

/// A debug trace of a new plan's re-integration error, interval by interval.
fn trace_interval_errors(request: u64, p: &Plan) {
    let e = interval_errors(&p.transcription, &p.trajectory, 40);
    let worst = e.iter().cloned().fold(0.0, f64::max);
    let k = e.iter().position(|&x| x == worst).unwrap_or(0);
    let (mesh, ts) = (&p.transcription.mesh, &p.trajectory.t_s);
    let (a, n) = (mesh.offset(k), mesh.degrees()[k]);
    tracing::debug!(
        "plan {request}: worst interval error {worst:.1e} in #{k} [{:.1}, {:.1}] s, N = {n}; θ − θ_max up to {:+.3}°; {}",
        ts[a], ts[a + n],
        p.transcription.path_angle_excess(&p.w).to_degrees(),
        p.stats.message
    );
}

/// The planner's initial state from the estimate at t, with the command in force.
pub fn initial_state(t: f64, est: &EstimatorOutput, u: Control<f64>) -> InitialState {
    InitialState {
        t0_s: t,
        h_m: est.estimate.h_m,
        s_m: est.range_m,
        v_mps: est.estimate.v_mps,
        theta_rad: est.estimate.theta_rad,
        m_kg: est.mass_kg,
        throttle: Some(u.throttle),
        alpha_rad: Some(u.alpha),
    }
}

fn row(
    truth: &TruthFrame,
    est: &EstimatorOutput,
    out: &ascent_tracker::TrackerOutput,
    limited: bool,
) -> StepRow {
    let x = truth.state;
    let (ref_id, rh, rv, rt) = match out.reference {
        Some((id, s)) => (id as i64, s.h_m, s.v_mps, s.theta_rad.to_degrees()),
        None => (-1, f64::NAN, f64::NAN, f64::NAN),
    };
    let f: ScaleFactors = est.factors;
    StepRow {
        t_s: truth.t_s,
        h_m: x.h,
        s_m: x.s,
        v_mps: x.v,
        theta_deg: x.theta.to_degrees(),
        m_kg: x.m,
        mach: truth.mach,
        q_pa: truth.dynamic_pressure_pa,
        throttle: out.command.throttle,
        alpha_deg: out.command.alpha.to_degrees(),
        est_h_m: est.estimate.h_m,
        est_v_mps: est.estimate.v_mps,
        est_theta_deg: est.estimate.theta_rad.to_degrees(),
        est_dist_v_mps2: est.estimate.dist_v_mps2,
        est_dist_theta_mps2: est.estimate.dist_theta_mps2,
        k_thrust: f.thrust,
        k_drag: f.drag,
        k_lift: f.lift,
        ref_id,
        ref_h_m: rh,
        ref_v_mps: rv,
        ref_theta_deg: rt,
        tracker: out.state.name().to_string(),
        alpha_rate_limited: limited,
    }
}

#[cfg(test)]
mod tests {
    use super::RegenStatus;

    #[test]
    fn a_regeneration_status_prints_as_the_run_folder_names_it() {
        use RegenStatus::*;
        for s in [
            Converged,
            Acceptable,
            IterationLimit,
            Infeasible,
            Diverged,
            TimeBudget,
            Refused,
            Skipped,
            Error,
        ] {
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{s}\""));
        }
        assert!(Acceptable.published() && !TimeBudget.published());
    }
}
