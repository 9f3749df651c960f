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
