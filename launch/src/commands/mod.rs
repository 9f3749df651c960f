//! The bodies of the `ascent` subcommands; `main.rs` only parses the command line.

pub mod args;
pub mod bench;
pub mod bench_tail;
pub mod conformance;
pub mod faults;
pub mod node;
pub mod plan;
pub mod replay;
pub mod report;
pub mod run;
pub mod vehicle;
