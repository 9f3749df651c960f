//! Sequence numbers 1, 2, 3, ... per key; a repeated number only as a retransmission, the
//! same bytes (`msgs/PROTOCOL.md`, "Keys and roles", "Retransmission").

use super::at_of;
use crate::conformance::report::{At, Check, Rule};
use crate::conformance::roles::RoleKeys;
use crate::conformance::session::Observation;
use crate::outputs::record::header_fields;
use std::collections::BTreeMap;

pub fn checks(obs: &Observation, keys: &RoleKeys) -> Vec<Check> {
    keys.outputs
        .iter()
        .filter(|k| obs.seen.iter().any(|s| &s.topic == *k))
        .map(|k| key(obs, k))
        .collect()
}

fn key(obs: &Observation, key: &str) -> Check {
    let rule = Rule::Sequence;
    // sequence -> the bytes first sent with it.
    let mut sent: BTreeMap<u64, &[u8]> = BTreeMap::new();
    let mut next = 1u64;
    let mut copies = 0usize;
    for s in obs.seen.iter().filter(|s| s.topic == key) {
        let Some((seq, _)) = header_fields(&s.payload) else {
            return Check::fail(rule, at_of(s), key, "a sample too short for a header");
        };
        match sent.get(&seq) {
            Some(bytes) if *bytes == s.payload.as_slice() => copies += 1,
            Some(_) => {
                return Check::fail(
                    rule,
                    at_of(s),
                    key,
                    format!("sequence {seq} again with other bytes (not a copy)"),
                )
            }
            None if seq == next => {
                sent.insert(seq, &s.payload);
                next += 1;
            }
            None => {
                return Check::fail(
                    rule,
                    at_of(s),
                    key,
                    format!("sequence {seq} where {next} was due"),
                )
            }
        }
    }
    Check::pass(
        rule,
        At::Phase("flight"),
        key,
        format!("1..{} in order, {copies} byte-identical copies", next - 1),
    )
}
