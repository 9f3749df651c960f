//! `ascent conformance <role> [--case FILE] [--out DIR] -- <command…>`: the conformance kit
//! ([`crate::conformance`]) on an external node; prints the report.

use crate::commands::args::seconds;
use crate::conformance::session::Limits;
use crate::conformance::{KitError, KitRequest, Report, Tolerance};
use crate::launch_file::role::NodeRole;
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args, Debug)]
pub struct ConformanceArgs {
    /// The role the node plays: plant, estimator, tracker or planner.
    pub role: NodeRole,
    /// The case to fly (a launch file); default: the nominal case, cut to --duration-s.
    #[arg(long)]
    pub case: Option<PathBuf>,
    /// Where the sessions' run folders go (default: runs/conformance-<role>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Simulated seconds of the lockstep sessions.
    #[arg(long, default_value_t = 2.0, value_parser = seconds)]
    pub duration_s: f64,
    /// Seconds of the realtime session (1× wall time).
    #[arg(long, default_value_t = 2.0, value_parser = seconds)]
    pub realtime_duration_s: f64,
    /// Skip the comparison with the built-in node.
    #[arg(long)]
    pub no_compare: bool,
    /// Skip the realtime session.
    #[arg(long)]
    pub no_realtime: bool,
    /// How long the node may take to declare its liveliness token [s].
    #[arg(long, default_value_t = 60.0, value_parser = seconds)]
    pub startup_timeout_s: f64,
    /// How long the loop may stand still between two steps before the kit stops it [s].
    #[arg(long, default_value_t = 20.0, value_parser = seconds)]
    pub stall_timeout_s: f64,
    /// How long the node may take to exit after Stop [s].
    #[arg(long, default_value_t = 10.0, value_parser = seconds)]
    pub stop_timeout_s: f64,
    /// The node's command: program and arguments (the launcher's options for the role are
    /// appended, as for a launch file's `command`).
    #[arg(last = true, required = true)]
    pub command: Vec<String>,
}

impl ConformanceArgs {
    pub fn request(&self) -> KitRequest {
        let limits = Limits {
            startup: Duration::from_secs_f64(self.startup_timeout_s),
            stall: Duration::from_secs_f64(self.stall_timeout_s),
            stop: Duration::from_secs_f64(self.stop_timeout_s),
            ..Limits::default()
        };
        KitRequest {
            role: self.role,
            command: self.command.clone(),
            case: self.case.clone(),
            out: self.out.clone().unwrap_or_else(|| {
                PathBuf::from("runs").join(format!("conformance-{}", self.role))
            }),
            duration_s: self.duration_s,
            realtime_duration_s: self.realtime_duration_s,
            compare: !self.no_compare,
            realtime: !self.no_realtime,
            limits,
            tolerance: Tolerance::default(),
        }
    }
}

/// Run the kit and print its report on stdout.
pub fn run(args: &ConformanceArgs) -> Result<Report, KitError> {
    let report = crate::conformance::run(&args.request())?;
    println!("{report}");
    Ok(report)
}
