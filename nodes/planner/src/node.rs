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
use anyhow::bail;
use ascent_model::{ScaleFactors, Vehicle};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::node::{self, Joined, LivelinessToken};
use ascent_msgs::{
    Bus, Command, Estimate, EstimatorStatus, ModelFactors, NodeStatus, PlannerStatus, Reference,
    SessionControl, TypedPublisher, TypedSubscriber,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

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

/// The node (`msgs/PROTOCOL.md`): load the settings and the vehicle, connect and declare,
/// join the session (wait for `Start`, or rejoin warm), publish the off-board reference
/// (request 0), answer each due estimate with a regeneration until the launcher's `Stop`,
/// then publish the final `NodeStatus`.
pub fn run(args: &PlannerArgs) -> anyhow::Result<()> {
    let (settings, vehicle) = load(args)?;
    let name = NodeName::new(SENDER)?;
    let bus = node::connect(&args.session, &args.connect)?;
    let mut node = PlannerNode::declare(&bus, &name, args, settings, vehicle)?;
    let Some(_alive) = node.join(&bus, &name)? else {
        return Ok(());
    };
    if !args.rejoin {
        node.publish_offboard()?;
    }
    node.set_schedule()?;
    loop {
        let est = match node.next_estimate()? {
            Next::Stopped => break,
            Next::Nothing => continue,
            Next::Estimate(est) => est,
        };
        let Some(request) = node.due_request(&est) else {
            continue;
        };
        let Some((factors, command)) = node.inputs_of(&est)? else {
            break;
        };
        node.regenerate(request, &est, factors, command)?;
    }
    node.finish()
}

/// The settings (`--config`, or the defaults), the checks of the options, and the vehicle.
fn load(args: &PlannerArgs) -> anyhow::Result<(PlannerSettings, Arc<Vehicle>)> {
    let settings: PlannerSettings = match &args.config {
        Some(p) => node::load_toml(p)?,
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
    Ok((settings, vehicle))
}

/// What the loop's wait for an estimate brought.
enum Next {
    /// The launcher's `Stop`.
    Stopped,
    /// No new estimate (none yet, or a step already seen, answered again in lockstep).
    Nothing,
    Estimate(Estimate),
}

/// The factors of a step (and whether the estimator has identified them).
type Factors = (ScaleFactors, bool);

/// The planner on the bus: the receding-horizon planner, its publishers and subscribers, the
/// schedule, and the samples kept for the next regeneration.
struct PlannerNode<'a> {
    args: &'a PlannerArgs,
    planner: RecedingPlanner,
    references: TypedPublisher<Reference>,
    statuses: TypedPublisher<PlannerStatus>,
    health: TypedPublisher<NodeStatus>,
    estimates: TypedSubscriber<Estimate>,
    factors_sub: TypedSubscriber<ModelFactors>,
    commands: TypedSubscriber<Command>,
    control: TypedSubscriber<SessionControl>,
    schedule: Option<Schedule>,
    /// The due time of the next regeneration; `None` once the schedule is over (or, joining
    /// mid-flight, until the first estimate sets it).
    next_due: Option<f64>,
    /// Whether the first estimate has been seen (joining mid-flight).
    joined: bool,
    /// The step of the last estimate taken, and the answers sent again.
    last_step: Option<u64>,
    resent: u64,
    /// Factors by time and commands by step, so a regeneration uses exactly those of its
    /// step whatever order the samples arrive in (lockstep determinism); with the factors,
    /// whether the estimator has identified them.
    factors_at: BTreeMap<u64, Factors>,
    commands_at: BTreeMap<u64, Command>,
}

impl<'a> PlannerNode<'a> {
    /// Start, step 1: the publishers and the subscribers, and the planner.
    fn declare(
        bus: &Bus,
        name: &NodeName,
        args: &'a PlannerArgs,
        settings: PlannerSettings,
        vehicle: Arc<Vehicle>,
    ) -> anyhow::Result<Self> {
        let references = bus.publisher(Topic::PlannerReference)?;
        let statuses = bus.publisher(Topic::PlannerStatus)?;
        let health = bus.publisher(Topic::NodeStatus(name.clone()))?;
        let estimates = bus.subscriber::<Estimate>(Topic::EstimatorEstimate)?;
        let factors_sub = bus.subscriber::<ModelFactors>(Topic::EstimatorFactors)?;
        let commands = bus.subscriber::<Command>(Topic::TrackerCommand)?;
        let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
        Ok(PlannerNode {
            args,
            planner: RecedingPlanner::new(vehicle, settings),
            references,
            statuses,
            health,
            estimates,
            factors_sub,
            commands,
            control,
            schedule: None,
            next_due: None,
            joined: !args.rejoin,
            last_step: None,
            resent: 0,
            factors_at: BTreeMap::new(),
            commands_at: BTreeMap::new(),
        })
    }

    /// Start, steps 2 and 3: the liveliness token, then `Start` (`None`: stopped before it).
    /// Rejoining, the off-board plan is re-solved first as the warm start, and only then is
    /// the token declared (the estimates queued during the solve are dropped).
    fn join(&mut self, bus: &Bus, name: &NodeName) -> anyhow::Result<Option<LivelinessToken>> {
        if !self.args.rejoin {
            let timeout = Duration::from_secs_f64(self.args.start_timeout_s);
            return Ok(match node::join(bus, name, &self.control, timeout)? {
                Joined::Started(alive) => Some(alive),
                Joined::Stopped(_) => None,
            });
        }
        tracing::warn!(
            "rejoining a session in flight: re-solving the off-board plan as the warm start"
        );
        let plan = self
            .planner
            .cold_start(ScaleFactors::NOMINAL)
            .map_err(|e| {
                anyhow::anyhow!("planner: rejoining: the off-board re-solve failed: {e}")
            })?;
        tracing::info!(
            tf = plan.tf_s(),
            "warm start ready; planning from the next regeneration due"
        );
        // Estimates queued during the solve are old; the first one after the token counts.
        Ok(Some(node::rejoin(bus, name, &self.estimates)?))
    }

    /// Request 0: the off-board reference from the launch state, or `Failed` and an error.
    fn publish_offboard(&mut self) -> anyhow::Result<()> {
        match self.planner.cold_start(ScaleFactors::NOMINAL) {
            Ok(plan) => {
                self.references.put(reference_msg(plan, 0, 0.0, 0.0))?;
                self.statuses.put(status_msg(
                    0,
                    0.0,
                    &plan.stats,
                    (plan.trajectory.final_mass_kg(), plan.tf_s()),
                    &[],
                ))?;
                Ok(())
            }
            Err(e) => {
                self.health
                    .put(NodeStatus::failed(SENDER, 0.0, e.to_string()))?;
                bail!("planner: the off-board solve failed: {e}");
            }
        }
    }

    /// The regeneration schedule (none when `--period-s` is 0) and its first due time;
    /// joining mid-flight, the first estimate seen sets that.
    fn set_schedule(&mut self) -> anyhow::Result<()> {
        let args = self.args;
        self.schedule = (args.period_s > 0.0).then_some(Schedule {
            period_s: args.period_s,
            delay_s: args.delay_s,
            first_s: args.first_s,
        });
        if let Some(s) = &self.schedule {
            s.validate()
                .map_err(|e| anyhow::anyhow!("planner schedule: {e}"))?;
        }
        self.next_due = self
            .schedule
            .filter(|_| !args.rejoin)
            .map(|s| s.next_after(None));
        Ok(())
    }

    /// Take in the factors and commands that arrived.
    fn drain(&mut self) -> anyhow::Result<()> {
        while let Some(f) = self.factors_sub.try_recv()? {
            self.factors_at.insert(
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
        while let Some(c) = self.commands.try_recv()? {
            self.commands_at.insert(c.step, c);
        }
        Ok(())
    }

    /// The next estimate of a step not seen yet (realtime: the newest).
    fn next_estimate(&mut self) -> anyhow::Result<Next> {
        if node::stop_received(&self.control)?.is_some() {
            return Ok(Next::Stopped);
        }
        self.drain()?;
        let Some(mut est) = self.estimates.recv_timeout(Duration::from_millis(50))? else {
            return Ok(Next::Nothing);
        };
        if self.args.realtime {
            // Samples queued while the last solve ran are old: take the newest (the others
            // still count in the deviation window).
            while let Some(e) = self.estimates.try_recv()? {
                self.observe(&est);
                est = e;
            }
        }
        // Lockstep retransmission (`ascent_msgs::bus::RESEND_AFTER`): an estimate of a step
        // already seen means the loop is waiting; the status (and reference) it may be
        // waiting for could have been lost, so send the last ones again, byte for byte.
        if !self.args.realtime && self.last_step.is_some_and(|s| est.step <= s) {
            self.references.put_again()?;
            if self.statuses.put_again()? {
                self.resent += 1;
            }
            return Ok(Next::Nothing);
        }
        self.last_step = Some(est.step);
        self.observe(&est);
        Ok(Next::Estimate(est))
    }

    /// The estimate's deviation from the plan in force, for the state the next
    /// regeneration plans from (`RecedingPlanner::observe`).
    fn observe(&mut self, est: &Estimate) {
        if matches!(est.status, EstimatorStatus::Ok | EstimatorStatus::Coasting) {
            self.planner.observe(
                est.header.sim_time_s,
                est.altitude_m,
                est.velocity_mps,
                est.path_angle_rad,
            );
        }
    }

    /// The request a regeneration due at this estimate answers (`None`: none is due; the
    /// samples of older steps are let go).
    fn due_request(&mut self, est: &Estimate) -> Option<u64> {
        let t = est.header.sim_time_s;
        if !self.joined {
            self.joined = true;
            if let Some(s) = &self.schedule {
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
                self.next_due = Some(due);
            }
        }
        let (Some(sched), Some(due)) = (self.schedule, self.next_due) else {
            self.factors_at.clear();
            self.commands_at.clear();
            return None;
        };
        if !Schedule::is_due(t, due) {
            // Keep those of this step and later, and the newest of each (realtime holds it).
            let (nf, nc) = (
                self.factors_at.keys().next_back().copied(),
                self.commands_at.keys().next_back().copied(),
            );
            self.factors_at
                .retain(|&bits, _| f64::from_bits(bits) >= t || Some(bits) == nf);
            self.commands_at
                .retain(|&k, _| k + 1 >= est.step || Some(k) == nc);
            return None;
        }
        self.next_due = Some(sched.next_after(Some(t)));
        Some(sched.request_of(due))
    }

    /// The factors of this frame and the command in force over the last step (realtime: the
    /// newest); `None`: the launcher's `Stop` came first.
    fn inputs_of(&mut self, est: &Estimate) -> anyhow::Result<Option<(Factors, Option<Command>)>> {
        let t = est.header.sim_time_s;
        let deadline = Instant::now() + Duration::from_secs_f64(self.args.step_timeout_s);
        loop {
            self.drain()?;
            let mut f = self.factors_at.get(&t.to_bits()).copied();
            let mut c = match est.step {
                0 => Some(None),
                k => self.commands_at.get(&(k - 1)).map(|c| Some(c.clone())),
            };
            if self.args.realtime {
                f = f
                    .or(self.factors_at.values().next_back().copied())
                    .or(Some((ScaleFactors::NOMINAL, false)));
                c = c.or(Some(self.commands_at.values().next_back().cloned()));
            }
            if let (Some(f), Some(c)) = (f, c) {
                return Ok(Some((f, c)));
            }
            if node::stop_received(&self.control)?.is_some() {
                return Ok(None);
            }
            if Instant::now() >= deadline {
                bail!(
                    "planner: no ModelFactors for t = {t} s or Command for step {} within {} s",
                    est.step.saturating_sub(1),
                    self.args.step_timeout_s
                );
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Regeneration `request` from this estimate, its factors and the command in force, and
    /// its answer: the `Reference` (when one was planned), then the `PlannerStatus`.
    fn regenerate(
        &mut self,
        request: u64,
        est: &Estimate,
        factors: Factors,
        command: Option<Command>,
    ) -> anyhow::Result<()> {
        let t = est.header.sim_time_s;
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
        let factors = self.planner.planning_factors(factors.0, factors.1);
        let state = self.planner.request_state(state);
        let regeneration = self.planner.regenerate(state, factors);
        self.publish(request, t, regeneration)
    }

    /// The answer to a regeneration planned at `t`.
    fn publish(&mut self, request: u64, t: f64, regeneration: Regeneration) -> anyhow::Result<()> {
        let planner = &self.planner;
        match regeneration {
            Regeneration::Updated(stats) => {
                let plan = planner.current().expect("updated");
                // From t_r + d at the earliest (realtime: when it arrives); under a work
                // budget (lockstep), when realtime would have it.
                let from =
                    crate::horizon::in_force_from(&planner.settings, t, self.args.delay_s, &stats);
                self.references.put(reference_msg(plan, request, t, from))?;
                self.statuses.put(status_msg(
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
                self.statuses.put(st)?;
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
                self.statuses.put(status_msg(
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
                self.statuses.put(st)?;
                self.next_due = None;
            }
        }
        Ok(())
    }

    /// Stop: the final `NodeStatus`.
    fn finish(mut self) -> anyhow::Result<()> {
        let resent = self.resent;
        if resent > 0 {
            tracing::info!(resent, "statuses sent again (lockstep retransmission)");
        }
        let dropped = self.estimates.dropped()
            + self.factors_sub.dropped()
            + self.commands.dropped()
            + self.control.dropped();
        self.health
            .put(NodeStatus::finished(SENDER, 0.0, dropped, String::new()))?;
        Ok(())
    }
}
