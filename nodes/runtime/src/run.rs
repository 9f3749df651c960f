//! A node's life (`msgs/PROTOCOL.md`): connect and declare, join (wait for `Start`, or
//! rejoin), step until the launcher's `Stop` (or the node's own end of the flight), publish
//! the final status.

use std::time::Duration;

use ascent_msgs::bus::RESEND_AFTER;
use ascent_msgs::{NodeStatus, SessionAction, SessionControl};
use tokio::time::{sleep_until, timeout, Instant};
use zenoh::liveliness::LivelinessToken;
use zenoh::Session;

use crate::args::NodeArgs;
use crate::error::RuntimeError;
use crate::io::{connect, NodeIo};
use crate::step::{Reaction, StepNode};
use crate::wiring::Wiring;

/// How long a node that ended the flight itself ([`Reaction::Finished`]) waits for the
/// launcher's `Stop` before it exits all the same (`msgs/PROTOCOL.md`, "Stop").
pub const STOP_WAIT: Duration = Duration::from_secs(5);

/// How the flight ended for the node.
enum End {
    /// The launcher's `Stop`, with its reason.
    Stop(String),
    /// The node's own [`Reaction::Finished`].
    Finished,
}

/// Runs `node` with its `wiring` on a tokio runtime of its own until it ends: `Ok` after
/// the launcher's `Stop` (or a `Stop` before `Start`, or [`STOP_WAIT`] after the node ended
/// the flight itself), else the error that ended it.
pub fn run<N: StepNode>(
    args: &NodeArgs,
    wiring: Wiring<N::Input>,
    node: N,
) -> Result<(), RuntimeError> {
    // Zenoh needs the multi-thread scheduler (it panics on the current-thread one); one
    // worker keeps the node on one thread beside Zenoh's own.
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(RuntimeError::Reactor)?
        .block_on(run_async(args, wiring, node))
}

/// [`run`] on the caller's tokio runtime (a multi-thread one), on a session of its own.
pub async fn run_async<N: StepNode>(
    args: &NodeArgs,
    wiring: Wiring<N::Input>,
    node: N,
) -> Result<(), RuntimeError> {
    let timeouts = Timeouts::of::<N>(args)?;
    let zenoh = connect(args).await?;
    let ended = run_on(&zenoh, args, timeouts, wiring, node).await;
    close(zenoh, ended).await
}

/// One Zenoh session that several nodes of one process share, each a task of that process
/// ([`run_shared`]): the nodes still talk over the bus, to each other as to any node.
#[derive(Clone)]
pub struct SharedSession(Session);

impl SharedSession {
    /// A client of the router(s) of `args`'s `--connect`, as [`run_async`] opens for one node.
    pub async fn open(args: &NodeArgs) -> Result<Self, RuntimeError> {
        connect(args).await.map(SharedSession)
    }

    /// Closes the session once every node on it is done.
    pub async fn close(self) -> Result<(), RuntimeError> {
        close(self.0, Ok(())).await
    }
}

/// [`run_async`] on a session that other nodes of the process share: the same protocol;
/// the session stays open when the node ends (its token and subscribers go).
pub async fn run_shared<N: StepNode>(
    session: &SharedSession,
    args: &NodeArgs,
    wiring: Wiring<N::Input>,
    node: N,
) -> Result<(), RuntimeError> {
    let timeouts = Timeouts::of::<N>(args)?;
    run_on(&session.0, args, timeouts, wiring, node).await
}

/// The node's timeouts, checked before anything is opened.
#[derive(Clone, Copy)]
struct Timeouts {
    start: Duration,
    step: Duration,
}

impl Timeouts {
    fn of<N: StepNode>(args: &NodeArgs) -> Result<Self, RuntimeError> {
        Ok(Timeouts {
            start: args.start_timeout(N::START_TIMEOUT_S)?,
            step: args.step_timeout(N::STEP_TIMEOUT_S)?,
        })
    }
}

/// Declare, join, fly and end on `zenoh`; the liveliness token goes when this returns.
async fn run_on<N: StepNode>(
    zenoh: &Session,
    args: &NodeArgs,
    timeouts: Timeouts,
    wiring: Wiring<N::Input>,
    mut node: N,
) -> Result<(), RuntimeError> {
    let mut io = NodeIo::declare(zenoh, wiring).await?;
    let flown = match join(zenoh, &mut io, args.rejoin, timeouts.start).await {
        Ok(Some(alive)) => fly(&mut io, &mut node, timeouts.step)
            .await
            .map(|end| (alive, end)),
        Ok(None) => return Ok(()),
        Err(e) => Err(e),
    };
    match flown {
        // The token stays until the node is done: the launcher watches it.
        Ok((_alive, end)) => end_flight(&mut io, &mut node, end).await,
        Err(e) if N::REPORTS_FAILURE => report_failure(&mut io, e).await,
        Err(e) => Err(e),
    }
}

/// Start, steps 2 and 3: the liveliness token, then `Start` within `start_timeout`
/// (`None`: a `Stop` came first). Rejoining, the inputs queued before the token are
/// dropped and `Start` is not awaited.
async fn join<I: Send + 'static>(
    zenoh: &Session,
    io: &mut NodeIo<I>,
    rejoin: bool,
    start_timeout: Duration,
) -> Result<Option<LivelinessToken>, RuntimeError> {
    if rejoin {
        tracing::info!(
            node = io.node,
            "rejoining: inputs queued before the token dropped, no Start awaited"
        );
        io.drop_queued_inputs();
        return io.declare_alive(zenoh).await.map(Some);
    }
    let alive = io.declare_alive(zenoh).await?;
    let first = timeout(start_timeout, io.control.recv()).await;
    match first {
        Err(_) => Err(RuntimeError::Timeout {
            node: io.node.clone(),
            what: format!("Start on {}", io.control_key),
            waited: start_timeout,
        }),
        Ok(None) => Err(io.control_closed()),
        Ok(Some(c)) => Ok(match stop_reason(c) {
            None => Some(alive),
            Some(reason) => {
                tracing::info!(node = io.node, reason, "stopped before Start");
                None
            }
        }),
    }
}

/// The loop: each input to the step, in arrival order, until `Stop` or the node's
/// [`Reaction::Finished`]. `Stop` is looked at first, so that nothing is answered once it
/// has come. The step timeout runs from the last step answered while the node awaits
/// something ([`StepNode::awaiting`]); a node that resends while waiting sends its answers
/// again every `RESEND_AFTER` without a step, while it awaits something; a node that asks to
/// be woken ([`StepNode::wake_at`]) is, at that time.
async fn fly<N: StepNode>(
    io: &mut NodeIo<N::Input>,
    node: &mut N,
    step_timeout: Duration,
) -> Result<End, RuntimeError> {
    node.on_start(&mut io.outbox)
        .map_err(|e| step_error(io, e))?;
    io.publish_queued().await?;
    let mut clock = Clock::new(step_timeout);
    loop {
        let wake = node.wake_at().map(Instant::from_std);
        let waiting = node.awaiting().is_some();
        let reaction = tokio::select! {
            biased;
            control = io.control.recv() => {
                let control = control.ok_or_else(|| io.control_closed())?;
                if let Some(reason) = stop_reason(control) {
                    tracing::info!(node = io.node, reason, "Stop");
                    return Ok(End::Stop(reason));
                }
                Reaction::Ignored
            }
            input = io.inputs.recv() => {
                let input = input.ok_or_else(|| io.inputs_closed())?;
                node.on_input(input, &mut io.outbox).map_err(|e| step_error(io, e))?
            }
            _ = sleep_until(wake.unwrap_or(clock.deadline)), if wake.is_some() => {
                node.on_wake(&mut io.outbox).map_err(|e| step_error(io, e))?
            }
            _ = sleep_until(clock.resend_at), if N::RESEND_WHILE_WAITING && waiting => {
                clock.resend_at = Instant::now() + RESEND_AFTER;
                Reaction::Repeat
            }
            _ = sleep_until(clock.deadline), if waiting => {
                return Err(RuntimeError::Timeout {
                    node: io.node.clone(),
                    what: node.awaiting().unwrap_or_default(),
                    waited: step_timeout,
                });
            }
        };
        io.publish_queued().await?;
        match reaction {
            Reaction::Stepped => clock.stepped(),
            Reaction::Repeat => io.resend().await?,
            Reaction::Ignored => {}
            Reaction::Finished => return Ok(End::Finished),
        }
    }
}

/// The step deadline and the resend timer, both from the last step answered.
struct Clock {
    step_timeout: Duration,
    deadline: Instant,
    resend_at: Instant,
}

impl Clock {
    fn new(step_timeout: Duration) -> Self {
        let now = Instant::now();
        Clock {
            step_timeout,
            deadline: now + step_timeout,
            resend_at: now + RESEND_AFTER,
        }
    }

    fn stepped(&mut self) {
        *self = Clock::new(self.step_timeout);
    }
}

/// The end of the flight. On `Stop`: the node's closing messages, then the final status. On
/// the node's own end (its closing messages sent): the final status at once, then the wait
/// for `Stop`.
async fn end_flight<N: StepNode>(
    io: &mut NodeIo<N::Input>,
    node: &mut N,
    end: End,
) -> Result<(), RuntimeError> {
    match end {
        End::Stop(reason) => {
            node.on_stop(&reason, &mut io.outbox)
                .map_err(|e| step_error(io, e))?;
            finish(io, node).await
        }
        End::Finished => {
            finish(io, node).await?;
            await_stop(io).await
        }
    }
}

/// After the node's own end: `Stop` within [`STOP_WAIT`] (inputs are left unanswered); the
/// node ends cleanly without it too, as it has said all it had to.
async fn await_stop<I: Send + 'static>(io: &mut NodeIo<I>) -> Result<(), RuntimeError> {
    let deadline = Instant::now() + STOP_WAIT;
    loop {
        match tokio::time::timeout_at(deadline, io.control.recv()).await {
            Err(_) => {
                tracing::warn!(
                    node = io.node,
                    waited = ?STOP_WAIT,
                    "no Stop after the end of the flight"
                );
                return Ok(());
            }
            Ok(None) => return Err(io.control_closed()),
            Ok(Some(c)) => {
                if let Some(reason) = stop_reason(c) {
                    tracing::info!(node = io.node, reason, "Stop");
                    return Ok(());
                }
            }
        }
    }
}

/// The final `NodeStatus { state: Finished }`, with the samples the subscribers dropped and
/// what the node says it worked around.
async fn finish<N: StepNode>(io: &mut NodeIo<N::Input>, node: &mut N) -> Result<(), RuntimeError> {
    let finish = node.finish();
    if io.resent > 0 {
        tracing::info!(
            node = io.node,
            resent = io.resent,
            "answers sent again (lockstep retransmission)"
        );
    }
    let dropped = io.dropped() + finish.refused;
    let status = NodeStatus::finished(&io.node, finish.sim_time_s, dropped, finish.last_error);
    io.outbox.status(status).map_err(|e| step_error(io, e))?;
    io.publish_queued().await
}

/// `NodeStatus { state: Failed }` naming `error`, then `error`.
async fn report_failure<I: Send + 'static>(
    io: &mut NodeIo<I>,
    error: RuntimeError,
) -> Result<(), RuntimeError> {
    io.outbox.take_queued();
    let status = NodeStatus::failed(&io.node, 0.0, error.to_string());
    if io.outbox.status(status).is_ok() {
        if let Err(e) = io.publish_queued().await {
            tracing::warn!(node = io.node, error = %e, "the Failed status was not sent");
        }
    }
    Err(error)
}

/// Closes the session once the node is done (undeclaring the token); a failure to close
/// after a clean flight is only logged.
async fn close(zenoh: Session, ended: Result<(), RuntimeError>) -> Result<(), RuntimeError> {
    if let Err(e) = zenoh.close().await {
        tracing::warn!(error = %e, "closing the session");
    }
    ended
}

fn step_error<I: Send + 'static>(
    io: &NodeIo<I>,
    e: impl std::error::Error + Send + Sync + 'static,
) -> RuntimeError {
    RuntimeError::Step {
        node: io.node.clone(),
        source: Box::new(e),
    }
}

fn stop_reason(c: SessionControl) -> Option<String> {
    match c.action {
        SessionAction::Stop { reason } => Some(reason),
        SessionAction::Start => None,
    }
}
