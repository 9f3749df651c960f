//! The flight went on step by step with the node, to its end, and the launcher's session
//! ended cleanly.

use super::last_step;
use crate::conformance::report::{Check, Rule};
use crate::conformance::session::{LauncherEnd, Observation};

pub fn check(obs: &Observation) -> Check {
    let at = last_step(&obs.seen);
    let rule = Rule::LockstepProgress;
    if let Some(why) = &obs.aborted {
        let then = match &obs.launcher {
            LauncherEnd::Finished => String::new(),
            LauncherEnd::Failed(e) => format!("; the session then failed: {}", first_line(e)),
            LauncherEnd::Abandoned => "; the launcher did not end".to_string(),
        };
        return Check::fail(
            rule,
            at,
            "plant/truth",
            format!("the kit stopped the flight: {why}{then}"),
        );
    }
    match &obs.launcher {
        LauncherEnd::Finished => Check::pass(
            rule,
            at,
            "plant/truth",
            "the flight ran to its end and the session closed",
        ),
        LauncherEnd::Failed(e) => Check::fail(
            rule,
            at,
            "-",
            format!("the session failed: {}", first_line(e)),
        ),
        LauncherEnd::Abandoned => Check::fail(
            rule,
            at,
            "-",
            "the launcher did not end after the kit stopped the flight",
        ),
    }
}

/// The error's first line, without the launcher's lead-in to a node's log lines (they are in
/// the run folder).
fn first_line(e: &str) -> &str {
    let line = e.lines().next().unwrap_or(e);
    line.strip_suffix("; its last log lines:").unwrap_or(line)
}
