//! What can end a node: every variant names the key, option or wait involved.

use std::path::PathBuf;
use std::time::Duration;

use ascent_model::{ModelError, SettingError};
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
    Option { option: String, reason: String },
    /// The `--config` file.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A setting of the `--config` file (or a default) is out of range: its file and line
    /// (0 when the key is not written there), and its key.
    #[error("{}:{line}: key `{key}`: {message}", file.as_ref().map_or("the default settings".into(), |f| f.display().to_string()))]
    Setting {
        file: Option<PathBuf>,
        line: usize,
        key: String,
        message: String,
    },
    /// The `--vehicle` data (the message names the file, and the line or key).
    #[error(transparent)]
    Vehicle(#[from] ModelError),
    /// The node's own preparation failed before it connected (the planner's off-board
    /// re-solve when rejoining). The error is part of the message, not a `source`:
    /// chained reports would print it twice.
    #[error("{node}: {error}")]
    Setup {
        node: String,
        error: Box<dyn std::error::Error + Send + Sync>,
    },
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
    /// The node's step panicked (caught where it ran: on Zenoh's receiving thread a panic
    /// would otherwise end that thread, not the node).
    #[error("{node}: a step panicked: {message}")]
    Panicked { node: String, message: String },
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

impl RuntimeError {
    /// `option` (as spelt on the command line, `--drop-sensors`) is unusable.
    pub fn option(option: impl Into<String>, reason: impl Into<String>) -> Self {
        RuntimeError::Option {
            option: option.into(),
            reason: reason.into(),
        }
    }

    /// A setting error of options spelt as settings (`period_s` → `--period-s`).
    pub fn from_options(e: SettingError) -> Self {
        RuntimeError::option(format!("--{}", e.key.replace('_', "-")), e.message)
    }
}

pub(crate) fn zenoh_err(action: impl Into<String>) -> impl FnOnce(zenoh::Error) -> RuntimeError {
    let action = action.into();
    move |source| RuntimeError::Zenoh { action, source }
}
