//! `ascent replay <record.mcap> --node <role> [-- <command…>]` (`crate::replay`).

use crate::launch_file::role::NodeRole;
use crate::replay::{replay, DivergenceKind, Outcome, ReplayReport, ReplayRequest};
use std::path::PathBuf;
use std::time::Duration;

/// The exit code of `ascent replay` when the node diverged from the record.
pub const DIVERGED_EXIT: u8 = 4;

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The record of a lockstep session over the bus, e.g. runs/table3/record.mcap.
    pub record: PathBuf,
    /// The role to replay: plant, estimator, tracker or planner.
    #[arg(long)]
    pub node: NodeRole,
    /// Where the node's config and log go (default: beside the record, replay-<role>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Start the node with this config file instead of the recorded one (what would it have
    /// published with other settings, from the same inputs?).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The longest wait for one message of the node [s].
    #[arg(long, default_value_t = 120.0, value_parser = crate::commands::args::seconds)]
    pub timeout_s: f64,
    /// An external node's command (it gets the role's options after it); default: the
    /// built-in node.
    #[arg(last = true)]
    pub command: Vec<String>,
}

/// Replay, print the report; `Ok(false)` when the node diverged.
pub fn run(args: &ReplayArgs) -> anyhow::Result<bool> {
    let out = args.out.clone().unwrap_or_else(|| {
        args.record
            .parent()
            .unwrap_or(std::path::Path::new("."))
            .join(format!("replay-{}", args.node))
    });
    let report = replay(&ReplayRequest {
        record: args.record.clone(),
        role: args.node,
        command: args.command.clone(),
        out,
        timeout: Duration::from_secs_f64(args.timeout_s),
        config: args.config.clone(),
    })?;
    print!("{}", text(&report));
    Ok(report.outcome == Outcome::Identical)
}

/// The printed report.
pub fn text(r: &ReplayReport) -> String {
    let mut s = format!(
        "replay of the {} of session `{}`: {} simulated times, {} messages of the node compared ({} the same bytes), {:.1} s\n",
        r.role, r.session, r.steps, r.compared, r.same_bytes, r.wall_s
    );
    match &r.outcome {
        Outcome::Identical => s += "IDENTICAL: every message of the node as recorded\n",
        Outcome::Diverged(d) => {
            s += &format!(
                "DIVERGED at t = {:.3} s: {} sequence {}\n",
                d.sim_time_s, d.key, d.sequence
            );
            s += &match &d.kind {
                DivergenceKind::Field(f) => {
                    format!("  recorded:  {}\n  published: {}\n", f.recorded, f.published)
                }
                DivergenceKind::Conflicting(f) => format!(
                    "  two different messages with this sequence number:\n  first:  {}\n  second: {}\n",
                    f.recorded, f.published
                ),
                DivergenceKind::Missing { waited_s } => {
                    format!("  not published within {waited_s:.1} s\n")
                }
                DivergenceKind::Exited { status, log_tail } => format!(
                    "  the node exited first ({status}); its last log lines:\n{}\n",
                    log_tail
                        .iter()
                        .map(|l| format!("    {l}"))
                        .collect::<Vec<_>>()
                        .join("\n")
                ),
            };
        }
    }
    s
}
