//! The plant as a bus node, the lockstep driver (`msgs/PROTOCOL.md`, docs/design.md):
//!
//! - for k = 0, 1, …: publish `Sensors(k)` and `Truth(k)`, wait for the `Command` with
//!   `step == k` (older steps are ignored, corrupt samples counted and dropped by the
//!   runtime; `Sensors(k)` goes out again every `RESEND_AFTER` meanwhile), hold it over
//!   [t_k, t_k+1] and integrate. Realtime (`--realtime-speed`): take off once the off-board
//!   reference exists, pace simulated time by the wall clock, fly the newest command, never
//!   wait;
//! - if the tracker's liveliness token vanishes, hold the last command for
//!   `--tracker-loss-hold-s` of simulated time (a tracker back within it is waited for
//!   again), then end the flight naming the tracker. At a fault barrier (`--fault-barrier`,
//!   lockstep `[faults] kill`) publish `Truth(k)` first and `Sensors(k)` only once the killed
//!   node's token has vanished, or the restarted node's is back ([`crate::barrier`]);
//! - the plant ends the flight itself (its duration flown, the envelope left, the tracker
//!   lost) with `PlantDone` and its final status before the launcher's `Stop`
//!   ([`Reaction::Finished`](ascent_runtime::Reaction::Finished)); a `Stop` that comes first
//!   ends it with `PlantDone` too.
//!
//! The protocol (joining, `Start` and `Stop`, the timeouts, the resend, the final status) is
//! the runtime's (`ascent-runtime`); the phases of a step are in [`steps`].

mod report;
mod setup;
mod steps;
mod tokens;

pub use steps::StepError;

use crate::barrier::{Barriers, FaultBarrier};
use crate::wire::SENDER;
use ascent_msgs::bus::AliveEvent;
use ascent_msgs::keys::Topic;
use ascent_msgs::{Command, PlannerStatus};
use ascent_runtime::{Finish, NodeArgs, Outbox, Reaction, Resend, RuntimeError, StepNode, Wiring};
use std::time::Instant;
use steps::{Mode, Outputs, PlantNode};
use tokens::Tokens;

#[derive(clap::Args, Debug, Clone)]
pub struct PlantArgs {
    // Session, router, `--config` (the fields of `PlantConfig`), vehicle, timeouts
    // (`--start-timeout-s`: `Start` and, realtime, the off-board reference, 30 s;
    // `--step-timeout-s`: each step's command and each fault barrier, 10 s).
    #[command(flatten)]
    pub node: NodeArgs,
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

/// What the plant listens to, as one stream.
pub enum Input {
    Command(Command),
    /// Realtime only: request 0's status is the take-off.
    PlannerStatus(PlannerStatus),
    Alive(AliveEvent),
}

/// The node (`msgs/PROTOCOL.md`, run by `ascent-runtime`): load the settings and the
/// vehicle, then fly from `Start` to the end of the flight and the launcher's `Stop`.
pub fn run(args: &PlantArgs) -> Result<(), RuntimeError> {
    let (wiring, node) = build(args)?;
    ascent_runtime::run(&args.node, wiring, node)
}

/// The node and its wiring, ready for the runtime (a process of its own, [`run`], or a task
/// of a process that runs several, `ascent_runtime::run_shared`).
pub fn build(
    args: &PlantArgs,
) -> Result<(Wiring<Input>, impl StepNode<Input = Input>), RuntimeError> {
    let (plant, mode) = setup::load(args)?;
    let mut wiring = Wiring::new(&args.node, SENDER)?;
    wiring.input(Topic::TrackerCommand, Input::Command)?;
    if let Mode::Realtime { .. } = mode {
        // In lockstep the tracker's gate holds step 0 until the off-board reference.
        wiring.input(Topic::PlannerStatus, Input::PlannerStatus)?;
    }
    wiring.liveliness(Input::Alive);
    let outputs = Outputs {
        // Sensors(k) is what the wait for Command(k) sends again; the others never.
        sensors: wiring.output(Topic::PlantSensors, Resend::WithStep)?,
        truth: wiring.output(Topic::PlantTruth, Resend::Never)?,
        done: wiring.output(Topic::PlantDone, Resend::Never)?,
    };
    let node = PlantNode::new(
        plant,
        outputs,
        mode,
        Tokens::new(args.tracker_loss_hold_s),
        Barriers::new(args.fault_barrier.clone()),
        args.node.step_timeout(PlantNode::STEP_TIMEOUT_S)?,
        args.node.start_timeout(PlantNode::START_TIMEOUT_S)?,
    );
    tracing::info!(session = %args.node.session, "plant ready");
    Ok((wiring, node))
}

impl StepNode for PlantNode {
    type Input = Input;
    type Error = StepError;
    const START_TIMEOUT_S: f64 = 30.0;
    const STEP_TIMEOUT_S: f64 = 10.0;
    /// Waiting for Command(k), Sensors(k) again every `RESEND_AFTER`.
    const RESEND_WHILE_WAITING: bool = true;

    /// `Running`, then step 0 (lockstep) or the wait for the off-board reference.
    fn on_start(&mut self, out: &mut Outbox) -> Result<(), StepError> {
        self.start(out)
    }

    fn on_input(&mut self, input: Input, out: &mut Outbox) -> Result<Reaction, StepError> {
        self.take(input, out)
    }

    /// Only Command(k): the barriers and the take-off bound their waits themselves.
    fn awaiting(&self) -> Option<String> {
        self.awaited()
    }

    fn wake_at(&self) -> Option<Instant> {
        self.phase_wake_at()
    }

    fn on_wake(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        self.woken(out)
    }

    /// The launcher ended the flight: `PlantDone` before the final status.
    fn on_stop(&mut self, reason: &str, out: &mut Outbox) -> Result<(), StepError> {
        self.stopped(reason, out)
    }

    fn finish(&mut self) -> Finish {
        self.final_words()
    }
}
