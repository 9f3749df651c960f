//! The tracker as a bus node. Per estimate k: pair it with the `ModelFactors` of the same
//! time, take in any new `Reference`, pass the lockstep *planning gate*, step [`Tracker`], and
//! publish `Command(k)`.
//!
//! The planning gate (lockstep, DESIGN.md): regeneration n is planned from the first step at
//! or after its nominal time t_r ([`Schedule`]) and takes effect at t_r + d. The tracker — and
//! with it the plant, which waits for every command — does not pass t_r + d before the
//! planner's `PlannerStatus` for request n has arrived (and, when it converged, its
//! `Reference`). Request 0, the off-board reference, gates step 0. A `Skipped` status ends
//! the schedule (terminal phase). In realtime mode (`--no-gate`) references apply when they
//! arrive.

use crate::{ReferenceTrajectory, Tracker, TrackerSettings, TrackerState};
use anyhow::{bail, Context};
use ascent_estimator::EsoEstimate;
use ascent_model::{ScaleFactors, Vehicle};
use ascent_msgs::bus::{wait_for_start, Bus, BusConfig, StartOutcome, TypedSubscriber};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::{
    Command, Estimate, Header, ModelFactors, NodeState, NodeStatus, PlanOutcome, PlannerStatus,
    Reference, SessionAction, SessionControl, TrackerStatus,
};
use ascent_planner::schedule::Schedule;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub const SENDER: &str = "tracker";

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
}

impl Inbox {
    fn drain(&mut self, tracker: &mut Tracker) -> anyhow::Result<()> {
        while let Some(r) = self.references.try_recv()? {
            match reference_from_msg(&r) {
                Ok(rt) => {
                    tracker.offer(rt);
                    self.received.insert(r.id, true);
                }
                Err(e) => {
                    self.rejected += 1;
                    tracing::warn!(id = r.id, %e, "reference refused");
                }
            }
        }
        while let Some(s) = self.statuses.try_recv()? {
            self.outcomes.insert(s.request_id, s.outcome);
        }
        Ok(())
    }

    /// Block until request n is resolved (its status, and its reference if it converged).
    fn resolve(
        &mut self,
        tracker: &mut Tracker,
        n: u64,
        timeout: Duration,
        control: &TypedSubscriber<SessionControl>,
    ) -> anyhow::Result<Option<PlanOutcome>> {
        let deadline = Instant::now() + timeout;
        loop {
            self.drain(tracker)?;
            match self.outcomes.get(&n) {
                Some(PlanOutcome::Converged) if !self.received.contains_key(&n) => {}
                Some(o) => return Ok(Some(*o)),
                None => {}
            }
            if let Some(SessionControl {
                action: SessionAction::Stop { .. },
                ..
            }) = control.try_recv()?
            {
                return Ok(None);
            }
            if Instant::now() >= deadline {
                bail!(
                    "tracker: planning gate: no PlannerStatus/Reference for request {n} on planner/status within {} s",
                    timeout.as_secs_f64()
                );
            }
            std::thread::sleep(Duration::from_micros(200));
        }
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
    let vehicle = match &args.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    };
    let mut tracker = Tracker::new(cfg.settings()).map_err(anyhow::Error::msg)?;
    let node = NodeName::new(SENDER)?;
    let bus = Bus::connect(BusConfig::client(&args.session, &args.connect)?)?;
    let mut commands = bus.publisher(Topic::TrackerCommand)?;
    let mut health = bus.publisher(Topic::NodeStatus(node.clone()))?;
    let estimates = bus.subscriber::<Estimate>(Topic::EstimatorEstimate)?;
    let factors_sub = bus.subscriber::<ModelFactors>(Topic::EstimatorFactors)?;
    let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
    let mut inbox = Inbox {
        references: bus.subscriber::<Reference>(Topic::PlannerReference)?,
        statuses: bus.subscriber::<PlannerStatus>(Topic::PlannerStatus)?,
        outcomes: BTreeMap::new(),
        received: BTreeMap::new(),
        rejected: 0,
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
    // Request 0 (the off-board reference) gates step 0.
    if gate && inbox.resolve(&mut tracker, 0, timeout, &control)?.is_none() {
        return Ok(());
    }
    let mut factors_at: BTreeMap<u64, ScaleFactors> = BTreeMap::new();
    let mut next_due = schedule.map(|s| s.next_after(None));
    let mut request = 0u64;
    let mut pending: Vec<(u64, f64)> = Vec::new();
    'run: loop {
        let deadline = Instant::now() + timeout;
        let est = loop {
            if let Some(SessionControl {
                action: SessionAction::Stop { .. },
                ..
            }) = control.try_recv()?
            {
                break 'run;
            }
            if Instant::now() >= deadline {
                bail!(
                    "tracker: no Estimate on estimator/estimate within {} s",
                    args.step_timeout_s
                );
            }
            if let Some(e) = estimates.recv_timeout(Duration::from_millis(20))? {
                break e;
            }
        };
        let t = est.header.sim_time_s;
        let k = est.step;
        // Its factors (same time).
        let deadline = Instant::now() + timeout;
        let factors = loop {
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
        };
        factors_at.retain(|&bits, _| f64::from_bits(bits) > t);
        // The schedule and the gate.
        if let (Some(s), Some(due)) = (schedule, next_due) {
            if Schedule::is_due(t, due) {
                request += 1;
                pending.push((request, t));
                next_due = Some(s.next_after(Some(t)));
            }
        }
        if gate {
            let d = args.delay_s;
            while let Some(&(n, tr)) = pending.first() {
                if t + 1e-9 < tr + d {
                    break;
                }
                match inbox.resolve(&mut tracker, n, timeout, &control)? {
                    None => break 'run,
                    Some(PlanOutcome::Skipped) => {
                        next_due = None;
                        pending.clear();
                    }
                    Some(_) => {
                        pending.remove(0);
                    }
                }
            }
        }
        inbox.drain(&mut tracker)?;
        let out = tracker.step(&vehicle, t, &eso_estimate(&est), est.mass_kg, &factors);
        commands.put(command_msg(k, t, &out))?;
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
        last_error: String::new(),
    })?;
    Ok(())
}
