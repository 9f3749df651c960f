//! What stops the kit itself (as opposed to a check that fails): the case, the bus, the
//! node's command, the run folder.

use std::path::PathBuf;

/// An error of the launcher's machinery (anyhow there), kept with its chain.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// A program error of the kit: the report could not be made. A node that breaks the
/// protocol is no error but a failed check ([`super::report::Check`]).
#[derive(Debug, thiserror::Error)]
pub enum KitError {
    #[error("the case {file}: {source}")]
    Case {
        file: PathBuf,
        /// Boxed: a launch error is large (clippy's `result_large_err`).
        #[source]
        source: Box<crate::launch_file::LaunchError>,
    },
    #[error("the case's session: {0}")]
    SessionName(#[from] ascent_msgs::keys::KeyError),
    #[error("the kit's bus: {0}")]
    Bus(#[from] ascent_msgs::bus::BusError),
    #[error("the kit's bus: {0}")]
    Setup(#[source] BoxError),
    #[error("cannot start the node under test `{program}`: {source}")]
    Spawn {
        program: String,
        #[source]
        source: BoxError,
    },
    #[error("no command to start the node under test (give it after `--`)")]
    NoCommand,
    #[error("cannot start the launcher's thread: {0}")]
    Thread(#[source] std::io::Error),
}
