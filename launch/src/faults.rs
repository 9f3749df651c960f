//! Fault injection in bus sessions (`[faults]` of the launch file) and the log of what
//! happened to the nodes, written into `summary.json` (`faults`).
//!
//! - Node kills: the launcher sends SIGKILL to a node's process as soon as it sees a `Truth`
//!   frame at or past `at_s` (in lockstep the loop is then at most a few steps further).
//!   What follows is the restart policy's business (`[nodes.<name>] restart`).
//! - Message faults are options of the nodes that apply them, passed by the launcher: the
//!   estimator drops `drop_sensors` of the Sensors frames on receipt (`--drop-sensors`,
//!   `--fault-seed`; in lockstep the first copy only, which the plant's retransmission
//!   recovers), the tracker applies references `delay_references_s` late
//!   (`--reference-delay-s`, realtime only).

use crate::launchfile::FaultsSection;
use serde::Serialize;

/// One event in the life of a node during a session, at the plant's simulated time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultEvent {
    pub node: String,
    /// `killed` (by the launcher), `died` (its process ended: how), `restarted`,
    /// `gone` / `alive` (its liveliness token vanished / appeared after the start).
    pub event: String,
    pub at_s: f64,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

/// The kills still to do, in time order.
#[derive(Debug, Clone)]
pub struct KillSchedule {
    pending: Vec<(f64, String)>,
}

impl KillSchedule {
    pub fn new(faults: &FaultsSection) -> Self {
        let mut pending: Vec<(f64, String)> = faults
            .kill
            .iter()
            .map(|k| (k.at_s, k.node.clone()))
            .collect();
        pending.sort_by(|a, b| b.0.total_cmp(&a.0));
        KillSchedule { pending }
    }

    /// The nodes to kill now that the plant's time is `now_s`.
    pub fn due(&mut self, now_s: f64) -> Vec<String> {
        let mut out = Vec::new();
        while self.pending.last().is_some_and(|(t, _)| now_s + 1e-9 >= *t) {
            out.push(self.pending.pop().expect("checked").1);
        }
        out
    }
}

/// The extra options of each node for the message faults.
pub fn node_options(faults: &FaultsSection, session_seed: u64, node: &str) -> Vec<String> {
    match node {
        "estimator" if faults.drop_sensors > 0.0 => vec![
            "--drop-sensors".into(),
            faults.drop_sensors.to_string(),
            "--fault-seed".into(),
            faults.seed.unwrap_or(session_seed).to_string(),
        ],
        "tracker" if faults.delay_references_s > 0.0 => vec![
            "--reference-delay-s".into(),
            faults.delay_references_s.to_string(),
        ],
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::launchfile::KillFault;

    #[test]
    fn kills_come_due_in_time_order_once() {
        let f = FaultsSection {
            kill: vec![
                KillFault {
                    node: "tracker".into(),
                    at_s: 30.0,
                },
                KillFault {
                    node: "planner".into(),
                    at_s: 20.0,
                },
            ],
            ..Default::default()
        };
        let mut k = KillSchedule::new(&f);
        assert!(k.due(19.99).is_empty());
        assert_eq!(k.due(20.0), vec!["planner".to_string()]);
        assert!(k.due(25.0).is_empty());
        assert_eq!(k.due(40.0), vec!["tracker".to_string()]);
        assert!(k.due(50.0).is_empty());
    }
}
