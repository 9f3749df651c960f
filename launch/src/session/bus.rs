//! The closed-loop guidance session over the bus: the embedded router (or an external one),
//! the four nodes — plant, estimator, tracker, planner — each its own process (`ascent node
//! <name>`), supervised; the launcher records what crosses the bus and scores the flight.
//!
//! The flight ends at the t_f of the reference in force (the newest whose `valid_from` has
//! passed): the launcher interpolates the true state to t_f between the two bracketing
//! steps, stops the session, and keeps the rows up to that step — so the rows do not depend
//! on how quickly `Stop` reaches the plant. A plant that ends first (duration, envelope) ends
//! the session as not completed. A node that exits early ends it with its name, exit code
//! and last log lines — unless its restart policy (`[nodes.<name>] restart`) starts it again,
//! or the launcher killed it on purpose (`[faults] kill`, see [`crate::session::faults`]): then the
//! session goes on and the other nodes' fallbacks act (README, "Faults"). What happened
//! to the nodes is listed in `summary.json` (`faults`).

//!
//! [`run_over_bus`] reads as its steps: write the nodes' files, secure the bus, open it and
//! subscribe, start the nodes and wait for their tokens, fly ([`Flight::fly`], one loop
//! iteration per `Truth`), stop, collect the rows and write the run folder.

use crate::launch_file::role::NodeRole;
use crate::launch_file::{Launch, NodeSpec, RestartPolicy};
use crate::outputs::record::{NodeLaunch, Recorder};
use crate::outputs::summary::Summary;
use crate::session::faults::{FaultEvent, KillSchedule};
use crate::session::in_process::{terminal_error, LoopResult, RegenRecord, RegenStatus, StepRow};
use crate::session::pacing::Pacing;
use crate::session::setup;
use crate::session::supervisor::{Poll, SpawnSpec, Supervised};
use anyhow::{bail, Context};
use ascent_msgs::bus::{AliveEvent, AliveWatch, Bus, BusConfig, Mode, TypedSubscriber};
use ascent_msgs::keys::{SessionName, Topic};
use ascent_msgs::{
    Command, Estimate, Header, ModelFactors, PlannerStatus, PlantDone, Reference, SessionAction,
    SessionControl, Truth,
};
use ascent_tracker::node::reference_from_msg;
use ascent_tracker::ReferenceTrajectory;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long the lockstep planning gate may wait for one regeneration [s] (beyond the launch
/// file's `step_timeout_s`).
const GATE_ALLOWANCE_S: f64 = 600.0;
/// How long a lockstep kill waits for the doomed node's last answer to reach the launcher.
const LAST_ANSWER_WAIT: Duration = Duration::from_secs(5);

pub fn run_over_bus(
    launch: &Launch,
    run_dir: &Path,
    connect: Option<&str>,
    quiet: bool,
) -> anyhow::Result<Summary> {
    run_over_bus_with(launch, run_dir, connect, quiet, &mut || {})
}

/// [`run_over_bus`], calling `before_stop` once the flight has ended (its last step
/// answered) and before the launcher's `Stop` goes out: the conformance kit
/// ([`crate::conformance`]) probes the paused loop there.
pub fn run_over_bus_with(
    launch: &Launch,
    run_dir: &Path,
    connect: Option<&str>,
    quiet: bool,
    before_stop: &mut dyn FnMut(),
) -> anyhow::Result<Summary> {
    let spec = &launch.spec;
    let name = spec.session.name.clone();
    setup::create_run_folder(run_dir)?;
    let configs = NodeConfigs::write(launch, run_dir)?;
    let session = SessionName::new(name.as_str())?;
    let security = Security::prepare(launch, run_dir, &session, connect)?;
    let scheme = if spec.bus.tls { "tls" } else { "tcp" };
    let (bus, endpoint) = setup::open_bus(session, connect, security.router, scheme)?;
    write_bus_json(launch, run_dir, &endpoint, security.access_control)?;
    let subs = Subscriptions::declare(&bus)?;
    let mut control = bus.publisher(Topic::SessionControl)?;
    let watch = bus.watch_alive()?;
    let recorder = Recorder::start(&bus)?;

    let realtime =
        (spec.session.mode == crate::launch_file::Mode::Realtime).then_some(spec.session.speed);
    let mut nodes = Nodes::start(
        launch,
        run_dir,
        &endpoint,
        &configs,
        &security.node_env,
        realtime,
    )?;
    nodes.wait_for_liveliness(launch, &watch)?;

    let wall = Instant::now();
    control.put(SessionControl {
        header: Header::new("launcher", 0.0),
        action: SessionAction::Start,
    })?;
    let mut flight = Flight::new(realtime);
    let (ended, end) = flight.fly(launch, &subs, &watch, &mut nodes, quiet)?;
    let wall_s = wall.elapsed().as_secs_f64();
    if !quiet {
        eprintln!();
    }
    // The last step flown by the whole loop: the record ends there.
    let t_end = flight.truths.last().map_or(0.0, |t| t.header.sim_time_s);
    if realtime.is_none() && end.is_some() {
        flight.await_last_command(&subs)?;
    }
    before_stop();
    control.put(SessionControl {
        header: Header::new("launcher", t_end),
        action: SessionAction::Stop {
            reason: ended.clone(),
        },
    })?;
    flight.take_late_samples(&subs)?;
    nodes.finish();
    flight.date_regenerations();
    let launches = node_launches(launch, &configs, realtime)?;
    let record = recorder.finish(&run_dir.join("record.mcap"), end.map(|_| t_end), &launches)?;

    let result = flight.result(launch, ended, end);
    let mode = if realtime.is_some() {
        "realtime"
    } else {
        "lockstep"
    };
    let mut summary = Summary::new(&name, mode, launch.vehicle.m0, &result, wall_s, run_dir);
    summary.record = Some(record);
    summary.faults = nodes.faults;
    summary.pacing = flight.pacing.map(|p| p.report());
    crate::outputs::summary::complete_and_write(launch, run_dir, summary, &result)
}

/// Where the session's bus is (for monitors and tests).
fn write_bus_json(
    launch: &Launch,
    run_dir: &Path,
    endpoint: &str,
    access_control: bool,
) -> anyhow::Result<()> {
    let name = &launch.spec.session.name;
    setup::write_run_file(
        run_dir,
        "bus.json",
        serde_json::json!({ "endpoint": endpoint, "session": name, "access_control": access_control, "tls": launch.spec.bus.tls })
            .to_string(),
    )?;
    Ok(())
}

/// The command line the launcher would give the built-in node of `role` (less the program
/// and `node <role>`), its `--config` file written into `config_dir`: what the conformance
/// kit starts a node under test with, as a launch file's `command` node gets it.
pub fn node_command_line(
    launch: &Launch,
    role: NodeRole,
    endpoint: &str,
    config_dir: &Path,
    realtime: Option<f64>,
) -> anyhow::Result<Vec<String>> {
    let configs = NodeConfigs::write(launch, config_dir)?;
    Ok(node_options(launch, role, endpoint, &configs, realtime)[2..].to_vec())
}

/// The files the nodes read their settings from (`--config`), in the run folder.
struct NodeConfigs {
    plant: String,
    estimator: String,
    tracker: String,
    planner: String,
}

impl NodeConfigs {
    fn path(&self, role: NodeRole) -> &str {
        match role {
            NodeRole::Plant => &self.plant,
            NodeRole::Estimator => &self.estimator,
            NodeRole::Tracker => &self.tracker,
            NodeRole::Planner => &self.planner,
        }
    }

    fn write(launch: &Launch, run_dir: &Path) -> anyhow::Result<Self> {
        let spec = &launch.spec;
        let write = |file: &str, text: String| -> anyhow::Result<String> {
            Ok(setup::write_run_file(run_dir, file, text)?
                .display()
                .to_string())
        };
        let plant = write("plant.toml", toml::to_string(&launch.plant_config())?)?;
        let mut est_cfg = spec.estimator;
        est_cfg.step_s = spec.session.step_s;
        let estimator = write("estimator.toml", toml::to_string(&est_cfg)?)?;
        let mut trk_cfg = spec.tracker;
        trk_cfg.step_s = spec.session.step_s;
        let tracker = write("tracker.toml", toml::to_string(&trk_cfg)?)?;
        let planner = write("planner.toml", toml::to_string(&launch.planner_settings())?)?;
        Ok(NodeConfigs {
            plant,
            estimator,
            tracker,
            planner,
        })
    }
}

/// The embedded router's configuration and what each node gets in its environment for it:
/// credentials (`[bus] access_control`), the CA (`[bus] tls`) or peer links.
struct Security {
    access_control: bool,
    router: BusConfig,
    node_env: NodeEnv,
}

type NodeEnv = BTreeMap<&'static str, Vec<(String, String)>>;

impl Security {
    fn prepare(
        launch: &Launch,
        run_dir: &Path,
        session: &SessionName,
        connect: Option<&str>,
    ) -> anyhow::Result<Self> {
        let spec = &launch.spec;
        let secure = spec.bus.access_control;
        if secure && connect.is_some() {
            bail!("[bus] access_control configures the embedded router; it cannot be combined with --connect");
        }
        if spec.bus.tls && connect.is_some() {
            bail!("[bus] tls configures the embedded router; it cannot be combined with --connect");
        }
        let mut node_env = NodeEnv::new();
        let mut router = BusConfig::new(session.clone()).mode(Mode::Router);
        if secure {
            router = access_control(router, &mut node_env, run_dir, session)?;
        }
        if spec.bus.tls {
            router = tls(router, &mut node_env, run_dir, &spec.session.name)?;
        }
        // Peer links between the nodes of this host (`ENV_PEER_LISTEN`): only on the embedded
        // router of a session without access control or TLS, which the router enforces.
        if connect.is_none() && !secure && !spec.bus.tls && !spec.session.one_process {
            peer_links(&mut node_env, launch);
        }
        Ok(Security {
            access_control: secure,
            router,
            node_env,
        })
    }
}

/// Access control: a fresh password per node, the router's dictionary and ACL.
fn access_control(
    router: BusConfig,
    node_env: &mut NodeEnv,
    run_dir: &Path,
    session: &SessionName,
) -> anyhow::Result<BusConfig> {
    use rand::Rng;
    let mut rng = rand::rng();
    let mut dict = String::new();
    for node in NodeRole::names() {
        let password: String = (0..24)
            .map(|_| rng.sample(rand::distr::Alphanumeric) as char)
            .collect();
        dict.push_str(&format!("{node}:{password}\n"));
        node_env.insert(
            node,
            vec![
                (ascent_msgs::bus::ENV_USER.to_string(), node.to_string()),
                (ascent_msgs::bus::ENV_PASSWORD.to_string(), password),
            ],
        );
    }
    let path = run_dir.join("credentials.txt");
    std::fs::write(&path, dict).with_context(|| format!("cannot write {}", path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))?;
    }
    Ok(router.accept_credentials_file(path).zenoh_override(
        "access_control",
        ascent_msgs::acl::access_control_json5(session, &NodeRole::names()),
    ))
}

/// TLS: a fresh CA and router certificate; the nodes get the CA in their environment.
fn tls(
    router: BusConfig,
    node_env: &mut NodeEnv,
    run_dir: &Path,
    name: &str,
) -> anyhow::Result<BusConfig> {
    let files = crate::session::tls::generate(&run_dir.join("tls"), name)?;
    for node in NodeRole::names() {
        node_env.entry(node).or_default().push((
            ascent_msgs::bus::ENV_TLS_ROOT_CA.to_string(),
            files.ca_certificate.display().to_string(),
        ));
    }
    Ok(router.tls_listen(&files.router_certificate, &files.router_key))
}

/// Built-in nodes only: a node given as a command or external stays a client of the
/// router, which brokers between it and the peers.
fn peer_links(node_env: &mut NodeEnv, launch: &Launch) {
    let spec = &launch.spec;
    let builtin: Vec<&'static str> = NodeRole::names()
        .into_iter()
        .filter(|n| {
            spec.nodes
                .get(*n)
                .is_none_or(|s| !s.external && s.command.is_none())
        })
        .collect();
    for node in &builtin {
        node_env.entry(node).or_default().extend([
            (
                ascent_msgs::bus::ENV_PEER_LISTEN.to_string(),
                "tcp/127.0.0.1:0".to_string(),
            ),
            (
                ascent_msgs::bus::ENV_PEERS.to_string(),
                (builtin.len() - 1).to_string(),
            ),
        ]);
    }
}

/// The launcher's subscriptions: what it scores the flight with.
struct Subscriptions {
    truth: TypedSubscriber<Truth>,
    estimate: TypedSubscriber<Estimate>,
    factors: TypedSubscriber<ModelFactors>,
    command: TypedSubscriber<Command>,
    reference: TypedSubscriber<Reference>,
    status: TypedSubscriber<PlannerStatus>,
    done: TypedSubscriber<PlantDone>,
}

impl Subscriptions {
    fn declare(bus: &Bus) -> anyhow::Result<Self> {
        Ok(Subscriptions {
            truth: bus.subscriber::<Truth>(Topic::PlantTruth)?,
            estimate: bus.subscriber::<Estimate>(Topic::EstimatorEstimate)?,
            factors: bus.subscriber::<ModelFactors>(Topic::EstimatorFactors)?,
            command: bus.subscriber::<Command>(Topic::TrackerCommand)?,
            reference: bus.subscriber::<Reference>(Topic::PlannerReference)?,
            status: bus.subscriber::<PlannerStatus>(Topic::PlannerStatus)?,
            done: bus.subscriber::<PlantDone>(Topic::PlantDone)?,
        })
    }
}

/// The node processes under supervision, the kills still to inject, and what happened to
/// the nodes (`summary.json`'s `faults`).
struct Nodes {
    procs: Vec<Supervised>,
    faults: Vec<FaultEvent>,
    kills: KillSchedule,
}

impl Nodes {
    /// Start every node the launcher runs (an external one is waited for only).
    fn start(
        launch: &Launch,
        run_dir: &Path,
        endpoint: &str,
        configs: &NodeConfigs,
        node_env: &NodeEnv,
        realtime: Option<f64>,
    ) -> anyhow::Result<Self> {
        let spec = &launch.spec;
        let exe = std::env::current_exe().context("cannot locate the ascent executable")?;
        let mut procs: Vec<Supervised> = Vec::new();
        // `[session] one_process`: the built-in nodes' command lines, for one `ascent nodes`.
        let mut shared: Vec<String> = Vec::new();
        for role in NodeRole::ALL {
            let node = role.as_str();
            let args = node_options(launch, role, endpoint, configs, realtime);
            let log = run_dir.join(format!("{node}.log"));
            let env = node_env.get(node).cloned().unwrap_or_default();
            let n = spec.nodes.get(node);
            let (program, args) = match n {
                Some(n) if n.external => {
                    tracing::info!(node, "external: waiting for its liveliness token");
                    continue;
                }
                // A command in any language: the same options as the built-in node.
                Some(NodeSpec {
                    command: Some(cmd), ..
                }) => {
                    let mut full: Vec<String> = cmd[1..].to_vec();
                    full.extend(args[2..].iter().cloned());
                    (PathBuf::from(&cmd[0]), full)
                }
                _ if spec.session.one_process => {
                    if !shared.is_empty() {
                        shared.push(crate::commands::node::LINE_SEPARATOR.to_string());
                    }
                    shared.extend(args[1..].iter().cloned());
                    continue;
                }
                _ => (exe.clone(), args),
            };
            procs.push(Supervised::start(
                SpawnSpec {
                    name: node.to_string(),
                    program,
                    args,
                    env,
                    log,
                },
                n.map(|n| n.restart_policy()).unwrap_or_default(),
                n.map_or(1, |n| n.max_restarts),
            )?);
        }
        if !shared.is_empty() {
            procs.push(Self::one_process(run_dir, &exe, shared, node_env)?);
        }
        Ok(Nodes {
            procs,
            faults: Vec::new(),
            kills: KillSchedule::new(&spec.faults),
        })
    }

    /// The built-in nodes as tasks of one process (`ascent nodes <line> :: <line>…`), its
    /// log `nodes.log`. The nodes share its environment: only a TLS CA can be in it, the
    /// same for all (no credentials, no peer links: see `validate_one_process`).
    fn one_process(
        run_dir: &Path,
        exe: &Path,
        lines: Vec<String>,
        node_env: &NodeEnv,
    ) -> anyhow::Result<Supervised> {
        let env = node_env.values().next().cloned().unwrap_or_default();
        let args = std::iter::once("nodes".to_string()).chain(lines).collect();
        Supervised::start(
            SpawnSpec {
                name: "nodes".to_string(),
                program: exe.to_path_buf(),
                args,
                env,
                log: run_dir.join("nodes.log"),
            },
            RestartPolicy::Never,
            1,
        )
    }

    /// Every node's liveliness token (external nodes get 300 s to come, the others 60 s).
    fn wait_for_liveliness(&mut self, launch: &Launch, watch: &AliveWatch) -> anyhow::Result<()> {
        let startup = if launch.spec.nodes.values().any(|n| n.external) {
            300
        } else {
            60
        };
        let deadline = Instant::now() + Duration::from_secs(startup);
        let missing = setup::wait_for_liveliness(watch, &NodeRole::names(), deadline, || {
            self.supervise(0.0)
        })?;
        if !missing.is_empty() {
            bail!("nodes {missing:?} did not show their liveliness tokens within {startup} s");
        }
        Ok(())
    }

    /// Poll every process: a restart or a killed node's end is a fault event, a node that
    /// died otherwise ends the session.
    fn supervise(&mut self, now: f64) -> anyhow::Result<()> {
        for p in self.procs.iter_mut() {
            match p.poll(now)? {
                Poll::Running => {}
                Poll::Restarted { restart, how } => self.faults.push(FaultEvent {
                    node: p.spec.name.clone(),
                    event: "restarted".into(),
                    at_s: now,
                    detail: format!(
                        "restart {restart} of at most {} after it ended ({how})",
                        p.max_restarts
                    ),
                }),
                Poll::Gone { how } => self.faults.push(FaultEvent {
                    node: p.spec.name.clone(),
                    event: "died".into(),
                    at_s: now,
                    detail: format!("{how}; not restarted"),
                }),
            }
        }
        Ok(())
    }

    /// After the start every liveliness change is a fault or a recovery from one.
    fn note_liveliness(&mut self, watch: &AliveWatch, now_sim: f64) -> anyhow::Result<()> {
        while let Some(ev) = watch.recv_timeout(Duration::ZERO)? {
            let (n, event, detail) = match ev {
                AliveEvent::Alive(n) => (n, "alive", "liveliness token appeared (joined)"),
                AliveEvent::Gone(n) => (n, "gone", "liveliness token vanished"),
            };
            self.faults.push(FaultEvent {
                node: n.to_string(),
                event: event.into(),
                at_s: now_sim,
                detail: detail.into(),
            });
        }
        Ok(())
    }

    /// `[faults] kill`: SIGKILL the nodes whose time has come.
    fn inject_kills(&mut self, now_sim: f64) {
        for kill in self.kills.due(now_sim) {
            let node = kill.node.clone();
            let killed = self
                .procs
                .iter_mut()
                .find(|p| p.spec.name == node)
                .is_some_and(|p| p.kill(kill.restart_at_s()));
            tracing::warn!(%node, t = now_sim, killed, "fault injection: SIGKILL");
            self.faults.push(FaultEvent {
                node,
                event: "killed".into(),
                at_s: now_sim,
                detail: if killed {
                    "SIGKILL by [faults] kill".into()
                } else {
                    "[faults] kill: the node was not running".into()
                },
            });
        }
    }

    fn finish(&mut self) {
        for p in self.procs.iter_mut() {
            p.finish(Duration::from_secs(10));
        }
    }
}

/// One node's command line as the built-in node takes it (`node <name> --session ...`).
fn node_options(
    launch: &Launch,
    role: NodeRole,
    endpoint: &str,
    configs: &NodeConfigs,
    realtime: Option<f64>,
) -> Vec<String> {
    let spec = &launch.spec;
    let node = role.as_str();
    let mut args = setup::node_args(node, &spec.session.name, endpoint);
    let schedule = launch.schedule();
    let sched_args = |v: &mut Vec<String>| match &schedule {
        Some(s) => {
            v.extend([
                "--period-s".into(),
                s.period_s.to_string(),
                "--delay-s".into(),
                s.delay_s.to_string(),
            ]);
            if let Some(f) = s.first_s {
                v.extend(["--first-s".into(), f.to_string()]);
            }
        }
        None => v.extend(["--period-s".into(), "0".into()]),
    };
    match role {
        // The plant waits for each command, and the planning gate may hold the loop for a
        // whole solve: a recovery regeneration (the continuation) has taken 90 s here.
        NodeRole::Plant => args.extend([
            "--config".into(),
            configs.plant.clone(),
            "--step-timeout-s".into(),
            (spec.session.step_timeout_s + GATE_ALLOWANCE_S + 20.0).to_string(),
        ]),
        NodeRole::Estimator => args.extend([
            "--config".into(),
            configs.estimator.clone(),
            "--step-timeout-s".into(),
            (spec.session.step_timeout_s + GATE_ALLOWANCE_S + 20.0).to_string(),
        ]),
        NodeRole::Tracker => {
            args.extend([
                "--config".into(),
                configs.tracker.clone(),
                "--step-timeout-s".into(),
                (spec.session.step_timeout_s + GATE_ALLOWANCE_S).to_string(),
            ]);
            sched_args(&mut args);
        }
        NodeRole::Planner => {
            args.extend(["--config".into(), configs.planner.clone()]);
            sched_args(&mut args);
        }
    }
    if let Some(v) = &launch.vehicle_path {
        args.extend(["--vehicle".into(), v.display().to_string()]);
    }
    args.extend(crate::session::faults::node_options(
        &spec.faults,
        spec.session.seed,
        node,
    ));
    if role == NodeRole::Plant {
        args.extend([
            "--tracker-loss-hold-s".into(),
            spec.plant.tracker_loss_hold_s.to_string(),
        ]);
        if realtime.is_none() {
            args.extend(crate::session::faults::plant_barriers(&spec.faults));
        }
    }
    if let Some(speed) = realtime {
        match role {
            NodeRole::Plant => args.extend(["--realtime-speed".into(), speed.to_string()]),
            NodeRole::Tracker => args.push("--no-gate".into()),
            NodeRole::Estimator | NodeRole::Planner => args.push("--realtime".into()),
        }
    }
    args
}

/// How each node was started, for the record (`ascent replay` starts a node from it).
fn node_launches(
    launch: &Launch,
    configs: &NodeConfigs,
    realtime: Option<f64>,
) -> anyhow::Result<Vec<NodeLaunch>> {
    NodeRole::ALL
        .into_iter()
        .map(|role| {
            let args = node_options(launch, role, "", configs, realtime);
            let path = configs.path(role);
            let text =
                std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
            Ok(NodeLaunch::from_args(role.as_str(), &args, text))
        })
        .collect()
}

/// The true state where the flight ended: at the t_f of the reference in force,
/// interpolated between the two bracketing steps.
#[derive(Debug, Clone, Copy)]
struct FlightEnd {
    t_s: f64,
    h_m: f64,
    v_mps: f64,
    theta_rad: f64,
    m_kg: f64,
}

/// What the launcher has taken from the bus during the flight.
struct Flight {
    truths: Vec<Truth>,
    estimates: BTreeMap<u64, Estimate>,
    /// By their time's bits (that of the estimate they go with).
    factors: BTreeMap<u64, ModelFactors>,
    commands: BTreeMap<u64, Command>,
    references: Vec<(Reference, ReferenceTrajectory)>,
    regens: Vec<RegenRecord>,
    seen_refs: BTreeSet<(u64, u64)>,
    seen_statuses: BTreeSet<(u64, u64)>,
    pacing: Option<Pacing>,
}

impl Flight {
    fn new(realtime: Option<f64>) -> Self {
        Flight {
            truths: Vec::new(),
            estimates: BTreeMap::new(),
            factors: BTreeMap::new(),
            commands: BTreeMap::new(),
            references: Vec::new(),
            regens: Vec::new(),
            seen_refs: BTreeSet::new(),
            seen_statuses: BTreeSet::new(),
            pacing: realtime.map(Pacing::new),
        }
    }

    /// The loop, one iteration per `Truth` (or 20 ms without one): supervise the nodes,
    /// inject the faults that are due, take in what the nodes published, and end at the
    /// reference's final time or when the plant ends first. Why it ended, and where.
    fn fly(
        &mut self,
        launch: &Launch,
        subs: &Subscriptions,
        watch: &AliveWatch,
        nodes: &mut Nodes,
        quiet: bool,
    ) -> anyhow::Result<(String, Option<FlightEnd>)> {
        let spec = &launch.spec;
        let mut last_seen = Instant::now();
        let stall = Duration::from_secs_f64(spec.session.step_timeout_s + GATE_ALLOWANCE_S + 40.0);
        let mut last_progress = 0.0;
        loop {
            let now_sim = self.truths.last().map_or(0.0, |t| t.header.sim_time_s);
            nodes.supervise(now_sim)?;
            nodes.note_liveliness(watch, now_sim)?;
            if self.pacing.is_none() {
                self.await_last_answers(subs, &nodes.kills)?;
            }
            nodes.inject_kills(now_sim);
            self.take_plans(subs, now_sim)?;
            self.take_samples(subs, true)?;
            if let Some(d) = subs.done.try_recv()? {
                self.take_last_truths(subs, &d)?;
                return Ok((
                    format!("the plant ended the flight first: {}", d.reason),
                    None,
                ));
            }
            let Some(t) = subs.truth.recv_timeout(Duration::from_millis(20))? else {
                if last_seen.elapsed() > stall {
                    bail!("no Truth from the plant for {stall:?}");
                }
                continue;
            };
            last_seen = Instant::now();
            let now = t.header.sim_time_s;
            if let Some(p) = self.pacing.as_mut() {
                p.truth(now);
            }
            if !quiet && now >= last_progress + 10.0 {
                last_progress = now;
                eprint!(
                    "\r  t = {:>7.2} s  h = {:>8.0} m  v = {:>7.1} m/s  regenerations {}",
                    now,
                    t.altitude_m,
                    t.velocity_mps,
                    self.regens.len()
                );
            }
            if let Some(end) = self.end_at(&t) {
                self.truths.push(t);
                let ended = format!("reached the reference's final time {:.2} s", end.t_s);
                return Ok((ended, Some(end)));
            }
            self.truths.push(t);
        }
    }

    /// Lockstep, at a kill's barrier step k: wait until the launcher has the doomed node's
    /// answer to step k − 1 before the SIGKILL. That answer reached the plant (which then
    /// published Truth(k)) by another link than the launcher's, and a killed process loses
    /// what it has not yet sent: the record would miss the node's last steps.
    fn await_last_answers(
        &mut self,
        subs: &Subscriptions,
        kills: &KillSchedule,
    ) -> anyhow::Result<()> {
        let Some(t) = self.truths.last() else {
            return Ok(());
        };
        let (now, Some(before)) = (t.header.sim_time_s, t.step.checked_sub(1)) else {
            return Ok(());
        };
        let doomed: Vec<NodeRole> = kills
            .due_nodes(now)
            .filter_map(|n| n.parse().ok())
            .collect();
        let deadline = Instant::now() + LAST_ANSWER_WAIT;
        loop {
            self.take_samples(subs, false)?;
            let missing: Vec<NodeRole> = doomed
                .iter()
                .copied()
                .filter(|r| !self.has_answer(*r, before))
                .collect();
            if missing.is_empty() {
                return Ok(());
            }
            if Instant::now() > deadline {
                tracing::warn!(
                    ?missing,
                    step = before,
                    "launcher: killing without the node's last answer in the record"
                );
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Has the launcher the role's step output for `step`? (The planner answers requests, not
    /// steps: nothing to wait for.)
    fn has_answer(&self, role: NodeRole, step: u64) -> bool {
        match role {
            NodeRole::Estimator => self.estimates.contains_key(&step),
            NodeRole::Tracker => self.commands.contains_key(&step),
            NodeRole::Planner | NodeRole::Plant => true,
        }
    }

    /// References and planner statuses. A lockstep retransmission
    /// (`ascent_msgs::bus::RESEND_AFTER`) repeats a message with its sequence number: taken
    /// once.
    fn take_plans(&mut self, subs: &Subscriptions, now_sim: f64) -> anyhow::Result<()> {
        while let Some(r) = subs.reference.try_recv()? {
            if !self.seen_refs.insert((r.id, r.header.sequence)) {
                continue;
            }
            match reference_from_msg(&r) {
                Ok(rt) => self.references.push((r, rt)),
                Err(e) => tracing::warn!(id = r.id, %e, "launcher: reference refused"),
            }
        }
        while let Some(s) = subs.status.try_recv()? {
            if !self.seen_statuses.insert((s.request_id, s.header.sequence)) {
                continue;
            }
            self.regens.push(RegenRecord {
                received_at_s: now_sim,
                in_force_from_s: f64::NAN,
                request: s.request_id,
                t_s: s.planned_from_s,
                status: RegenStatus::of_outcome(s.outcome),
                solve_ms: s.solve_time_ms,
                iterations: s.iterations as usize,
                qp_solves: s.qp_solves as usize,
                final_time_s: s.final_time_s,
                final_mass_kg: s.final_mass_kg,
                message: s.message.clone(),
                attempts: s
                    .attempts
                    .iter()
                    .map(ascent_planner::wire::attempt_of_msg)
                    .collect(),
            });
        }
        Ok(())
    }

    /// Estimates, model factors and commands (the commands also feed the pacing report
    /// while flying, `paced`).
    fn take_samples(&mut self, subs: &Subscriptions, paced: bool) -> anyhow::Result<()> {
        while let Some(e) = subs.estimate.try_recv()? {
            self.estimates.insert(e.step, e);
        }
        while let Some(f) = subs.factors.try_recv()? {
            self.factors.insert(f.header.sim_time_s.to_bits(), f);
        }
        while let Some(c) = subs.command.try_recv()? {
            if let Some(p) = self.pacing.as_mut().filter(|_| paced) {
                p.command(c.header.sim_time_s);
            }
            self.commands.insert(c.step, c);
        }
        Ok(())
    }

    /// The plant ended first: its last frames were published before PlantDone, take them in.
    fn take_last_truths(&mut self, subs: &Subscriptions, d: &PlantDone) -> anyhow::Result<()> {
        let settle = Instant::now() + Duration::from_millis(500);
        while self.truths.last().is_none_or(|t| t.step < d.steps) && Instant::now() < settle {
            if let Some(t) = subs.truth.recv_timeout(Duration::from_millis(20))? {
                self.truths.push(t);
            }
        }
        Ok(())
    }

    /// The flight's end if `t` has reached the t_f of the reference in force: the true
    /// state interpolated to t_f from the previous frame.
    fn end_at(&self, t: &Truth) -> Option<FlightEnd> {
        let now = t.header.sim_time_s;
        let tf = self
            .in_force(now)
            .map(|(_, r)| r.final_s())
            .unwrap_or(f64::INFINITY);
        if !reached_end(now, tf) {
            return None;
        }
        let prev = self.truths.last().unwrap_or(t);
        let dt = t.header.sim_time_s - prev.header.sim_time_s;
        let w = if dt > 0.0 {
            ((tf - prev.header.sim_time_s) / dt).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let lerp = |a: f64, b: f64| a + w * (b - a);
        Some(FlightEnd {
            t_s: tf,
            h_m: lerp(prev.altitude_m, t.altitude_m),
            v_mps: lerp(prev.velocity_mps, t.velocity_mps),
            theta_rad: lerp(prev.path_angle_rad, t.path_angle_rad),
            m_kg: lerp(prev.mass_kg, t.mass_kg),
        })
    }

    /// The reference in force at `now`: the newest whose `valid_from` has passed.
    fn in_force(&self, now: f64) -> Option<&(Reference, ReferenceTrajectory)> {
        self.references
            .iter()
            .filter(|(_, r)| r.valid_from_s <= now + 1e-9)
            .max_by_key(|(m, _)| m.id)
    }

    /// Lockstep: let the loop answer the last step (its Estimate, ModelFactors and Command)
    /// before Stop goes out. Otherwise Stop races the estimator's answer, and the tracker's
    /// last Command is computed in one run and held (StaleEstimate) in the next, so two runs'
    /// records differ in their final message.
    fn await_last_command(&mut self, subs: &Subscriptions) -> anyhow::Result<()> {
        let Some(last) = self.truths.last() else {
            return Ok(());
        };
        let deadline = Instant::now() + Duration::from_secs(5);
        while !self.commands.contains_key(&last.step) && Instant::now() < deadline {
            if let Some(c) = subs.command.recv_timeout(Duration::from_millis(10))? {
                self.commands.insert(c.step, c);
            }
        }
        if !self.commands.contains_key(&last.step) {
            tracing::warn!(
                step = last.step,
                "no Command for the last step within 5 s; stopping the session anyway"
            );
        }
        Ok(())
    }

    /// Late samples of the last steps, for 300 ms after Stop.
    fn take_late_samples(&mut self, subs: &Subscriptions) -> anyhow::Result<()> {
        let settle = Instant::now() + Duration::from_millis(300);
        while Instant::now() < settle {
            self.take_samples(subs, false)?;
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    /// The regenerations in request order, each with the time its reference came into force.
    fn date_regenerations(&mut self) {
        self.regens.sort_by_key(|r| r.request);
        for g in self.regens.iter_mut() {
            if let Some((r, _)) = self.references.iter().find(|(r, _)| r.id == g.request) {
                g.in_force_from_s = r.valid_from_s;
            }
        }
    }

    /// The flight as [`LoopResult`], the same as an in-process session's.
    fn result(&mut self, launch: &Launch, ended: String, end: Option<FlightEnd>) -> LoopResult {
        let veh = &launch.vehicle;
        let (rows, max_q, limited_n) = self.rows(launch, end);
        let completed = end.is_some();
        let end = end.unwrap_or_else(|| {
            let t = self.truths.last().expect("at least one truth frame");
            FlightEnd {
                t_s: t.header.sim_time_s,
                h_m: t.altitude_m,
                v_mps: t.velocity_mps,
                theta_rad: t.path_angle_rad,
                m_kg: t.mass_kg,
            }
        });
        let n = rows.len().max(1) as f64;
        LoopResult {
            terminal_error: terminal_error(veh, end.h_m, end.v_mps, end.theta_rad),
            rows,
            regenerations: std::mem::take(&mut self.regens),
            ended,
            completed,
            final_time_s: end.t_s,
            final_mass_kg: end.m_kg,
            max_dynamic_pressure_pa: max_q,
            alpha_rate_limited_share: limited_n as f64 / n,
            throttle_saturated_share: f64::NAN,
        }
    }

    /// Rows at the control rate (the steps at which the whole loop ran), with the maximum
    /// dynamic pressure and the number of rate-limited commands.
    fn rows(&self, launch: &Launch, end: Option<FlightEnd>) -> (Vec<StepRow>, f64, usize) {
        let veh = &launch.vehicle;
        let dt = launch.spec.session.step_s;
        let alpha_rate = veh
            .limits
            .alpha_rate_max_rad_s
            .min(-veh.limits.alpha_rate_min_rad_s);
        let mut rows = Vec::new();
        let mut prev_alpha: Option<f64> = None;
        let (mut max_q, mut limited_n) = (0.0f64, 0usize);
        for t in &self.truths {
            let k = t.step;
            let (Some(e), Some(c)) = (self.estimates.get(&k), self.commands.get(&k)) else {
                continue;
            };
            // ModelFactors go with the estimate of the same time (frames dropped or missed by
            // the estimator have neither).
            let f = self.factors.get(&t.header.sim_time_s.to_bits());
            let now = t.header.sim_time_s;
            if end.is_some_and(|end| reached_end(now, end.t_s)) {
                break;
            }
            max_q = max_q.max(t.dynamic_pressure_pa);
            let sample = self.in_force(now).map(|(m, rt)| (m.id as i64, rt.at(now)));
            let limited = prev_alpha
                .is_some_and(|a| (c.alpha_rad - a).abs() >= alpha_rate * dt * (1.0 - 1e-9));
            limited_n += limited as usize;
            prev_alpha = Some(c.alpha_rad);
            rows.push(step_row(t, e, f, c, sample, limited));
        }
        (rows, max_q, limited_n)
    }
}

/// The flight's end test, `now >= tf - 1e-9` (kept in this form: `now < tf - 1e-9` differs
/// for a NaN).
fn reached_end(now: f64, tf: f64) -> bool {
    now >= tf - 1e-9
}

/// One row of `run.csv`: truth, estimate, factors, command and the reference in force.
fn step_row(
    t: &Truth,
    e: &Estimate,
    f: Option<&ModelFactors>,
    c: &Command,
    sample: Option<(i64, ascent_tracker::ReferenceSample)>,
    limited: bool,
) -> StepRow {
    StepRow {
        t_s: t.header.sim_time_s,
        h_m: t.altitude_m,
        s_m: t.range_m,
        v_mps: t.velocity_mps,
        theta_deg: t.path_angle_rad.to_degrees(),
        m_kg: t.mass_kg,
        mach: t.mach,
        q_pa: t.dynamic_pressure_pa,
        throttle: c.throttle,
        alpha_deg: c.alpha_rad.to_degrees(),
        est_h_m: e.altitude_m,
        est_v_mps: e.velocity_mps,
        est_theta_deg: e.path_angle_rad.to_degrees(),
        est_dist_v_mps2: e.disturbance_v_mps2,
        est_dist_theta_mps2: e.disturbance_theta_mps2,
        k_thrust: f.map_or(f64::NAN, |f| f.k_thrust),
        k_drag: f.map_or(f64::NAN, |f| f.k_drag),
        k_lift: f.map_or(f64::NAN, |f| f.k_lift),
        ref_id: sample.map_or(-1, |s| s.0),
        ref_h_m: sample.map_or(f64::NAN, |s| s.1.h_m),
        ref_v_mps: sample.map_or(f64::NAN, |s| s.1.v_mps),
        ref_theta_deg: sample.map_or(f64::NAN, |s| s.1.theta_rad.to_degrees()),
        tracker: format!("{:?}", c.status),
        alpha_rate_limited: limited,
    }
}
