//! The kit's report: one line per check — passed or failed, the rule, the step (sim step
//! k or a phase) and the key — and the verdict.

use std::fmt;

/// The rules of `msgs/PROTOCOL.md` the kit checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Start: the liveliness token `ascent/<session>/alive/<role>`.
    StartLiveliness,
    /// Start: nothing on the role's outputs before `Start`.
    StartSilent,
    /// Lockstep: the flight goes on step by step with the node (no stall, no early exit).
    LockstepProgress,
    /// Lockstep: each output answers the right step, with its time.
    LockstepPairing,
    /// Sequence numbers 1, 2, 3, ... per key; a repeat is a byte-identical copy.
    Sequence,
    /// Retransmission: the last input again gets the last answer again, byte for byte.
    Retransmission,
    /// A corrupt sample is dropped and counted; the node goes on.
    CorruptSample,
    /// Stop: the final `NodeStatus { state: Finished }`.
    StopStatus,
    /// Stop: exit code 0 within the timeout.
    StopExit,
    /// The outputs agree with the built-in node's on the same case.
    MatchesBuiltin,
    /// Realtime: the same session at 1× completes with the node.
    Realtime,
}

impl Rule {
    pub fn name(self) -> &'static str {
        match self {
            Rule::StartLiveliness => "start.liveliness",
            Rule::StartSilent => "start.silent-before-start",
            Rule::LockstepProgress => "lockstep.progress",
            Rule::LockstepPairing => "lockstep.pairing",
            Rule::Sequence => "sequence.per-key",
            Rule::Retransmission => "retransmission",
            Rule::CorruptSample => "corrupt-sample",
            Rule::StopStatus => "stop.final-status",
            Rule::StopExit => "stop.exit",
            Rule::MatchesBuiltin => "outputs.match-builtin",
            Rule::Realtime => "realtime.completes",
        }
    }
}

/// Where in the session a check looked: a step or a phase.
#[derive(Debug, Clone, PartialEq)]
pub enum At {
    Step(u64),
    /// A message's simulated time (one without a step).
    Time(f64),
    Phase(&'static str),
}

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            At::Step(k) => write!(f, "step {k}"),
            At::Time(t) => write!(f, "t = {t:.2} s"),
            At::Phase(p) => f.write_str(p),
        }
    }
}

/// One check's outcome.
#[derive(Debug, Clone)]
pub struct Check {
    pub rule: Rule,
    pub passed: bool,
    /// Not applicable to the role (counts as passed).
    pub skipped: bool,
    pub at: At,
    /// The key (without `ascent/<session>/`) or `-`.
    pub key: String,
    pub detail: String,
}

impl Check {
    pub fn pass(rule: Rule, at: At, key: &str, detail: impl Into<String>) -> Self {
        Check {
            rule,
            passed: true,
            skipped: false,
            at,
            key: key.to_string(),
            detail: detail.into(),
        }
    }

    pub fn skip(rule: Rule, at: At, key: &str, detail: impl Into<String>) -> Self {
        Check {
            skipped: true,
            ..Check::pass(rule, at, key, detail)
        }
    }

    pub fn fail(rule: Rule, at: At, key: &str, detail: impl Into<String>) -> Self {
        Check {
            passed: false,
            ..Check::pass(rule, at, key, detail)
        }
    }
}

impl fmt::Display for Check {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<6} {:<26} {:<16} {:<22} {}",
            match (self.passed, self.skipped) {
                (_, true) => "n/a",
                (true, false) => "passed",
                (false, false) => "FAILED",
            },
            self.rule.name(),
            self.at.to_string(),
            self.key,
            self.detail
        )
    }
}

/// The whole report.
#[derive(Debug, Clone, Default)]
pub struct Report {
    pub title: String,
    pub checks: Vec<Check>,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }

    pub fn failed(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| !c.passed)
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.title)?;
        for c in &self.checks {
            writeln!(f, "{c}")?;
        }
        let failed = self.failed().count();
        if failed == 0 {
            write!(f, "conformance: all {} checks passed", self.checks.len())
        } else {
            write!(
                f,
                "conformance: {failed} of {} checks FAILED",
                self.checks.len()
            )
        }
    }
}
