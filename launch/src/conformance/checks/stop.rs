//! Stop: after `SessionControl::Stop` the node publishes its final
//! `NodeStatus { state: Finished }` and exits with code 0 within
//! [`Limits::stop`](crate::conformance::session::Limits).

use super::{control_index, final_status};
use crate::conformance::report::{At, Check, Rule};
use crate::conformance::roles::RoleKeys;
use crate::conformance::session::Observation;

pub fn checks(obs: &Observation, keys: &RoleKeys) -> Vec<Check> {
    vec![status(obs, keys), exit(obs)]
}

fn status(obs: &Observation, keys: &RoleKeys) -> Check {
    let key = keys.status();
    let at = At::Phase("after Stop");
    match final_status(obs, keys) {
        Some(s) => Check::pass(
            Rule::StopStatus,
            at,
            &key,
            format!(
                "Finished, dropped_messages {}, last_error {:?}",
                s.dropped_messages, s.last_error
            ),
        ),
        None => Check::fail(
            Rule::StopStatus,
            at,
            &key,
            "no NodeStatus { state: Finished } from the node",
        ),
    }
}

fn exit(obs: &Observation) -> Check {
    let at = At::Phase("after Stop");
    let rule = Rule::StopExit;
    let Some(stop) = control_index(&obs.seen, true).map(|i| obs.seen[i].at) else {
        return Check::fail(rule, at, "session/control", "no Stop was sent");
    };
    let Some(e) = &obs.exit else {
        return Check::skip(rule, at, "-", "the built-in node (the launcher's child)");
    };
    if e.killed_by_kit {
        return Check::fail(
            rule,
            at,
            "session/control",
            format!(
                "still running {:?} after Stop: killed by the kit",
                obs.limits.stop
            ),
        );
    }
    let after = e.at.saturating_duration_since(stop).as_secs_f64();
    if e.at < stop {
        return Check::fail(
            rule,
            at,
            "session/control",
            format!("the node ended before Stop ({})", e.how),
        );
    }
    if e.code != Some(0) {
        return Check::fail(
            rule,
            at,
            "session/control",
            format!("{} after Stop, not exit code 0", e.how),
        );
    }
    if after > obs.limits.stop.as_secs_f64() {
        return Check::fail(
            rule,
            at,
            "session/control",
            format!("exit code 0 only {after:.2} s after Stop"),
        );
    }
    Check::pass(
        rule,
        at,
        "session/control",
        format!("exit code 0, {after:.2} s after Stop"),
    )
}
