use ascent_launch::commands::node::NodeCommand;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// Ascent guidance of a TBCC vehicle over a Zenoh bus.
#[derive(Parser, Debug)]
#[command(name = "ascent", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Fly the session a launch file describes, every node its own process on the bus.
    Run {
        /// The launch file (TOML).
        launch_file: PathBuf,
        /// Run folder (default: runs/<session name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Attach to this router instead of opening the embedded one (e.g. tcp/10.0.0.2:7447).
        #[arg(long)]
        connect: Option<String>,
        /// Step the same libraries in this process, without the bus.
        #[arg(long)]
        in_process: bool,
        /// The built-in nodes as tasks of one process, on one Zenoh session, still over the
        /// bus (as `[session] one_process = true`).
        #[arg(long, conflicts_with = "in_process")]
        one_process: bool,
    },
    /// Fly a set of launch files and print their terminal errors beside the paper's Tables 5-6.
    Report(ascent_launch::commands::report::ReportArgs),
    /// A dispersion campaign: N dispersed cases flown by worker processes over the bus.
    Campaign(ascent_launch::campaign::CampaignArgs),
    /// The robustness envelope: campaigns that widen one dispersion each (their
    /// `[envelope]` section), flown, tabulated and plotted against the dispersion's size.
    Envelope(ascent_launch::campaign::envelope::EnvelopeArgs),
    /// Take campaign cases from the bus, fly them, return the results on the bus.
    Worker(ascent_launch::campaign::worker::WorkerArgs),
    /// Fly a realtime launch file under each combination of message faults (dropped sensor
    /// frames, delayed references) and print the terminal errors as a table.
    Faults(ascent_launch::commands::faults::FaultsArgs),
    /// Check a launch file (and the vehicle it names) without flying it.
    Validate { launch_file: PathBuf },
    /// Benchmarks (`ascent bench plan`): medians and percentiles on this machine.
    Bench(ascent_launch::commands::bench::BenchArgs),
    /// Solve the optimal ascent offline and write it as JSON.
    Plan(ascent_launch::commands::plan::PlanArgs),
    /// Print the atmosphere and every model quantity at one flight condition, as JSON.
    Vehicle(ascent_launch::commands::vehicle::VehicleArgs),
    /// Feed one node a lockstep record's inputs for its role and compare what it publishes
    /// with the record, message by message (the built-in node, or `-- <command…>`).
    Replay(ascent_launch::commands::replay::ReplayArgs),
    /// Check an external node against the node protocol (msgs/PROTOCOL.md): the other
    /// three roles built in, over the bus, in lockstep and realtime. Exit code 0 if every
    /// check passed, 4 if one failed.
    Conformance(ascent_launch::commands::conformance::ConformanceArgs),
    /// Work on a run's record (`record.mcap`).
    #[command(subcommand)]
    Record(Record),
    /// Run one node of a session (the launcher spawns these).
    #[command(subcommand)]
    Node(NodeCommand),
    /// Run several built-in nodes as tasks of this one process, on one Zenoh session, over
    /// the bus (the launcher spawns this for `[session] one_process = true`).
    Nodes(ascent_launch::commands::node::NodesArgs),
    /// Run a standalone Zenoh router (for sessions whose nodes live on several hosts).
    Router {
        /// Endpoint(s) to listen on, e.g. tcp/127.0.0.1:7447.
        #[arg(long, required = true)]
        listen: Vec<String>,
    },
}

#[derive(Subcommand, Debug)]
enum Record {
    /// Write the record with JSON channels (one JSON Schema per message type), which
    /// Foxglove and other MCAP viewers decode and plot.
    Export {
        /// The record, e.g. runs/table3/record.mcap.
        record: PathBuf,
        /// Output file (default: beside the record, record.foxglove.mcap).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

/// Zenoh's runtime for a node process: its five runtimes (rx, tx, acceptor, net, app)
/// handed over to one with a single worker thread. A lockstep step is three hops in a row,
/// each a handful of thread wake-ups on a machine of two cores; on one thread a node's
/// receive, its callback and its send need fewer of them. Measured on the nominal session
/// over peer links: the plant's Sensors → Command round trip 413 → 271-303 µs (p50), the
/// session 6.9-8.1 → 5.1-5.4 s. A `ZENOH_RUNTIME` set by the user is kept.
const NODE_ZENOH_RUNTIME: &str = "(rx: (handover: app), tx: (handover: app), acc: (handover: app), net: (handover: app), app: (worker_threads: 1))";

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let runs_nodes = matches!(cli.command, Command::Node(_) | Command::Nodes(_));
    if runs_nodes && std::env::var_os("ZENOH_RUNTIME").is_none() {
        // Before any thread exists, so before Zenoh reads it.
        std::env::set_var("ZENOH_RUNTIME", NODE_ZENOH_RUNTIME);
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("ASCENT_LOG")
                .unwrap_or_else(|_| "warn,ascent=info".into()),
        )
        .with_writer(std::io::stderr)
        // Node logs go to files (the launcher pipes them): colour codes only on a terminal.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let result = match cli.command {
        Command::Run {
            launch_file,
            out,
            connect,
            in_process,
            one_process,
        } => match ascent_launch::commands::run::run(&ascent_launch::commands::run::RunRequest {
            launch_file,
            out,
            connect,
            in_process,
            one_process,
            quiet: false,
        }) {
            // The flight ran but missed its mission: a code of its own (scripts and CI).
            Ok(Some(s)) if s.verdict.as_ref().is_some_and(|v| !v.success) => {
                return std::process::ExitCode::from(
                    ascent_launch::outputs::verdict::MISSION_MISSED_EXIT,
                )
            }
            r => r.map(|_| ()),
        },
        Command::Validate { launch_file } => ascent_launch::launch_file::Launch::load(&launch_file)
            .map(|l| {
                println!(
                    "{}: ok (session `{}`)",
                    launch_file.display(),
                    l.spec.session.name
                )
            })
            .map_err(anyhow::Error::from),
        Command::Campaign(args) => ascent_launch::campaign::run(&args).map(|_| ()),
        Command::Worker(args) => ascent_launch::campaign::worker::run(&args),
        Command::Envelope(args) => ascent_launch::campaign::envelope::run(&args).map(|_| ()),
        Command::Report(args) => ascent_launch::commands::report::run_report(&args),
        Command::Faults(args) => ascent_launch::commands::faults::run(&args),
        Command::Bench(args) => ascent_launch::commands::bench::run(&args),
        Command::Plan(args) => ascent_launch::commands::plan::run(&args),
        Command::Vehicle(args) => ascent_launch::commands::vehicle::run(&args),
        Command::Record(Record::Export { record, output }) => {
            let output = output
                .unwrap_or_else(|| ascent_launch::outputs::record_export::default_output(&record));
            ascent_launch::outputs::record_export::export(&record, &output)
                .map(|s| print!("{s}"))
                .map_err(anyhow::Error::from)
        }
        Command::Replay(args) => match ascent_launch::commands::replay::run(&args) {
            Ok(false) => {
                return std::process::ExitCode::from(ascent_launch::commands::replay::DIVERGED_EXIT)
            }
            r => r.map(|_| ()),
        },
        Command::Conformance(args) => match ascent_launch::commands::conformance::run(&args) {
            Ok(report) if !report.passed() => {
                return std::process::ExitCode::from(
                    ascent_launch::conformance::CONFORMANCE_FAILED_EXIT,
                )
            }
            r => r.map(|_| ()).map_err(anyhow::Error::from),
        },
        Command::Node(node) => node.run().map_err(anyhow::Error::from),
        Command::Nodes(args) => ascent_launch::commands::node::run_nodes(&args),
        Command::Router { listen } => ascent_launch::session::router::run_forever(listen),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
