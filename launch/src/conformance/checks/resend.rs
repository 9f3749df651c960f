//! Retransmission: once the flight has ended the kit sends the node's last input again,
//! byte for byte; the node must send its last answer again, byte for byte (the same
//! sequence number), within [`Limits::answer`](crate::conformance::session::Limits).

use super::at_of;
use crate::conformance::observe::copy_after;
use crate::conformance::report::{At, Check, Rule};
use crate::conformance::roles::RoleKeys;
use crate::conformance::session::{InjectionKind, Observation};
use crate::outputs::record::header_fields;

pub fn check(obs: &Observation, keys: &RoleKeys) -> Check {
    let rule = Rule::Retransmission;
    if !keys.answers_again {
        return Check::skip(
            rule,
            At::Phase("end of flight"),
            keys.input,
            "the plant has ended its flight when the loop pauses: nothing to answer again",
        );
    }
    let Some(inj) = obs
        .injections
        .iter()
        .find(|i| i.kind == InjectionKind::Resend)
    else {
        return Check::fail(
            rule,
            At::Phase("end of flight"),
            keys.input,
            "not probed: the flight did not reach its end, where the kit sends the last input again",
        );
    };
    let input = crate::conformance::observe::Seen {
        at: inj.at,
        topic: inj.topic.clone(),
        encoding: String::new(),
        payload: inj.payload.clone(),
    };
    let at = at_of(&input);
    let Some(copy) = copy_after(&obs.seen, keys, inj.index) else {
        return Check::fail(
            rule,
            at,
            keys.input,
            format!(
                "no copy of the node's last answer within {:?} of its input sent again",
                obs.limits.answer
            ),
        );
    };
    let waited = copy.at.saturating_duration_since(inj.at);
    if waited > obs.limits.answer {
        return Check::fail(
            rule,
            at,
            &copy.topic,
            format!("its answer again only after {waited:?}"),
        );
    }
    let last = obs.seen[..inj.index]
        .iter()
        .rev()
        .find(|s| s.topic == copy.topic)
        .map(|s| s.payload.as_slice());
    let seq = |p: &[u8]| header_fields(p).map_or(0, |(s, _)| s);
    if last != Some(copy.payload.as_slice()) {
        return Check::fail(
            rule,
            at,
            &copy.topic,
            format!(
                "sent an older answer again (sequence {}, its last was {})",
                seq(&copy.payload),
                last.map_or(0, seq)
            ),
        );
    }
    Check::pass(
        rule,
        at,
        &copy.topic,
        format!(
            "its last answer again, byte for byte (sequence {}), {:.0} ms after its input again",
            seq(&copy.payload),
            waited.as_secs_f64() * 1e3
        ),
    )
}
