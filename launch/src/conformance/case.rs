//! The case the kit flies: a launch file (by default the nominal case,
//! `launch/paper/nominal.toml`) cut to a short flight, in three variants — the node under
//! test in lockstep, the built-in node in lockstep (the reference), and the node under test
//! in realtime.

use super::error::KitError;
use crate::launch_file::role::NodeRole;
use crate::launch_file::{Launch, Mode, NodeSpec};
use std::path::{Path, PathBuf};

/// The default case, built into the binary (the kit runs from any folder).
const NOMINAL: &str = include_str!("../../paper/nominal.toml");
const NOMINAL_FILE: &str = "launch/paper/nominal.toml";

/// Which of the three sessions a variant is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The node under test, lockstep, with the kit's probes.
    UnderTest,
    /// The built-in node of the role, lockstep: what the outputs are compared with.
    Reference,
    /// The node under test at 1× wall time.
    Realtime,
}

impl Variant {
    pub fn suffix(self) -> &'static str {
        match self {
            Variant::UnderTest => "lockstep",
            Variant::Reference => "builtin",
            Variant::Realtime => "realtime",
        }
    }
}

/// The case file, or the built-in nominal case.
pub fn load(file: Option<&Path>) -> Result<Launch, KitError> {
    match file {
        Some(f) => Launch::load(f).map_err(|source| KitError::Case {
            file: f.to_path_buf(),
            source: Box::new(source),
        }),
        None => Launch::parse(Path::new(NOMINAL_FILE), NOMINAL).map_err(|source| KitError::Case {
            file: PathBuf::from(NOMINAL_FILE),
            source: Box::new(source),
        }),
    }
}

/// The name of a case's file, for the report.
pub fn name(file: Option<&Path>) -> String {
    file.map_or(NOMINAL_FILE.to_string(), |f| f.display().to_string())
}

/// `base` as one of the kit's sessions: its own session name, `duration_s` of flight, the
/// mode of the variant, and the role's node external (started by the kit) or built in;
/// without the case's `[bus]` security, `[faults]` and `[script]` (the closed loop).
pub fn variant(base: &Launch, role: NodeRole, which: Variant, duration_s: f64) -> Launch {
    let mut launch = base.clone();
    let session = &mut launch.spec.session;
    session.name = format!("conformance-{role}-{}", which.suffix());
    session.duration_s = duration_s.min(session.duration_s);
    if which == Variant::Realtime {
        session.mode = Mode::Realtime;
        session.speed = 1.0;
    } else {
        session.mode = Mode::Lockstep;
    }
    // The kit's router is plain TCP on loopback, and the kit injects its own faults.
    launch.spec.bus = Default::default();
    launch.spec.faults = Default::default();
    launch.spec.script = None;
    launch.spec.nodes.remove(role.as_str());
    if which != Variant::Reference {
        launch.spec.nodes.insert(
            role.as_str().to_string(),
            NodeSpec {
                command: None,
                external: true,
                restart: None,
                max_restarts: 1,
            },
        );
    }
    launch
}
