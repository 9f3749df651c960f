//! Session control and node health: [`SessionControl`] (launcher → nodes),
//! [`NodeStatus`] (each node → launcher), [`PlantDone`] (plant → all).
//!
//! Lockstep itself needs no extra message: the plant publishes the Sensors of
//! step k and waits for the Command with the same `step`; around a
//! regeneration it waits for the Reference or PlannerStatus of the request.

use crate::header::Header;
use crate::keys::NodeName;

/// What the launcher asks of every node of a session.
///
/// Wire tag (u32) in declaration order: Start = 0, Stop = 1 (followed by its
/// `reason` string).
#[derive(Debug, Clone, PartialEq, Eq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub enum SessionAction {
    /// All nodes are alive: begin (the plant publishes step 0).
    Start,
    /// Finish and exit cleanly.
    Stop { reason: String },
}

/// Launcher → nodes, on `session/control`.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct SessionControl {
    pub header: Header,
    pub action: SessionAction,
}

crate::message!(SessionControl, "ascent.SessionControl", |_m, _c| { Ok(()) });

/// Life cycle of a node.
///
/// Wire tag (u32) in declaration order: Starting = 0, Running = 1,
/// Finished = 2, Failed = 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub enum NodeState {
    Starting,
    Running,
    Finished,
    Failed,
}

/// A node's health, on `status/<node>`.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct NodeStatus {
    pub header: Header,
    /// The node's name, as in its key `status/<node>` (`[A-Za-z0-9_-]`, 1-64).
    pub node: String,
    pub state: NodeState,
    /// Bad samples its subscribers dropped so far (sum of
    /// [`TypedSubscriber::dropped`](crate::bus::TypedSubscriber::dropped)).
    pub dropped_messages: u64,
    /// Last error, empty if none.
    pub last_error: String,
}

crate::message!(NodeStatus, "ascent.NodeStatus", |m, c| {
    NodeName::new(m.node.as_str()).map_err(|e| c.invalid("node", e.to_string()))?;
    Ok(())
});

/// The plant's last message of a run, on `plant/done`.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct PlantDone {
    pub header: Header,
    /// Steps integrated.
    pub steps: u64,
    /// Simulated time at the end (s), ≥ 0.
    pub final_time_s: f64,
    /// Why the run ended (e.g. "terminal altitude reached", "duration").
    pub reason: String,
}

crate::message!(PlantDone, "ascent.PlantDone", |m, c| {
    c.finite("final_time_s", m.final_time_s)?;
    c.at_least("final_time_s", m.final_time_s, 0.0)
});
