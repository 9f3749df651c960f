//! One session of the kit: the kit's router (the embedded router of `ascent run`, opened
//! here so that the kit sees and injects on every key), the launcher's own session
//! ([`crate::session::bus::run_over_bus_with`], on a thread, attached to that router) with
//! the other three roles built in, and the node under test, which the kit starts itself (an
//! `external` node for the launcher) so that it sees its exit code.
//!
//! [`fly`] reads as its steps: open the router and watch it, start the node, start the
//! launcher, then watch the flight ([`Watch::tick`]) until the launcher is done — aborting a
//! flight that stalls (the kit's own `Stop`), so that a broken node gives failed checks,
//! never a hang — and wait for the node to exit.

use super::error::{BoxError, KitError};
use super::inject::Injector;
pub use super::inject::{Injection, InjectionKind};
use super::observe::{copy_after, new_output_after, Observed, Observer, Seen};
use super::roles::RoleKeys;
use super::watch::Watch;
use crate::launch_file::role::NodeRole;
use crate::launch_file::Launch;
use crate::session::setup;
use crate::session::supervisor::NodeProcess;
use ascent_msgs::bus::{BusConfig, Mode};
use ascent_msgs::keys::SessionName;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Every wait of a session, bounded.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// For the node's liveliness token, from its start.
    pub startup: Duration,
    /// For the plant's first step, from `Start` (the off-board solve comes first).
    pub first_step: Duration,
    /// Between two steps of the plant.
    pub stall: Duration,
    /// For the node's answer to the last input, and for its copy of it.
    pub answer: Duration,
    /// For the node's exit, from `Stop`.
    pub stop: Duration,
    /// For the launcher to end after the kit aborted the flight.
    pub session_end: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            startup: Duration::from_secs(60),
            first_step: Duration::from_secs(180),
            stall: Duration::from_secs(20),
            answer: Duration::from_secs(5),
            stop: Duration::from_secs(10),
            session_end: Duration::from_secs(60),
        }
    }
}

/// What the kit does to the node during the flight.
#[derive(Debug, Clone, Copy, Default)]
pub struct Probes {
    /// Publish one undecodable sample on the node's input once this many inputs went by.
    pub corrupt_after: Option<usize>,
    /// Once the flight has ended, send the node's last input again (byte for byte).
    pub resend: bool,
}

/// One session to fly.
pub struct Plan {
    pub launch: Launch,
    pub role: NodeRole,
    /// The node under test's program and arguments; `None`: the built-in node (the
    /// launcher starts it).
    pub command: Option<Vec<String>>,
    pub run_dir: PathBuf,
    pub probes: Probes,
    pub limits: Limits,
}

/// How the node under test ended.
#[derive(Debug, Clone)]
pub struct NodeExit {
    pub at: Instant,
    pub code: Option<i32>,
    pub how: String,
    /// It did not exit by itself: the kit killed it.
    pub killed_by_kit: bool,
}

/// How the launcher's session ended.
#[derive(Debug, Clone)]
pub enum LauncherEnd {
    Finished,
    Failed(String),
    /// It did not end within [`Limits::session_end`] after the kit aborted the flight.
    Abandoned,
}

/// Everything a session left for the checks.
#[derive(Debug)]
pub struct Observation {
    pub role: NodeRole,
    pub seen: Vec<Seen>,
    pub under_test: bool,
    pub spawned_at: Instant,
    pub alive_at: Option<Instant>,
    pub exit: Option<NodeExit>,
    pub launcher: LauncherEnd,
    /// Why the kit stopped the flight itself.
    pub aborted: Option<String>,
    pub injections: Vec<Injection>,
    pub node_log: PathBuf,
    pub limits: Limits,
}

/// Fly `plan`: see the module doc.
pub fn fly(plan: Plan) -> Result<Observation, KitError> {
    let keys = RoleKeys::of(plan.role);
    setup::create_run_folder(&plan.run_dir).map_err(setup_error)?;
    let session = SessionName::new(plan.launch.spec.session.name.as_str())?;
    let (bus, endpoint) = setup::open_bus(
        session.clone(),
        None,
        BusConfig::new(session).mode(Mode::Router),
        "tcp",
    )
    .map_err(setup_error)?;
    let observer = Observer::start(&bus)?;
    let alive = bus.watch_alive()?;
    let injector = Injector {
        zenoh: bus.zenoh().clone(),
        prefix: format!("ascent/{}/", bus.session_name()),
        done: Arc::default(),
    };
    let hook = end_of_flight_hook(&plan, &keys, &observer.seen, &injector);
    let node_log = plan.run_dir.join(format!("{}.under-test.log", plan.role));
    let node = match &plan.command {
        Some(cmd) => Some(start_node(&plan, cmd, &endpoint, &node_log)?),
        None => None,
    };
    let launcher = start_launcher(&plan, &endpoint, hook)?;
    let mut watch = Watch::new(&plan, node, alive, injector.clone());
    let launcher_end = loop {
        if launcher.is_finished() {
            break launcher_result(launcher);
        }
        watch.tick(&observer.seen, &keys)?;
        if watch.abandoned() {
            tracing::warn!("the launcher did not end after the kit stopped the flight");
            break LauncherEnd::Abandoned;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    watch.await_exit(&observer.seen);
    let injections = injector
        .done
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone();
    let seen = observer.seen.lock().clone();
    Ok(Observation {
        role: plan.role,
        seen,
        under_test: plan.command.is_some(),
        spawned_at: watch.spawned_at,
        alive_at: watch.alive_at,
        exit: watch.exit,
        launcher: launcher_end,
        aborted: watch.aborted.map(|(why, _)| why),
        injections,
        node_log,
        limits: plan.limits,
    })
}

fn setup_error(e: anyhow::Error) -> KitError {
    KitError::Setup(BoxError::from(format!("{e:#}")))
}

/// The node under test with the launcher's options for its role (its `--config` in
/// `<run>/under-test/`).
fn start_node(
    plan: &Plan,
    cmd: &[String],
    endpoint: &str,
    log: &Path,
) -> Result<NodeProcess, KitError> {
    let (program, lead) = cmd.split_first().ok_or(KitError::NoCommand)?;
    let realtime = (plan.launch.spec.session.mode == crate::launch_file::Mode::Realtime)
        .then_some(plan.launch.spec.session.speed);
    let config_dir = plan.run_dir.join("under-test");
    setup::create_run_folder(&config_dir).map_err(setup_error)?;
    let spawn_error = |e: anyhow::Error| KitError::Spawn {
        program: program.clone(),
        source: BoxError::from(format!("{e:#}")),
    };
    let options = crate::session::bus::node_command_line(
        &plan.launch,
        plan.role,
        endpoint,
        &config_dir,
        realtime,
    )
    .map_err(spawn_error)?;
    let args: Vec<String> = lead.iter().cloned().chain(options).collect();
    tracing::info!(role = %plan.role, program, ?args, "starting the node under test");
    NodeProcess::spawn(plan.role.as_str(), Path::new(program), &args, Some(log))
        .map_err(spawn_error)
}

/// The launcher's session on a thread of its own, attached to the kit's router.
fn start_launcher(
    plan: &Plan,
    endpoint: &str,
    mut hook: impl FnMut() + Send + 'static,
) -> Result<JoinHandle<anyhow::Result<()>>, KitError> {
    let launch = plan.launch.clone();
    let run_dir = plan.run_dir.clone();
    let endpoint = endpoint.to_string();
    std::thread::Builder::new()
        .name("launcher".into())
        .spawn(move || {
            crate::session::bus::run_over_bus_with(
                &launch,
                &run_dir,
                Some(&endpoint),
                true,
                &mut hook,
            )
            .map(|_| ())
        })
        .map_err(KitError::Thread)
}

fn launcher_result(handle: JoinHandle<anyhow::Result<()>>) -> LauncherEnd {
    match handle.join() {
        Ok(Ok(())) => LauncherEnd::Finished,
        Ok(Err(e)) => LauncherEnd::Failed(format!("{e:#}")),
        Err(_) => LauncherEnd::Failed("the launcher's thread panicked".into()),
    }
}

/// What the launcher runs once the flight has ended, before its `Stop`: wait (bounded) for
/// the node's answer to its last input, then, with [`Probes::resend`], send that input
/// again and wait (bounded) for the node's copy of its answer.
fn end_of_flight_hook(
    plan: &Plan,
    keys: &RoleKeys,
    seen: &Observed,
    injector: &Injector,
) -> impl FnMut() + Send + 'static {
    let (keys, seen, injector) = (keys.clone(), seen.clone(), injector.clone());
    let resend = plan.probes.resend && plan.command.is_some();
    let bound = plan.limits.answer;
    move || {
        if !keys.answers_again {
            return;
        }
        let Some((last_input, input)) = seen.last_on(keys.input) else {
            return;
        };
        wait_until(bound, || new_output_after(&seen.lock(), &keys, last_input));
        if !resend {
            return;
        }
        let mark = seen.len();
        if let Err(e) = injector.put(
            InjectionKind::Resend,
            mark,
            keys.input,
            &input.encoding,
            &input.payload,
        ) {
            tracing::warn!(%e, "cannot send the last input again");
            return;
        }
        wait_until(bound, || copy_after(&seen.lock(), &keys, mark).is_some());
    }
}

/// Poll `done` every 5 ms until it holds or `bound` has passed.
fn wait_until(bound: Duration, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + bound;
    while !done() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
}
