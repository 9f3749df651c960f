//! Realtime: the same session at 1× wall time, with the node under test, flies to its
//! end: the node answers, publishes its final status and exits with code 0 after `Stop`.

use super::{final_status, last_step, progress, stop};
use crate::conformance::observe::new_output_after;
use crate::conformance::report::{Check, Rule};
use crate::conformance::roles::RoleKeys;
use crate::conformance::session::Observation;

pub fn realtime(obs: &Observation) -> Vec<Check> {
    let keys = RoleKeys::of(obs.role);
    let at = last_step(&obs.seen);
    let rule = Rule::Realtime;
    let flown = progress::check(obs);
    let answers = obs
        .seen
        .iter()
        .filter(|s| keys.is_output(&s.topic) && s.topic != keys.status())
        .count();
    let problem = if !flown.passed {
        Some((flown.key.clone(), flown.detail.clone()))
    } else if !new_output_after(&obs.seen, &keys, 0) || answers == 0 {
        Some((
            keys.outputs[0].clone(),
            "the node published nothing".to_string(),
        ))
    } else if final_status(obs, &keys).is_none() {
        Some((
            keys.status(),
            "no final NodeStatus { state: Finished }".to_string(),
        ))
    } else {
        stop::checks(obs, &keys)
            .into_iter()
            .find(|c| !c.passed)
            .map(|c| (c.key, c.detail))
    };
    vec![match problem {
        Some((key, why)) => Check::fail(rule, at, &key, why),
        None => Check::pass(
            rule,
            at,
            &keys.outputs[0],
            format!(
                "flew at 1× to its end; {answers} samples from the node; Finished; exit code 0"
            ),
        ),
    }]
}
