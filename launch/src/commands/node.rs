//! `ascent node <role>` (one node, a process of its own) and `ascent nodes` (several built-in
//! nodes as tasks of one process, on one Zenoh session, over the bus).
//!
//! The nodes' code is the same either way: each crate's `build` gives the node and its
//! wiring, and the runtime runs it on a session of its own (`ascent_runtime::run`) or on the
//! process's shared one (`ascent_runtime::run_shared`).

use anyhow::{bail, Context};
use ascent_runtime::{NodeArgs, RuntimeError, SharedSession, StepNode, Wiring};
use clap::{Parser, Subcommand};
use tokio::task::JoinSet;
use tracing::Instrument;

use crate::launch_file::role::NodeRole;

/// One built-in node and its options.
#[derive(Subcommand, Debug, Clone)]
pub enum NodeCommand {
    /// The truth simulator and sensors.
    Plant(ascent_plant::node::PlantArgs),
    /// The onboard planner (off-board solve, then regeneration every T_r).
    Planner(ascent_planner::node::PlannerArgs),
    /// The extended state observer and RLS on the scale factors.
    Estimator(ascent_estimator::node::EstimatorArgs),
    /// The ADRC tracker (with the lockstep planning gate).
    Tracker(ascent_tracker::node::TrackerArgs),
}

/// What separates the nodes' command lines in `ascent nodes`.
pub const LINE_SEPARATOR: &str = "::";

/// `ascent nodes`: the command lines of the nodes to run together.
#[derive(clap::Args, Debug)]
pub struct NodesArgs {
    /// Each node's command line as `ascent node` takes it, separated by `::`, e.g.
    /// `plant --session s --connect tcp/127.0.0.1:7447 :: tracker --session s …`.
    #[arg(required = true, num_args = 1.., allow_hyphen_values = true, trailing_var_arg = true)]
    pub lines: Vec<String>,
}

/// How `ascent nodes` parses one command line (as `ascent node` would).
#[derive(Parser, Debug)]
#[command(name = "ascent node", no_binary_name = true)]
struct Line {
    #[command(subcommand)]
    node: NodeCommand,
}

impl NodeCommand {
    pub fn role(&self) -> NodeRole {
        match self {
            NodeCommand::Plant(_) => NodeRole::Plant,
            NodeCommand::Planner(_) => NodeRole::Planner,
            NodeCommand::Estimator(_) => NodeRole::Estimator,
            NodeCommand::Tracker(_) => NodeRole::Tracker,
        }
    }

    /// The options every node takes.
    pub fn node_args(&self) -> &NodeArgs {
        match self {
            NodeCommand::Plant(a) => &a.node,
            NodeCommand::Planner(a) => &a.node,
            NodeCommand::Estimator(a) => &a.node,
            NodeCommand::Tracker(a) => &a.node,
        }
    }

    /// The node as a process of its own.
    pub fn run(&self) -> Result<(), RuntimeError> {
        match self {
            NodeCommand::Plant(a) => ascent_plant::node::run(a),
            NodeCommand::Planner(a) => ascent_planner::node::run(a),
            NodeCommand::Estimator(a) => ascent_estimator::node::run(a),
            NodeCommand::Tracker(a) => ascent_tracker::node::run(a),
        }
    }

    /// The node as a task on `session`.
    async fn run_shared(self, session: SharedSession) -> anyhow::Result<()> {
        let args = self.node_args().clone();
        match self {
            NodeCommand::Plant(a) => {
                on_session(&session, &args, move || ascent_plant::node::build(&a)).await
            }
            NodeCommand::Planner(a) => {
                on_session(&session, &args, move || ascent_planner::node::build(&a)).await
            }
            NodeCommand::Estimator(a) => {
                on_session(&session, &args, move || ascent_estimator::node::build(&a)).await
            }
            NodeCommand::Tracker(a) => {
                on_session(&session, &args, move || ascent_tracker::node::build(&a)).await
            }
        }
    }
}

/// Builds a node off the reactor (its settings and vehicle; a planner rejoining solves
/// there too), then runs it on `session`.
async fn on_session<N, F>(session: &SharedSession, args: &NodeArgs, build: F) -> anyhow::Result<()>
where
    N: StepNode + Send + 'static,
    F: FnOnce() -> Result<(Wiring<N::Input>, N), RuntimeError> + Send + 'static,
{
    let (wiring, node) = tokio::task::spawn_blocking(build)
        .await
        .context("loading the node")??;
    Ok(ascent_runtime::run_shared(session, args, wiring, node).await?)
}

/// Splits `ascent nodes`'s arguments at [`LINE_SEPARATOR`] and parses each line as
/// `ascent node` would; every node must name the same session and router(s), and a role
/// may come once.
pub fn parse_lines(lines: &[String]) -> anyhow::Result<Vec<NodeCommand>> {
    let mut nodes: Vec<NodeCommand> = Vec::new();
    for (i, line) in lines.split(|a| a == LINE_SEPARATOR).enumerate() {
        let node = Line::try_parse_from(line)
            .with_context(|| format!("`ascent nodes`, command line {}: {}", i + 1, line.join(" ")))?
            .node;
        if let Some(first) = nodes.first() {
            let (a, b) = (first.node_args(), node.node_args());
            if a.session != b.session || a.connect != b.connect {
                bail!(
                    "`ascent nodes`, command line {}: `{}` names session `{}` at {:?}, but `{}` names `{}` at {:?}: nodes of one process share one session",
                    i + 1,
                    node.role(),
                    b.session,
                    b.connect,
                    first.role(),
                    a.session,
                    a.connect
                );
            }
        }
        if nodes.iter().any(|n| n.role() == node.role()) {
            bail!(
                "`ascent nodes`, command line {}: `{}` comes twice",
                i + 1,
                node.role()
            );
        }
        nodes.push(node);
    }
    Ok(nodes)
}

/// `ascent nodes`: the nodes as tasks of this process on one session, until every one has
/// ended. The first that fails ends the others (its `Failed` status is out) and the
/// process, with its error: the launcher sees it as it sees a node process die.
pub fn run_nodes(args: &NodesArgs) -> anyhow::Result<()> {
    let nodes = parse_lines(&args.lines)?;
    // One worker, as a node process has: a lockstep step's hops are then wake-ups on one
    // thread (the planner's solves run on threads of their own).
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the nodes' tokio runtime")?
        .block_on(run_tasks(nodes))
}

async fn run_tasks(nodes: Vec<NodeCommand>) -> anyhow::Result<()> {
    let first = nodes.first().context("`ascent nodes`: no node to run")?;
    let session = SharedSession::open(first.node_args()).await?;
    let mut tasks = JoinSet::new();
    for node in nodes {
        let role = node.role();
        let span = tracing::info_span!("node", %role);
        let fut = node.run_shared(session.clone()).instrument(span);
        tasks.spawn(async move { (role, fut.await) });
    }
    let mut failed = None;
    while let Some(joined) = tasks.join_next().await {
        match joined {
            Ok((role, Ok(()))) => tracing::info!(%role, "node ended"),
            Ok((role, Err(e))) => {
                failed = Some(e.context(format!("node `{role}`")));
                break;
            }
            Err(e) => {
                failed = Some(anyhow::anyhow!("a node's task ended abnormally: {e}"));
                break;
            }
        }
    }
    tasks.shutdown().await;
    session.close().await?;
    failed.map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn lines_split_at_the_separator_and_parse_as_ascent_node() {
        let nodes = parse_lines(&line(
            "plant --session s --connect tcp/127.0.0.1:1 :: tracker --session s --connect tcp/127.0.0.1:1 --period-s 5",
        ))
        .unwrap();
        let roles: Vec<NodeRole> = nodes.iter().map(NodeCommand::role).collect();
        assert_eq!(roles, [NodeRole::Plant, NodeRole::Tracker]);
        match &nodes[1] {
            NodeCommand::Tracker(a) => assert_eq!(a.schedule.period_s, 5.0),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_second_session_a_repeated_role_or_a_bad_option_is_refused_with_the_line() {
        let e = parse_lines(&line(
            "plant --session s --connect tcp/127.0.0.1:1 :: tracker --session t --connect tcp/127.0.0.1:1",
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("command line 2") && e.contains("share one session"),
            "{e}"
        );
        let e = parse_lines(&line(
            "plant --session s --connect tcp/127.0.0.1:1 :: plant --session s --connect tcp/127.0.0.1:1",
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("comes twice"), "{e}");
        let e = format!(
            "{:#}",
            parse_lines(&line(
                "plant --session s --connect tcp/127.0.0.1:1 --bogus 1"
            ))
            .unwrap_err()
        );
        assert!(e.contains("command line 1") && e.contains("--bogus"), "{e}");
    }
}
