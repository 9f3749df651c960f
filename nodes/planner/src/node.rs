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
//! Solves run on a thread of their own; the result comes back as one more input, so the node
//! keeps answering (`Stop`, the bus) while it solves. Estimates that arrive meanwhile are
//! taken in order once it is done (realtime: the newest, the others observed), so lockstep
//! waits for the plan exactly as before and realtime publishes the reference when the solve
//! finishes. Rejoining mid-flight: [`rejoin`].

mod answers;
mod config;
mod regeneration;
mod rejoin;

use crate::horizon::{PlanError, RecedingPlanner, Regeneration};
use crate::schedule::Schedule;
use crate::wire::SENDER;
use ascent_model::ScaleFactors;
use ascent_msgs::keys::Topic;
use ascent_msgs::{Command, Estimate, ModelFactors, PlannerStatus, Reference};
use ascent_runtime::{
    InputSender, InvalidOutput, Outbox, Output, Reaction, Resend, RuntimeError, StepNode, Wiring,
};
pub use config::PlannerArgs;
use std::collections::{BTreeMap, VecDeque};

pub enum Input {
    Estimate(Estimate),
    Factors(ModelFactors),
    Command(Command),
    /// A solve is done: the planner back from its thread, and what it solved.
    Solved(Box<(RecedingPlanner, Solve)>),
}

pub enum Solve {
    Offboard(Result<(), PlanError>),
    Regeneration {
        request: u64,
        t: f64,
        regeneration: Regeneration,
    },
    /// The carried work of a regeneration cut short, advanced in the idle time after it
    /// (`RecedingPlanner::advance_carried`); nothing is published.
    Advance,
}

#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error(transparent)]
    Publish(#[from] InvalidOutput),
    #[error("the off-board solve failed: {0}")]
    Offboard(#[source] PlanError),
    #[error("starting a solve's thread: {0}")]
    Thread(#[source] std::io::Error),
}

/// The node (`msgs/PROTOCOL.md`, run by `ascent-runtime`): load the settings and the
/// vehicle (rejoining, re-solve the off-board plan as the warm start), publish the off-board
/// reference (request 0), answer each due estimate with a regeneration until `Stop`.
pub fn run(args: &PlannerArgs) -> Result<(), RuntimeError> {
    let (wiring, node) = build(args)?;
    ascent_runtime::run(&args.node, wiring, node)
}

/// The node and its wiring, ready for the runtime (a process of its own, [`run`], or a task
/// of a process that runs several, `ascent_runtime::run_shared`).
pub fn build(
    args: &PlannerArgs,
) -> Result<(Wiring<Input>, impl StepNode<Input = Input>), RuntimeError> {
    let (settings, vehicle, schedule) = config::load(args)?;
    let mut planner = RecedingPlanner::new(vehicle, settings);
    if args.node.rejoin {
        rejoin::warm_start(&mut planner)?;
    }
    let mut wiring = Wiring::new(&args.node, SENDER)?;
    wiring.input(Topic::EstimatorEstimate, Input::Estimate)?;
    wiring.input(Topic::EstimatorFactors, Input::Factors)?;
    wiring.input(Topic::TrackerCommand, Input::Command)?;
    let node = PlannerNode {
        references: wiring.output(Topic::PlannerReference, Resend::WithStep)?,
        statuses: wiring.output(Topic::PlannerStatus, Resend::WithStep)?,
        results: wiring.sender(),
        planner: Some(planner),
        realtime: args.realtime,
        delay_s: args.schedule.delay_s,
        rejoin: args.node.rejoin,
        next_due: schedule
            .filter(|_| !args.node.rejoin)
            .map(|s| s.next_after(None)),
        schedule,
        joined: !args.node.rejoin,
        last_step: None,
        factors_at: BTreeMap::new(),
        commands_at: BTreeMap::new(),
        backlog: VecDeque::new(),
        due: None,
    };
    Ok((wiring, node))
}

/// The factors of a step (and whether the estimator has identified them).
type Factors = (ScaleFactors, bool);

struct PlannerNode {
    references: Output<Reference>,
    statuses: Output<PlannerStatus>,
    results: InputSender<Input>,
    /// `None` while a solve has it.
    planner: Option<RecedingPlanner>,
    realtime: bool,
    delay_s: f64,
    rejoin: bool,
    schedule: Option<Schedule>,
    /// The due time of the next regeneration; `None` once the schedule is over (or, joining
    /// mid-flight, until the first estimate sets it).
    next_due: Option<f64>,
    joined: bool,
    /// The step of the last estimate taken.
    last_step: Option<u64>,
    /// Factors by time and commands by step, so a regeneration uses exactly those of its
    /// step whatever order the samples arrive in (lockstep determinism).
    factors_at: BTreeMap<u64, Factors>,
    commands_at: BTreeMap<u64, Command>,
    /// Estimates not yet taken (they wait while a solve runs), and the due estimate waiting
    /// for its factors and command, with its request.
    backlog: VecDeque<Estimate>,
    due: Option<(u64, Estimate)>,
}

impl StepNode for PlannerNode {
    type Input = Input;
    type Error = StepError;
    const START_TIMEOUT_S: f64 = 60.0;
    const STEP_TIMEOUT_S: f64 = 30.0;
    /// An off-board solve that fails is reported (`Failed`) before the node exits.
    const REPORTS_FAILURE: bool = true;

    /// Request 0, solved on a thread of its own (rejoining: already solved, not published).
    fn on_start(&mut self, _out: &mut Outbox) -> Result<(), StepError> {
        if !self.rejoin {
            self.solve(|p| Solve::Offboard(p.cold_start(ScaleFactors::NOMINAL).map(|_| ())))?;
        }
        Ok(())
    }

    fn on_input(&mut self, input: Input, out: &mut Outbox) -> Result<Reaction, StepError> {
        match input {
            Input::Estimate(e) => self.backlog.push_back(e),
            Input::Factors(f) => self.take_factors(&f),
            Input::Command(c) => {
                self.commands_at.insert(c.step, c);
            }
            Input::Solved(done) => self.solved(*done, out)?,
        }
        self.go_on()
    }

    fn awaiting(&self) -> Option<String> {
        let (_, est) = self.due.as_ref()?;
        Some(format!(
            "ModelFactors for t = {} s on estimator/factors or Command for step {} on tracker/command",
            est.header.sim_time_s,
            est.step.saturating_sub(1)
        ))
    }
}
