//! The tracker as a bus node. Per estimate k: pair it with the `ModelFactors` of the same
//! time, take in any new `Reference`, pass the lockstep *planning gate*, step [`Tracker`], and
//! publish `Command(k)`.
//!
//! The planning gate (lockstep, docs/design.md): regeneration n is planned from the first step at
//! or after its nominal time t_r ([`Schedule`]) and takes effect at t_r + d. The tracker — and
//! with it the plant, which waits for every command — does not pass t_r + d before the
//! planner's `PlannerStatus` for request n has arrived (and, when it converged, its
//! `Reference`). Request 0, the off-board reference, gates step 0. A `Skipped` status ends
//! the schedule (terminal phase). In realtime mode (`--no-gate`) references apply when they
//! arrive (`--reference-delay-s`: the regenerated ones that much simulated time later, a
//! fault injection).
//!
//! Faults of the other nodes (their liveliness tokens tell the tracker):
//!
//! - **Planner gone** (killed, crashed): the gate releases every request it was waiting for
//!   and does not await the ones due while the planner is down; the tracker flies on with
//!   the reference it has; for the first 10 s of flight without a planner the lockstep loop
//!   is paced at real time, so that a restart costs the flight about the time it would in
//!   reality. A planner that joins again (a restart) is awaited from the
//!   regenerations due at least one step after its token appeared (it plans those). A gate
//!   that waits longer than `--step-timeout-s` says which request it waited for and flies on.
//! - **Estimator gone** (lockstep): the loop is driven by the plant's `Sensors(k)`; without
//!   `Estimate(k)` the tracker holds its last command for step k (status `StaleEstimate`),
//!   after waiting up to `--estimate-grace-s` of wall time for it at each step — so while an
//!   estimator restarts, the loop advances slowly in simulated time (at most
//!   step / grace, 0.5 s of flight per second at the defaults). A new estimator's token, or
//!   any estimate of it, makes the tracker wait for each step's estimate again; it holds at
//!   the steps the new estimator answers `Initialising` (its rejoin window) and tracks again
//!   from its first real estimate. In realtime the tracker publishes nothing without
//!   estimates and the plant holds the last command.

use crate::{ReferenceTrajectory, Tracker, TrackerSettings, TrackerState};
use anyhow::bail;
use ascent_estimator::EsoEstimate;
use ascent_model::schedule::Schedule;
use ascent_model::{ScaleFactors, Vehicle};
use ascent_msgs::bus::{AliveEvent, AliveWatch, Bus, TypedPublisher, TypedSubscriber};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::node::{self, Joined};
use ascent_msgs::{
    Command, Estimate, EstimatorStatus, Header, ModelFactors, NodeStatus, PlanOutcome,
    PlannerStatus, Reference, Sensors, SessionControl, TrackerStatus,
};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub const SENDER: &str = "tracker";

/// Lockstep, planner gone: the loop is paced at real time for at most this much flight [s],
/// so that a planner restart costs the flight about the time it would cost in reality
/// (unpaced, lockstep runs ~15× real time and flew half a minute on an old reference while a
/// restarted planner re-solved its warm start).
const PLANNER_LOSS_PACE_S: f64 = 10.0;

/// How long the tracker waits without any message before it looks for the launcher's `Stop`.
const QUIET: Duration = Duration::from_millis(20);
/// How long a vanished node is taken for the end of the session first: at the normal end
/// the estimator and the planner exit on the launcher's `Stop`, and their tokens can vanish
/// before the tracker reads it.
const STOP_GRACE: Duration = Duration::from_millis(250);

#[derive(clap::Args, Debug, Clone)]
pub struct TrackerArgs {
    #[arg(long)]
    pub session: String,
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// Tracker settings (TOML, the fields of [`TrackerConfig`]); defaults if omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Regeneration period T_r [s] (the gate's schedule); 0 = the off-board reference only.
    #[arg(long, default_value_t = 0.0)]
    pub period_s: f64,
    #[arg(long, default_value_t = 1.0)]
    pub delay_s: f64,
    #[arg(long)]
    pub first_s: Option<f64>,
    /// Realtime mode: no planning gate.
    #[arg(long)]
    pub no_gate: bool,
    #[arg(long, default_value_t = 60.0)]
    pub start_timeout_s: f64,
    /// How long to wait for an estimate, its factors, or a gated reference [s].
    #[arg(long, default_value_t = 60.0)]
    pub step_timeout_s: f64,
    /// Lockstep, estimator gone: how long to wait for each step's estimate before holding the
    /// last command [s of wall time].
    #[arg(long, default_value_t = 0.02)]
    pub estimate_grace_s: f64,
    /// Fault injection (realtime): apply each regenerated reference this long after it
    /// arrived [s of simulated time] (the off-board one is on board before take-off).
    #[arg(long, default_value_t = 0.0)]
    pub reference_delay_s: f64,
}

/// The launch file's `[tracker]` section: the gains of (22) and the filter.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    pub kappa_v1: f64,
    pub kappa_v2: f64,
    pub kappa_theta1: f64,
    pub kappa_theta2: f64,
    pub accel_filter_s: f64,
    pub step_s: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        let s = TrackerSettings::default();
        TrackerConfig {
            kappa_v1: s.law.kappa_v1,
            kappa_v2: s.law.kappa_v2,
            kappa_theta1: s.law.kappa_theta1,
            kappa_theta2: s.law.kappa_theta2,
            accel_filter_s: s.accel_filter_s,
            step_s: s.step_s,
        }
    }
}

impl TrackerConfig {
    pub fn settings(&self) -> TrackerSettings {
        let mut s = TrackerSettings::default();
        s.law.kappa_v1 = self.kappa_v1;
        s.law.kappa_v2 = self.kappa_v2;
        s.law.kappa_theta1 = self.kappa_theta1;
        s.law.kappa_theta2 = self.kappa_theta2;
        s.accel_filter_s = self.accel_filter_s;
        s.step_s = self.step_s;
        s
    }
}

/// A `Reference` message as the tracker holds it.
pub fn reference_from_msg(r: &Reference) -> Result<ReferenceTrajectory, crate::ReferenceError> {
    Ok(ReferenceTrajectory::new(
        r.id,
        r.mesh_fractions.clone(),
        r.mesh_degrees.iter().map(|&n| n as usize).collect(),
        r.t_s.clone(),
        [
            r.altitude_m.clone(),
            r.velocity_mps.clone(),
            r.path_angle_rad.clone(),
            r.mass_kg.clone(),
            r.throttle.clone(),
            r.alpha_rad.clone(),
        ],
        r.valid_from_s,
        r.valid_until_s,
    )?
    .with_factors(ScaleFactors {
        thrust: r.k_thrust,
        drag: r.k_drag,
        lift: r.k_lift,
    }))
}

pub fn eso_estimate(e: &Estimate) -> EsoEstimate {
    EsoEstimate {
        h_m: e.altitude_m,
        v_mps: e.velocity_mps,
        theta_rad: e.path_angle_rad,
        dist_v_mps2: e.disturbance_v_mps2,
        dist_theta_mps2: e.disturbance_theta_mps2,
    }
}

pub fn command_msg(k: u64, t: f64, out: &crate::TrackerOutput) -> Command {
    Command {
        header: Header::new(SENDER, t),
        step: k,
        throttle: out.command.throttle,
        alpha_rad: out.command.alpha,
        status: match out.state {
            TrackerState::Tracking => TrackerStatus::Tracking,
            TrackerState::NoReference => TrackerStatus::NoReference,
            TrackerState::StaleReference => TrackerStatus::StaleReference,
            TrackerState::Saturated { .. } => TrackerStatus::Saturated,
            TrackerState::Fault => TrackerStatus::Fault,
        },
    }
}

pub fn load_config(path: &std::path::Path) -> anyhow::Result<TrackerConfig> {
    Ok(node::load_toml(path)?)
}

struct Inbox {
    references: TypedSubscriber<Reference>,
    statuses: TypedSubscriber<PlannerStatus>,
    /// Request id → outcome, and the references received (id → offered).
    outcomes: BTreeMap<u64, PlanOutcome>,
    received: BTreeMap<u64, bool>,
    rejected: u64,
    /// Fault injection: references received and applied `delay_s` later (time to apply).
    delay_s: f64,
    delayed: Vec<(f64, f64, ReferenceTrajectory)>,
}

/// How a wait of the planning gate ended.
enum Gate {
    Resolved(PlanOutcome),
    /// Not resolved, and not waited for any longer (planner gone, timeout).
    Released,
    Stopped,
}

impl Inbox {
    /// Take in what arrived, at simulated time `t`.
    fn drain(&mut self, tracker: &mut Tracker, t: f64) -> anyhow::Result<()> {
        while let Some(r) = self.references.try_recv()? {
            match reference_from_msg(&r) {
                Ok(rt) => {
                    // The off-board reference (id 0) is on board before take-off: not delayed.
                    if self.delay_s > 0.0 && r.id > 0 {
                        self.delayed.push((t + self.delay_s, t, rt));
                    } else {
                        tracker.offer(rt);
                    }
                    self.received.insert(r.id, true);
                }
                Err(e) => {
                    self.rejected += 1;
                    tracing::warn!(id = r.id, %e, "reference refused");
                }
            }
        }
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.delayed)
            .into_iter()
            .partition(|(at, _, _)| *at <= t + 1e-9);
        self.delayed = later;
        for (_, received, rt) in due {
            tracing::info!(
                id = rt.id,
                received_s = received,
                applied_s = t,
                "delayed reference applied"
            );
            tracker.offer(rt);
        }
        while let Some(s) = self.statuses.try_recv()? {
            self.outcomes.insert(s.request_id, s.outcome);
        }
        Ok(())
    }

    /// Wait until request n is resolved (its status, and its reference if it converged), the
    /// planner is gone, or `timeout`.
    fn resolve(
        &mut self,
        tracker: &mut Tracker,
        (n, t): (u64, f64),
        timeout: Duration,
        stop: &mut StopWatch,
        peers: &mut Peers,
    ) -> anyhow::Result<Gate> {
        let deadline = Instant::now() + timeout;
        loop {
            self.drain(tracker, t)?;
            match self.outcomes.get(&n) {
                Some(o) if o.published_reference() && !self.received.contains_key(&n) => {}
                Some(o) => return Ok(Gate::Resolved(*o)),
                None => {}
            }
            if stop.now()? {
                return Ok(Gate::Stopped);
            }
            peers.poll(t)?;
            if peers.planner_since.is_none() {
                // Regenerations are still due: not the end of the session.
                peers.report(Lost::Planner);
                tracing::warn!(
                    request = n,
                    t,
                    "planning gate: the planner is gone; request released, flying on with the reference in force"
                );
                return Ok(Gate::Released);
            }
            if Instant::now() >= deadline {
                tracing::warn!(
                    request = n,
                    t,
                    "planning gate: no PlannerStatus/Reference for request {n} on planner/status within {} s; flying on with the reference in force",
                    timeout.as_secs_f64()
                );
                return Ok(Gate::Released);
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// The estimator and the planner as the tracker sees them, from their liveliness tokens.
struct Peers {
    watch: AliveWatch,
    /// The step count at which the planner's current token was first seen (-1: before the
    /// start); `None` while it is gone.
    planner_since: Option<i64>,
    /// The estimator's token vanished and no estimate has come since.
    estimator_lost_at: Option<f64>,
    /// When (simulated time, wall time) the planner's token vanished, while it is gone.
    planner_lost: Option<(f64, Instant)>,
    /// Tokens seen vanishing and not yet reported (node, simulated and wall time): a loss is
    /// a warning only if the launcher's `Stop` has not come STOP_GRACE later.
    unreported: Vec<(Lost, f64, Instant)>,
    step: i64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lost {
    Planner,
    Estimator,
}

/// The launcher's `Stop` on `session/control`, remembered once read: the loss checks look
/// for it too, and the run's loop must still see it.
struct StopWatch {
    control: TypedSubscriber<SessionControl>,
    seen: bool,
}

impl StopWatch {
    /// Has the Stop come (by now)?
    fn now(&mut self) -> anyhow::Result<bool> {
        if !self.seen {
            self.seen = node::stop_received(&self.control)?.is_some();
        }
        Ok(self.seen)
    }

    /// Does the Stop come within STOP_GRACE (waiting for it)?
    fn within_grace(&mut self) -> anyhow::Result<bool> {
        if !self.seen {
            self.seen = node::wait_for_stop(&self.control, Instant::now() + STOP_GRACE)?;
        }
        Ok(self.seen)
    }
}

impl Peers {
    /// Take in liveliness changes seen by now (the loop is at simulated time `t`).
    fn poll(&mut self, t: f64) -> anyhow::Result<()> {
        while let Some(ev) = self.watch.recv_timeout(Duration::ZERO)? {
            match ev {
                AliveEvent::Alive(n) if n.as_str() == "planner" => {
                    if self.planner_since.is_none() {
                        // Back before its loss was reported: the loss was real all the same.
                        self.report(Lost::Planner);
                        tracing::info!(
                            t,
                            "the planner joined: its regenerations are awaited again"
                        );
                        self.planner_since = Some(self.step);
                        self.planner_lost = None;
                    }
                }
                AliveEvent::Gone(n) if n.as_str() == "planner" => {
                    if self.planner_since.is_some() {
                        self.unreported.push((Lost::Planner, t, Instant::now()));
                    }
                    self.planner_since = None;
                    self.planner_lost.get_or_insert((t, Instant::now()));
                }
                AliveEvent::Alive(n)
                    if n.as_str() == "estimator"
                        && (self.estimator_lost_at.is_some()
                            || self.is_unreported(Lost::Estimator)) =>
                {
                    self.report(Lost::Estimator);
                    tracing::warn!(t, "the estimator is back: its estimates are awaited again");
                    self.estimator_lost_at = None;
                }
                AliveEvent::Gone(n) if n.as_str() == "estimator" => {
                    if !self.is_unreported(Lost::Estimator) {
                        self.unreported.push((Lost::Estimator, t, Instant::now()));
                    }
                    self.estimator_lost_at.get_or_insert(t);
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Report the losses seen STOP_GRACE ago or more, unless the launcher's `Stop` has come
    /// (the normal end of the session: the nodes exit on it). Never waits.
    fn settle_losses(&mut self, stop: &mut StopWatch) -> anyhow::Result<()> {
        if self.unreported.is_empty() || stop.now()? {
            return Ok(());
        }
        for who in [Lost::Planner, Lost::Estimator] {
            if self
                .unreported
                .iter()
                .any(|l| l.0 == who && l.2.elapsed() >= STOP_GRACE)
            {
                self.report(who);
            }
        }
        Ok(())
    }

    /// The warning for `who`'s loss, if it is not yet reported.
    fn report(&mut self, who: Lost) {
        let Some(i) = self.unreported.iter().position(|l| l.0 == who) else {
            return;
        };
        let (_, t, _) = self.unreported.remove(i);
        match who {
            Lost::Planner => {
                tracing::warn!(
                    t,
                    "the planner is gone: flying on with the reference in force"
                )
            }
            Lost::Estimator => tracing::warn!(
                t,
                "the estimator is gone: holding the last command without estimates"
            ),
        }
    }

    fn is_unreported(&self, who: Lost) -> bool {
        self.unreported.iter().any(|l| l.0 == who)
    }

    /// Will the planner answer a regeneration due at this step?
    fn planner_answers(&self) -> bool {
        self.planner_since.is_some_and(|s| s < self.step)
    }
}

/// The node (`msgs/PROTOCOL.md`): load the settings and the vehicle, connect and declare,
/// join the session (liveliness, then `Start`), wait for the off-board reference (the gate
/// of step 0), answer each step with a `Command` until the launcher's `Stop`, then publish
/// the final `NodeStatus`.
pub fn run(args: &TrackerArgs) -> anyhow::Result<()> {
    let (cfg, schedule, vehicle) = load(args)?;
    let tracker = Tracker::new(cfg.settings())?;
    let name = NodeName::new(SENDER)?;
    let bus = node::connect(&args.session, &args.connect)?;
    let mut node = TrackerNode::declare(&bus, &name, args, schedule, vehicle, tracker)?;
    let timeout = Duration::from_secs_f64(args.start_timeout_s);
    let _alive = match node::join(&bus, &name, &node.stop.control, timeout)? {
        Joined::Started(alive) => alive,
        Joined::Stopped(_) => return Ok(()),
    };
    // Request 0 (the off-board reference) gates step 0.
    if let Flow::Stop = node.gate_offboard()? {
        return Ok(());
    }
    while let Flow::Go(()) = node.step()? {}
    node.finish()
}

/// The settings (`--config`, or the defaults), the regeneration schedule, the checks of
/// the options, and the vehicle.
fn load(args: &TrackerArgs) -> anyhow::Result<(TrackerConfig, Option<Schedule>, Vehicle)> {
    let cfg = match &args.config {
        Some(p) => load_config(p)?,
        None => TrackerConfig::default(),
    };
    let schedule = (args.period_s > 0.0).then_some(Schedule {
        period_s: args.period_s,
        delay_s: args.delay_s,
        first_s: args.first_s,
    });
    if let Some(s) = &schedule {
        s.validate()
            .map_err(|e| anyhow::anyhow!("tracker schedule: {e}"))?;
    }
    anyhow::ensure!(
        args.reference_delay_s.is_finite() && args.reference_delay_s >= 0.0,
        "--reference-delay-s must be >= 0, found {}",
        args.reference_delay_s
    );
    anyhow::ensure!(
        args.estimate_grace_s.is_finite() && args.estimate_grace_s >= 0.0,
        "--estimate-grace-s must be >= 0, found {}",
        args.estimate_grace_s
    );
    let vehicle = match &args.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    };
    Ok((cfg, schedule, vehicle))
}

/// A part of the loop, or the launcher's `Stop`, which ends it.
enum Flow<T> {
    Go(T),
    Stop,
}

/// The tracker on the bus: the tracking law, its publishers and subscribers, the planner's
/// messages and the other nodes' tokens, and where the loop is.
struct TrackerNode<'a> {
    args: &'a TrackerArgs,
    vehicle: Vehicle,
    tracker: Tracker,
    schedule: Option<Schedule>,
    /// Lockstep: the planning gate holds the loop (off with `--no-gate`, realtime).
    gate: bool,
    commands: TypedPublisher<Command>,
    health: TypedPublisher<NodeStatus>,
    estimates: TypedSubscriber<Estimate>,
    factors_sub: TypedSubscriber<ModelFactors>,
    /// Lockstep: the plant's step clock, for the steps without an estimate.
    sensors: TypedSubscriber<Sensors>,
    inbox: Inbox,
    peers: Peers,
    stop: StopWatch,
    /// Factors by time, not yet used.
    factors_at: BTreeMap<u64, ScaleFactors>,
    /// The due time of the next regeneration, and the requests (n, t_r) the gate awaits.
    next_due: Option<f64>,
    pending: Vec<(u64, f64)>,
    /// Lockstep: sensor frames (step → time) and estimates (step → estimate) not yet used.
    frames: BTreeMap<u64, f64>,
    ests: BTreeMap<u64, Estimate>,
    next_k: u64,
    /// Steps flown on a held command (no estimate), and commands sent again.
    held: u64,
    resent: u64,
}

impl<'a> TrackerNode<'a> {
    /// Start, step 1: the publishers, the subscribers and the liveliness watch.
    fn declare(
        bus: &Bus,
        name: &NodeName,
        args: &'a TrackerArgs,
        schedule: Option<Schedule>,
        vehicle: Vehicle,
        tracker: Tracker,
    ) -> anyhow::Result<Self> {
        let commands = bus.publisher(Topic::TrackerCommand)?;
        let health = bus.publisher(Topic::NodeStatus(name.clone()))?;
        let estimates = bus.subscriber::<Estimate>(Topic::EstimatorEstimate)?;
        let factors_sub = bus.subscriber::<ModelFactors>(Topic::EstimatorFactors)?;
        let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
        let sensors = bus.subscriber::<Sensors>(Topic::PlantSensors)?;
        let inbox = Inbox {
            references: bus.subscriber::<Reference>(Topic::PlannerReference)?,
            statuses: bus.subscriber::<PlannerStatus>(Topic::PlannerStatus)?,
            outcomes: BTreeMap::new(),
            received: BTreeMap::new(),
            rejected: 0,
            delay_s: args.reference_delay_s,
            delayed: Vec::new(),
        };
        let peers = Peers {
            watch: bus.watch_alive()?,
            planner_since: Some(-1),
            estimator_lost_at: None,
            planner_lost: None,
            unreported: Vec::new(),
            step: 0,
        };
        Ok(TrackerNode {
            args,
            vehicle,
            tracker,
            next_due: schedule.map(|s| s.next_after(None)),
            schedule,
            gate: !args.no_gate,
            commands,
            health,
            estimates,
            factors_sub,
            sensors,
            inbox,
            peers,
            stop: StopWatch {
                control,
                seen: false,
            },
            factors_at: BTreeMap::new(),
            pending: Vec::new(),
            frames: BTreeMap::new(),
            ests: BTreeMap::new(),
            next_k: 0,
            held: 0,
            resent: 0,
        })
    }

    /// How long to wait for an estimate, its factors, or a gated reference.
    fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.args.step_timeout_s)
    }

    /// Lockstep: wait for request 0, the off-board reference, before step 0.
    fn gate_offboard(&mut self) -> anyhow::Result<Flow<()>> {
        if !self.gate {
            return Ok(Flow::Go(()));
        }
        let timeout = self.timeout();
        let gate = self.inbox.resolve(
            &mut self.tracker,
            (0, 0.0),
            timeout,
            &mut self.stop,
            &mut self.peers,
        )?;
        Ok(match gate {
            Gate::Stopped => Flow::Stop,
            _ => Flow::Go(()),
        })
    }

    /// One step k of the loop: its time, its estimate and factors, the schedule and the
    /// gate, then `Command(k)`.
    fn step(&mut self) -> anyhow::Result<Flow<()>> {
        // 1. The step.
        let Flow::Go((k, t)) = self.next_step()? else {
            return Ok(Flow::Stop);
        };
        self.peers.step = k as i64;
        self.peers.poll(t)?;
        self.peers.settle_losses(&mut self.stop)?;
        // 2. Its estimate.
        let Flow::Go(est) = self.estimate_of(k, t)? else {
            return Ok(Flow::Stop);
        };
        // 3. Its factors (same time).
        let factors = self.factors_of(est.as_ref(), t)?;
        // 4. The schedule and the gate.
        self.schedule_regeneration(est.is_some(), t);
        if let Flow::Stop = self.pass_gate(t)? {
            return Ok(Flow::Stop);
        }
        // 5. The command.
        self.command(k, t, est.as_ref(), factors)?;
        Ok(Flow::Go(()))
    }

    /// The next step (k, t_k): lockstep, the plant's next frame (or its estimate); realtime,
    /// the next estimate. A copy of the estimate just answered is answered again.
    fn next_step(&mut self) -> anyhow::Result<Flow<(u64, f64)>> {
        let gate = self.gate;
        let deadline = Instant::now() + self.timeout();
        // `Stop` is looked at only after QUIET without any message: the step in flight when
        // the launcher stops the session is still answered, as it always was.
        let mut heard = Instant::now();
        loop {
            if Instant::now() >= deadline {
                bail!(
                    "tracker: no Estimate on estimator/estimate{} for step {} within {} s",
                    if gate {
                        " nor Sensors on plant/sensors"
                    } else {
                        ""
                    },
                    self.next_k,
                    self.args.step_timeout_s
                );
            }
            let wait = Duration::from_millis(if gate { 1 } else { 20 });
            match self.estimates.recv_timeout(wait)? {
                Some(e) => {
                    heard = Instant::now();
                    if e.step >= self.next_k {
                        self.ests.insert(e.step, e);
                    } else if gate && e.step + 1 == self.next_k && self.commands.put_again()? {
                        // The estimate just answered, sent again: the command may have
                        // been lost (lockstep retransmission, `RESEND_AFTER`).
                        self.resent += 1;
                    }
                }
                None if heard.elapsed() >= QUIET && self.stop.now()? => return Ok(Flow::Stop),
                None => {}
            }
            if gate {
                while let Some(f) = self.sensors.try_recv()? {
                    heard = Instant::now();
                    if f.step >= self.next_k {
                        self.frames.insert(f.step, f.header.sim_time_s);
                    }
                }
            } else {
                while self.sensors.try_recv()?.is_some() {}
            }
            if let Some(step) = self.first_known_step() {
                return Ok(Flow::Go(step));
            }
        }
    }

    /// The earliest step known from an estimate or a sensor frame, with its time.
    fn first_known_step(&self) -> Option<(u64, f64)> {
        let from_est = self
            .ests
            .iter()
            .next()
            .map(|(k, e)| (*k, e.header.sim_time_s));
        let from_frame = self.frames.iter().next().map(|(k, t)| (*k, *t));
        match (from_est, from_frame) {
            (Some(a), Some(b)) => Some(if a.0 <= b.0 { a } else { b }),
            (a, None) => a,
            (None, b) => b,
        }
    }

    /// The estimate of step k, if any to fly on: one that is (re)initialising has no values
    /// to fly on, and the step is held as if none had come.
    fn estimate_of(&mut self, k: u64, t: f64) -> anyhow::Result<Flow<Option<Estimate>>> {
        let mut est = self.ests.remove(&k);
        if est.is_none() {
            let Flow::Go(e) = self.wait_for_estimate(k, t)? else {
                return Ok(Flow::Stop);
            };
            est = e;
        }
        if est.is_some() {
            if let Some(lost) = self.peers.estimator_lost_at.take() {
                // Only after a reported loss: the estimate of the step can still come from an
                // estimator that is exiting at the end of the session.
                if !self.peers.is_unreported(Lost::Estimator) {
                    let held = self.held;
                    tracing::warn!(t, lost_s = lost, held, "estimates again: tracking resumes");
                }
            }
        }
        Ok(Flow::Go(
            est.filter(|e| e.status != EstimatorStatus::Initialising),
        ))
    }

    /// Wait for the estimate of step k: long while the estimator is there, for
    /// `--estimate-grace-s` while it is gone (`None`: none came).
    fn wait_for_estimate(&mut self, k: u64, t: f64) -> anyhow::Result<Flow<Option<Estimate>>> {
        let timeout = self.timeout();
        let was_there = self.peers.estimator_lost_at.is_none();
        let started = Instant::now();
        let grace = Duration::from_secs_f64(self.args.estimate_grace_s);
        // A token that comes back during the grace makes the wait a long one again.
        let waited_out = |peers: &Peers| {
            started.elapsed()
                >= if peers.estimator_lost_at.is_none() {
                    timeout
                } else {
                    grace
                }
        };
        let heard = Instant::now();
        let mut est = None;
        while est.is_none() && !waited_out(&self.peers) {
            match self.estimates.recv_timeout(Duration::from_millis(1))? {
                Some(e) if e.step == k => est = Some(e),
                Some(e) if e.step > k => {
                    self.ests.insert(e.step, e);
                }
                Some(e) if self.gate && e.step + 1 == k => {
                    if self.commands.put_again()? {
                        self.resent += 1;
                    }
                }
                Some(_) => {}
                None if heard.elapsed() >= QUIET && self.stop.now()? => return Ok(Flow::Stop),
                None => {}
            }
            self.peers.poll(t)?;
            if was_there && self.peers.estimator_lost_at.is_some() {
                // At the end of a session the estimator can exit before the launcher's
                // Stop is read here: a Stop within a moment ends the run instead of a
                // held command (the nominal record once differed in the tracker's last
                // status by this race).
                if self.stop.within_grace()? {
                    return Ok(Flow::Stop);
                }
                self.peers.report(Lost::Estimator);
                break;
            }
        }
        if est.is_none() && self.peers.estimator_lost_at.is_none() {
            bail!(
                "tracker: no Estimate for step {k} (t = {t} s) on estimator/estimate within {} s",
                self.args.step_timeout_s
            );
        }
        Ok(Flow::Go(est))
    }

    /// The factors of time t, waited for when there is an estimate to fly on; the older ones
    /// are let go.
    fn factors_of(
        &mut self,
        est: Option<&Estimate>,
        t: f64,
    ) -> anyhow::Result<Option<ScaleFactors>> {
        let factors = match est {
            None => None,
            Some(_) => Some(self.wait_for_factors(t)?),
        };
        self.factors_at.retain(|&bits, _| f64::from_bits(bits) > t);
        Ok(factors)
    }

    fn wait_for_factors(&mut self, t: f64) -> anyhow::Result<ScaleFactors> {
        let deadline = Instant::now() + self.timeout();
        loop {
            while let Some(f) = self.factors_sub.try_recv()? {
                self.factors_at.insert(
                    f.header.sim_time_s.to_bits(),
                    ScaleFactors {
                        thrust: f.k_thrust,
                        drag: f.k_drag,
                        lift: f.k_lift,
                    },
                );
            }
            if let Some(f) = self.factors_at.get(&t.to_bits()) {
                return Ok(*f);
            }
            if Instant::now() >= deadline {
                bail!("tracker: no ModelFactors for t = {t} s on estimator/factors");
            }
            std::thread::sleep(Duration::from_micros(100));
        }
    }

    /// A regeneration due at this step: the gate awaits it (lockstep) when the planner will
    /// answer it.
    fn schedule_regeneration(&mut self, has_estimate: bool, t: f64) {
        let (Some(s), Some(due)) = (self.schedule, self.next_due) else {
            return;
        };
        if !Schedule::is_due(t, due) {
            return;
        }
        let n = s.request_of(due);
        if self.gate {
            if has_estimate && self.peers.planner_answers() {
                self.pending.push((n, t));
            } else {
                // A regeneration is due, so a planner that left did not leave at the end.
                self.peers.report(Lost::Planner);
                tracing::warn!(
                    request = n,
                    t,
                    "regeneration not awaited: {}",
                    if !has_estimate {
                        "no estimate at this step"
                    } else {
                        "the planner is not there"
                    }
                );
            }
        }
        self.next_due = Some(s.next_after(Some(t)));
    }

    /// The planning gate (lockstep): not past t_r + d before request n is resolved.
    fn pass_gate(&mut self, t: f64) -> anyhow::Result<Flow<()>> {
        if !self.gate {
            return Ok(Flow::Go(()));
        }
        let d = self.args.delay_s;
        if self.peers.planner_since.is_none() && !self.pending.is_empty() {
            self.peers.report(Lost::Planner);
            tracing::warn!(pending = ?self.pending, "the planner is gone: regenerations released");
            self.pending.clear();
        }
        let timeout = self.timeout();
        while let Some(&(n, tr)) = self.pending.first() {
            if t + 1e-9 < tr + d {
                break;
            }
            let gate = self.inbox.resolve(
                &mut self.tracker,
                (n, t),
                timeout,
                &mut self.stop,
                &mut self.peers,
            )?;
            match gate {
                Gate::Stopped => return Ok(Flow::Stop),
                Gate::Resolved(PlanOutcome::Skipped) => {
                    self.next_due = None;
                    self.pending.clear();
                }
                Gate::Resolved(_) => {
                    self.pending.remove(0);
                }
                Gate::Released => {
                    if self.peers.planner_since.is_none() {
                        self.pending.clear();
                    } else {
                        self.pending.remove(0);
                    }
                }
            }
        }
        Ok(Flow::Go(()))
    }

    /// `Command(k)`: the tracking law's, or the last command held (no estimate).
    fn command(
        &mut self,
        k: u64,
        t: f64,
        est: Option<&Estimate>,
        factors: Option<ScaleFactors>,
    ) -> anyhow::Result<()> {
        self.inbox.drain(&mut self.tracker, t)?;
        let cmd = match (est, factors) {
            (Some(e), Some(f)) => {
                let out = self
                    .tracker
                    .step(&self.vehicle, t, &eso_estimate(e), e.mass_kg, &f);
                command_msg(k, t, &out)
            }
            _ => {
                self.held += 1;
                let u = self.tracker.last_command();
                Command {
                    header: Header::new(SENDER, t),
                    step: k,
                    throttle: u.throttle,
                    alpha_rad: u.alpha,
                    status: TrackerStatus::StaleEstimate,
                }
            }
        };
        self.pace_without_planner(t);
        self.commands.put(cmd)?;
        self.next_k = k + 1;
        let next_k = self.next_k;
        self.frames.retain(|&s, _| s >= next_k);
        self.ests.retain(|&s, _| s >= next_k);
        Ok(())
    }

    /// Lockstep, planner gone: real time for the first `PLANNER_LOSS_PACE_S` of flight.
    fn pace_without_planner(&self, t: f64) {
        if let (true, Some((t0, w0))) = (self.gate, self.peers.planner_lost) {
            if t - t0 < PLANNER_LOSS_PACE_S {
                let due = w0 + Duration::from_secs_f64(t - t0);
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
            }
        }
    }

    /// Stop: the final `NodeStatus`, saying at how many steps the last command was held.
    fn finish(mut self) -> anyhow::Result<()> {
        for (who, t, _) in &self.peers.unreported {
            tracing::debug!(?who, t, "left at the end of the session");
        }
        let (held, resent) = (self.held, self.resent);
        if held > 0 {
            tracing::warn!(held, "steps flown on a held command (no estimate)");
        }
        if resent > 0 {
            tracing::info!(resent, "commands sent again (lockstep retransmission)");
        }
        let dropped = self.estimates.dropped()
            + self.factors_sub.dropped()
            + self.stop.control.dropped()
            + self.inbox.references.dropped()
            + self.inbox.statuses.dropped()
            + self.inbox.rejected;
        let last_error = if held > 0 {
            format!("held the last command at {held} steps without an estimate")
        } else {
            String::new()
        };
        self.health
            .put(NodeStatus::finished(SENDER, 0.0, dropped, last_error))?;
        Ok(())
    }
}
