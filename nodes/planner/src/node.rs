//! The planner as a bus node: on `Start` it solves the off-board reference from the launch
//! state and publishes it (request 0); then, every `period_s` of simulated time, it
//! regenerates from the newest `Estimate`, the newest `ModelFactors` and the command in
//! force (`tracker/command`), and publishes the new `Reference` (valid from t_r + delay) and
//! a `PlannerStatus` — or only the status when the solve fails, so the previous reference
//! stands. Corrupt samples are counted and dropped by the subscribers.
//!
//! Regenerations are numbered by their due time ([`Schedule::request_of`]), so a restarted
//! planner numbers them as the tracker's gate does.
//!
//! Rejoining (`--rejoin`, a restart by the launcher mid-flight): a restarted planner has no
//! previous solution. It re-solves the off-board reference (the deterministic request 0, not
//! published again) as its warm start, and only then declares its liveliness token — so the
//! tracker's gate awaits only regenerations it will answer — and plans the next regeneration
//! due (from the current estimate, warm from that plan; the recovery continuation covers
//! factors far from nominal). Until then the tracker flies the last reference it has.

use crate::horizon::{PlannerSettings, RecedingPlanner, Regeneration};
use crate::problem::InitialState;
use crate::schedule::Schedule;
use crate::wire::{reference_msg, status_msg, SENDER};
use anyhow::{bail, Context};
use ascent_model::{ScaleFactors, Vehicle};
use ascent_msgs::bus::{wait_for_start, Bus, BusConfig, StartOutcome};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::{
    Command, Estimate, Header, ModelFactors, NodeState, NodeStatus, SessionAction, SessionControl,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

#[derive(clap::Args, Debug, Clone)]
pub struct PlannerArgs {
    #[arg(long)]
    pub session: String,
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// Planner settings (TOML, the fields of `PlannerSettings`); defaults if omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Regeneration period T_r [s] of simulated time; 0 disables regeneration.
    #[arg(long, default_value_t = 5.0)]
    pub period_s: f64,
    /// Planning delay d [s]: a reference planned from t_r applies from t_r + d.
    #[arg(long, default_value_t = 1.0)]
    pub delay_s: f64,
    /// An early first regeneration at this time [s] (see `schedule::Schedule`).
    #[arg(long)]
    pub first_s: Option<f64>,
    /// How long to wait for the factors and the command that go with a due estimate [s].
    #[arg(long, default_value_t = 30.0)]
    pub step_timeout_s: f64,
    /// Realtime mode: plan from the newest estimate with the newest factors and command,
    /// without waiting for those of its step.
    #[arg(long)]
    pub realtime: bool,
    #[arg(long, default_value_t = 60.0)]
    pub start_timeout_s: f64,
    /// Join a session already flying (a restart): do not wait for `Start`, re-solve the
    /// off-board plan as the warm start without publishing it, then plan the regenerations
    /// due from the first estimate seen on.
    #[arg(long)]
    pub rejoin: bool,
}

pub fn run(args: &PlannerArgs) -> anyhow::Result<()> {
    let settings: PlannerSettings = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?;
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
        }
        None => PlannerSettings::default(),
    };
    settings
        .validate()
        .map_err(|e| anyhow::anyhow!("planner settings: {e}"))?;
    anyhow::ensure!(
        args.period_s >= 0.0 && args.period_s.is_finite(),
        "--period-s must be >= 0"
    );
    anyhow::ensure!(
        args.delay_s >= 0.0 && args.delay_s.is_finite(),
        "--delay-s must be >= 0"
    );
    let vehicle = Arc::new(match &args.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    });
    let node = NodeName::new(SENDER)?;
    let bus = Bus::connect(BusConfig::client(&args.session, &args.connect)?)?;
    let mut references = bus.publisher(Topic::PlannerReference)?;
    let mut statuses = bus.publisher(Topic::PlannerStatus)?;
    let mut health = bus.publisher(Topic::NodeStatus(node.clone()))?;
    let estimates = bus.subscriber::<Estimate>(Topic::EstimatorEstimate)?;
    let factors_sub = bus.subscriber::<ModelFactors>(Topic::EstimatorFactors)?;
    let commands = bus.subscriber::<Command>(Topic::TrackerCommand)?;
    let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
    let mut planner = RecedingPlanner::new(vehicle, settings);
    let _alive = if args.rejoin {
        tracing::warn!(
            "rejoining a session in flight: re-solving the off-board plan as the warm start"
        );
        let plan = planner.cold_start(ScaleFactors::NOMINAL).map_err(|e| {
            anyhow::anyhow!("planner: rejoining: the off-board re-solve failed: {e}")
        })?;
        tracing::info!(
            tf = plan.tf_s(),
            "warm start ready; planning from the next regeneration due"
        );
        // Estimates queued during the solve are old; the first one after the token counts.
        while estimates.try_recv()?.is_some() {}
        bus.declare_alive(&node)?
    } else {
        let alive = bus.declare_alive(&node)?;
        let timeout = Duration::from_secs_f64(args.start_timeout_s);
        if let StartOutcome::Stopped(_) = wait_for_start(&control, SENDER, timeout)? {
            return Ok(());
        }
        alive
    };
    let first = if args.rejoin {
        None
    } else {
        Some(planner.cold_start(ScaleFactors::NOMINAL))
    };
    match first {
        None => {}
        Some(Ok(plan)) => {
            references.put(reference_msg(plan, 0, 0.0, 0.0))?;
            statuses.put(status_msg(
                0,
                0.0,
                &plan.stats,
                (plan.trajectory.final_mass_kg(), plan.tf_s()),
                &[],
            ))?;
        }
        Some(Err(e)) => {
            health.put(NodeStatus {
                header: Header::new(SENDER, 0.0),
                node: SENDER.into(),
                state: NodeState::Failed,
                dropped_messages: 0,
                last_error: e.to_string(),
            })?;
            bail!("planner: the off-board solve failed: {e}");
        }
    }
    let schedule = (args.period_s > 0.0).then_some(Schedule {
        period_s: args.period_s,
        delay_s: args.delay_s,
        first_s: args.first_s,
    });
    if let Some(s) = &schedule {
        s.validate()
            .map_err(|e| anyhow::anyhow!("planner schedule: {e}"))?;
    }
    // Joining mid-flight: the first due time is set by the first estimate seen.
    let mut next_due = schedule
        .filter(|_| !args.rejoin)
        .map(|s| s.next_after(None));
    let mut joined = !args.rejoin;
    let (mut last_step, mut resent): (Option<u64>, u64) = (None, 0);
    let step_timeout = Duration::from_secs_f64(args.step_timeout_s);
    // Factors by time and commands by step, so a regeneration uses exactly those of its
    // step whatever order the samples arrive in (lockstep determinism); with the factors,
    // whether the estimator has identified them.
    let mut factors_at: BTreeMap<u64, (ScaleFactors, bool)> = BTreeMap::new();
    let mut commands_at: BTreeMap<u64, Command> = BTreeMap::new();
    let drain = |factors_at: &mut BTreeMap<u64, (ScaleFactors, bool)>,
                 commands_at: &mut BTreeMap<u64, Command>|
     -> anyhow::Result<()> {
        while let Some(f) = factors_sub.try_recv()? {
            factors_at.insert(
                f.header.sim_time_s.to_bits(),
                (
                    ScaleFactors {
                        thrust: f.k_thrust,
                        drag: f.k_drag,
                        lift: f.k_lift,
                    },
                    f.converged,
                ),
            );
        }
        while let Some(c) = commands.try_recv()? {
            commands_at.insert(c.step, c);
        }
        Ok(())
    };
    loop {
        if let Some(SessionControl {
            action: SessionAction::Stop { .. },
            ..
        }) = control.try_recv()?
        {
            break;
        }
        drain(&mut factors_at, &mut commands_at)?;
        let Some(mut est) = estimates.recv_timeout(Duration::from_millis(50))? else {
            continue;
        };
        if args.realtime {
            // Samples queued while the last solve ran are old: take the newest.
            while let Some(e) = estimates.try_recv()? {
                est = e;
            }
        }
        // Lockstep retransmission (`ascent_msgs::bus::RESEND_AFTER`): an estimate of a step
        // already seen means the loop is waiting; the status (and reference) it may be
        // waiting for could have been lost, so send the last ones again, byte for byte.
        if !args.realtime && last_step.is_some_and(|s| est.step <= s) {
            references.put_again()?;
            if statuses.put_again()? {
                resent += 1;
            }
            continue;
        }
        last_step = Some(est.step);
        let t = est.header.sim_time_s;
        if !joined {
            joined = true;
            if let Some(s) = &schedule {
                let step_s = if est.step > 0 {
                    t / est.step as f64
                } else {
                    0.0
                };
                let due = s.first_due_on_joining(t, step_s);
                tracing::info!(
                    t,
                    due,
                    request = s.request_of(due),
                    "joined: first estimate; first regeneration"
                );
                next_due = Some(due);
            }
        }
        let (Some(sched), Some(due)) = (schedule, next_due) else {
            factors_at.clear();
            commands_at.clear();
            continue;
        };
        if !Schedule::is_due(t, due) {
            // Keep those of this step and later, and the newest of each (realtime holds it).
            let (nf, nc) = (
                factors_at.keys().next_back().copied(),
                commands_at.keys().next_back().copied(),
            );
            factors_at.retain(|&bits, _| f64::from_bits(bits) >= t || Some(bits) == nf);
            commands_at.retain(|&k, _| k + 1 >= est.step || Some(k) == nc);
            continue;
        }
        next_due = Some(sched.next_after(Some(t)));
        // The factors of this frame and the command in force over the last step.
        let deadline = std::time::Instant::now() + step_timeout;
        let Some((factors, command)) = (loop {
            drain(&mut factors_at, &mut commands_at)?;
            let mut f = factors_at.get(&t.to_bits()).copied();
            let mut c = match est.step {
                0 => Some(None),
                k => commands_at.get(&(k - 1)).map(|c| Some(c.clone())),
            };
            if args.realtime {
                f = f
                    .or(factors_at.values().next_back().copied())
                    .or(Some((ScaleFactors::NOMINAL, false)));
                c = c.or(Some(commands_at.values().next_back().cloned()));
            }
            if let (Some(f), Some(c)) = (f, c) {
                break Some((f, c));
            }
            if let Some(SessionControl {
                action: SessionAction::Stop { .. },
                ..
            }) = control.try_recv()?
            {
                break None;
            }
            if std::time::Instant::now() >= deadline {
                bail!(
                    "planner: no ModelFactors for t = {t} s or Command for step {} within {} s",
                    est.step.saturating_sub(1),
                    args.step_timeout_s
                );
            }
            std::thread::sleep(Duration::from_micros(200));
        }) else {
            break;
        };
        let request = sched.request_of(due);
        let state = InitialState {
            t0_s: t,
            h_m: est.altitude_m,
            s_m: est.range_m,
            v_mps: est.velocity_mps,
            theta_rad: est.path_angle_rad,
            m_kg: est.mass_kg,
            throttle: command.as_ref().map(|c| c.throttle),
            alpha_rad: command.as_ref().map(|c| c.alpha_rad),
        };
        let factors = planner.planning_factors(factors.0, factors.1);
        match planner.regenerate(state, factors) {
            Regeneration::Updated(stats) => {
                let plan = planner.current().expect("updated");
                // From t_r + d at the earliest (realtime: when it arrives); under a work
                // budget (lockstep), when realtime would have it.
                let from =
                    crate::horizon::in_force_from(&planner.settings, t, args.delay_s, &stats);
                references.put(reference_msg(plan, request, t, from))?;
                statuses.put(status_msg(
                    request,
                    t,
                    &stats,
                    (plan.trajectory.final_mass_kg(), plan.tf_s()),
                    &planner.attempts(),
                ))?;
            }
            Regeneration::Kept(crate::horizon::PlanError::Problem(why)) => {
                tracing::warn!(t, %why, "regeneration refused; the previous reference stands");
                let refused = crate::sqp::SolveStats::not_run(
                    crate::sqp::SolveStatus::Diverged,
                    format!("refused: {why}"),
                );
                let mut st = status_msg(request, t, &refused, (f64::NAN, f64::NAN), &[]);
                st.outcome = ascent_msgs::PlanOutcome::Refused;
                statuses.put(st)?;
            }
            Regeneration::Kept(err) => {
                tracing::warn!(t, %err, "regeneration failed; the previous reference stands");
                let stats = match &err {
                    crate::horizon::PlanError::NotConverged { stats, .. } => (**stats).clone(),
                    _ => crate::sqp::SolveStats::not_run(
                        crate::sqp::SolveStatus::Diverged,
                        err.to_string(),
                    ),
                };
                statuses.put(status_msg(
                    request,
                    t,
                    &stats,
                    (f64::NAN, f64::NAN),
                    &planner.attempts(),
                ))?;
            }
            Regeneration::Skipped(reason) => {
                let skipped = crate::sqp::SolveStats::not_run(
                    crate::sqp::SolveStatus::Converged,
                    reason.to_string(),
                );
                let mut st = status_msg(request, t, &skipped, (f64::NAN, f64::NAN), &[]);
                st.outcome = ascent_msgs::PlanOutcome::Skipped;
                statuses.put(st)?;
                next_due = None;
            }
        }
    }
    if resent > 0 {
        tracing::info!(resent, "statuses sent again (lockstep retransmission)");
    }
    health.put(NodeStatus {
        header: Header::new(SENDER, 0.0),
        node: SENDER.into(),
        state: NodeState::Finished,
        dropped_messages: estimates.dropped()
            + factors_sub.dropped()
            + commands.dropped()
            + control.dropped(),
        last_error: String::new(),
    })?;
    Ok(())
}
