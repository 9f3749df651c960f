//! The checks, each a function of what a session left ([`Observation`]): a list of
//! [`Check`]s, one per rule and key, the first violation named with its step.

pub mod compare;
mod corrupt;
mod pairing;
mod progress;
mod realtime;
mod resend;
mod sequence;
mod start;
mod stop;

use super::observe::{first_copies, Seen};
use super::report::{At, Check};
use super::roles::RoleKeys;
use super::session::Observation;
use ascent_msgs::{
    Command, Estimate, NodeState, NodeStatus, Sensors, SessionAction, SessionControl, Truth,
};

pub use compare::compare_with_builtin;
pub use realtime::realtime;

/// Every check of the lockstep session with the node under test.
pub fn lockstep(obs: &Observation) -> Vec<Check> {
    let keys = RoleKeys::of(obs.role);
    let mut checks = start::checks(obs, &keys);
    checks.push(progress::check(obs));
    checks.extend(pairing::checks(obs));
    checks.extend(sequence::checks(obs, &keys));
    checks.push(resend::check(obs, &keys));
    checks.push(corrupt::check(obs, &keys));
    checks.extend(stop::checks(obs, &keys));
    checks
}

/// The index of the first `SessionControl` of `action`'s kind.
fn control_index(seen: &[Seen], stop: bool) -> Option<usize> {
    seen.iter().position(|s| {
        s.topic == "session/control"
            && ascent_msgs::codec::decode::<SessionControl>(&s.payload)
                .is_ok_and(|c| matches!(c.action, SessionAction::Stop { .. }) == stop)
    })
}

/// The node's `NodeStatus { state: Finished }`, if it sent one.
fn final_status(obs: &Observation, keys: &RoleKeys) -> Option<NodeStatus> {
    first_copies::<NodeStatus>(&obs.seen, &keys.status())
        .into_iter()
        .map(|a| a.msg)
        .find(|s| s.state == NodeState::Finished)
}

/// Where a sample belongs: its step if its message has one, else its time.
fn at_of(s: &Seen) -> At {
    use ascent_msgs::codec::decode;
    let step = match s.topic.as_str() {
        "plant/sensors" => decode::<Sensors>(&s.payload).ok().map(|m| m.step),
        "plant/truth" => decode::<Truth>(&s.payload).ok().map(|m| m.step),
        "estimator/estimate" => decode::<Estimate>(&s.payload).ok().map(|m| m.step),
        "tracker/command" => decode::<Command>(&s.payload).ok().map(|m| m.step),
        _ => None,
    };
    match (step, crate::outputs::record::header_fields(&s.payload)) {
        (Some(k), _) => At::Step(k),
        (None, Some((_, t))) => At::Time(t),
        (None, None) => At::Phase("flight"),
    }
}

/// The last step the plant published, as the place of a session-wide check.
fn last_step(seen: &[Seen]) -> At {
    first_copies::<Truth>(seen, "plant/truth")
        .last()
        .map_or(At::Phase("start"), |t| At::Step(t.msg.step))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conformance::observe::copy_after;
    use crate::conformance::session::{LauncherEnd, Limits};
    use crate::launch_file::role::NodeRole;
    use std::time::Instant;

    /// A payload with the common header (WIRE.md: u16 version, u64 sequence, f64 time)
    /// and `tail`.
    fn payload(seq: u64, t: f64, tail: u8) -> Vec<u8> {
        let mut p = 3u16.to_le_bytes().to_vec();
        p.extend(seq.to_le_bytes());
        p.extend(t.to_le_bytes());
        p.push(tail);
        p
    }

    fn seen(topic: &str, payload: Vec<u8>) -> Seen {
        Seen {
            at: Instant::now(),
            topic: topic.into(),
            encoding: String::new(),
            payload,
        }
    }

    fn observation(seen: Vec<Seen>) -> Observation {
        Observation {
            role: NodeRole::Estimator,
            seen,
            under_test: true,
            spawned_at: Instant::now(),
            alive_at: None,
            exit: None,
            launcher: LauncherEnd::Finished,
            aborted: None,
            injections: Vec::new(),
            node_log: "estimator.log".into(),
            limits: Limits::default(),
        }
    }

    fn sequence_of(samples: Vec<Seen>) -> Check {
        let obs = observation(samples);
        sequence::checks(&obs, &RoleKeys::of(NodeRole::Estimator))
            .into_iter()
            .next()
            .expect("one key")
    }

    const KEY: &str = "estimator/estimate";

    #[test]
    fn sequences_one_two_three_with_copies_pass() {
        let c = sequence_of(vec![
            seen(KEY, payload(1, 0.0, 1)),
            seen(KEY, payload(2, 0.01, 2)),
            seen(KEY, payload(2, 0.01, 2)),
            seen(KEY, payload(3, 0.02, 3)),
        ]);
        assert!(c.passed, "{c}");
        assert!(c.detail.contains("1..3"), "{c}");
        assert!(c.detail.contains("1 byte-identical"), "{c}");
    }

    #[test]
    fn a_gap_in_the_sequence_fails_at_its_time() {
        let c = sequence_of(vec![
            seen(KEY, payload(1, 0.0, 1)),
            seen(KEY, payload(3, 0.02, 3)),
        ]);
        assert!(!c.passed);
        assert_eq!(c.at, At::Time(0.02));
        assert!(c.detail.contains("sequence 3 where 2 was due"), "{c}");
    }

    #[test]
    fn a_repeated_sequence_with_other_bytes_fails() {
        let c = sequence_of(vec![
            seen(KEY, payload(1, 0.0, 1)),
            seen(KEY, payload(1, 0.0, 9)),
        ]);
        assert!(!c.passed);
        assert!(c.detail.contains("not a copy"), "{c}");
    }

    #[test]
    fn a_copy_is_found_only_after_the_mark() {
        let keys = RoleKeys::of(NodeRole::Estimator);
        let samples = vec![
            seen(KEY, payload(1, 0.0, 1)),
            seen("plant/sensors", payload(1, 0.0, 7)),
            seen(KEY, payload(1, 0.0, 1)),
        ];
        assert!(copy_after(&samples, &keys, 2).is_some());
        assert!(
            copy_after(&samples, &keys, 0).is_none(),
            "nothing before the mark"
        );
        assert!(
            copy_after(&samples, &keys, 3).is_none(),
            "nothing after the end"
        );
    }

    #[test]
    fn nothing_before_start_passes_and_an_early_output_fails() {
        use ascent_msgs::codec::encode;
        let start = encode(&SessionControl {
            header: ascent_msgs::Header {
                sequence: 1,
                ..ascent_msgs::Header::new("launcher", 0.0)
            },
            action: SessionAction::Start,
        });
        let keys = RoleKeys::of(NodeRole::Estimator);
        let good = observation(vec![
            seen("session/control", start.clone()),
            seen(KEY, payload(1, 0.0, 1)),
        ]);
        let bad = observation(vec![
            seen(KEY, payload(1, 0.0, 1)),
            seen("session/control", start),
        ]);
        let silent = |o: &Observation| {
            start::checks(o, &keys)
                .into_iter()
                .find(|c| c.rule == crate::conformance::Rule::StartSilent)
                .expect("the check")
        };
        assert!(silent(&good).passed);
        let c = silent(&bad);
        assert!(!c.passed);
        assert_eq!(c.key, KEY);
    }
}
