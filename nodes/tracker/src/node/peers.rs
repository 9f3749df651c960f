//! The estimator and the planner as the tracker sees them, from their liveliness tokens.
//! Token changes are queued as they arrive and taken in at the points of the loop that look
//! at them (the start of a step, the waits for an estimate and for the gate), with the step
//! and time the loop is at.

use ascent_msgs::bus::AliveEvent;
use std::time::{Duration, Instant};

/// How long a vanished node is taken for the end of the session first: at the normal end
/// the estimator and the planner exit on the launcher's `Stop`, and their tokens can vanish
/// before the tracker reads it.
pub const STOP_GRACE: Duration = Duration::from_millis(250);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lost {
    Planner,
    Estimator,
}

pub struct Peers {
    /// Token changes not yet taken in.
    queued: Vec<AliveEvent>,
    /// The step count at which the planner's current token was first seen (-1: before the
    /// start); `None` while it is gone.
    pub planner_since: Option<i64>,
    /// The estimator's token vanished and no estimate has come since.
    pub estimator_lost_at: Option<f64>,
    /// When (simulated time, wall time) the planner's token vanished, while it is gone.
    pub planner_lost: Option<(f64, Instant)>,
    /// Tokens seen vanishing and not yet reported (node, simulated and wall time): a loss is
    /// a warning only if the launcher's `Stop` has not come STOP_GRACE later.
    pub unreported: Vec<(Lost, f64, Instant)>,
    pub step: i64,
}

impl Peers {
    pub fn new() -> Self {
        Peers {
            queued: Vec::new(),
            planner_since: Some(-1),
            estimator_lost_at: None,
            planner_lost: None,
            unreported: Vec::new(),
            step: 0,
        }
    }

    pub fn queue(&mut self, ev: AliveEvent) {
        self.queued.push(ev);
    }

    /// Take in the token changes queued (the loop is at simulated time `t`).
    pub fn poll(&mut self, t: f64) {
        for ev in std::mem::take(&mut self.queued) {
            match ev {
                AliveEvent::Alive(n) if n.as_str() == "planner" => {
                    if self.planner_since.is_none() {
                        // Back before its loss was reported: the loss was real all the same.
                        self.report(Lost::Planner);
                        tracing::info!(
                            t,
                            "the planner joined: its regenerations are awaited again"
                        );
                        self.planner_since = Some(self.step);
                        self.planner_lost = None;
                    }
                }
                AliveEvent::Gone(n) if n.as_str() == "planner" => {
                    if self.planner_since.is_some() {
                        self.unreported.push((Lost::Planner, t, Instant::now()));
                    }
                    self.planner_since = None;
                    self.planner_lost.get_or_insert((t, Instant::now()));
                }
                AliveEvent::Alive(n)
                    if n.as_str() == "estimator"
                        && (self.estimator_lost_at.is_some()
                            || self.is_unreported(Lost::Estimator)) =>
                {
                    self.report(Lost::Estimator);
                    tracing::warn!(t, "the estimator is back: its estimates are awaited again");
                    self.estimator_lost_at = None;
                }
                AliveEvent::Gone(n) if n.as_str() == "estimator" => {
                    if !self.is_unreported(Lost::Estimator) {
                        self.unreported.push((Lost::Estimator, t, Instant::now()));
                    }
                    self.estimator_lost_at.get_or_insert(t);
                }
                _ => {}
            }
        }
    }

    /// Report the losses seen STOP_GRACE ago or more (the launcher's `Stop` has not come:
    /// the runtime would have ended the node). Never waits.
    pub fn settle_losses(&mut self) {
        for who in [Lost::Planner, Lost::Estimator] {
            if self
                .unreported
                .iter()
                .any(|l| l.0 == who && l.2.elapsed() >= STOP_GRACE)
            {
                self.report(who);
            }
        }
    }

    /// The warning for `who`'s loss, if it is not yet reported.
    pub fn report(&mut self, who: Lost) {
        let Some(i) = self.unreported.iter().position(|l| l.0 == who) else {
            return;
        };
        let (_, t, _) = self.unreported.remove(i);
        match who {
            Lost::Planner => {
                tracing::warn!(
                    t,
                    "the planner is gone: flying on with the reference in force"
                )
            }
            Lost::Estimator => tracing::warn!(
                t,
                "the estimator is gone: holding the last command without estimates"
            ),
        }
    }

    pub fn is_unreported(&self, who: Lost) -> bool {
        self.unreported.iter().any(|l| l.0 == who)
    }

    /// Will the planner answer a regeneration due at this step?
    pub fn planner_answers(&self) -> bool {
        self.planner_since.is_some_and(|s| s < self.step)
    }
}
