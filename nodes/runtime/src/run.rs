//! A node's life (`msgs/PROTOCOL.md`): connect and declare, join (wait for `Start`, or
//! rejoin), step until the launcher's `Stop` (or the node's own end of the flight), publish
//! the final status.

use std::sync::Arc;
use std::time::Duration;

use ascent_msgs::{NodeStatus, SessionAction, SessionControl};
use tokio::sync::mpsc::UnboundedReceiver;
use tokio::time::{sleep_until, timeout, Instant};
use zenoh::liveliness::LivelinessToken;
use zenoh::Session;

use crate::args::NodeArgs;
use crate::error::RuntimeError;
use crate::flight::{Core, End, Event, Flight};
use crate::io::{self, connect, Declared, Subscriptions};
use crate::step::StepNode;
use crate::wiring::Wiring;

/// How long a node that ended the flight itself ([`Reaction::Finished`]) waits for the
/// launcher's `Stop` before it exits all the same (`msgs/PROTOCOL.md`, "Stop").
pub const STOP_WAIT: Duration = Duration::from_secs(5);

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
    node: N,
) -> Result<(), RuntimeError> {
    let Declared {
        publishers,
        inputs,
        own: (_keep_open, mut own),
    } = io::declare(zenoh, wiring).await?;
    let core = Arc::new(Core::new(node, publishers, timeouts.step));
    let to_core = core.clone();
    let deliver = Arc::new(move |i| to_core.deliver(Event::Input(i)));
    let to_core = core.clone();
    let on_stop = move |reason| to_core.deliver(Event::Stop(reason));
    let mut subs = inputs.subscribe(zenoh, deliver, on_stop).await?;
    let flown = match join(zenoh, &core, &mut subs, args.rejoin, timeouts.start).await {
        Ok(Some(alive)) => fly(&core, &mut subs, &mut own)
            .await
            .map(|end| (alive, end)),
        Ok(None) => return Ok(()),
        Err(e) => Err(e),
    };
    match flown {
        // The token stays until the node is done: the launcher watches it.
        Ok((_alive, end)) => end_flight(&core, &mut subs, end).await,
        Err(e) if N::REPORTS_FAILURE => report_failure(&core, e),
        Err(e) => Err(e),
    }
}

/// Start, steps 2 and 3: the liveliness token, then `Start` within `start_timeout`
/// (`None`: a `Stop` came first). Rejoining, the inputs queued before the token are
/// dropped and `Start` is not awaited.
async fn join<N: StepNode>(
    zenoh: &Session,
    core: &Core<N>,
    subs: &mut Subscriptions,
    rejoin: bool,
    start_timeout: Duration,
) -> Result<Option<LivelinessToken>, RuntimeError> {
    if rejoin {
        tracing::info!(
            node = subs.node,
            "rejoining: inputs queued before the token dropped, no Start awaited"
        );
        core.deliver(Event::Start { drop_pending: true });
        return subs.declare_alive(zenoh).await.map(Some);
    }
    let alive = subs.declare_alive(zenoh).await?;
    let first = timeout(start_timeout, subs.control.recv()).await;
    match first {
        Err(_) => Err(RuntimeError::Timeout {
            node: subs.node.clone(),
            what: format!("Start on {}", subs.control_key),
            waited: start_timeout,
        }),
        Ok(None) => Err(subs.control_closed()),
        Ok(Some(c)) => Ok(match stop_reason(c) {
            None => {
                core.deliver(Event::Start {
                    drop_pending: false,
                });
                Some(alive)
            }
            Some(reason) => {
                tracing::info!(node = subs.node, reason, "stopped before Start");
                None
            }
        }),
    }
}

/// The task's part of the flight (`crate::flight` steps the inputs, and `Stop`, where they
/// arrive): the node's own inputs and the timers, until the flight ends.
async fn fly<N: StepNode>(
    core: &Core<N>,
    subs: &mut Subscriptions,
    own: &mut UnboundedReceiver<N::Input>,
) -> Result<End, RuntimeError> {
    loop {
        let next = match core.next_timer() {
            Ok(next) => next,
            Err(end) => return end,
        };
        let sleep_to = next.map_or_else(|| Instant::now() + FAR, Instant::from_std);
        tokio::select! {
            biased;
            // `Stop` is already in the node's queue (its subscriber delivers it there, before
            // this channel): the channel is only drained, and watched for the session's end.
            control = subs.control.recv() => {
                control.ok_or_else(|| subs.control_closed())?;
            }
            () = core.notify.notified() => {}
            Some(input) = own.recv() => core.deliver(Event::Input(input)),
            () = sleep_until(sleep_to), if next.is_some() => core.deliver(Event::Tick),
        }
    }
}

/// A sleep toward no timer (the branch is disabled then).
const FAR: Duration = Duration::from_secs(86_400);

/// The end of the flight. On `Stop`: the node's closing messages, then the final status. On
/// the node's own end (its closing messages sent): the final status at once, then the wait
/// for `Stop`.
async fn end_flight<N: StepNode>(
    core: &Core<N>,
    subs: &mut Subscriptions,
    end: End,
) -> Result<(), RuntimeError> {
    match end {
        End::Stop(reason) => {
            let mut flight = core.ended();
            let f = &mut *flight;
            f.node
                .on_stop(&reason, &mut f.out.outbox)
                .map_err(|e| f.out.step_error(e))?;
            finish(f, subs.dropped())
        }
        End::Finished => {
            finish(&mut core.ended(), subs.dropped())?;
            await_stop(subs).await
        }
    }
}

/// After the node's own end: `Stop` within [`STOP_WAIT`] (inputs are left unanswered); the
/// node ends cleanly without it too, as it has said all it had to.
async fn await_stop(subs: &mut Subscriptions) -> Result<(), RuntimeError> {
    let deadline = Instant::now() + STOP_WAIT;
    loop {
        match tokio::time::timeout_at(deadline, subs.control.recv()).await {
            Err(_) => {
                tracing::warn!(
                    node = subs.node,
                    waited = ?STOP_WAIT,
                    "no Stop after the end of the flight"
                );
                return Ok(());
            }
            Ok(None) => return Err(subs.control_closed()),
            Ok(Some(c)) => {
                if let Some(reason) = stop_reason(c) {
                    tracing::info!(node = subs.node, reason, "Stop");
                    return Ok(());
                }
            }
        }
    }
}

/// The final `NodeStatus { state: Finished }`, with the samples the subscribers dropped and
/// what the node says it worked around.
fn finish<N: StepNode>(f: &mut Flight<N>, dropped: u64) -> Result<(), RuntimeError> {
    let finish = f.node.finish();
    if f.out.resent > 0 {
        tracing::info!(
            node = f.out.node,
            resent = f.out.resent,
            "answers sent again (lockstep retransmission)"
        );
    }
    let dropped = dropped + finish.refused;
    let status = NodeStatus::finished(&f.out.node, finish.sim_time_s, dropped, finish.last_error);
    f.out
        .outbox
        .status(status)
        .map_err(|e| f.out.step_error(e))?;
    f.out.publish_queued()
}

/// `NodeStatus { state: Failed }` naming `error`, then `error`.
fn report_failure<N: StepNode>(core: &Core<N>, error: RuntimeError) -> Result<(), RuntimeError> {
    let mut f = core.ended();
    f.out.outbox.take_queued();
    let status = NodeStatus::failed(&f.out.node, 0.0, error.to_string());
    if f.out.outbox.status(status).is_ok() {
        if let Err(e) = f.out.publish_queued() {
            tracing::warn!(node = f.out.node, error = %e, "the Failed status was not sent");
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

fn stop_reason(c: SessionControl) -> Option<String> {
    match c.action {
        SessionAction::Stop { reason } => Some(reason),
        SessionAction::Start => None,
    }
}
