//! The node runtime: the node protocol (`msgs/PROTOCOL.md`) written once, on tokio and
//! Zenoh's async API, around a node's own logic.
//!
//! A node is its step logic behind [`StepNode`], and its [`Wiring`] (typed inputs merged
//! into one stream, typed outputs). [`run`] then does the rest, as every node must:
//!
//! 1. connect as a client of the session's router (`--connect`; credentials, TLS and peer
//!    links from the environment) and declare the outputs, the `status/<node>` output,
//!    the inputs and `session/control`;
//! 2. declare the liveliness token, after the subscribers;
//! 3. wait for `Start` (bounded by `--start-timeout-s`; a `Stop` first ends the node
//!    cleanly), or, with `--rejoin`, drop what was queued and go on at once;
//! 4. hand each input to [`StepNode::on_input`] where it arrives, on Zenoh's receiving
//!    thread (and each wake-up the node asked for to [`StepNode::on_wake`]), and publish
//!    what it put in the [`Outbox`] from there;
//!    answer a repeated input with the last answers byte for byte ([`Reaction::Repeat`]);
//!    fail with an error naming what was awaited once `--step-timeout-s` passes without
//!    a step;
//! 5. on the launcher's `Stop`, publish the node's closing messages
//!    ([`StepNode::on_stop`]) and `NodeStatus { state: Finished }` with the dropped samples
//!    of every subscriber, and return; a node that ends the flight itself
//!    ([`Reaction::Finished`]: the plant) publishes them at once, then waits (at most
//!    [`STOP_WAIT`]) for `Stop`.
//!
//! Errors are [`RuntimeError`]s; logs go through `tracing`.

mod args;
mod error;
mod flight;
mod io;
mod run;
mod step;
mod wiring;

pub use args::{non_negative, NodeArgs, ScheduleArgs};
pub use error::{InvalidOutput, RuntimeError};
pub use run::{run, run_async, run_shared, SharedSession, STOP_WAIT};
pub use step::{Finish, Reaction, StepNode};
pub use wiring::{InputSender, Outbox, Output, Resend, Wiring};

/// Lockstep retransmission period (re-exported from `ascent-msgs`).
pub use ascent_msgs::bus::RESEND_AFTER;
