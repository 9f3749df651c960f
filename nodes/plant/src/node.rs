//! The plant as a bus node (the lockstep protocol of docs/design.md):
//!
//! 1. declare its subscribers, then its liveliness token `ascent/<session>/alive/plant`;
//! 2. wait for `SessionControl::Start`;
//! 3. for k = 0, 1, …: publish `Truth(k)` and `Sensors(k)`, wait for the `Command` with
//!    `step == k` (stale steps are ignored, corrupt samples counted and dropped by the
//!    subscriber), hold it over [t_k, t_k+1] and integrate;
//!    If the tracker's liveliness token vanishes (killed, crashed), the plant stops waiting
//!    for commands: it holds the last one for `--tracker-loss-hold-s` of simulated time (a
//!    tracker whose token comes back within it is waited for again), then ends the flight
//!    with a reason that names the tracker. At a fault barrier (`--fault-barrier`, lockstep
//!    `[faults] kill`) the plant publishes `Truth(k)` first and `Sensors(k)` only once the
//!    killed node's token has vanished, or the restarted node's token is back
//!    ([`crate::barrier`]);
//! 4. at the end of the duration, on leaving the envelope, or on `Stop`: publish `PlantDone`
//!    and a final `NodeStatus`, then wait (bounded) for the launcher's `Stop` and exit.
//!
//! Every wait has a timeout whose error names what it waited for.

use crate::barrier::{Barriers, FaultBarrier, Presence};
use crate::config::PlantConfig;
use crate::sim::{CommandOutcome, Plant, PlantError};
use crate::wire::{sensors_msg, truth_msg, SENDER};
use anyhow::bail;
use ascent_model::Vehicle;
use ascent_msgs::bus::RESEND_AFTER;
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::node::{self, Joined};
use ascent_msgs::{
    Bus, Command, Header, NodeStatus, PlannerStatus, PlantDone, Sensors, SessionControl, Truth,
    TypedPublisher, TypedSubscriber,
};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug, Clone)]
pub struct PlantArgs {
    /// Session name: every key is `ascent/<session>/...`.
    #[arg(long)]
    pub session: String,
    /// Router endpoint(s) to connect to, e.g. tcp/127.0.0.1:7447.
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// Plant settings (TOML, the fields of `PlantConfig`); defaults if omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Vehicle folder or vehicle.toml; the default vehicle if omitted.
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// How long to wait for the session's Start [s].
    #[arg(long, default_value_t = 30.0)]
    pub start_timeout_s: f64,
    /// How long to wait for each step's command [s].
    #[arg(long, default_value_t = 10.0)]
    pub step_timeout_s: f64,
    /// Realtime mode: pace simulated time at this many times wall time and never wait for a
    /// command — the newest one received is held (lockstep when absent).
    #[arg(long)]
    pub realtime_speed: Option<f64>,
    /// When the tracker's liveliness token vanishes: hold the last command this long [s of
    /// simulated time], then end the flight.
    #[arg(long, default_value_t = 1.0)]
    pub tracker_loss_hold_s: f64,
    /// Lockstep fault barrier `NODE:gone@T` or `NODE:back@T` (repeatable): at the first step
    /// at or after T, publish `Truth` and hold `Sensors` until the node's liveliness token has
    /// vanished (gone) or is there (back). The launcher passes these for `[faults] kill`.
    #[arg(long)]
    pub fault_barrier: Vec<FaultBarrier>,
}

/// The other nodes as the plant sees them, from their liveliness tokens: the tracker's
/// loss (the hold, then the end of the flight) and the fault barriers' conditions.
struct Tokens {
    watch: ascent_msgs::bus::AliveWatch,
    present: std::collections::BTreeSet<String>,
    /// Simulated time at which the tracker's token vanished; `None` while it is there.
    tracker_lost_at: Option<f64>,
    hold_s: f64,
}

impl Tokens {
    /// Take in liveliness changes seen by now (the flight is at simulated time `t`).
    fn poll(&mut self, t: f64) -> anyhow::Result<()> {
        use ascent_msgs::bus::AliveEvent;
        while let Some(ev) = self.watch.recv_timeout(Duration::ZERO)? {
            match ev {
                AliveEvent::Gone(n) => {
                    self.present.remove(n.as_str());
                    if n.as_str() == "tracker" {
                        tracing::warn!(
                            t,
                            hold_s = self.hold_s,
                            "the tracker is gone: holding the last command"
                        );
                        self.tracker_lost_at.get_or_insert(t);
                    }
                }
                AliveEvent::Alive(n) => {
                    if n.as_str() == "tracker" && self.tracker_lost_at.is_some() {
                        tracing::warn!(t, "the tracker is back: waiting for its commands again");
                        self.tracker_lost_at = None;
                    }
                    self.present.insert(n.as_str().to_string());
                }
            }
        }
        Ok(())
    }

    /// Take in liveliness changes; `Some(reason)` once the hold after a tracker loss is over.
    fn check(&mut self, t: f64) -> anyhow::Result<Option<String>> {
        self.poll(t)?;
        Ok(match self.tracker_lost_at {
            Some(lost) if t + 1e-9 >= lost + self.hold_s => Some(format!(
                "tracker lost: its liveliness token vanished at t = {lost:.2} s and no tracker came back; the plant held the last command for {:.2} s",
                self.hold_s
            )),
            _ => None,
        })
    }

    /// Hold the flight at a fault barrier until its condition holds (bounded by `timeout`).
    fn wait_for(&mut self, b: &FaultBarrier, t: f64, timeout: Duration) -> anyhow::Result<()> {
        let deadline = Instant::now() + timeout;
        let met = |s: &Self| match b.presence {
            Presence::Gone => !s.present.contains(&b.node),
            Presence::Back => s.present.contains(&b.node),
        };
        loop {
            self.poll(t)?;
            if met(self) {
                tracing::info!(t, barrier = %b, "fault barrier passed");
                return Ok(());
            }
            if Instant::now() >= deadline {
                bail!(
                    "plant: fault barrier {b} at t = {t:.3} s: the liveliness token of `{}` is still {} after {} s",
                    b.node,
                    match b.presence {
                        Presence::Gone => "there",
                        Presence::Back => "missing",
                    },
                    timeout.as_secs_f64()
                );
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

pub fn load_config(path: &std::path::Path) -> anyhow::Result<PlantConfig> {
    let cfg: PlantConfig = node::load_toml(path)?;
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(cfg)
}

/// Run the plant node until the flight ends. Errors name what failed.
///
/// The steps of `msgs/PROTOCOL.md`: load the settings and the vehicle, connect and declare,
/// join (liveliness, then `Start`), publish `Running`, take off (realtime: once the off-board
/// reference exists), fly step by step, then `PlantDone`, the final `NodeStatus`, and wait
/// for the launcher's `Stop`.
pub fn run(args: &PlantArgs) -> anyhow::Result<()> {
    let plant = load(args)?;
    let name = NodeName::new(SENDER)?;
    let bus = node::connect(&args.session, &args.connect)?;
    let mut node = PlantNode::declare(&bus, &name, args, plant)?;

    // 2. Start.
    tracing::info!(session = %args.session, "plant ready");
    let timeout = Duration::from_secs_f64(args.start_timeout_s);
    let _alive = match node::join(&bus, &name, &node.control, timeout)? {
        Joined::Started(alive) => alive,
        Joined::Stopped(reason) => {
            tracing::info!(%reason, "stopped before start");
            return Ok(());
        }
    };
    node.status_pub.put(NodeStatus::running(SENDER, 0.0))?;

    // 3. Lockstep (or realtime).
    node.take_off()?;
    let reason = node.fly()?;
    node.report_flight(&reason);

    // 4. The end of the flight, then stay until the launcher has what it needs (bounded).
    node.finish(reason)?;
    node::wait_for_stop(&node.control, Instant::now() + Duration::from_secs(5))?;
    Ok(())
}

/// The settings (`--config`, or the defaults) and the vehicle: the plant at step 0.
fn load(args: &PlantArgs) -> anyhow::Result<Plant> {
    let cfg = match &args.config {
        Some(p) => load_config(p)?,
        None => PlantConfig::default(),
    };
    let vehicle = Arc::new(match &args.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    });
    Plant::new(vehicle, cfg).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The plant on the bus: the simulator, its publishers and subscribers, the other nodes'
/// tokens, and the counts of the flight.
struct PlantNode<'a> {
    args: &'a PlantArgs,
    plant: Plant,
    sensors_pub: TypedPublisher<Sensors>,
    truth_pub: TypedPublisher<Truth>,
    done_pub: TypedPublisher<PlantDone>,
    status_pub: TypedPublisher<NodeStatus>,
    commands: TypedSubscriber<Command>,
    control: TypedSubscriber<SessionControl>,
    planner_status: TypedSubscriber<PlannerStatus>,
    tokens: Tokens,
    barriers: Barriers,
    step_timeout: Duration,
    /// Commands of other steps ignored, and non-finite ones refused.
    stale: u64,
    refused: u64,
    /// Wall time from Sensors(k) to Command(k), per lockstep step [µs].
    round_trips_us: Vec<f64>,
    /// Sensors frames sent again while waiting for a command.
    resent: u64,
    /// What the final `NodeStatus` reports (the tracker's loss, leaving the envelope).
    last_error: String,
}

/// How the wait for a step's command ended.
enum Waited {
    Command(Command),
    /// The tracker's token is gone: the last command stays held.
    TrackerGone,
    /// The launcher's `Stop`, with its reason.
    Stopped(String),
}

impl<'a> PlantNode<'a> {
    /// Start, step 1: the publishers, the subscribers and the liveliness watch; the checks
    /// of the options.
    fn declare(
        bus: &Bus,
        name: &NodeName,
        args: &'a PlantArgs,
        plant: Plant,
    ) -> anyhow::Result<Self> {
        let sensors_pub = bus.publisher(Topic::PlantSensors)?;
        let truth_pub = bus.publisher(Topic::PlantTruth)?;
        let done_pub = bus.publisher(Topic::PlantDone)?;
        let status_pub = bus.publisher(Topic::NodeStatus(name.clone()))?;
        let commands = bus.subscriber::<Command>(Topic::TrackerCommand)?;
        let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
        let planner_status = bus.subscriber::<PlannerStatus>(Topic::PlannerStatus)?;
        anyhow::ensure!(
            args.tracker_loss_hold_s.is_finite() && args.tracker_loss_hold_s >= 0.0,
            "--tracker-loss-hold-s must be >= 0, found {}",
            args.tracker_loss_hold_s
        );
        let step_timeout = Duration::from_secs_f64(args.step_timeout_s);
        let tokens = Tokens {
            watch: bus.watch_alive()?,
            present: Default::default(),
            tracker_lost_at: None,
            hold_s: args.tracker_loss_hold_s,
        };
        anyhow::ensure!(
            args.fault_barrier.is_empty() || args.realtime_speed.is_none(),
            "--fault-barrier is for lockstep sessions (a realtime plant never waits)"
        );
        Ok(PlantNode {
            args,
            plant,
            sensors_pub,
            truth_pub,
            done_pub,
            status_pub,
            commands,
            control,
            planner_status,
            tokens,
            barriers: Barriers::new(args.fault_barrier.clone()),
            step_timeout,
            stale: 0,
            refused: 0,
            round_trips_us: Vec::new(),
            resent: 0,
            last_error: String::new(),
        })
    }

    /// Realtime: take off once the off-board reference exists (request 0's status), as a
    /// vehicle would; in lockstep the tracker's gate does this.
    fn take_off(&mut self) -> anyhow::Result<()> {
        let args = self.args;
        if let Some(x) = args.realtime_speed {
            anyhow::ensure!(
                x.is_finite() && x > 0.0,
                "--realtime-speed must be > 0, found {x}"
            );
        }
        if args.realtime_speed.is_none() {
            return Ok(());
        }
        let deadline = Instant::now() + Duration::from_secs_f64(args.start_timeout_s);
        loop {
            match self
                .planner_status
                .recv_timeout(Duration::from_millis(50))?
            {
                Some(s) if s.request_id == 0 => return Ok(()),
                _ => {}
            }
            if Instant::now() >= deadline {
                bail!(
                    "plant: no off-board reference (planner/status request 0) within {} s",
                    args.start_timeout_s
                );
            }
        }
    }

    /// The flight, step by step, until its end; why it ended.
    fn fly(&mut self) -> anyhow::Result<String> {
        let wall_start = Instant::now();
        loop {
            let k = self.plant.step();
            self.publish_step()?;
            if self.plant.finished() {
                return Ok(format!(
                    "duration {} s flown",
                    self.plant.config().duration_s
                ));
            }
            if let Some(reason) = self.tokens.check(self.plant.time_s())? {
                self.last_error = reason.clone();
                return Ok(reason);
            }
            let stopped = match self.args.realtime_speed {
                Some(speed) => self.realtime_command(wall_start, speed)?,
                None => self.lockstep_command(k)?,
            };
            if let Some(reason) = stopped {
                return Ok(format!("stopped by the launcher: {reason}"));
            }
            if let Some(reason) = self.advance()? {
                return Ok(reason);
            }
        }
    }

    /// Sensors(k) and Truth(k). Sensors first: they start the step's chain (estimator,
    /// tracker, back here). At a fault barrier Truth(k) first, which tells the launcher to
    /// kill (or restart) the node, and Sensors(k) only once that has happened.
    fn publish_step(&mut self) -> anyhow::Result<()> {
        let due = self.barriers.take_due(self.plant.time_s());
        if due.is_empty() {
            self.sensors_pub.put(sensors_msg(&self.plant.sensors()))?;
            self.truth_pub.put(truth_msg(&self.plant.truth()))?;
        } else {
            self.truth_pub.put(truth_msg(&self.plant.truth()))?;
            for b in &due {
                self.tokens
                    .wait_for(b, self.plant.time_s(), self.step_timeout)?;
            }
            self.sensors_pub.put(sensors_msg(&self.plant.sensors()))?;
        }
        Ok(())
    }

    /// Realtime: the newest command, if any, then wait for the wall clock. `Some(reason)`:
    /// the launcher's `Stop`.
    fn realtime_command(
        &mut self,
        wall_start: Instant,
        speed: f64,
    ) -> anyhow::Result<Option<String>> {
        if let Some(reason) = node::stop_received(&self.control)? {
            return Ok(Some(reason));
        }
        let mut newest: Option<Command> = None;
        while let Some(c) = self.commands.try_recv()? {
            if newest.as_ref().is_none_or(|n| c.step >= n.step) {
                newest = Some(c);
            }
        }
        if let Some(c) = newest {
            self.apply(&c);
        }
        let due = wall_start
            + Duration::from_secs_f64((self.plant.time_s() + self.plant.config().step_s) / speed);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        Ok(None)
    }

    /// Lockstep: wait for Command(k) and hold it; without a tracker the last command stays
    /// held (zero-order hold). `Some(reason)`: the launcher's `Stop`.
    fn lockstep_command(&mut self, k: u64) -> anyhow::Result<Option<String>> {
        match self.wait_for_command(k)? {
            Waited::Command(cmd) => self.apply(&cmd),
            Waited::TrackerGone => {}
            Waited::Stopped(reason) => return Ok(Some(reason)),
        }
        Ok(None)
    }

    /// Wait for Command(k) (older steps are ignored), sending Sensors(k) again every
    /// `RESEND_AFTER` (lockstep retransmission).
    fn wait_for_command(&mut self, k: u64) -> anyhow::Result<Waited> {
        let deadline = Instant::now() + self.step_timeout;
        let mut sent = Instant::now();
        let published = sent;
        loop {
            if let Some(reason) = node::stop_received(&self.control)? {
                return Ok(Waited::Stopped(reason));
            }
            self.tokens.check(self.plant.time_s())?;
            if self.tokens.tracker_lost_at.is_some() {
                return Ok(Waited::TrackerGone);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!(
                    "plant: no Command for step {k} (t = {:.3} s) on tracker/command within {} s",
                    self.plant.time_s(),
                    self.args.step_timeout_s
                );
            }
            match self.commands.recv_timeout(left.min(RESEND_AFTER))? {
                Some(c) if c.step == k => {
                    self.round_trips_us
                        .push(published.elapsed().as_secs_f64() * 1e6);
                    return Ok(Waited::Command(c));
                }
                Some(c) if c.step < k => self.stale += 1,
                Some(c) => {
                    tracing::warn!(
                        step = c.step,
                        expected = k,
                        "command from the future ignored"
                    );
                    self.stale += 1;
                }
                // Nothing yet: send Sensors(k) again (lockstep retransmission). A sample
                // lost on the way — to the estimator, or its Estimate to the tracker, or the
                // Command back here — is sent again by the node that sent it when this
                // reaches it; while the planning gate holds the loop the copies are ignored.
                None if sent.elapsed() >= RESEND_AFTER => {
                    if self.sensors_pub.put_again()? {
                        self.resent += 1;
                    }
                    sent = Instant::now();
                }
                None => {}
            }
        }
    }

    /// Hold `c` over the step (a non-finite one is refused and counted).
    fn apply(&mut self, c: &Command) {
        if self.plant.apply(c.throttle, c.alpha_rad) == CommandOutcome::RejectedNonFinite {
            self.refused += 1;
        }
    }

    /// Integrate over the step; `Some(reason)` when the flight left the envelope.
    fn advance(&mut self) -> anyhow::Result<Option<String>> {
        match self.plant.advance() {
            Ok(()) => Ok(None),
            Err(PlantError::OutOfEnvelope { reason, .. }) => {
                self.last_error = reason.clone();
                Ok(Some(format!("left the envelope: {reason}")))
            }
            Err(e) => bail!("plant: {e}"),
        }
    }

    /// The flight's counts in the log.
    fn report_flight(&mut self, reason: &str) {
        let (stale, refused, resent) = (self.stale, self.refused, self.resent);
        if stale > 0 || refused > 0 {
            tracing::info!(stale, refused, "commands ignored");
        }
        let round_trips_us = &mut self.round_trips_us;
        if !round_trips_us.is_empty() {
            // Wall time from Sensors(k) to Command(k): the bus loop's latency (and, at the
            // planning gate, the regenerations).
            round_trips_us.sort_by(f64::total_cmp);
            let q =
                |p: f64| round_trips_us[((round_trips_us.len() - 1) as f64 * p).round() as usize];
            tracing::info!(
                steps = round_trips_us.len(),
                p50_us = q(0.5).round(),
                p90_us = q(0.9).round(),
                p99_us = q(0.99).round(),
                total_s = round_trips_us.iter().sum::<f64>() * 1e-6,
                "Sensors → Command round trips"
            );
        }
        if resent > 0 {
            tracing::info!(
                resent,
                "Sensors frames sent again while waiting for a command"
            );
        }
        tracing::info!(%reason, steps = self.plant.step(), "flight over");
    }

    /// `PlantDone` and the final `NodeStatus`, at the final time.
    fn finish(&mut self, reason: String) -> anyhow::Result<()> {
        let t_end = self.plant.time_s();
        self.done_pub.put(PlantDone {
            header: Header::new(SENDER, t_end),
            steps: self.plant.step(),
            final_time_s: t_end,
            reason,
        })?;
        let dropped = self.commands.dropped() + self.control.dropped();
        let last_error = std::mem::take(&mut self.last_error);
        self.status_pub
            .put(NodeStatus::finished(SENDER, t_end, dropped, last_error))?;
        Ok(())
    }
}
