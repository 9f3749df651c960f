//! The `ascent` application: launch files, guidance sessions over the bus (with the
//! embedded router), and the checks a user runs on a vehicle. The binary (`main.rs`) is a
//! thin command-line front end; every node also runs from it as `ascent node <name>`.

pub mod bench_tail;
pub mod campaign;
pub mod closed_loop;
pub mod cmd_bench;
pub mod cmd_faults;
pub mod cmd_plan;
pub mod cmd_report;
pub mod cmd_run;
pub mod cmd_vehicle;
pub mod config_file;
pub mod error_budget;
pub mod faults;
pub mod figures;
pub mod guidance;
pub mod launchfile;
pub mod pacing;
pub mod record;
pub mod record_export;
pub mod report;
pub mod role;
pub mod router;
pub mod session;
pub mod supervisor;
pub mod tls;
pub mod verdict;
