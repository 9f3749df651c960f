//! The tracker's loop as phases, each a wait that its inputs or its own clock end: the
//! off-board gate, then per step k its estimate, its factors, the planning gate and (planner
//! gone) the pace, then `Command(k)`. [`TrackerNode::advance`] goes through the phases as far
//! as what has arrived allows.

use super::inbox::Inbox;
use super::messages::{command_msg, eso_estimate, factors, held_command};
use super::peers::{Lost, Peers, STOP_GRACE};
use super::{Input, TrackerArgs};
use crate::Tracker;
use ascent_model::schedule::Schedule;
use ascent_model::{ScaleFactors, Vehicle};
use ascent_msgs::{Command, Estimate, EstimatorStatus, PlanOutcome};
use ascent_runtime::{Finish, InvalidOutput, Outbox, Output, Reaction};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Lockstep, planner gone: the loop is paced at real time for at most this much flight [s],
/// so that a planner restart costs the flight about the time it would cost in reality
/// (unpaced, lockstep runs ~15× real time and flew half a minute on an old reference while a
/// restarted planner re-solved its warm start).
const PLANNER_LOSS_PACE_S: f64 = 10.0;

#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error(transparent)]
    Publish(#[from] InvalidOutput),
    #[error("no Estimate for step {k} (t = {t} s) on estimator/estimate within {waited:?}")]
    NoEstimate { k: u64, t: f64, waited: Duration },
    #[error("no ModelFactors for t = {t} s on estimator/factors within {waited:?}")]
    NoFactors { t: f64, waited: Duration },
}

/// What the loop waits for now.
enum Phase {
    /// Lockstep: request 0, the off-board reference, before step 0.
    Offboard,
    /// The next step's estimate or (lockstep) frame.
    Idle,
    /// The step's estimate: long while the estimator is there, `--estimate-grace-s` while
    /// it is gone.
    Estimate { was_there: bool },
    /// The estimator's token vanished during that wait: at the end of a session it exits
    /// before the launcher's `Stop` arrives, so a moment passes before the loss counts.
    LossGrace { until: Instant },
    /// The factors of the step's time.
    Factors,
    /// The planning gate (lockstep): not past t_r + d before request n is resolved.
    Gate,
    /// Planner gone: the command goes out at real time.
    Pace { cmd: Command, at: Instant },
}

/// How a wait of the planning gate ended.
enum Gate {
    Resolved(PlanOutcome),
    /// Not resolved, and not waited for any longer (planner gone, timeout).
    Released,
}

/// The step in flight: its number and time, and what it flies on.
struct Step {
    k: u64,
    t: f64,
    est: Option<Estimate>,
    factors: Option<ScaleFactors>,
}

pub struct TrackerNode {
    commands: Output<Command>,
    vehicle: Vehicle,
    tracker: Tracker,
    schedule: Option<Schedule>,
    /// Lockstep: the planning gate holds the loop (off with `--no-gate`, realtime).
    gate: bool,
    delay_s: f64,
    timeout: Duration,
    grace: Duration,
    inbox: Inbox,
    peers: Peers,
    phase: Phase,
    /// When the current wait began.
    since: Instant,
    step: Option<Step>,
    /// Factors by time, not yet used.
    factors_at: BTreeMap<u64, ScaleFactors>,
    /// The due time of the next regeneration, and the requests (n, t_r) the gate awaits.
    next_due: Option<f64>,
    pending: Vec<(u64, f64)>,
    /// Lockstep: sensor frames (step → time) and estimates (step → estimate) not yet used.
    frames: BTreeMap<u64, f64>,
    ests: BTreeMap<u64, Estimate>,
    next_k: u64,
    /// Steps flown on a held command (no estimate).
    held: u64,
    /// What the inputs and wake-ups since the last reaction did.
    stepped: bool,
    repeat: bool,
}

impl TrackerNode {
    pub fn new(
        args: &TrackerArgs,
        commands: Output<Command>,
        timeout: Duration,
        schedule: Option<Schedule>,
        vehicle: Vehicle,
        tracker: Tracker,
    ) -> Self {
        let gate = !args.no_gate;
        TrackerNode {
            commands,
            vehicle,
            tracker,
            next_due: schedule.map(|s| s.next_after(None)),
            schedule,
            gate,
            delay_s: args.schedule.delay_s,
            timeout,
            grace: Duration::from_secs_f64(args.estimate_grace_s),
            inbox: Inbox::new(args.reference_delay_s),
            peers: Peers::new(),
            phase: if gate { Phase::Offboard } else { Phase::Idle },
            since: Instant::now(),
            step: None,
            factors_at: BTreeMap::new(),
            pending: Vec::new(),
            frames: BTreeMap::new(),
            ests: BTreeMap::new(),
            next_k: 0,
            held: 0,
            stepped: false,
            repeat: false,
        }
    }

    /// Keep what arrived for the phase that uses it. A copy of the estimate just answered
    /// (lockstep) asks for the command again: it may have been lost.
    pub(super) fn take_in(&mut self, input: Input) {
        match input {
            Input::Estimate(e) if e.step >= self.next_k => {
                self.ests.insert(e.step, e);
            }
            Input::Estimate(e) => self.repeat |= self.gate && e.step + 1 == self.next_k,
            Input::Factors(f) => {
                self.factors_at
                    .insert(f.header.sim_time_s.to_bits(), factors(&f));
            }
            Input::Sensors(f) if self.gate && f.step >= self.next_k => {
                self.frames.insert(f.step, f.header.sim_time_s);
            }
            Input::Sensors(_) => {}
            Input::Reference(r) => self.inbox.reference(r),
            Input::Status(s) => self.inbox.status(s),
            Input::Alive(ev) => self.peers.queue(ev),
        }
    }

    /// Through the phases as far as what has arrived allows.
    pub(super) fn advance(&mut self, out: &mut Outbox) -> Result<Reaction, StepError> {
        loop {
            let next = match &self.phase {
                Phase::Offboard => self.resolve(0, 0.0).map(|_| self.flying()),
                Phase::Idle => self.first_known_step().map(|(k, t)| self.begin_step(k, t)),
                &Phase::Estimate { was_there } => self.estimate_came(was_there),
                Phase::LossGrace { .. } => None,
                Phase::Factors => self.factors_came(),
                Phase::Gate => self.pass_gate(),
                &Phase::Pace { at, .. } if Instant::now() < at => None,
                Phase::Pace { .. } => {
                    let Phase::Pace { cmd, .. } = std::mem::replace(&mut self.phase, Phase::Idle)
                    else {
                        unreachable!()
                    };
                    self.publish(cmd, out)?;
                    Some(Phase::Idle)
                }
            };
            match next {
                Some(p) => self.enter(p),
                None => break,
            }
        }
        let reaction = if self.stepped {
            Reaction::Stepped
        } else if self.repeat {
            Reaction::Repeat
        } else {
            Reaction::Ignored
        };
        (self.stepped, self.repeat) = (false, false);
        Ok(reaction)
    }

    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.since = Instant::now();
    }

    /// The step deadline's wait: between steps only.
    pub(super) fn idle_awaiting(&self) -> Option<String> {
        matches!(self.phase, Phase::Idle).then(|| {
            format!(
                "Estimate on estimator/estimate{} for step {}",
                if self.gate {
                    " nor Sensors on plant/sensors"
                } else {
                    ""
                },
                self.next_k
            )
        })
    }

    pub(super) fn phase_wake_at(&self) -> Option<Instant> {
        match &self.phase {
            Phase::Idle => None,
            Phase::Estimate { .. } if self.peers.estimator_lost_at.is_some() => {
                Some(self.since + self.grace)
            }
            Phase::Offboard | Phase::Estimate { .. } | Phase::Factors | Phase::Gate => {
                Some(self.since + self.timeout)
            }
            &Phase::LossGrace { until } => Some(until),
            &Phase::Pace { at, .. } => Some(at),
        }
    }

    /// A wait's own clock ran out.
    pub(super) fn woken(&mut self) -> Result<(), StepError> {
        let (k, t) = self.step.as_ref().map_or((0, 0.0), |s| (s.k, s.t));
        match self.phase {
            Phase::Offboard => {
                if self.resolve(0, 0.0).is_none() {
                    self.gate_timed_out(0, 0.0);
                }
                let p = self.flying();
                self.enter(p);
            }
            Phase::Estimate { was_there } => {
                self.peers.poll(t);
                let lost = self.peers.estimator_lost_at.is_some();
                if was_there && lost {
                    self.enter(Phase::LossGrace {
                        until: Instant::now() + STOP_GRACE,
                    });
                } else if lost && self.since.elapsed() >= self.grace {
                    let p = self.after_estimate(None);
                    self.enter(p);
                } else if !lost && self.since.elapsed() >= self.timeout {
                    return Err(StepError::NoEstimate {
                        k,
                        t,
                        waited: self.timeout,
                    });
                }
            }
            Phase::LossGrace { .. } => {
                self.peers.report(Lost::Estimator);
                let est = self.step.as_mut().and_then(|s| s.est.take());
                let p = self.after_estimate(est);
                self.enter(p);
            }
            Phase::Factors => {
                return Err(StepError::NoFactors {
                    t,
                    waited: self.timeout,
                })
            }
            Phase::Gate => {
                let (n, _) = self.pending[0];
                let gate = self.resolve(n, t).unwrap_or_else(|| {
                    self.gate_timed_out(n, t);
                    Gate::Released
                });
                self.gate_passed(gate);
                self.since = Instant::now();
            }
            Phase::Idle | Phase::Pace { .. } => {}
        }
        Ok(())
    }

    /// Past the off-board gate: the steps begin (and the step deadline with them).
    fn flying(&mut self) -> Phase {
        self.stepped = true;
        Phase::Idle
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

    /// Step k at t_k: the tokens, then its estimate (at hand, or waited for).
    fn begin_step(&mut self, k: u64, t: f64) -> Phase {
        self.peers.step = k as i64;
        self.peers.poll(t);
        self.peers.settle_losses();
        let est = self.ests.remove(&k);
        self.step = Some(Step {
            k,
            t,
            est: None,
            factors: None,
        });
        match est {
            Some(e) => self.after_estimate(Some(e)),
            None => Phase::Estimate {
                was_there: self.peers.estimator_lost_at.is_none(),
            },
        }
    }

    /// The wait for the step's estimate, after an input: the estimate, or the estimator's
    /// loss (a token that vanished during the wait).
    fn estimate_came(&mut self, was_there: bool) -> Option<Phase> {
        let (k, t) = self.step.as_ref().map(|s| (s.k, s.t))?;
        let est = self.ests.remove(&k);
        self.peers.poll(t);
        if was_there && self.peers.estimator_lost_at.is_some() {
            if let Some(s) = self.step.as_mut() {
                s.est = est;
            }
            return Some(Phase::LossGrace {
                until: Instant::now() + STOP_GRACE,
            });
        }
        est.map(|e| self.after_estimate(Some(e)))
    }

    /// The step's estimate, if any to fly on: one that is (re)initialising has no values to
    /// fly on, and the step is held as if none had come.
    fn after_estimate(&mut self, est: Option<Estimate>) -> Phase {
        let t = self.step.as_ref().map_or(0.0, |s| s.t);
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
        let est = est.filter(|e| e.status != EstimatorStatus::Initialising);
        let flies = est.is_some();
        if let Some(s) = self.step.as_mut() {
            s.est = est;
        }
        if flies {
            Phase::Factors
        } else {
            self.after_factors()
        }
    }

    /// The factors of the step's time (the older ones are let go).
    fn factors_came(&mut self) -> Option<Phase> {
        let s = self.step.as_mut()?;
        s.factors = Some(*self.factors_at.get(&s.t.to_bits())?);
        Some(self.after_factors())
    }

    /// The schedule, then the gate.
    fn after_factors(&mut self) -> Phase {
        let (t, has_estimate) = self
            .step
            .as_ref()
            .map_or((0.0, false), |s| (s.t, s.est.is_some()));
        self.factors_at.retain(|&bits, _| f64::from_bits(bits) > t);
        self.schedule_regeneration(has_estimate, t);
        if self.gate && self.peers.planner_since.is_none() && !self.pending.is_empty() {
            self.peers.report(Lost::Planner);
            tracing::warn!(pending = ?self.pending, "the planner is gone: regenerations released");
            self.pending.clear();
        }
        Phase::Gate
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

    /// The planning gate: every request due by t_k resolved, then the command.
    fn pass_gate(&mut self) -> Option<Phase> {
        let t = self.step.as_ref()?.t;
        while let Some(&(n, tr)) = self.pending.first() {
            if !self.gate || t + 1e-9 < tr + self.delay_s {
                break;
            }
            let gate = self.resolve(n, t)?;
            self.gate_passed(gate);
            self.since = Instant::now();
        }
        Some(self.command())
    }

    /// Request n resolved (its status, and its reference if it converged), or released
    /// because the planner is gone; `None`: still waited for.
    fn resolve(&mut self, n: u64, t: f64) -> Option<Gate> {
        self.inbox.drain(&mut self.tracker, t);
        if let Some(o) = self.inbox.resolved(n) {
            return Some(Gate::Resolved(o));
        }
        self.peers.poll(t);
        if self.peers.planner_since.is_none() {
            // Regenerations are still due: not the end of the session.
            self.peers.report(Lost::Planner);
            tracing::warn!(
                request = n,
                t,
                "planning gate: the planner is gone; request released, flying on with the reference in force"
            );
            return Some(Gate::Released);
        }
        None
    }

    fn gate_timed_out(&self, n: u64, t: f64) {
        tracing::warn!(
            request = n,
            t,
            "planning gate: no PlannerStatus/Reference for request {n} on planner/status within {} s; flying on with the reference in force",
            self.timeout.as_secs_f64()
        );
    }

    fn gate_passed(&mut self, gate: Gate) {
        match gate {
            Gate::Resolved(PlanOutcome::Skipped) => {
                self.next_due = None;
                self.pending.clear();
            }
            Gate::Released if self.peers.planner_since.is_none() => self.pending.clear(),
            Gate::Resolved(_) | Gate::Released => {
                self.pending.remove(0);
            }
        }
    }

    /// `Command(k)`: the tracking law's, or the last command held (no estimate); lockstep
    /// with the planner gone, at real time for the first `PLANNER_LOSS_PACE_S` of flight.
    fn command(&mut self) -> Phase {
        let Step { k, t, est, factors } = self.step.take().expect("a step in flight");
        self.inbox.drain(&mut self.tracker, t);
        let cmd = match (est, factors) {
            (Some(e), Some(f)) => {
                let out = self
                    .tracker
                    .step(&self.vehicle, t, &eso_estimate(&e), e.mass_kg, &f);
                command_msg(k, t, &out)
            }
            _ => {
                self.held += 1;
                held_command(k, t, self.tracker.last_command())
            }
        };
        let mut at = Instant::now();
        if let (true, Some((t0, w0))) = (self.gate, self.peers.planner_lost) {
            if t - t0 < PLANNER_LOSS_PACE_S {
                at = at.max(w0 + Duration::from_secs_f64(t - t0));
            }
        }
        Phase::Pace { cmd, at }
    }

    fn publish(&mut self, cmd: Command, out: &mut Outbox) -> Result<(), StepError> {
        self.next_k = cmd.step + 1;
        out.put(&self.commands, cmd)?;
        let next_k = self.next_k;
        self.frames.retain(|&s, _| s >= next_k);
        self.ests.retain(|&s, _| s >= next_k);
        self.stepped = true;
        Ok(())
    }

    /// Stop: at how many steps the last command was held, and the references refused.
    pub(super) fn final_words(&mut self) -> Finish {
        for (who, t, _) in &self.peers.unreported {
            tracing::debug!(?who, t, "left at the end of the session");
        }
        let held = self.held;
        if held > 0 {
            tracing::warn!(held, "steps flown on a held command (no estimate)");
        }
        Finish {
            sim_time_s: 0.0,
            last_error: if held > 0 {
                format!("held the last command at {held} steps without an estimate")
            } else {
                String::new()
            },
            refused: self.inbox.rejected,
        }
    }
}
