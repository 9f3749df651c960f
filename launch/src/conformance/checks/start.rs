//! Start: the node's liveliness token, and nothing on its outputs before `Start`.

use super::control_index;
use crate::conformance::report::{At, Check, Rule};
use crate::conformance::roles::RoleKeys;
use crate::conformance::session::Observation;

pub fn checks(obs: &Observation, keys: &RoleKeys) -> Vec<Check> {
    vec![liveliness(obs), silent_before_start(obs, keys)]
}

fn liveliness(obs: &Observation) -> Check {
    let key = format!("alive/{}", obs.role);
    let at = At::Phase("start");
    match obs.alive_at {
        Some(t) => Check::pass(
            Rule::StartLiveliness,
            at,
            &key,
            format!(
                "token seen {:.2} s after the node started",
                t.duration_since(obs.spawned_at).as_secs_f64()
            ),
        ),
        None => Check::fail(
            Rule::StartLiveliness,
            at,
            &key,
            match &obs.exit {
                Some(e) if !e.killed_by_kit => {
                    format!("no liveliness token: the node ended first ({})", e.how)
                }
                _ => format!(
                    "no liveliness token within {:?} of the node's start",
                    obs.limits.startup
                ),
            },
        ),
    }
}

fn silent_before_start(obs: &Observation, keys: &RoleKeys) -> Check {
    let at = At::Phase("before Start");
    let Some(start) = control_index(&obs.seen, false) else {
        return Check::fail(
            Rule::StartSilent,
            at,
            "session/control",
            "the launcher never sent Start (it waits for every token)",
        );
    };
    match obs.seen[..start].iter().find(|s| keys.is_output(&s.topic)) {
        Some(s) => Check::fail(
            Rule::StartSilent,
            at,
            &s.topic,
            "the node published before Start",
        ),
        None => Check::pass(
            Rule::StartSilent,
            at,
            "session/control",
            "nothing on the node's outputs before Start",
        ),
    }
}
