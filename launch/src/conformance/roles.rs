//! What the kit watches for each role (`msgs/PROTOCOL.md`, "Keys and roles"): the keys it
//! publishes, the input the kit copies and corrupts, and the keys compared with the
//! built-in node's.

use crate::launch_file::role::NodeRole;
use ascent_msgs::codec::encoding_string;
use ascent_msgs::{Command, Estimate, Sensors};

/// The keys (topics, without `ascent/<session>/`) of one role.
#[derive(Debug, Clone)]
pub struct RoleKeys {
    pub role: NodeRole,
    /// Everything the role publishes, its `status/<role>` included.
    pub outputs: Vec<String>,
    /// The paced input it answers: what the kit sends again and corrupts.
    pub input: &'static str,
    /// The Zenoh encoding of the input's type (a corrupt sample keeps it, so that it is
    /// its bytes that do not decode).
    pub input_encoding: String,
    /// The outputs compared with the built-in node's.
    pub compared: &'static [&'static str],
    /// Whether the node is waiting for an input at the end of the flight (the plant has
    /// ended its flight by then: there is nothing it could answer again).
    pub answers_again: bool,
}

impl RoleKeys {
    pub fn of(role: NodeRole) -> Self {
        let done: &[&str] = if role == NodeRole::Plant {
            &["plant/done"]
        } else {
            &[]
        };
        let outputs: Vec<String> = role
            .step_outputs()
            .iter()
            .chain(done)
            .map(|k| k.to_string())
            .chain([format!("status/{role}")])
            .collect();
        match role {
            NodeRole::Plant => RoleKeys {
                role,
                outputs,
                input: "tracker/command",
                input_encoding: encoding_string::<Command>(),
                compared: &["plant/sensors", "plant/truth"],
                answers_again: false,
            },
            NodeRole::Estimator => RoleKeys {
                role,
                outputs,
                input: "plant/sensors",
                input_encoding: encoding_string::<Sensors>(),
                compared: &["estimator/estimate", "estimator/factors"],
                answers_again: true,
            },
            NodeRole::Tracker => RoleKeys {
                role,
                outputs,
                input: "estimator/estimate",
                input_encoding: encoding_string::<Estimate>(),
                compared: &["tracker/command"],
                answers_again: true,
            },
            NodeRole::Planner => RoleKeys {
                role,
                outputs,
                input: "estimator/estimate",
                input_encoding: encoding_string::<Estimate>(),
                compared: &["planner/reference"],
                answers_again: true,
            },
        }
    }

    /// The role's final status key.
    pub fn status(&self) -> String {
        format!("status/{}", self.role)
    }

    pub fn is_output(&self, topic: &str) -> bool {
        self.outputs.iter().any(|o| o == topic)
    }
}
