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
use anyhow::{bail, Context};
use ascent_model::Vehicle;
use ascent_msgs::bus::{wait_for_start, Bus, BusConfig, StartOutcome, RESEND_AFTER};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::{
    Command, Header, NodeState, NodeStatus, PlantDone, SessionAction, SessionControl,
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
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let cfg: PlantConfig =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(cfg)
}

/// Run the plant node until the flight ends. Errors name what failed.
pub fn run(args: &PlantArgs) -> anyhow::Result<()> {
    let cfg = match &args.config {
        Some(p) => load_config(p)?,
        None => PlantConfig::default(),
    };
    let vehicle = Arc::new(match &args.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    });
    let mut plant = Plant::new(vehicle, cfg).map_err(|e| anyhow::anyhow!("{e}"))?;

    let node = NodeName::new(SENDER)?;
    let bus = Bus::connect(BusConfig::client(&args.session, &args.connect)?)?;
    let mut sensors_pub = bus.publisher(Topic::PlantSensors)?;
    let mut truth_pub = bus.publisher(Topic::PlantTruth)?;
    let mut done_pub = bus.publisher(Topic::PlantDone)?;
    let mut status_pub = bus.publisher(Topic::NodeStatus(node.clone()))?;
    let commands = bus.subscriber::<Command>(Topic::TrackerCommand)?;
    let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
    let planner_status = bus.subscriber::<ascent_msgs::PlannerStatus>(Topic::PlannerStatus)?;
    anyhow::ensure!(
        args.tracker_loss_hold_s.is_finite() && args.tracker_loss_hold_s >= 0.0,
        "--tracker-loss-hold-s must be >= 0, found {}",
        args.tracker_loss_hold_s
    );
    let step_timeout = Duration::from_secs_f64(args.step_timeout_s);
    let mut tokens = Tokens {
        watch: bus.watch_alive()?,
        present: Default::default(),
        tracker_lost_at: None,
        hold_s: args.tracker_loss_hold_s,
    };
    anyhow::ensure!(
        args.fault_barrier.is_empty() || args.realtime_speed.is_none(),
        "--fault-barrier is for lockstep sessions (a realtime plant never waits)"
    );
    let mut barriers = Barriers::new(args.fault_barrier.clone());
    let _alive = bus.declare_alive(&node)?;
    tracing::info!(session = %args.session, "plant ready");

    // 2. Start.
    let timeout = Duration::from_secs_f64(args.start_timeout_s);
    if let StartOutcome::Stopped(reason) = wait_for_start(&control, SENDER, timeout)? {
        tracing::info!(%reason, "stopped before start");
        return Ok(());
    }
    status_pub.put(NodeStatus {
        header: Header::new(SENDER, 0.0),
        node: SENDER.into(),
        state: NodeState::Running,
        dropped_messages: 0,
        last_error: String::new(),
    })?;

    // 3. Lockstep (or realtime).
    if let Some(x) = args.realtime_speed {
        anyhow::ensure!(
            x.is_finite() && x > 0.0,
            "--realtime-speed must be > 0, found {x}"
        );
    }
    if args.realtime_speed.is_some() {
        // Realtime: take off once the off-board reference exists (request 0's status), as a
        // vehicle would; in lockstep the tracker's gate does this.
        let deadline = Instant::now() + timeout;
        loop {
            match planner_status.recv_timeout(Duration::from_millis(50))? {
                Some(s) if s.request_id == 0 => break,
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
    let wall_start = Instant::now();
    let mut stale = 0u64;
    let mut round_trips_us: Vec<f64> = Vec::new();
    let mut refused = 0u64;
    let mut resent = 0u64;
    let mut last_error = String::new();
    let reason = 'flight: loop {
        let k = plant.step();
        let due = barriers.take_due(plant.time_s());
        if due.is_empty() {
            // Sensors first: they start the step's chain (estimator, tracker, back here).
            sensors_pub.put(sensors_msg(&plant.sensors()))?;
            truth_pub.put(truth_msg(&plant.truth()))?;
        } else {
            // A fault barrier: Truth(k) tells the launcher to kill (or restart) the node;
            // Sensors(k) only once that has happened.
            truth_pub.put(truth_msg(&plant.truth()))?;
            for b in &due {
                tokens.wait_for(b, plant.time_s(), step_timeout)?;
            }
            sensors_pub.put(sensors_msg(&plant.sensors()))?;
        }
        if plant.finished() {
            break format!("duration {} s flown", plant.config().duration_s);
        }
        if let Some(reason) = tokens.check(plant.time_s())? {
            last_error = reason.clone();
            break reason;
        }
        if let Some(speed) = args.realtime_speed {
            // Realtime: the newest command, if any, then wait for the wall clock.
            if let Some(SessionControl {
                action: SessionAction::Stop { reason },
                ..
            }) = control.try_recv()?
            {
                break 'flight format!("stopped by the launcher: {reason}");
            }
            let mut newest: Option<Command> = None;
            while let Some(c) = commands.try_recv()? {
                if newest.as_ref().is_none_or(|n| c.step >= n.step) {
                    newest = Some(c);
                }
            }
            if let Some(c) = newest {
                if plant.apply(c.throttle, c.alpha_rad) == CommandOutcome::RejectedNonFinite {
                    refused += 1;
                }
            }
            let due = wall_start
                + Duration::from_secs_f64((plant.time_s() + plant.config().step_s) / speed);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            match plant.advance() {
                Ok(()) => continue,
                Err(PlantError::OutOfEnvelope { reason, .. }) => {
                    last_error = reason.clone();
                    break format!("left the envelope: {reason}");
                }
                Err(e) => bail!("plant: {e}"),
            }
        }
        let deadline = Instant::now() + step_timeout;
        let mut sent = Instant::now();
        let published = sent;
        let cmd = 'wait: loop {
            if let Some(SessionControl {
                action: SessionAction::Stop { reason },
                ..
            }) = control.try_recv()?
            {
                break 'flight format!("stopped by the launcher: {reason}");
            }
            tokens.check(plant.time_s())?;
            if tokens.tracker_lost_at.is_some() {
                break 'wait None;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!(
                    "plant: no Command for step {k} (t = {:.3} s) on tracker/command within {} s",
                    plant.time_s(),
                    args.step_timeout_s
                );
            }
            match commands.recv_timeout(left.min(RESEND_AFTER))? {
                Some(c) if c.step == k => {
                    round_trips_us.push(published.elapsed().as_secs_f64() * 1e6);
                    break Some(c);
                }
                Some(c) if c.step < k => stale += 1,
                Some(c) => {
                    tracing::warn!(
                        step = c.step,
                        expected = k,
                        "command from the future ignored"
                    );
                    stale += 1;
                }
                // Nothing yet: send Sensors(k) again (lockstep retransmission). A sample
                // lost on the way — to the estimator, or its Estimate to the tracker, or the
                // Command back here — is sent again by the node that sent it when this
                // reaches it; while the planning gate holds the loop the copies are ignored.
                None if sent.elapsed() >= RESEND_AFTER => {
                    if sensors_pub.put_again()? {
                        resent += 1;
                    }
                    sent = Instant::now();
                }
                None => {}
            }
        };
        // Without a tracker the last command stays held (zero-order hold).
        if let Some(cmd) = cmd {
            if plant.apply(cmd.throttle, cmd.alpha_rad) == CommandOutcome::RejectedNonFinite {
                refused += 1;
            }
        }
        match plant.advance() {
            Ok(()) => {}
            Err(PlantError::OutOfEnvelope { reason, .. }) => {
                last_error = reason.clone();
                break format!("left the envelope: {reason}");
            }
            Err(e) => bail!("plant: {e}"),
        }
    };
    if stale > 0 || refused > 0 {
        tracing::info!(stale, refused, "commands ignored");
    }
    if !round_trips_us.is_empty() {
        // Wall time from Sensors(k) to Command(k): the bus loop's latency (and, at the
        // planning gate, the regenerations).
        round_trips_us.sort_by(f64::total_cmp);
        let q = |p: f64| round_trips_us[((round_trips_us.len() - 1) as f64 * p).round() as usize];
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
    tracing::info!(%reason, steps = plant.step(), "flight over");
    let t_end = plant.time_s();
    done_pub.put(PlantDone {
        header: Header::new(SENDER, t_end),
        steps: plant.step(),
        final_time_s: t_end,
        reason: reason.clone(),
    })?;
    status_pub.put(NodeStatus {
        header: Header::new(SENDER, t_end),
        node: SENDER.into(),
        state: NodeState::Finished,
        dropped_messages: commands.dropped() + control.dropped(),
        last_error,
    })?;
    // 4. Stay until the launcher has what it needs (bounded).
    let linger = Instant::now() + Duration::from_secs(5);
    while Instant::now() < linger {
        if let Some(SessionControl {
            action: SessionAction::Stop { .. },
            ..
        }) = control.recv_timeout(linger.saturating_duration_since(Instant::now()))?
        {
            break;
        }
    }
    Ok(())
}
