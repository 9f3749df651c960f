//! A node's own logic, as the runtime drives it.

use std::time::Instant;

use crate::wiring::Outbox;

/// What a step made of one input; the runtime acts on it after publishing the outbox.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reaction {
    /// A new step was answered: the step timeout (and the resend timer) start again.
    Stepped,
    /// A copy of the input just answered came (the sender's retransmission, so an answer
    /// may have been lost): the last message of every [`Resend::WithStep`] output is sent
    /// again, byte for byte.
    ///
    /// [`Resend::WithStep`]: crate::Resend::WithStep
    Repeat,
    /// Nothing to do (an old step, a frame lost by fault injection, an input the node only
    /// keeps): the wait for the next step goes on.
    Ignored,
    /// The node ended the flight itself (the plant: its duration flown, the envelope left,
    /// the tracker lost), its closing messages in the outbox (`PlantDone`). The runtime sends
    /// them, then the final status ([`StepNode::finish`]) at once, before the launcher's
    /// `Stop`; it then takes no more inputs and waits at most [`STOP_WAIT`] for `Stop`
    /// (the launcher may still need the node's token), and the node ends cleanly either way.
    ///
    /// [`STOP_WAIT`]: crate::STOP_WAIT
    Finished,
}

/// What the final `NodeStatus { state: Finished }` says besides the dropped samples (which
/// the runtime counts).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Finish {
    /// The plant's final time; 0 for the others.
    pub sim_time_s: f64,
    /// What the node had to work around (empty if nothing).
    pub last_error: String,
    /// Messages that passed the subscribers' checks but the node refused (the tracker's
    /// unusable references): counted with the dropped samples.
    pub refused: u64,
}

/// A node's logic behind the runtime. The runtime owns the protocol (joining, `Start` and
/// `Stop`, timeouts, retransmission, the final status); the node sees its inputs one at a
/// time, in arrival order, and puts its answers in the [`Outbox`].
///
/// Steps run where their input arrives (Zenoh's receiving thread; the node's task for its
/// own inputs and wake-ups), one at a time, and must not block for long: a node whose step solves
/// (the planner) hands the work to a thread of its own and answers when its result comes
/// back as an input ([`Wiring::sender`](crate::Wiring::sender)). A node that waits on the
/// wall clock (a grace, a pace) says until when with [`StepNode::wake_at`].
pub trait StepNode: Send + 'static {
    /// The node's inputs as one type (an enum for a node of several topics), built by the
    /// `wrap` of each [`Wiring::input`](crate::Wiring::input).
    type Input: Send + 'static;
    type Error: std::error::Error + Send + Sync + 'static;

    /// `--start-timeout-s` and `--step-timeout-s` when not given [s].
    const START_TIMEOUT_S: f64 = 60.0;
    const STEP_TIMEOUT_S: f64 = 30.0;
    /// Waiting for the next step's input ([`StepNode::awaiting`] is `Some`), send the last
    /// answers again every `RESEND_AFTER` (the plant, waiting for `Command(k)`, sends
    /// `Sensors(k)` again; not at a fault barrier, nor in realtime). Off: answers are sent
    /// again only on [`Reaction::Repeat`].
    const RESEND_WHILE_WAITING: bool = false;
    /// When the node fails after `Start`, publish `NodeStatus { state: Failed }` naming the
    /// error before exiting.
    const REPORTS_FAILURE: bool = false;

    /// Once `Start` has come (or at once, rejoining): the first messages (the plant's
    /// `Running` status and step 0).
    fn on_start(&mut self, _out: &mut Outbox) -> Result<(), Self::Error> {
        Ok(())
    }

    /// One input.
    fn on_input(&mut self, input: Self::Input, out: &mut Outbox) -> Result<Reaction, Self::Error>;

    /// What the node waits for now, for the step timeout's error, with the key: e.g.
    /// "Sensors frame on plant/sensors (expected step 12)". `None`: nothing the runtime
    /// should time out (a node idle between regenerations, or a wait the node bounds itself
    /// with [`StepNode::wake_at`]); the deadline still runs from the last step answered.
    fn awaiting(&self) -> Option<String>;

    /// When the node is to be woken without an input ([`StepNode::on_wake`]); `None`: only
    /// inputs wake it. Asked again after every input and wake.
    fn wake_at(&self) -> Option<Instant> {
        None
    }

    /// [`StepNode::wake_at`] has passed.
    fn on_wake(&mut self, _out: &mut Outbox) -> Result<Reaction, Self::Error> {
        Ok(Reaction::Ignored)
    }

    /// The launcher's `Stop` came while the node was still flying (not after
    /// [`Reaction::Finished`]): its closing messages, sent before its final status (the
    /// plant's `PlantDone`).
    fn on_stop(&mut self, _reason: &str, _out: &mut Outbox) -> Result<(), Self::Error> {
        Ok(())
    }

    /// The flight is over (the launcher's `Stop`, or [`Reaction::Finished`]): what the final
    /// status says.
    fn finish(&mut self) -> Finish {
        Finish::default()
    }
}
