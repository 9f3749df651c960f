//! Fault barriers of a lockstep session: the defined point of the step protocol at which a
//! `[faults] kill` lands (docs/faults.md).
//!
//! A barrier `NODE:gone@T` holds the plant at the first step k with t_k ≥ T: it publishes
//! `Truth(k)` (the launcher kills the node on seeing it), waits until the node's liveliness
//! token has vanished, and only then publishes `Sensors(k)`. The node therefore dies after it
//! answered step k − 1 and before it saw step k, in every run. `NODE:back@T` holds the
//! plant in the same way until the node's token is there again (its restart, which the
//! launcher starts on seeing that `Truth`): the node's first frame is `Sensors(k)`.

use std::fmt;
use std::str::FromStr;

/// What a barrier waits for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// The node's liveliness token has vanished.
    Gone,
    /// The node's liveliness token is there (again).
    Back,
}

/// One `--fault-barrier NODE:gone@T` or `NODE:back@T`.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultBarrier {
    pub node: String,
    pub presence: Presence,
    /// Simulated time [s]: the barrier holds the first step at or after it.
    pub at_s: f64,
}

/// Has the flight, at step time `t`, reached the fault time `at_s`? The one rule of the
/// plant's barriers and of the launcher's kills and restarts, so that they pick the same step
/// (times reached by steps of 0.01 s land a hair below their decimal value).
pub fn reached(t: f64, at_s: f64) -> bool {
    t + 1e-9 >= at_s
}

impl FaultBarrier {
    /// Is step time `t` the barrier's step (or past it)?
    pub fn is_due(&self, t: f64) -> bool {
        reached(t, self.at_s)
    }
}

/// A `--fault-barrier` value that is not `NODE:gone@T` or `NODE:back@T`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--fault-barrier `{given}`: {reason} (expected NODE:gone@T or NODE:back@T, T in s)")]
pub struct BarrierParseError {
    pub given: String,
    pub reason: &'static str,
}

impl FromStr for FaultBarrier {
    type Err = BarrierParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let fail = |reason| BarrierParseError {
            given: s.to_string(),
            reason,
        };
        let (node, rest) = s.split_once(':').ok_or_else(|| fail("no `:`"))?;
        let (presence, at) = rest.split_once('@').ok_or_else(|| fail("no `@`"))?;
        if node.is_empty() {
            return Err(fail("no node name"));
        }
        let presence = match presence {
            "gone" => Presence::Gone,
            "back" => Presence::Back,
            _ => return Err(fail("the condition is neither `gone` nor `back`")),
        };
        let at_s: f64 = at.parse().map_err(|_| fail("the time is not a number"))?;
        if !(at_s.is_finite() && at_s >= 0.0) {
            return Err(fail("the time must be finite and >= 0"));
        }
        Ok(FaultBarrier {
            node: node.to_string(),
            presence,
            at_s,
        })
    }
}

impl fmt::Display for FaultBarrier {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = match self.presence {
            Presence::Gone => "gone",
            Presence::Back => "back",
        };
        write!(f, "{}:{p}@{}", self.node, self.at_s)
    }
}

/// The barriers still ahead of the flight, in time order.
#[derive(Debug, Clone, Default)]
pub struct Barriers {
    pending: Vec<FaultBarrier>,
}

impl Barriers {
    pub fn new(mut barriers: Vec<FaultBarrier>) -> Self {
        barriers.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        Barriers { pending: barriers }
    }

    /// The barriers that hold step time `t`, removed from the schedule, in time order.
    pub fn take_due(&mut self, t: f64) -> Vec<FaultBarrier> {
        let n = self.pending.iter().take_while(|b| b.is_due(t)).count();
        self.pending.drain(..n).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_both_conditions() {
        let b: FaultBarrier = "estimator:gone@32".parse().unwrap();
        assert_eq!(b.node, "estimator");
        assert_eq!(b.presence, Presence::Gone);
        assert_eq!(b.at_s, 32.0);
        let back: FaultBarrier = "planner:back@22.5".parse().unwrap();
        assert_eq!(back.presence, Presence::Back);
        assert_eq!(back.to_string(), "planner:back@22.5");
        assert_eq!(back.to_string().parse::<FaultBarrier>().unwrap(), back);
    }

    #[test]
    fn bad_values_name_what_is_wrong() {
        for (s, why) in [
            ("estimator", "no `:`"),
            ("estimator:gone", "no `@`"),
            (":gone@3", "no node name"),
            ("estimator:dead@3", "neither"),
            ("estimator:gone@x", "not a number"),
            ("estimator:gone@-1", "finite"),
            ("estimator:gone@NaN", "finite"),
        ] {
            let e = s.parse::<FaultBarrier>().unwrap_err();
            assert!(e.to_string().contains(why), "{s}: {e}");
            assert!(e.to_string().contains(s), "{s}: {e}");
        }
    }

    #[test]
    fn barriers_come_due_once_in_time_order() {
        let mut b = Barriers::new(vec![
            "e:back@32.3".parse().unwrap(),
            "e:gone@32".parse().unwrap(),
        ]);
        assert!(b.take_due(31.99).is_empty());
        // 32.0 reached by steps of 0.01 s lands a hair below 32 in floating point.
        let due = b.take_due(31.999_999_999_9);
        assert_eq!(due.len(), 1);
        assert_eq!(due[0].presence, Presence::Gone);
        assert!(b.take_due(32.1).is_empty());
        let due = b.take_due(40.0);
        assert_eq!(due.len(), 1);
        assert_eq!(due[0].presence, Presence::Back);
        assert!(b.take_due(50.0).is_empty());
    }
}
