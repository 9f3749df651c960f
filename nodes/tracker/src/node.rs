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
use anyhow::{bail, Context};
use ascent_estimator::EsoEstimate;
use ascent_model::schedule::Schedule;
use ascent_model::{ScaleFactors, Vehicle};
use ascent_msgs::bus::{
    wait_for_start, AliveEvent, AliveWatch, Bus, BusConfig, StartOutcome, TypedSubscriber,
};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::{
    Command, Estimate, EstimatorStatus, Header, ModelFactors, NodeState, NodeStatus, PlanOutcome,
    PlannerStatus, Reference, Sensors, SessionAction, SessionControl, TrackerStatus,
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
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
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
struct StopWatch<'a> {
    control: &'a TypedSubscriber<SessionControl>,
    seen: bool,
}

impl StopWatch<'_> {
    fn is_stop(c: Option<SessionControl>) -> bool {
        matches!(
            c,
            Some(SessionControl {
                action: SessionAction::Stop { .. },
                ..
            })
        )
    }

    /// Has the Stop come (by now)?
    fn now(&mut self) -> anyhow::Result<bool> {
        if !self.seen {
            self.seen = Self::is_stop(self.control.try_recv()?);
        }
        Ok(self.seen)
    }

    /// Does the Stop come within STOP_GRACE (waiting for it)?
    fn within_grace(&mut self) -> anyhow::Result<bool> {
        let until = Instant::now() + STOP_GRACE;
        while !self.seen && Instant::now() < until {
            self.seen = Self::is_stop(self.control.recv_timeout(Duration::from_millis(5))?);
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

pub fn run(args: &TrackerArgs) -> anyhow::Result<()> {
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
    let mut tracker = Tracker::new(cfg.settings())?;
    let node = NodeName::new(SENDER)?;
    let bus = Bus::connect(BusConfig::client(&args.session, &args.connect)?)?;
    let mut commands = bus.publisher(Topic::TrackerCommand)?;
    let mut health = bus.publisher(Topic::NodeStatus(node.clone()))?;
    let estimates = bus.subscriber::<Estimate>(Topic::EstimatorEstimate)?;
    let factors_sub = bus.subscriber::<ModelFactors>(Topic::EstimatorFactors)?;
    let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
    // Lockstep: the plant's step clock, for the steps without an estimate.
    let sensors = bus.subscriber::<Sensors>(Topic::PlantSensors)?;
    let mut inbox = Inbox {
        references: bus.subscriber::<Reference>(Topic::PlannerReference)?,
        statuses: bus.subscriber::<PlannerStatus>(Topic::PlannerStatus)?,
        outcomes: BTreeMap::new(),
        received: BTreeMap::new(),
        rejected: 0,
        delay_s: args.reference_delay_s,
        delayed: Vec::new(),
    };
    let mut peers = Peers {
        watch: bus.watch_alive()?,
        planner_since: Some(-1),
        estimator_lost_at: None,
        planner_lost: None,
        unreported: Vec::new(),
        step: 0,
    };
    let _alive = bus.declare_alive(&node)?;
    if let StartOutcome::Stopped(_) = wait_for_start(
        &control,
        SENDER,
        Duration::from_secs_f64(args.start_timeout_s),
    )? {
        return Ok(());
    }
    let timeout = Duration::from_secs_f64(args.step_timeout_s);
    let gate = !args.no_gate;
    let mut stop = StopWatch {
        control: &control,
        seen: false,
    };
    // Request 0 (the off-board reference) gates step 0.
    if gate {
        if let Gate::Stopped =
            inbox.resolve(&mut tracker, (0, 0.0), timeout, &mut stop, &mut peers)?
        {
            return Ok(());
        }
    }
    let mut factors_at: BTreeMap<u64, ScaleFactors> = BTreeMap::new();
    let mut next_due = schedule.map(|s| s.next_after(None));
    let mut pending: Vec<(u64, f64)> = Vec::new();
    // Lockstep: sensor frames (step → time) and estimates (step → estimate) not yet used.
    let mut frames: BTreeMap<u64, f64> = BTreeMap::new();
    let mut ests: BTreeMap<u64, Estimate> = BTreeMap::new();
    let mut next_k = 0u64;
    let mut held = 0u64;
    let mut resent = 0u64;
    'run: loop {
        // 1. The step: lockstep, the plant's next frame (or its estimate); realtime, the next
        //    estimate.
        let deadline = Instant::now() + timeout;
        // `Stop` is looked at only after QUIET without any message: the step in flight when
        // the launcher stops the session is still answered, as it always was.
        let mut heard = Instant::now();
        let (k, t) =
            loop {
                if Instant::now() >= deadline {
                    bail!(
                    "tracker: no Estimate on estimator/estimate{} for step {next_k} within {} s",
                    if gate { " nor Sensors on plant/sensors" } else { "" },
                    args.step_timeout_s
                );
                }
                match estimates.recv_timeout(Duration::from_millis(if gate { 1 } else { 20 }))? {
                    Some(e) => {
                        heard = Instant::now();
                        if e.step >= next_k {
                            ests.insert(e.step, e);
                        } else if gate && e.step + 1 == next_k && commands.put_again()? {
                            // The estimate just answered, sent again: the command may have
                            // been lost (lockstep retransmission, `RESEND_AFTER`).
                            resent += 1;
                        }
                    }
                    None if heard.elapsed() >= QUIET && stop.now()? => break 'run,
                    None => {}
                }
                if gate {
                    while let Some(f) = sensors.try_recv()? {
                        heard = Instant::now();
                        if f.step >= next_k {
                            frames.insert(f.step, f.header.sim_time_s);
                        }
                    }
                } else {
                    while sensors.try_recv()?.is_some() {}
                }
                let from_est = ests.iter().next().map(|(k, e)| (*k, e.header.sim_time_s));
                let from_frame = frames.iter().next().map(|(k, t)| (*k, *t));
                match (from_est, from_frame) {
                    (Some(a), Some(b)) => break if a.0 <= b.0 { a } else { b },
                    (Some(a), None) => break a,
                    (None, Some(b)) => break b,
                    (None, None) => {}
                }
            };
        peers.step = k as i64;
        peers.poll(t)?;
        peers.settle_losses(&mut stop)?;
        // 2. Its estimate: waited for while the estimator is there, briefly while it is gone.
        let mut est = ests.remove(&k);
        if est.is_none() {
            let was_there = peers.estimator_lost_at.is_none();
            let started = Instant::now();
            let grace = Duration::from_secs_f64(args.estimate_grace_s);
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
            while est.is_none() && !waited_out(&peers) {
                match estimates.recv_timeout(Duration::from_millis(1))? {
                    Some(e) if e.step == k => est = Some(e),
                    Some(e) if e.step > k => {
                        ests.insert(e.step, e);
                    }
                    Some(e) if gate && e.step + 1 == k => {
                        if commands.put_again()? {
                            resent += 1;
                        }
                    }
                    Some(_) => {}
                    None if heard.elapsed() >= QUIET && stop.now()? => break 'run,
                    None => {}
                }
                peers.poll(t)?;
                if was_there && peers.estimator_lost_at.is_some() {
                    // At the end of a session the estimator can exit before the launcher's
                    // Stop is read here: a Stop within a moment ends the run instead of a
                    // held command (the nominal record once differed in the tracker's last
                    // status by this race).
                    if stop.within_grace()? {
                        break 'run;
                    }
                    peers.report(Lost::Estimator);
                    break;
                }
            }
            if est.is_none() && peers.estimator_lost_at.is_none() {
                bail!(
                    "tracker: no Estimate for step {k} (t = {t} s) on estimator/estimate within {} s",
                    args.step_timeout_s
                );
            }
        }
        if est.is_some() {
            if let Some(lost) = peers.estimator_lost_at.take() {
                // Only after a reported loss: the estimate of the step can still come from an
                // estimator that is exiting at the end of the session.
                if !peers.is_unreported(Lost::Estimator) {
                    tracing::warn!(t, lost_s = lost, held, "estimates again: tracking resumes");
                }
            }
        }
        // An estimator that is (re)initialising publishes estimates without values to fly on:
        // the step is held as if none had come.
        let est = est.filter(|e| e.status != EstimatorStatus::Initialising);
        // 3. Its factors (same time).
        let factors = match &est {
            None => None,
            Some(_) => {
                let deadline = Instant::now() + timeout;
                Some(loop {
                    while let Some(f) = factors_sub.try_recv()? {
                        factors_at.insert(
                            f.header.sim_time_s.to_bits(),
                            ScaleFactors {
                                thrust: f.k_thrust,
                                drag: f.k_drag,
                                lift: f.k_lift,
                            },
                        );
                    }
                    if let Some(f) = factors_at.get(&t.to_bits()) {
                        break *f;
                    }
                    if Instant::now() >= deadline {
                        bail!("tracker: no ModelFactors for t = {t} s on estimator/factors");
                    }
                    std::thread::sleep(Duration::from_micros(100));
                })
            }
        };
        factors_at.retain(|&bits, _| f64::from_bits(bits) > t);
        // 4. The schedule and the gate.
        if let (Some(s), Some(due)) = (schedule, next_due) {
            if Schedule::is_due(t, due) {
                let n = s.request_of(due);
                if !gate {
                } else if est.is_some() && peers.planner_answers() {
                    pending.push((n, t));
                } else {
                    // A regeneration is due, so a planner that left did not leave at the end.
                    peers.report(Lost::Planner);
                    tracing::warn!(
                        request = n,
                        t,
                        "regeneration not awaited: {}",
                        if est.is_none() {
                            "no estimate at this step"
                        } else {
                            "the planner is not there"
                        }
                    );
                }
                next_due = Some(s.next_after(Some(t)));
            }
        }
        if gate {
            let d = args.delay_s;
            if peers.planner_since.is_none() && !pending.is_empty() {
                peers.report(Lost::Planner);
                tracing::warn!(?pending, "the planner is gone: regenerations released");
                pending.clear();
            }
            while let Some(&(n, tr)) = pending.first() {
                if t + 1e-9 < tr + d {
                    break;
                }
                match inbox.resolve(&mut tracker, (n, t), timeout, &mut stop, &mut peers)? {
                    Gate::Stopped => break 'run,
                    Gate::Resolved(PlanOutcome::Skipped) => {
                        next_due = None;
                        pending.clear();
                    }
                    Gate::Resolved(_) => {
                        pending.remove(0);
                    }
                    Gate::Released => {
                        if peers.planner_since.is_none() {
                            pending.clear();
                        } else {
                            pending.remove(0);
                        }
                    }
                }
            }
        }
        // 5. The command.
        inbox.drain(&mut tracker, t)?;
        let cmd = match (&est, factors) {
            (Some(e), Some(f)) => {
                let out = tracker.step(&vehicle, t, &eso_estimate(e), e.mass_kg, &f);
                command_msg(k, t, &out)
            }
            _ => {
                held += 1;
                let u = tracker.last_command();
                Command {
                    header: Header::new(SENDER, t),
                    step: k,
                    throttle: u.throttle,
                    alpha_rad: u.alpha,
                    status: TrackerStatus::StaleEstimate,
                }
            }
        };
        if let (true, Some((t0, w0))) = (gate, peers.planner_lost) {
            if t - t0 < PLANNER_LOSS_PACE_S {
                let due = w0 + Duration::from_secs_f64(t - t0);
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
            }
        }
        commands.put(cmd)?;
        next_k = k + 1;
        frames.retain(|&s, _| s >= next_k);
        ests.retain(|&s, _| s >= next_k);
    }
    for (who, t, _) in &peers.unreported {
        tracing::debug!(?who, t, "left at the end of the session");
    }
    if held > 0 {
        tracing::warn!(held, "steps flown on a held command (no estimate)");
    }
    if resent > 0 {
        tracing::info!(resent, "commands sent again (lockstep retransmission)");
    }
    health.put(NodeStatus {
        header: Header::new(SENDER, 0.0),
        node: SENDER.into(),
        state: NodeState::Finished,
        dropped_messages: estimates.dropped()
            + factors_sub.dropped()
            + control.dropped()
            + inbox.references.dropped()
            + inbox.statuses.dropped()
            + inbox.rejected,
        last_error: if held > 0 {
            format!("held the last command at {held} steps without an estimate")
        } else {
            String::new()
        },
    })?;
    Ok(())
}
