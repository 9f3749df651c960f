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
//! finishes.
//!
//! Rejoining (`--rejoin`, a restart by the launcher mid-flight): a restarted planner has no
//! previous solution. It re-solves the off-board reference (the deterministic request 0, not
//! published again) as its warm start, and only then declares its liveliness token — so the
//! tracker's gate awaits only regenerations it will answer — and plans the next regeneration
//! due (from the current estimate, warm from that plan; the recovery continuation covers
//! factors far from nominal). Until then the tracker flies the last reference it has.

mod answers;
mod regeneration;

use crate::horizon::{PlanError, PlannerSettings, RecedingPlanner, Regeneration};
use crate::schedule::Schedule;
use crate::wire::SENDER;
use answers::{answer, offboard, Answer};
use ascent_model::{ScaleFactors, Vehicle};
use ascent_msgs::keys::Topic;
use ascent_msgs::{Command, Estimate, ModelFactors, PlannerStatus, Reference};
use ascent_runtime::{
    InputSender, InvalidOutput, NodeArgs, Outbox, Output, Reaction, Resend, StepNode, Wiring,
};
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

#[derive(clap::Args, Debug, Clone)]
pub struct PlannerArgs {
    // Session, router, `--config` (the fields of `PlannerSettings`), vehicle, timeouts
    // (`--step-timeout-s`: the wait for the factors and the command that go with a due
    // estimate, 30 s), `--rejoin` (re-solve the off-board plan as the warm start without
    // publishing it, then plan the regenerations due from the first estimate seen on).
    #[command(flatten)]
    pub node: NodeArgs,
    /// Regeneration period T_r [s] of simulated time; 0 disables regeneration.
    #[arg(long, default_value_t = 5.0)]
    pub period_s: f64,
    /// Planning delay d [s]: a reference planned from t_r applies from t_r + d.
    #[arg(long, default_value_t = 1.0)]
    pub delay_s: f64,
    /// An early first regeneration at this time [s] (see `schedule::Schedule`).
    #[arg(long)]
    pub first_s: Option<f64>,
    /// Realtime mode: plan from the newest estimate with the newest factors and command,
    /// without waiting for those of its step.
    #[arg(long)]
    pub realtime: bool,
}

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
pub fn run(args: &PlannerArgs) -> anyhow::Result<()> {
    let (wiring, node) = build(args)?;
    Ok(ascent_runtime::run(&args.node, wiring, node)?)
}

/// The node and its wiring, ready for the runtime (a process of its own, [`run`], or a task
/// of a process that runs several, `ascent_runtime::run_shared`).
pub fn build(args: &PlannerArgs) -> anyhow::Result<(Wiring<Input>, impl StepNode<Input = Input>)> {
    let (settings, vehicle, schedule) = load(args)?;
    let mut planner = RecedingPlanner::new(vehicle, settings);
    if args.node.rejoin {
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
        delay_s: args.delay_s,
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

/// The settings (`--config`, or the defaults), the checks of the options, the vehicle and
/// the regeneration schedule (none when `--period-s` is 0).
fn load(args: &PlannerArgs) -> anyhow::Result<(PlannerSettings, Arc<Vehicle>, Option<Schedule>)> {
    let settings: PlannerSettings = args.node.load_config()?;
    settings
        .validate()
        .map_err(|e| anyhow::anyhow!("planner settings: {e}"))?;
    let schedule = Schedule::from_options(args.period_s, args.delay_s, args.first_s)
        .map_err(|e| anyhow::anyhow!("planner: --{}: {}", e.key.replace('_', "-"), e.message))?;
    let vehicle = Arc::new(match &args.node.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    });
    Ok((settings, vehicle, schedule))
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

    /// Request 0, solved off the reactor (rejoining: already solved, not published).
    fn on_start(&mut self, _out: &mut Outbox) -> Result<(), StepError> {
        if !self.rejoin {
            self.solve(|p| Solve::Offboard(p.cold_start(ScaleFactors::NOMINAL).map(|_| ())))?;
        }
        Ok(())
    }

    fn on_input(&mut self, input: Input, out: &mut Outbox) -> Result<Reaction, StepError> {
        match input {
            Input::Estimate(e) => self.backlog.push_back(e),
            Input::Factors(f) => {
                let k = ScaleFactors {
                    thrust: f.k_thrust,
                    drag: f.k_drag,
                    lift: f.k_lift,
                };
                self.factors_at
                    .insert(f.header.sim_time_s.to_bits(), (k, f.converged));
            }
            Input::Command(c) => {
                self.commands_at.insert(c.step, c);
            }
            Input::Solved(done) => {
                let (planner, solve) = *done;
                let answer = match solve {
                    Solve::Offboard(r) => r
                        .map(|()| offboard(&planner))
                        .map_err(StepError::Offboard)?,
                    Solve::Regeneration {
                        request,
                        t,
                        regeneration,
                    } => answer(&planner, request, t, self.delay_s, regeneration),
                };
                self.planner = Some(planner);
                self.publish(answer, out)?;
            }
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

impl PlannerNode {
    /// `work` on the planner, on a thread of its own; its result comes back as an input.
    fn solve(
        &mut self,
        work: impl FnOnce(&mut RecedingPlanner) -> Solve + Send + 'static,
    ) -> Result<(), StepError> {
        let mut planner = self.planner.take().expect("no solve running");
        let results = self.results.clone();
        std::thread::Builder::new()
            .name("planner-solve".into())
            .spawn(move || {
                let solve = work(&mut planner);
                results.send(Input::Solved(Box::new((planner, solve))));
            })
            .map_err(StepError::Thread)?;
        Ok(())
    }

    fn publish(&mut self, a: Answer, out: &mut Outbox) -> Result<(), StepError> {
        if let Some(r) = a.reference {
            out.put(&self.references, r)?;
        }
        out.put(&self.statuses, a.status)?;
        if a.skipped {
            self.next_due = None;
        }
        Ok(())
    }
}
