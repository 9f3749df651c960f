//! Fault injection in bus sessions (`[faults]` of the launch file) and the log of what
//! happened to the nodes, written into `summary.json` (`faults`).
//!
//! - Node kills: the launcher sends SIGKILL to a node's process as soon as it sees a `Truth`
//!   frame at or past `at_s`. In lockstep the plant holds that step at a fault barrier
//!   (`ascent_plant::barrier`) until the node's token has vanished, so the node dies after
//!   answering step k − 1 and before it sees step k, in every run. What follows is the
//!   restart policy's business (`[nodes.<name>] restart`); with `down_s` the restart waits
//!   until `at_s + down_s`, and in lockstep the plant holds that step until the new token is
//!   there (docs/faults.md says what is and is not the same from run to run).
//! - Message faults are options of the nodes that apply them, passed by the launcher: the
//!   estimator drops `drop_sensors` of the Sensors frames on receipt (`--drop-sensors`,
//!   `--fault-seed`; in lockstep the first copy only, which the plant's retransmission
//!   recovers), the tracker applies references `delay_references_s` late
//!   (`--reference-delay-s`, realtime only).

use crate::launch_file::{FaultsSection, KillFault};
use ascent_plant::barrier::reached;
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
    pending: Vec<KillFault>,
}

impl KillSchedule {
    pub fn new(faults: &FaultsSection) -> Self {
        let mut pending = faults.kill.clone();
        pending.sort_by(|a, b| b.at_s.total_cmp(&a.at_s));
        KillSchedule { pending }
    }

    /// The nodes whose kill is due at `now_s`, without taking the kills.
    pub fn due_nodes(&self, now_s: f64) -> impl Iterator<Item = &str> {
        self.pending
            .iter()
            .rev()
            .take_while(move |k| reached(now_s, k.at_s))
            .map(|k| k.node.as_str())
    }

    /// The kills due now that the plant's time is `now_s` (the plant's barrier rule).
    pub fn due(&mut self, now_s: f64) -> Vec<KillFault> {
        let mut out = Vec::new();
        while self.pending.last().is_some_and(|k| reached(now_s, k.at_s)) {
            out.push(self.pending.pop().expect("checked"));
        }
        out
    }
}

/// The plant's `--fault-barrier` options of a lockstep session: one `gone` barrier per kill,
/// and a `back` barrier per kill with a `down_s` (the restart).
pub fn plant_barriers(faults: &FaultsSection) -> Vec<String> {
    let mut out = Vec::new();
    for k in &faults.kill {
        out.extend([
            "--fault-barrier".into(),
            format!("{}:gone@{}", k.node, k.at_s),
        ]);
        if let Some(t) = k.restart_at_s() {
            out.extend(["--fault-barrier".into(), format!("{}:back@{t}", k.node)]);
        }
    }
    out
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

    #[test]
    fn kills_come_due_in_time_order_once() {
        let f = FaultsSection {
            kill: vec![
                KillFault {
                    node: "tracker".into(),
                    at_s: 30.0,
                    down_s: None,
                },
                KillFault {
                    node: "planner".into(),
                    at_s: 20.0,
                    down_s: Some(2.0),
                },
            ],
            ..Default::default()
        };
        let mut k = KillSchedule::new(&f);
        assert!(k.due(19.99).is_empty());
        assert_eq!(k.due(20.0)[0].node, "planner");
        assert!(k.due(25.0).is_empty());
        assert_eq!(k.due(40.0)[0].node, "tracker");
        assert!(k.due(50.0).is_empty());
        // The plant's barriers: gone at each kill, back at the planner's restart.
        assert_eq!(
            plant_barriers(&f),
            [
                "--fault-barrier",
                "tracker:gone@30",
                "--fault-barrier",
                "planner:gone@20",
                "--fault-barrier",
                "planner:back@22"
            ]
        );
        // Each parses as the plant reads it.
        for b in plant_barriers(&f).iter().skip(1).step_by(2) {
            b.parse::<ascent_plant::barrier::FaultBarrier>().unwrap();
        }
    }
}
