//! The `ascent` application: launch files, guidance sessions over the bus (with the
//! embedded router), and the checks a user runs on a vehicle. The binary (`main.rs`) is a
//! thin command-line front end; every node also runs from it as `ascent node <name>`.
//!
//! - [`commands`]: the bodies of `main`'s subcommands (`ascent run`, `report`, `bench`, ...).
//! - [`launch_file`]: reading and validating launch files (and what campaign files share).
//! - [`session`]: flying a session — over the bus (router, node processes, supervision,
//!   faults, pacing) or in process.
//! - [`outputs`]: what a session leaves — the record, `summary.json`, `run.csv`, figures,
//!   the verdict and the error budget.
//! - [`campaign`]: many sessions over seeds and dispersions, on workers.
//! - [`replay`]: one node fed a record's inputs, its outputs compared with the record.
//! - [`conformance`]: the conformance kit for external nodes (`ascent conformance`).

pub mod campaign;
pub mod commands;
pub mod conformance;
pub mod launch_file;
pub mod outputs;
pub mod replay;
pub mod session;
