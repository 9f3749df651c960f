//! A node's flight, from `Start` to its end: every input, the node's own wake-ups and the
//! runtime's timers as one queue of events, stepped by whichever thread delivers an event
//! ([`Core::deliver`]).
//!
//! An input is stepped where it arrives, on Zenoh's receiving thread, and the answer is
//! published from there: no hand-over to the node's task on the way (a thread wake-up
//! each, which on two cores cost more than the bus's own hop; `docs/results.md`, session
//! 28). One thread steps at a time; a thread that delivers while another steps leaves its
//! event in the queue for that one, so events are stepped in the order they were
//! delivered, and a node whose answer comes straight back to it in the same thread (nodes
//! of one process, where Zenoh delivers locally in the publisher's thread) loops instead
//! of recursing. `Stop` is delivered by its subscriber's callback too, so that a thread
//! that keeps stepping (in one process the whole loop can run in the thread that delivered
//! `Start`, the node's task) sees it in order. The node's task only waits: for `Start`, the
//! node's own inputs (a solve's result), the timers, and the end.

use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use ascent_msgs::bus::RESEND_AFTER;
use tokio::sync::Notify;

use crate::error::RuntimeError;
use crate::io::Publishers;
use crate::step::{Reaction, StepNode};
use crate::wiring::Outbox;

/// What a flight is fed.
pub(crate) enum Event<I> {
    /// `Start` has come (or the node rejoins, `drop_pending`: what came before is dropped).
    Start {
        drop_pending: bool,
    },
    Input(I),
    /// A time the task slept toward ([`Core::next_timer`]) has passed: the node's wake-up,
    /// the resend or the step deadline, whichever is due.
    Tick,
    /// The launcher's `Stop`, with its reason.
    Stop(String),
}

/// How the flight ended for the node.
pub(crate) enum End {
    Stop(String),
    /// The node's own [`Reaction::Finished`].
    Finished,
}

struct Queue<I> {
    events: VecDeque<Event<I>>,
    /// A thread is stepping the events: others only queue theirs.
    draining: bool,
    /// The flight is over: events are dropped unseen.
    ended: bool,
}

#[derive(PartialEq, Eq)]
enum Phase {
    /// Before `Start`: inputs are kept, in order, for then.
    Joining,
    Flying,
    Ended,
}

/// The node and everything its steps touch; locked by the thread that steps.
pub(crate) struct Flight<N: StepNode> {
    pub node: N,
    pub out: Publishers,
    phase: Phase,
    pending: Vec<N::Input>,
    /// A `Stop` delivered before `Start` was (the control callback and the task's wait for
    /// `Start` race): the flight ends with it once started.
    stop_before_start: Option<String>,
    step_timeout: Duration,
    /// From the last step answered.
    deadline: Instant,
    resend_at: Instant,
    /// The time the task sleeps toward; an event that brings a timer before it wakes the task.
    task_sleeps_until: Option<Instant>,
    end: Option<Result<End, RuntimeError>>,
}

/// The queue and the flight of one node, shared by its subscribers' callbacks and its task.
pub(crate) struct Core<N: StepNode> {
    queue: Mutex<Queue<N::Input>>,
    flight: Mutex<Flight<N>>,
    /// Wakes the task: the flight ended, or a timer came before the one it sleeps toward.
    pub notify: Notify,
}

fn locked<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A step's panic is caught inside the lock (`Flight::step`), so a poisoned lock holds a
    // consistent flight.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl<N: StepNode> Core<N> {
    pub fn new(node: N, out: Publishers, step_timeout: Duration) -> Self {
        let now = Instant::now();
        Core {
            queue: Mutex::new(Queue {
                events: VecDeque::new(),
                draining: false,
                ended: false,
            }),
            flight: Mutex::new(Flight {
                node,
                out,
                phase: Phase::Joining,
                pending: Vec::new(),
                stop_before_start: None,
                step_timeout,
                deadline: now + step_timeout,
                resend_at: now + RESEND_AFTER,
                task_sleeps_until: None,
                end: None,
            }),
            notify: Notify::new(),
        }
    }

    /// Queues `event` and, unless another thread is stepping, steps the queue until it is
    /// empty.
    pub fn deliver(&self, event: Event<N::Input>) {
        {
            let mut q = locked(&self.queue);
            if q.ended {
                return;
            }
            q.events.push_back(event);
            if q.draining {
                return;
            }
            q.draining = true;
        }
        loop {
            let event = {
                let mut q = locked(&self.queue);
                match q.events.pop_front() {
                    Some(e) if !q.ended => e,
                    _ => {
                        q.events.clear();
                        q.draining = false;
                        return;
                    }
                }
            };
            let mut f = locked(&self.flight);
            f.handle(event);
            if f.end.is_some() {
                locked(&self.queue).ended = true;
                self.notify.notify_one();
            } else if f.wakes_task() {
                self.notify.notify_one();
            }
        }
    }

    /// The earliest timer of the flight, recorded as the one the task sleeps toward; `Err`
    /// with the end once the flight is over.
    pub fn next_timer(&self) -> Result<Option<Instant>, Result<End, RuntimeError>> {
        let mut f = locked(&self.flight);
        if let Some(end) = f.end.take() {
            return Err(end);
        }
        let next = f.next_timer();
        f.task_sleeps_until = next;
        Ok(next)
    }

    /// The flight, once it is over (the end taken): for the closing messages and the status.
    pub fn ended(&self) -> MutexGuard<'_, Flight<N>> {
        locked(&self.queue).ended = true;
        locked(&self.flight)
    }
}

impl<N: StepNode> Flight<N> {
    fn handle(&mut self, event: Event<N::Input>) {
        match (&self.phase, event) {
            (Phase::Ended, _) => {}
            (Phase::Joining, Event::Input(i)) => self.pending.push(i),
            (Phase::Joining, Event::Start { drop_pending }) => {
                if drop_pending {
                    self.pending.clear();
                }
                self.phase = Phase::Flying;
                self.stepped();
                self.step(|node, out| node.on_start(out).map(|()| Reaction::Ignored));
                for input in std::mem::take(&mut self.pending) {
                    if self.end.is_some() {
                        break;
                    }
                    self.step(|node, out| node.on_input(input, out));
                }
                if let Some(reason) = self.stop_before_start.take() {
                    self.stop(reason);
                }
            }
            (Phase::Joining, Event::Stop(reason)) => self.stop_before_start = Some(reason),
            (Phase::Joining, Event::Tick) => {}
            (Phase::Flying, Event::Input(i)) => self.step(|node, out| node.on_input(i, out)),
            (Phase::Flying, Event::Tick) => self.tick(),
            (Phase::Flying, Event::Stop(reason)) => self.stop(reason),
            (Phase::Flying, Event::Start { .. }) => {}
        }
        if self.end.is_some() {
            self.phase = Phase::Ended;
        }
    }

    /// What is due of the node's wake-up, the resend and the step deadline, in that order.
    fn tick(&mut self) {
        // The wake-up first, then the clock: a node woken "at once" says so with `now`.
        let wake = self.node.wake_at();
        let now = Instant::now();
        if wake.is_some_and(|w| now >= w) {
            self.step(|node, out| node.on_wake(out));
        }
        let waiting = self.node.awaiting().is_some();
        if self.end.is_none() && N::RESEND_WHILE_WAITING && waiting && now >= self.resend_at {
            self.resend_at = now + RESEND_AFTER;
            self.react(Reaction::Repeat);
        }
        if self.end.is_none() && waiting && now >= self.deadline {
            self.end = Some(Err(RuntimeError::Timeout {
                node: self.out.node.clone(),
                what: self.node.awaiting().unwrap_or_default(),
                waited: self.step_timeout,
            }));
        }
    }

    /// One step of the node, then what it put in the outbox published and its reaction acted
    /// on; an error or a panic ends the flight with it.
    fn step(&mut self, step: impl FnOnce(&mut N, &mut Outbox) -> Result<Reaction, N::Error>) {
        let (node, out) = (&mut self.node, &mut self.out.outbox);
        let reaction = match catch_unwind(AssertUnwindSafe(|| step(node, out))) {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => return self.fail(self.out.step_error(e)),
            Err(panic) => {
                let message = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic without a message".into());
                return self.fail(RuntimeError::Panicked {
                    node: self.out.node.clone(),
                    message,
                });
            }
        };
        if let Err(e) = self.out.publish_queued() {
            return self.fail(e);
        }
        self.react(reaction);
    }

    fn react(&mut self, reaction: Reaction) {
        match reaction {
            Reaction::Stepped => self.stepped(),
            Reaction::Repeat => {
                if let Err(e) = self.out.resend() {
                    self.fail(e);
                }
            }
            Reaction::Ignored => {}
            Reaction::Finished => self.end = Some(Ok(End::Finished)),
        }
    }

    fn stop(&mut self, reason: String) {
        if self.end.is_none() {
            tracing::info!(node = self.out.node, reason, "Stop");
            self.end = Some(Ok(End::Stop(reason)));
        }
    }

    fn stepped(&mut self) {
        let now = Instant::now();
        self.deadline = now + self.step_timeout;
        self.resend_at = now + RESEND_AFTER;
    }

    fn fail(&mut self, e: RuntimeError) {
        self.end = Some(Err(e));
    }

    /// The earliest of the node's wake-up, and, while it awaits something, the resend (for
    /// a node that resends while waiting) and the step deadline.
    fn next_timer(&self) -> Option<Instant> {
        let waiting = self.node.awaiting().is_some();
        let resend = (N::RESEND_WHILE_WAITING && waiting).then_some(self.resend_at);
        let deadline = waiting.then_some(self.deadline);
        [self.node.wake_at(), resend, deadline]
            .into_iter()
            .flatten()
            .min()
    }

    /// A timer now comes before the time the task sleeps toward.
    fn wakes_task(&self) -> bool {
        match (self.next_timer(), self.task_sleeps_until) {
            (Some(next), Some(until)) => next < until,
            (Some(_), None) => true,
            (None, _) => false,
        }
    }
}
