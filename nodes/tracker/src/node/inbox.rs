//! The planner's messages as the tracker takes them in: references (offered to the
//! tracking law, or delayed by the fault injection) and statuses (the outcome of each
//! request, for the planning gate).

use super::messages::reference_from_msg;
use crate::{ReferenceTrajectory, Tracker};
use ascent_msgs::{PlanOutcome, PlannerStatus, Reference};
use std::collections::BTreeMap;

#[derive(Default)]
pub struct Inbox {
    /// Received, not yet taken in (they are at the points of the loop that look at them).
    references: Vec<Reference>,
    statuses: Vec<PlannerStatus>,
    /// Request id → outcome, and the references taken in (id → offered).
    outcomes: BTreeMap<u64, PlanOutcome>,
    received: BTreeMap<u64, bool>,
    /// References that are not valid trajectories.
    pub rejected: u64,
    /// Fault injection: references received and applied `delay_s` later (time to apply).
    delay_s: f64,
    delayed: Vec<(f64, f64, ReferenceTrajectory)>,
}

impl Inbox {
    pub fn new(delay_s: f64) -> Self {
        Inbox {
            delay_s,
            ..Inbox::default()
        }
    }

    pub fn reference(&mut self, r: Reference) {
        self.references.push(r);
    }

    pub fn status(&mut self, s: PlannerStatus) {
        self.statuses.push(s);
    }

    /// Take in what arrived, at simulated time `t`.
    pub fn drain(&mut self, tracker: &mut Tracker, t: f64) {
        for r in std::mem::take(&mut self.references) {
            match reference_from_msg(&r) {
                Ok(rt) => {
                    // The off-board reference (id 0) is on board before take-off: not delayed.
                    if self.delay_s > 0.0 && r.id > 0 {
                        self.delayed.push((t + self.delay_s, t, rt));
                    } else {
                        tracker.offer(rt);
                    }
                    self.received.insert(r.id, true);
                }
                Err(e) => {
                    self.rejected += 1;
                    tracing::warn!(id = r.id, %e, "reference refused");
                }
            }
        }
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.delayed)
            .into_iter()
            .partition(|(at, _, _)| *at <= t + 1e-9);
        self.delayed = later;
        for (_, received, rt) in due {
            tracing::info!(
                id = rt.id,
                received_s = received,
                applied_s = t,
                "delayed reference applied"
            );
            tracker.offer(rt);
        }
        for s in std::mem::take(&mut self.statuses) {
            self.outcomes.insert(s.request_id, s.outcome);
        }
    }

    /// Request n's outcome once it is resolved: its status, and its reference if it
    /// published one.
    pub fn resolved(&self, n: u64) -> Option<PlanOutcome> {
        match self.outcomes.get(&n) {
            Some(o) if o.published_reference() && !self.received.contains_key(&n) => None,
            o => o.copied(),
        }
    }
}
