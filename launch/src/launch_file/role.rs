//! The four roles of a session's nodes. A launch file names them as strings (`[nodes.planner]`,
//! `[[faults.kill]] node = "tracker"`); the launcher works with the enum, so that what it
//! does per role is an exhaustive `match`.

use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum NodeRole {
    Plant,
    Estimator,
    Tracker,
    Planner,
}

impl NodeRole {
    /// Every role, in the order the launcher starts them.
    pub const ALL: [NodeRole; 4] = [
        NodeRole::Plant,
        NodeRole::Estimator,
        NodeRole::Tracker,
        NodeRole::Planner,
    ];

    /// The role's name: its `ascent node <role>` subcommand, its log file and its bus name.
    pub fn as_str(self) -> &'static str {
        match self {
            NodeRole::Plant => "plant",
            NodeRole::Estimator => "estimator",
            NodeRole::Tracker => "tracker",
            NodeRole::Planner => "planner",
        }
    }

    /// The topics (after `ascent/<session>/`) the role publishes at each step, its status
    /// and `plant/done` aside (msgs/PROTOCOL.md, "Keys and roles").
    pub fn step_outputs(self) -> &'static [&'static str] {
        match self {
            NodeRole::Plant => &["plant/sensors", "plant/truth"],
            NodeRole::Estimator => &["estimator/factors", "estimator/estimate"],
            NodeRole::Tracker => &["tracker/command"],
            NodeRole::Planner => &["planner/reference", "planner/status"],
        }
    }

    /// The topics the role takes in lockstep, `session/control` aside (msgs/PROTOCOL.md).
    pub fn step_inputs(self) -> &'static [&'static str] {
        match self {
            NodeRole::Plant => &["tracker/command", "planner/status"],
            NodeRole::Estimator => &["plant/sensors"],
            NodeRole::Tracker => &[
                "estimator/estimate",
                "estimator/factors",
                "plant/sensors",
                "planner/reference",
                "planner/status",
            ],
            NodeRole::Planner => &["estimator/estimate", "estimator/factors", "tracker/command"],
        }
    }

    /// The names of all roles.
    pub fn names() -> [&'static str; 4] {
        NodeRole::ALL.map(NodeRole::as_str)
    }
}

impl fmt::Display for NodeRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A name that is no role.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown node `{0}`: the nodes are plant, estimator, tracker, planner")]
pub struct UnknownRole(pub String);

impl FromStr for NodeRole {
    type Err = UnknownRole;
    fn from_str(s: &str) -> Result<Self, UnknownRole> {
        NodeRole::ALL
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| UnknownRole(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_role_parses_from_its_name_and_nothing_else_does() {
        for r in NodeRole::ALL {
            assert_eq!(r.as_str().parse::<NodeRole>(), Ok(r));
        }
        let e = "router".parse::<NodeRole>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown node `router`: the nodes are plant, estimator, tracker, planner"
        );
    }
}
