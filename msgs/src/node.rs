//! The parts of the node protocol (`PROTOCOL.md`) that every node does the same way:
//!
//! - connect to the session's router as a client ([`connect`]);
//! - declare its liveliness token and wait for `Start` ([`join`]), or, restarted mid-flight
//!   (`--rejoin`), drop what was queued and declare it without waiting ([`rejoin`]);
//! - notice the launcher's `Stop` on `session/control` ([`stop_received`],
//!   [`wait_for_stop`]);
//! - read its `--config` TOML ([`load_toml`], feature `config`).
//!
//! The `NodeStatus` a node publishes (running, finished, failed) is built by
//! [`NodeStatus::running`], [`NodeStatus::finished`] and [`NodeStatus::failed`].
//!
//! Logging stays with the nodes, so that each log line keeps its node's target.

use std::time::{Duration, Instant};

/// A node's liveliness token (`ascent/<session>/alive/<node>`): held for as long as it runs.
pub use zenoh::liveliness::LivelinessToken;

use crate::bus::{wait_for_start, Bus, BusConfig, BusError, StartOutcome, TypedSubscriber};
use crate::header::Message;
use crate::keys::NodeName;
use crate::{NodeState, NodeStatus, SessionAction, SessionControl};

/// Start, step 1: a client of the router(s) at `endpoints` (`--connect`) in `session`
/// ([`BusConfig::client`]: credentials, TLS and peer links from the environment).
pub fn connect(session: &str, endpoints: &[String]) -> Result<Bus, BusError> {
    Bus::connect(BusConfig::client(session, endpoints)?)
}

/// How [`join`] ended.
#[derive(Debug)]
pub enum Joined {
    /// `Start` came; the node keeps its token for as long as it runs.
    Started(LivelinessToken),
    /// The launcher sent `Stop` (with this reason) before `Start`: the node ends cleanly.
    Stopped(String),
}

/// Start, steps 2 and 3: declare the liveliness token of `node` (after the subscribers, so
/// that what is published once it is seen is received), then wait for `Start` on `control`
/// for at most `start_timeout` (the error names the node and the key).
pub fn join(
    bus: &Bus,
    node: &NodeName,
    control: &TypedSubscriber<SessionControl>,
    start_timeout: Duration,
) -> Result<Joined, BusError> {
    let alive = bus.declare_alive(node)?;
    Ok(
        match wait_for_start(control, node.as_str(), start_timeout)? {
            StartOutcome::Start => Joined::Started(alive),
            StartOutcome::Stopped(reason) => Joined::Stopped(reason),
        },
    )
}

/// Start of a node restarted mid-flight (`--rejoin`): no `Start` to wait for; what `queued`
/// received before the token is dropped, then the token of `node` is declared.
pub fn rejoin<M: Message>(
    bus: &Bus,
    node: &NodeName,
    queued: &TypedSubscriber<M>,
) -> Result<LivelinessToken, BusError> {
    while queued.try_recv()?.is_some() {}
    bus.declare_alive(node)
}

/// The reason of the launcher's `Stop`, if the next message on `control` (already received,
/// not waited for) is one. A `Start` read here is used up.
pub fn stop_received(
    control: &TypedSubscriber<SessionControl>,
) -> Result<Option<String>, BusError> {
    Ok(control.try_recv()?.and_then(stop_reason))
}

/// Waits until `deadline` for the launcher's `Stop` on `control`; whether it came.
pub fn wait_for_stop(
    control: &TypedSubscriber<SessionControl>,
    deadline: Instant,
) -> Result<bool, BusError> {
    while Instant::now() < deadline {
        if control
            .recv_deadline(deadline)?
            .and_then(stop_reason)
            .is_some()
        {
            return Ok(true);
        }
    }
    Ok(false)
}

fn stop_reason(c: SessionControl) -> Option<String> {
    match c.action {
        SessionAction::Stop { reason } => Some(reason),
        SessionAction::Start => None,
    }
}

impl NodeStatus {
    /// `Running`, at simulated time `sim_time_s` (the plant's, once `Start` has come).
    pub fn running(node: &str, sim_time_s: f64) -> Self {
        Self::with_state(node, sim_time_s, NodeState::Running, 0, String::new())
    }

    /// The final status (Stop): `Finished`, with the bad samples the node's subscribers
    /// dropped and what it had to work around (empty if nothing).
    pub fn finished(
        node: &str,
        sim_time_s: f64,
        dropped_messages: u64,
        last_error: String,
    ) -> Self {
        Self::with_state(
            node,
            sim_time_s,
            NodeState::Finished,
            dropped_messages,
            last_error,
        )
    }

    /// `Failed`: the node cannot go on, for the reason `last_error`.
    pub fn failed(node: &str, sim_time_s: f64, last_error: String) -> Self {
        Self::with_state(node, sim_time_s, NodeState::Failed, 0, last_error)
    }

    fn with_state(
        node: &str,
        sim_time_s: f64,
        state: NodeState,
        dropped_messages: u64,
        last_error: String,
    ) -> Self {
        NodeStatus {
            header: crate::Header::new(node, sim_time_s),
            node: node.into(),
            state,
            dropped_messages,
            last_error,
        }
    }
}

/// A `--config` file that could not be read or parsed; the message starts with its path.
#[cfg(feature = "config")]
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: cannot read", path.display())]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Parse {
        path: std::path::PathBuf,
        message: String,
    },
}

/// A node's settings from its `--config` TOML file.
#[cfg(feature = "config")]
pub fn load_toml<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}
