//! A corrupt sample: the kit publishes bytes that do not decode on the node's input key
//! mid-flight; the node goes on, and its final `NodeStatus.dropped_messages` counts it.

use super::{at_of, final_status};
use crate::conformance::observe::new_output_after;
use crate::conformance::report::{At, Check, Rule};
use crate::conformance::roles::RoleKeys;
use crate::conformance::session::{InjectionKind, Observation};

pub fn check(obs: &Observation, keys: &RoleKeys) -> Check {
    let rule = Rule::CorruptSample;
    let sent: Vec<_> = obs
        .injections
        .iter()
        .filter(|i| i.kind == InjectionKind::Corrupt)
        .collect();
    let Some(first) = sent.first() else {
        return Check::fail(
            rule,
            At::Phase("flight"),
            keys.input,
            "the flight ended before the kit could send its corrupt sample",
        );
    };
    let at = obs.seen[..first.index.min(obs.seen.len())]
        .iter()
        .rev()
        .find(|s| s.topic == keys.input)
        .map_or(At::Phase("flight"), at_of);
    if !new_output_after(&obs.seen, keys, first.index) {
        return Check::fail(
            rule,
            at,
            keys.input,
            "the node published nothing new after the corrupt sample",
        );
    }
    let status = keys.status();
    match final_status(obs, keys) {
        None => Check::fail(
            rule,
            at,
            &status,
            "no final NodeStatus to count the corrupt sample in",
        ),
        Some(s) if s.dropped_messages < sent.len() as u64 => Check::fail(
            rule,
            at,
            &status,
            format!(
                "dropped_messages = {}, the kit sent {} corrupt sample(s) on {}",
                s.dropped_messages,
                sent.len(),
                keys.input
            ),
        ),
        Some(s) => Check::pass(
            rule,
            at,
            keys.input,
            format!(
                "the node went on; its final dropped_messages = {} (the kit sent {})",
                s.dropped_messages,
                sent.len()
            ),
        ),
    }
}
