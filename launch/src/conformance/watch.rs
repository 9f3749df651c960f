//! The kit's watch over a flight, every 20 ms: the node's token and exit, Start, Stop and
//! the plant's steps, the corrupt sample, and the flight's progress — a flight that cannot
//! go on is stopped by the kit itself, so that nothing waits for ever.

use super::error::KitError;
use super::inject::{InjectionKind, Injector};
use super::observe::Observed;
use super::roles::RoleKeys;
use super::session::{Limits, NodeExit, Plan, Probes};
use crate::launch_file::role::NodeRole;
use crate::session::supervisor::NodeProcess;
use ascent_msgs::bus::{AliveEvent, AliveWatch};
use ascent_msgs::codec::decode;
use ascent_msgs::keys::NodeName;
use ascent_msgs::{SessionAction, SessionControl, Truth};
use std::time::{Duration, Instant};

/// The kit's watch over a flight: the node's token and exit, the corrupt sample, and
/// the flight's progress (a flight that stalls is stopped by the kit).
pub struct Watch {
    role: NodeRole,
    limits: Limits,
    probes: Probes,
    node: Option<NodeProcess>,
    alive: AliveWatch,
    injector: Injector,
    pub spawned_at: Instant,
    pub alive_at: Option<Instant>,
    pub exit: Option<NodeExit>,
    corrupted: bool,
    /// How many samples were looked at.
    cursor: usize,
    start_at: Option<Instant>,
    stop_at: Option<Instant>,
    plant_done: bool,
    last_truth: Option<(u64, Instant)>,
    pub aborted: Option<(String, Instant)>,
    /// When the kit last sent its own `Stop`.
    stop_sent: Instant,
}

impl Watch {
    pub fn new(
        plan: &Plan,
        node: Option<NodeProcess>,
        alive: AliveWatch,
        injector: Injector,
    ) -> Self {
        Watch {
            role: plan.role,
            limits: plan.limits,
            probes: plan.probes,
            node,
            alive,
            injector,
            spawned_at: Instant::now(),
            alive_at: None,
            exit: None,
            corrupted: false,
            cursor: 0,
            start_at: None,
            stop_at: None,
            plant_done: false,
            last_truth: None,
            aborted: None,
            stop_sent: Instant::now(),
        }
    }

    pub fn tick(&mut self, seen: &Observed, keys: &RoleKeys) -> Result<(), KitError> {
        self.note_liveliness()?;
        self.note_exit();
        self.note_samples(seen);
        self.corrupt_input(seen, keys)?;
        match &self.aborted {
            None => {
                if let Some(why) = self.stalled() {
                    tracing::warn!(%why, "the kit stops the flight");
                    self.injector.stop(&format!("conformance kit: {why}"))?;
                    self.aborted = Some((why, Instant::now()));
                    self.stop_sent = Instant::now();
                }
            }
            // Again every second, for the nodes that subscribed after the first one.
            Some((why, _)) if self.stop_sent.elapsed() > Duration::from_secs(1) => {
                self.injector.stop(&format!("conformance kit: {why}"))?;
                self.stop_sent = Instant::now();
            }
            Some(_) => {}
        }
        Ok(())
    }

    fn note_liveliness(&mut self) -> Result<(), KitError> {
        let me = NodeName::new(self.role.as_str())?;
        while let Some(ev) = self.alive.recv_timeout(Duration::ZERO)? {
            if matches!(&ev, AliveEvent::Alive(n) if *n == me) {
                self.alive_at.get_or_insert_with(Instant::now);
            }
        }
        Ok(())
    }

    fn note_exit(&mut self) {
        if self.exit.is_some() {
            return;
        }
        let Some(p) = self.node.as_mut() else {
            return;
        };
        if let Ok(Some(status)) = p.child.try_wait() {
            self.exit = Some(NodeExit {
                at: Instant::now(),
                code: status.code(),
                how: p.exited().unwrap_or_else(|| status.to_string()),
                killed_by_kit: false,
            });
        }
    }

    /// Start, Stop, the plant's steps and its end, from the samples that came since the
    /// last look.
    fn note_samples(&mut self, seen: &Observed) {
        let seen = seen.lock();
        for s in &seen[self.cursor..] {
            match s.topic.as_str() {
                "session/control" => match decode::<SessionControl>(&s.payload) {
                    Ok(c) if c.action == SessionAction::Start => {
                        self.start_at.get_or_insert(s.at);
                    }
                    Ok(_) => {
                        self.stop_at.get_or_insert(s.at);
                    }
                    Err(_) => {}
                },
                "plant/truth" => {
                    if let Ok(t) = decode::<Truth>(&s.payload) {
                        self.last_truth = Some((t.step, s.at));
                    }
                }
                "plant/done" => self.plant_done = true,
                _ => {}
            }
        }
        self.cursor = seen.len();
    }

    /// [`Probes::corrupt_after`]: bytes that do not decode, on the node's input key, with
    /// the input's encoding.
    fn corrupt_input(&mut self, seen: &Observed, keys: &RoleKeys) -> Result<(), KitError> {
        let Some(after) = self.probes.corrupt_after else {
            return Ok(());
        };
        if self.corrupted || self.node.is_none() || seen.count(keys.input) < after {
            return Ok(());
        }
        self.corrupted = true;
        let garbage = b"\x01\x00not an ascent message".to_vec();
        self.injector.put(
            InjectionKind::Corrupt,
            seen.len(),
            keys.input,
            &keys.input_encoding,
            &garbage,
        )
    }

    /// Why the flight cannot go on, if it cannot.
    fn stalled(&self) -> Option<String> {
        let role = self.role;
        if self.node.is_some()
            && self.alive_at.is_none()
            && self.spawned_at.elapsed() > self.limits.startup
        {
            return Some(format!(
                "no liveliness token alive/{role} within {:?} of the node's start",
                self.limits.startup
            ));
        }
        if let Some(e) = self.exit.as_ref().filter(|_| self.stop_at.is_none()) {
            return Some(format!("the node under test ended before Stop ({})", e.how));
        }
        if self.plant_done || self.stop_at.is_some() {
            return None;
        }
        match (self.start_at, self.last_truth) {
            (Some(start), None) if start.elapsed() > self.limits.first_step => Some(format!(
                "no step 0 from the plant within {:?} of Start",
                self.limits.first_step
            )),
            (_, Some((k, at))) if at.elapsed() > self.limits.stall => Some(format!(
                "the loop stalled after step {k}: no Truth({}) for {:?}",
                k + 1,
                self.limits.stall
            )),
            _ => None,
        }
    }

    pub fn abandoned(&self) -> bool {
        self.aborted
            .as_ref()
            .is_some_and(|(_, at)| at.elapsed() > self.limits.session_end)
    }

    /// Wait for the node's exit (bounded by [`Limits::stop`] from now), then kill it.
    pub fn await_exit(&mut self, seen: &Observed) {
        self.note_samples(seen);
        let deadline = Instant::now() + self.limits.stop;
        while self.exit.is_none() && self.node.is_some() && Instant::now() < deadline {
            self.note_exit();
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.note_liveliness();
        if let (None, Some(p)) = (&self.exit, self.node.as_mut()) {
            tracing::warn!(role = %self.role, "the node under test did not exit: killing it");
            let _ = p.child.kill();
            let _ = p.child.wait();
            self.exit = Some(NodeExit {
                at: Instant::now(),
                code: None,
                how: "killed by the kit".into(),
                killed_by_kit: true,
            });
        }
    }
}
