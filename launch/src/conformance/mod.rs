//! The conformance kit for external nodes (`ascent conformance <role> -- <command…>`):
//! it runs the other three roles, built in, against the node the command starts, over the
//! real bus, and checks the node protocol of `msgs/PROTOCOL.md` step by step.
//!
//! Three sessions of one short case ([`case`]), each flown by the launcher's own session
//! ([`crate::session::bus`]) attached to the kit's router ([`session`]):
//!
//! 1. the node under test in lockstep, with the kit's probes: a corrupt sample on its input
//!    mid-flight, and its last input sent again once the flight has ended;
//! 2. the built-in node of the role in lockstep: the outputs to compare with;
//! 3. the node under test in realtime at 1×.
//!
//! While it flies, the kit watches ([`watch`]) and publishes ([`inject`]) on its router.
//! The checks ([`checks`]) are functions of what each session left (every sample in arrival
//! order ([`observe`]), the node's token and exit); the [`report::Report`] lists them. Every wait of the
//! kit is bounded ([`session::Limits`]): a broken node gives a failed check naming the rule
//! and the step, never a hang.

pub mod case;
pub mod checks;
pub mod error;
pub mod inject;
pub mod observe;
pub mod report;
pub mod roles;
pub mod session;
pub mod watch;

pub use checks::compare::Tolerance;
pub use error::KitError;
pub use report::{Check, Report, Rule};

use crate::launch_file::role::NodeRole;
use case::Variant;
use session::{Limits, Plan, Probes};
use std::path::PathBuf;

/// `ascent conformance`'s exit code when a check fails (0: all passed; 1: the kit itself
/// failed, e.g. the command cannot be started).
pub const CONFORMANCE_FAILED_EXIT: u8 = 4;

/// What to check.
#[derive(Debug, Clone)]
pub struct KitRequest {
    pub role: NodeRole,
    /// The node under test: program and arguments (the role's options are appended).
    pub command: Vec<String>,
    /// The case (a launch file); the nominal case if `None`.
    pub case: Option<PathBuf>,
    /// Where the sessions' run folders go.
    pub out: PathBuf,
    /// Simulated seconds flown in lockstep.
    pub duration_s: f64,
    /// Simulated (= wall) seconds flown in realtime.
    pub realtime_duration_s: f64,
    /// Compare the outputs with the built-in node's (a second lockstep session).
    pub compare: bool,
    /// Fly the realtime session.
    pub realtime: bool,
    pub limits: Limits,
    pub tolerance: Tolerance,
}

/// Fly the sessions and check them.
pub fn run(req: &KitRequest) -> Result<Report, KitError> {
    if req.command.is_empty() {
        return Err(KitError::NoCommand);
    }
    let base = case::load(req.case.as_deref())?;
    let mut report = Report {
        title: format!(
            "conformance of `{}` as the {} (case {}, {} s lockstep{})",
            req.command.join(" "),
            req.role,
            case::name(req.case.as_deref()),
            req.duration_s,
            if req.realtime {
                format!(", {} s realtime", req.realtime_duration_s)
            } else {
                String::new()
            }
        ),
        checks: Vec::new(),
    };
    let steps = (req.duration_s / base.spec.session.step_s).max(2.0) as usize;
    tracing::info!(role = %req.role, "lockstep session with the node under test");
    let probes = Probes {
        corrupt_after: Some(steps / 2),
        resend: true,
    };
    let under_test = session::fly(plan(req, &base, Variant::UnderTest, probes))?;
    report.checks.extend(checks::lockstep(&under_test));
    if req.compare {
        tracing::info!(role = %req.role, "lockstep session with the built-in node");
        let builtin = session::fly(plan(req, &base, Variant::Reference, Probes::default()))?;
        report.checks.extend(checks::compare_with_builtin(
            &under_test,
            &builtin,
            req.tolerance,
        ));
    }
    if req.realtime {
        tracing::info!(role = %req.role, "realtime session with the node under test");
        let rt = session::fly(plan(req, &base, Variant::Realtime, Probes::default()))?;
        report.checks.extend(checks::realtime(&rt));
    }
    Ok(report)
}

fn plan(
    req: &KitRequest,
    base: &crate::launch_file::Launch,
    which: Variant,
    probes: Probes,
) -> Plan {
    let duration = match which {
        Variant::Realtime => req.realtime_duration_s,
        _ => req.duration_s,
    };
    Plan {
        launch: case::variant(base, req.role, which, duration),
        role: req.role,
        command: (which != Variant::Reference).then(|| req.command.clone()),
        run_dir: req.out.join(which.suffix()),
        probes,
        limits: req.limits,
    }
}
