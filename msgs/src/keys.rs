//! Zenoh key expressions of the bus: `ascent/<session>/<topic>` for data,
//! `ascent/<session>/alive/<node>` for liveliness tokens.

use std::fmt;

use thiserror::Error;

use crate::header::Message;
use crate::{
    Command, Estimate, ModelFactors, NodeStatus, PlannerStatus, PlantDone, Reference, Sensors,
    SessionControl, Truth,
};

/// First chunk of every key expression.
pub const ROOT: &str = "ascent";

/// Longest session or node name.
pub const MAX_NAME_LEN: usize = 64;

/// A session or node name that cannot go into a key expression.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum KeyError {
    #[error("{what} name is empty")]
    Empty { what: &'static str },
    #[error("{what} name {name:?} is longer than {MAX_NAME_LEN} characters")]
    TooLong { what: &'static str, name: String },
    #[error("{what} name {name:?} contains {found:?}; allowed: A-Z a-z 0-9 _ -")]
    BadCharacter {
        what: &'static str,
        name: String,
        found: char,
    },
}

fn check_name(what: &'static str, name: &str) -> Result<(), KeyError> {
    if name.is_empty() {
        return Err(KeyError::Empty { what });
    }
    if name.len() > MAX_NAME_LEN {
        return Err(KeyError::TooLong {
            what,
            name: name.to_string(),
        });
    }
    match name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        Some(found) => Err(KeyError::BadCharacter {
            what,
            name: name.to_string(),
            found,
        }),
        None => Ok(()),
    }
}

macro_rules! name_type {
    ($(#[$doc:meta])* $ty:ident, $what:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $ty(String);

        impl $ty {
            /// Checks the name: 1 to [`MAX_NAME_LEN`] characters of `[A-Za-z0-9_-]`.
            pub fn new(name: impl Into<String>) -> Result<Self, KeyError> {
                let name = name.into();
                check_name($what, &name)?;
                Ok(Self(name))
            }

            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl std::str::FromStr for $ty {
            type Err = KeyError;
            fn from_str(s: &str) -> Result<Self, KeyError> {
                Self::new(s)
            }
        }

        impl AsRef<str> for $ty {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }
    };
}

name_type!(
    /// Name of a session (the `<session>` chunk), so many sessions can share
    /// one Zenoh network.
    SessionName,
    "session"
);
name_type!(
    /// Name of a node (`plant`, `estimator`, ...), as in `status/<node>` and
    /// `alive/<node>`.
    NodeName,
    "node"
);

/// A data topic; its key expression is `ascent/<session>/<topic>`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `plant/sensors`, carries [`Sensors`].
    PlantSensors,
    /// `plant/truth`, carries [`Truth`].
    PlantTruth,
    /// `plant/done`, carries [`PlantDone`].
    PlantDone,
    /// `estimator/estimate`, carries [`Estimate`].
    EstimatorEstimate,
    /// `estimator/factors`, carries [`ModelFactors`].
    EstimatorFactors,
    /// `tracker/command`, carries [`Command`].
    TrackerCommand,
    /// `planner/reference`, carries [`Reference`].
    PlannerReference,
    /// `planner/status`, carries [`PlannerStatus`].
    PlannerStatus,
    /// `session/control`, carries [`SessionControl`].
    SessionControl,
    /// `status/<node>`, carries [`NodeStatus`].
    NodeStatus(NodeName),
}

impl Topic {
    /// The fixed topics (all but [`Topic::NodeStatus`]).
    pub const FIXED: [Topic; 9] = [
        Topic::PlantSensors,
        Topic::PlantTruth,
        Topic::PlantDone,
        Topic::EstimatorEstimate,
        Topic::EstimatorFactors,
        Topic::TrackerCommand,
        Topic::PlannerReference,
        Topic::PlannerStatus,
        Topic::SessionControl,
    ];

    /// The part after `ascent/<session>/`, e.g. `"plant/sensors"`.
    pub fn suffix(&self) -> String {
        match self {
            Topic::PlantSensors => "plant/sensors".into(),
            Topic::PlantTruth => "plant/truth".into(),
            Topic::PlantDone => "plant/done".into(),
            Topic::EstimatorEstimate => "estimator/estimate".into(),
            Topic::EstimatorFactors => "estimator/factors".into(),
            Topic::TrackerCommand => "tracker/command".into(),
            Topic::PlannerReference => "planner/reference".into(),
            Topic::PlannerStatus => "planner/status".into(),
            Topic::SessionControl => "session/control".into(),
            Topic::NodeStatus(node) => format!("status/{node}"),
        }
    }

    /// `ascent/<session>/<topic>`.
    pub fn key_expr(&self, session: &SessionName) -> String {
        format!("{ROOT}/{session}/{}", self.suffix())
    }

    /// The one node that publishes the topic (the header's `sender` of every valid message
    /// on it): `plant`, `estimator`, `tracker`, `planner`, the `launcher` for
    /// `session/control`, and the node itself for `status/<node>`.
    pub fn publisher(&self) -> String {
        match self {
            Topic::PlantSensors | Topic::PlantTruth | Topic::PlantDone => "plant".into(),
            Topic::EstimatorEstimate | Topic::EstimatorFactors => "estimator".into(),
            Topic::TrackerCommand => "tracker".into(),
            Topic::PlannerReference | Topic::PlannerStatus => "planner".into(),
            Topic::SessionControl => "launcher".into(),
            Topic::NodeStatus(node) => node.to_string(),
        }
    }

    /// [`Message::TYPE_NAME`] of the one message type the topic carries.
    pub fn message_type(&self) -> &'static str {
        match self {
            Topic::PlantSensors => Sensors::TYPE_NAME,
            Topic::PlantTruth => Truth::TYPE_NAME,
            Topic::PlantDone => PlantDone::TYPE_NAME,
            Topic::EstimatorEstimate => Estimate::TYPE_NAME,
            Topic::EstimatorFactors => ModelFactors::TYPE_NAME,
            Topic::TrackerCommand => Command::TYPE_NAME,
            Topic::PlannerReference => Reference::TYPE_NAME,
            Topic::PlannerStatus => PlannerStatus::TYPE_NAME,
            Topic::SessionControl => SessionControl::TYPE_NAME,
            Topic::NodeStatus(_) => NodeStatus::TYPE_NAME,
        }
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.suffix())
    }
}

/// `ascent/<session>/status/*`: the statuses of every node (subscribe only).
pub fn node_status_wildcard(session: &SessionName) -> String {
    format!("{ROOT}/{session}/status/*")
}

/// `ascent/<session>/alive/<node>`: the node's liveliness token.
pub fn alive_key(session: &SessionName, node: &NodeName) -> String {
    format!("{ROOT}/{session}/alive/{node}")
}

/// `ascent/<session>/alive/*`: every liveliness token of the session.
pub fn alive_wildcard(session: &SessionName) -> String {
    format!("{ROOT}/{session}/alive/*")
}

/// The node of a liveliness key of `session`, or `None` if `key` is not one.
pub fn parse_alive_key(session: &SessionName, key: &str) -> Option<NodeName> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let rest = rest
        .strip_prefix(session.as_str())?
        .strip_prefix("/alive/")?;
    NodeName::new(rest).ok()
}

/// Session whose liveliness tokens are the campaign workers: `ascent/workers/alive/<worker>`
/// (reserved: not a guidance session's name).
pub const WORKERS_SESSION: &str = "workers";

/// `ascent/campaign/<campaign>/case/<worker>`: the cases handed to one worker.
pub fn campaign_case_key(campaign: &SessionName, worker: &NodeName) -> String {
    format!("{ROOT}/campaign/{campaign}/case/{worker}")
}

/// `ascent/campaign/*/case/<worker>`: what a worker subscribes to (the cases of any campaign).
pub fn campaign_case_wildcard(worker: &NodeName) -> String {
    format!("{ROOT}/campaign/*/case/{worker}")
}

/// `ascent/campaign/<campaign>/ack/<worker>`: a worker's acknowledgements.
pub fn campaign_ack_key(campaign: &SessionName, worker: &NodeName) -> String {
    format!("{ROOT}/campaign/{campaign}/ack/{worker}")
}

/// `ascent/campaign/<campaign>/ack/*` (the coordinator subscribes).
pub fn campaign_ack_wildcard(campaign: &SessionName) -> String {
    format!("{ROOT}/campaign/{campaign}/ack/*")
}

/// `ascent/campaign/<campaign>/result/<worker>`: a worker's results.
pub fn campaign_result_key(campaign: &SessionName, worker: &NodeName) -> String {
    format!("{ROOT}/campaign/{campaign}/result/{worker}")
}

/// `ascent/campaign/<campaign>/result/*` (the coordinator subscribes).
pub fn campaign_result_wildcard(campaign: &SessionName) -> String {
    format!("{ROOT}/campaign/{campaign}/result/*")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s1() -> SessionName {
        SessionName::new("s1").unwrap()
    }

    #[test]
    fn topics_map_to_the_documented_keys() {
        let expected = [
            "ascent/s1/plant/sensors",
            "ascent/s1/plant/truth",
            "ascent/s1/plant/done",
            "ascent/s1/estimator/estimate",
            "ascent/s1/estimator/factors",
            "ascent/s1/tracker/command",
            "ascent/s1/planner/reference",
            "ascent/s1/planner/status",
            "ascent/s1/session/control",
        ];
        for (topic, key) in Topic::FIXED.iter().zip(expected) {
            assert_eq!(topic.key_expr(&s1()), key);
        }
        let node = NodeName::new("tracker").unwrap();
        assert_eq!(
            Topic::NodeStatus(node.clone()).key_expr(&s1()),
            "ascent/s1/status/tracker"
        );
        assert_eq!(alive_key(&s1(), &node), "ascent/s1/alive/tracker");
        assert_eq!(alive_wildcard(&s1()), "ascent/s1/alive/*");
        assert_eq!(node_status_wildcard(&s1()), "ascent/s1/status/*");
    }

    #[test]
    fn names_outside_the_charset_are_refused() {
        assert!(SessionName::new("run_2024-01").is_ok());
        assert_eq!(
            SessionName::new(""),
            Err(KeyError::Empty { what: "session" })
        );
        for bad in ["a/b", "a*", "$x", "a b", "é", "a?"] {
            assert!(
                matches!(SessionName::new(bad), Err(KeyError::BadCharacter { .. })),
                "{bad}"
            );
            assert!(NodeName::new(bad).is_err(), "{bad}");
        }
        assert!(matches!(
            NodeName::new("x".repeat(MAX_NAME_LEN + 1)),
            Err(KeyError::TooLong { .. })
        ));
        assert!(NodeName::new("x".repeat(MAX_NAME_LEN)).is_ok());
    }

    #[test]
    fn campaign_keys_are_the_documented_ones() {
        let c = SessionName::new("t4").unwrap();
        let w = NodeName::new("host-12").unwrap();
        assert_eq!(campaign_case_key(&c, &w), "ascent/campaign/t4/case/host-12");
        assert_eq!(campaign_case_wildcard(&w), "ascent/campaign/*/case/host-12");
        assert_eq!(campaign_ack_key(&c, &w), "ascent/campaign/t4/ack/host-12");
        assert_eq!(campaign_ack_wildcard(&c), "ascent/campaign/t4/ack/*");
        assert_eq!(
            campaign_result_key(&c, &w),
            "ascent/campaign/t4/result/host-12"
        );
        assert_eq!(campaign_result_wildcard(&c), "ascent/campaign/t4/result/*");
    }

    #[test]
    fn alive_keys_parse_back_to_their_node() {
        let node = NodeName::new("planner").unwrap();
        assert_eq!(parse_alive_key(&s1(), &alive_key(&s1(), &node)), Some(node));
        assert_eq!(parse_alive_key(&s1(), "ascent/s2/alive/planner"), None);
        assert_eq!(parse_alive_key(&s1(), "ascent/s1/status/planner"), None);
        assert_eq!(parse_alive_key(&s1(), "ascent/s1/alive/a/b"), None);
    }

    #[test]
    fn each_topic_names_a_distinct_message_type() {
        let mut names: Vec<_> = Topic::FIXED.iter().map(Topic::message_type).collect();
        names.push(Topic::NodeStatus(NodeName::new("n").unwrap()).message_type());
        let n = names.len();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), n);
    }
}
