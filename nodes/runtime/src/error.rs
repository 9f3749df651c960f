//! What can end a node: every variant names the key, option or wait involved.

use std::time::Duration;

use ascent_msgs::bus::BusError;
use ascent_msgs::keys::KeyError;
use ascent_msgs::node::ConfigError;
use ascent_msgs::MsgError;
use thiserror::Error;

/// An error of the runtime, or of the node's step (`Step`).
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// A node option is unusable.
    #[error("{option} {reason}")]
    Option {
        option: &'static str,
        reason: String,
    },
    /// The `--config` file.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The session or node name.
    #[error(transparent)]
    Key(#[from] KeyError),
    /// The bus configuration, or a topic declared with the wrong message type.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// Zenoh refused an operation.
    #[error("zenoh: {action}: {source}")]
    Zenoh {
        action: String,
        #[source]
        source: zenoh::Error,
    },
    /// A wait ran out: `what` names what was waited for, and on which key.
    #[error("{node}: no {what} within {waited:?}")]
    Timeout {
        node: String,
        what: String,
        waited: Duration,
    },
    /// A subscription's channel closed (the session was closed).
    #[error("{key_expr}: subscription closed")]
    Disconnected { key_expr: String },
    /// The tokio runtime could not be built.
    #[error("starting the node's tokio runtime: {0}")]
    Reactor(#[source] std::io::Error),
    /// The node's step failed.
    #[error("{node}: {source}")]
    Step {
        node: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// A message the step put in its outbox that cannot be sent; nothing was queued.
#[derive(Debug, Error)]
#[error("{key_expr}: not publishing an invalid message: {source}")]
pub struct InvalidOutput {
    pub key_expr: String,
    #[source]
    pub source: MsgError,
}

pub(crate) fn zenoh_err(action: impl Into<String>) -> impl FnOnce(zenoh::Error) -> RuntimeError {
    let action = action.into();
    move |source| RuntimeError::Zenoh { action, source }
}
