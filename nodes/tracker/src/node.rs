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

//!
//! The protocol (joining, `Start` and `Stop`, the final status, retransmission) is the
//! runtime's (`ascent-runtime`); the loop's waits are the phases of [`steps`].

mod config;
mod inbox;
mod messages;
mod peers;
mod steps;

pub use config::{TrackerArgs, TrackerConfig};
pub use messages::{command_msg, eso_estimate, reference_from_msg};

use crate::Tracker;
use ascent_msgs::bus::AliveEvent;
use ascent_msgs::keys::Topic;
use ascent_msgs::{Estimate, ModelFactors, PlannerStatus, Reference, Sensors};
use ascent_runtime::{Finish, Outbox, Reaction, Resend, RuntimeError, StepNode, Wiring};
use std::time::Instant;
use steps::{StepError, TrackerNode};

pub const SENDER: &str = "tracker";

/// What the tracker listens to, as one stream.
pub enum Input {
    Estimate(Estimate),
    Factors(ModelFactors),
    /// Lockstep: the plant's step clock, for the steps without an estimate.
    Sensors(Sensors),
    Reference(Reference),
    Status(PlannerStatus),
    Alive(AliveEvent),
}

/// The node (`msgs/PROTOCOL.md`, run by `ascent-runtime`): load the settings and the
/// vehicle, wait for the off-board reference (the gate of step 0), then answer each step
/// with a `Command` until the launcher's `Stop`.
pub fn run(args: &TrackerArgs) -> Result<(), RuntimeError> {
    let (wiring, node) = build(args)?;
    ascent_runtime::run(&args.node, wiring, node)
}

/// The node and its wiring, ready for the runtime (a process of its own, [`run`], or a task
/// of a process that runs several, `ascent_runtime::run_shared`).
pub fn build(
    args: &TrackerArgs,
) -> Result<(Wiring<Input>, impl StepNode<Input = Input>), RuntimeError> {
    let (cfg, schedule, vehicle) = config::load(args)?;
    let tracker = Tracker::new(cfg.settings()).map_err(|e| args.node.setting_error(e))?;
    let mut wiring = Wiring::new(&args.node, SENDER)?;
    wiring.input(Topic::EstimatorEstimate, Input::Estimate)?;
    wiring.input(Topic::EstimatorFactors, Input::Factors)?;
    wiring.input(Topic::PlantSensors, Input::Sensors)?;
    wiring.input(Topic::PlannerReference, Input::Reference)?;
    wiring.input(Topic::PlannerStatus, Input::Status)?;
    wiring.liveliness(Input::Alive);
    let commands = wiring.output(Topic::TrackerCommand, Resend::WithStep)?;
    let timeout = args.node.step_timeout(TrackerNode::STEP_TIMEOUT_S)?;
    let node = TrackerNode::new(args, commands, timeout, schedule, vehicle, tracker);
    Ok((wiring, node))
}

impl StepNode for TrackerNode {
    type Input = Input;
    type Error = StepError;
    const START_TIMEOUT_S: f64 = 60.0;
    const STEP_TIMEOUT_S: f64 = 60.0;

    /// Lockstep: request 0 (the off-board reference) gates step 0.
    fn on_start(&mut self, out: &mut Outbox) -> Result<(), StepError> {
        self.advance(out).map(|_| ())
    }

    fn on_input(&mut self, input: Input, out: &mut Outbox) -> Result<Reaction, StepError> {
        self.take_in(input);
        self.advance(out)
    }

    /// Only between steps: the waits within a step have timeouts of their own.
    fn awaiting(&self) -> Option<String> {
        self.idle_awaiting()
    }

    fn wake_at(&self) -> Option<Instant> {
        self.phase_wake_at()
    }

    fn on_wake(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        self.woken()?;
        self.advance(out)
    }

    /// The final status says at how many steps the last command was held.
    fn finish(&mut self) -> Finish {
        self.final_words()
    }
}
