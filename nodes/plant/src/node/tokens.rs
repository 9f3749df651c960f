//! The other nodes as the plant sees them, from their liveliness tokens: the tracker's loss
//! (the hold, then the end of the flight) and the fault barriers' conditions. Token changes
//! are inputs of the runtime, taken in as they come, at the simulated time the flight is at.

use crate::barrier::{FaultBarrier, Presence};
use ascent_msgs::bus::AliveEvent;
use std::collections::BTreeSet;

pub struct Tokens {
    present: BTreeSet<String>,
    /// Simulated time at which the tracker's token vanished; `None` while it is there.
    tracker_lost_at: Option<f64>,
    hold_s: f64,
}

impl Tokens {
    pub fn new(hold_s: f64) -> Self {
        Tokens {
            present: BTreeSet::new(),
            tracker_lost_at: None,
            hold_s,
        }
    }

    /// One liveliness change, seen with the flight at simulated time `t`.
    pub fn take_in(&mut self, ev: AliveEvent, t: f64) {
        match ev {
            AliveEvent::Gone(n) => {
                self.present.remove(n.as_str());
                if n.as_str() == "tracker" {
                    tracing::warn!(
                        t,
                        hold_s = self.hold_s,
                        "the tracker is gone: holding the last command"
                    );
                    self.tracker_lost_at.get_or_insert(t);
                }
            }
            AliveEvent::Alive(n) => {
                if n.as_str() == "tracker" && self.tracker_lost_at.is_some() {
                    tracing::warn!(t, "the tracker is back: waiting for its commands again");
                    self.tracker_lost_at = None;
                }
                self.present.insert(n.as_str().to_string());
            }
        }
    }

    pub fn tracker_lost(&self) -> bool {
        self.tracker_lost_at.is_some()
    }

    /// `Some(reason)` once the hold after a tracker loss is over at step time `t`.
    pub fn hold_over(&self, t: f64) -> Option<String> {
        match self.tracker_lost_at {
            Some(lost) if t + 1e-9 >= lost + self.hold_s => Some(format!(
                "tracker lost: its liveliness token vanished at t = {lost:.2} s and no tracker came back; the plant held the last command for {:.2} s",
                self.hold_s
            )),
            _ => None,
        }
    }

    /// Does the barrier's condition hold?
    pub fn meets(&self, b: &FaultBarrier) -> bool {
        match b.presence {
            Presence::Gone => !self.present.contains(&b.node),
            Presence::Back => self.present.contains(&b.node),
        }
    }
}
