//! The plant's flight as phases the runtime drives: the take-off (realtime), a step held
//! at fault barriers, the wait for Command(k) (lockstep), the hold without a tracker, the
//! pace by the wall clock (realtime), and the end of the flight.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use ascent_msgs::{Command, Header, PlannerStatus, PlantDone, Sensors, Truth};
use ascent_runtime::{Finish, InvalidOutput, Outbox, Output, Reaction};

use super::report::Counts;
use super::tokens::Tokens;
use super::Input;
use crate::barrier::{Barriers, FaultBarrier, Presence};
use crate::sim::{CommandOutcome, Plant, PlantError};
use crate::wire::{sensors_msg, truth_msg, SENDER};

/// What can end the plant's step (the runtime adds `plant: `).
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error(transparent)]
    Publish(#[from] InvalidOutput),
    /// The simulator failed (other than by leaving the envelope, which ends the flight).
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error("fault barrier {barrier} at t = {t_s:.3} s: the liveliness token of `{node}` is still {still} after {waited_s} s")]
    Barrier {
        barrier: FaultBarrier,
        node: String,
        t_s: f64,
        still: &'static str,
        waited_s: f64,
    },
    #[error("no off-board reference (planner/status request 0) within {waited_s} s")]
    NoReference { waited_s: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    Lockstep,
    /// Simulated time at `speed` × wall time.
    Realtime {
        speed: f64,
    },
}

pub struct Outputs {
    pub sensors: Output<Sensors>,
    pub truth: Output<Truth>,
    pub done: Output<PlantDone>,
}

/// Where the flight is.
enum Phase {
    /// Realtime: waiting for request 0's `PlannerStatus` until `deadline`.
    TakeOff { deadline: Instant },
    /// Lockstep: `Truth(k)` is out; `Sensors(k)` waits for these barriers' conditions, in
    /// order, the first's until `deadline`.
    Barrier {
        due: VecDeque<FaultBarrier>,
        deadline: Instant,
    },
    /// Lockstep: `Sensors(k)` went out at `since`; waiting for `Command(k)`.
    Command { since: Instant },
    /// Lockstep, the tracker gone: the last command stays held, the next step at once.
    Hold,
    /// Realtime: the next step at `due` by the wall clock.
    Pace { due: Instant },
    /// The flight is over (`PlantDone` queued).
    Over,
}

/// The simulator on the bus, where its flight is, and its counts.
pub struct PlantNode {
    plant: Plant,
    out: Outputs,
    mode: Mode,
    phase: Phase,
    tokens: Tokens,
    barriers: Barriers,
    step_timeout: Duration,
    start_timeout: Duration,
    /// Lockstep: commands that came outside the wait for one (at a barrier, in a hold).
    pending: VecDeque<Command>,
    /// Realtime: the newest command since the last step, flown from the next one.
    newest: Option<Command>,
    /// Realtime: the wall time of the take-off, the pace's origin.
    took_off: Option<Instant>,
    counts: Counts,
    /// What the final `NodeStatus` reports (the tracker's loss, leaving the envelope).
    last_error: String,
}

impl PlantNode {
    pub fn new(
        plant: Plant,
        out: Outputs,
        mode: Mode,
        tokens: Tokens,
        barriers: Barriers,
        step_timeout: Duration,
        start_timeout: Duration,
    ) -> Self {
        PlantNode {
            plant,
            out,
            mode,
            // Until `Start` (`start` sets the first phase).
            phase: Phase::Over,
            tokens,
            barriers,
            step_timeout,
            start_timeout,
            pending: VecDeque::new(),
            newest: None,
            took_off: None,
            counts: Counts::default(),
            last_error: String::new(),
        }
    }

    /// Start: `Running`, then step 0 (lockstep; the tracker's gate holds it) or the wait
    /// for the off-board reference (realtime: take off once it exists, as a vehicle would).
    pub fn start(&mut self, out: &mut Outbox) -> Result<(), StepError> {
        out.running(0.0)?;
        match self.mode {
            Mode::Lockstep => {
                // A flight over at step 0 ends at the first wake (`Phase::Over`).
                self.begin_step(out)?;
            }
            Mode::Realtime { .. } => {
                let deadline = Instant::now() + self.start_timeout;
                self.phase = Phase::TakeOff { deadline };
            }
        }
        Ok(())
    }

    pub fn take(&mut self, input: Input, out: &mut Outbox) -> Result<Reaction, StepError> {
        match input {
            Input::Command(c) => self.command(c, out),
            Input::PlannerStatus(s) => self.planner_status(s, out),
            Input::Alive(ev) => {
                self.tokens.take_in(ev, self.plant.time_s());
                match self.phase {
                    Phase::Barrier { .. } => self.pass_barriers(out),
                    // Without a tracker the last command stays held (zero-order hold).
                    Phase::Command { .. } if self.tokens.tracker_lost() => self.advance(out),
                    _ => Ok(Reaction::Ignored),
                }
            }
        }
    }

    pub fn awaited(&self) -> Option<String> {
        matches!(self.phase, Phase::Command { .. }).then(|| {
            format!(
                "Command for step {} (t = {:.3} s) on tracker/command",
                self.plant.step(),
                self.plant.time_s()
            )
        })
    }

    pub fn phase_wake_at(&self) -> Option<Instant> {
        match &self.phase {
            Phase::TakeOff { deadline } | Phase::Barrier { deadline, .. } => Some(*deadline),
            Phase::Pace { due } => Some(*due),
            // At once, after the inputs already queued (a tracker back, a Stop).
            Phase::Hold | Phase::Over => Some(Instant::now()),
            Phase::Command { .. } => None,
        }
    }

    pub fn woken(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        let now = Instant::now();
        match &self.phase {
            Phase::Hold | Phase::Pace { .. } => self.advance(out),
            Phase::Over => Ok(Reaction::Finished),
            Phase::TakeOff { deadline } if now >= *deadline => Err(StepError::NoReference {
                waited_s: self.start_timeout.as_secs_f64(),
            }),
            Phase::Barrier { due, deadline } if now >= *deadline => {
                let b = due
                    .front()
                    .expect("a barrier phase holds a barrier")
                    .clone();
                Err(StepError::Barrier {
                    node: b.node.clone(),
                    still: match b.presence {
                        Presence::Gone => "there",
                        Presence::Back => "missing",
                    },
                    barrier: b,
                    t_s: self.plant.time_s(),
                    waited_s: self.step_timeout.as_secs_f64(),
                })
            }
            _ => Ok(Reaction::Ignored),
        }
    }

    /// The launcher's `Stop` came first.
    pub fn stopped(&mut self, reason: &str, out: &mut Outbox) -> Result<(), StepError> {
        if !matches!(self.phase, Phase::Over) {
            self.end(format!("stopped by the launcher: {reason}"), out)?;
        }
        Ok(())
    }

    /// The final status, at the final time.
    pub fn final_words(&mut self) -> Finish {
        Finish {
            sim_time_s: self.plant.time_s(),
            last_error: std::mem::take(&mut self.last_error),
            // Refused (non-finite) commands are logged, not counted as dropped samples.
            refused: 0,
        }
    }

    fn command(&mut self, c: Command, out: &mut Outbox) -> Result<Reaction, StepError> {
        match (self.mode, &self.phase) {
            (Mode::Lockstep, Phase::Command { since }) => {
                let since = *since;
                self.answer(c, since, out)
            }
            (Mode::Lockstep, Phase::Over) => Ok(Reaction::Ignored),
            (Mode::Lockstep, _) => {
                self.pending.push_back(c);
                Ok(Reaction::Ignored)
            }
            (Mode::Realtime { .. }, _) => {
                if self.newest.as_ref().is_none_or(|n| c.step >= n.step) {
                    self.newest = Some(c);
                }
                Ok(Reaction::Ignored)
            }
        }
    }

    /// Lockstep: Command(k) is the step's; older (and future) steps are ignored.
    fn answer(
        &mut self,
        c: Command,
        since: Instant,
        out: &mut Outbox,
    ) -> Result<Reaction, StepError> {
        let k = self.plant.step();
        if c.step == k {
            self.counts.round_trip(since);
            self.apply(&c);
            return self.advance(out);
        }
        if c.step > k {
            tracing::warn!(
                step = c.step,
                expected = k,
                "command from the future ignored"
            );
        }
        self.counts.stale += 1;
        Ok(Reaction::Ignored)
    }

    fn planner_status(
        &mut self,
        s: PlannerStatus,
        out: &mut Outbox,
    ) -> Result<Reaction, StepError> {
        if s.request_id == 0 && matches!(self.phase, Phase::TakeOff { .. }) {
            self.took_off = Some(Instant::now());
            return self.begin_step(out);
        }
        Ok(Reaction::Ignored)
    }

    /// Step k: Sensors(k) and Truth(k). Sensors first: they start the step's chain
    /// (estimator, tracker, back here). At a fault barrier Truth(k) first, which tells the
    /// launcher to kill (or restart) the node, and Sensors(k) only once that has happened.
    fn begin_step(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        let due = self.barriers.take_due(self.plant.time_s());
        if due.is_empty() {
            out.put(&self.out.sensors, sensors_msg(&self.plant.sensors()))?;
            out.put(&self.out.truth, truth_msg(&self.plant.truth()))?;
            return self.stepped(out);
        }
        out.put(&self.out.truth, truth_msg(&self.plant.truth()))?;
        let deadline = Instant::now() + self.step_timeout;
        self.phase = Phase::Barrier {
            due: due.into(),
            deadline,
        };
        self.pass_barriers(out)
    }

    /// The barriers whose condition holds are passed, each waited for `--step-timeout-s`
    /// from the one before; once all are, Sensors(k).
    fn pass_barriers(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        let t = self.plant.time_s();
        let Phase::Barrier { due, deadline } = &mut self.phase else {
            return Ok(Reaction::Ignored);
        };
        while let Some(b) = due.front() {
            if !self.tokens.meets(b) {
                return Ok(Reaction::Ignored);
            }
            tracing::info!(t, barrier = %b, "fault barrier passed");
            due.pop_front();
            *deadline = Instant::now() + self.step_timeout;
        }
        out.put(&self.out.sensors, sensors_msg(&self.plant.sensors()))?;
        self.stepped(out)
    }

    /// Sensors(k) is out: the end of the flight, or what step k waits for.
    fn stepped(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        let t = self.plant.time_s();
        if self.plant.finished() {
            let reason = format!("duration {} s flown", self.plant.config().duration_s);
            return self.end(reason, out);
        }
        if let Some(reason) = self.tokens.hold_over(t) {
            self.last_error = reason.clone();
            return self.end(reason, out);
        }
        match self.mode {
            Mode::Realtime { speed } => {
                if let Some(c) = self.newest.take() {
                    self.apply(&c);
                }
                let took_off = self.took_off.expect("a realtime flight has taken off");
                let next_s = t + self.plant.config().step_s;
                self.phase = Phase::Pace {
                    due: took_off + Duration::from_secs_f64(next_s / speed),
                };
            }
            Mode::Lockstep if self.tokens.tracker_lost() => self.phase = Phase::Hold,
            Mode::Lockstep => {
                let since = Instant::now();
                self.phase = Phase::Command { since };
                // The commands that came before the wait, in order, as the blocking plant
                // read them from its queue.
                while let Some(c) = self.pending.pop_front() {
                    let reaction = self.answer(c, since, out)?;
                    if reaction != Reaction::Ignored {
                        return Ok(reaction);
                    }
                }
            }
        }
        Ok(Reaction::Stepped)
    }

    /// Hold `c` over the step (a non-finite one is refused and counted).
    fn apply(&mut self, c: &Command) {
        if self.plant.apply(c.throttle, c.alpha_rad) == CommandOutcome::RejectedNonFinite {
            self.counts.refused += 1;
        }
    }

    /// Integrate over the step and begin the next, or end the flight out of the envelope.
    fn advance(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        match self.plant.advance() {
            Ok(()) => self.begin_step(out),
            Err(PlantError::OutOfEnvelope { reason, .. }) => {
                self.last_error = reason.clone();
                self.end(format!("left the envelope: {reason}"), out)
            }
            Err(e) => Err(e.into()),
        }
    }

    /// The end of the flight: the counts in the log and `PlantDone`, at the final time; the
    /// runtime publishes the final status next.
    fn end(&mut self, reason: String, out: &mut Outbox) -> Result<Reaction, StepError> {
        self.counts.log(&reason, self.plant.step());
        let t_end = self.plant.time_s();
        self.phase = Phase::Over;
        out.put(
            &self.out.done,
            PlantDone {
                header: Header::new(SENDER, t_end),
                steps: self.plant.step(),
                final_time_s: t_end,
                reason,
            },
        )?;
        Ok(Reaction::Finished)
    }
}
