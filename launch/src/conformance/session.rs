//! One session of the kit: the kit's router (the embedded router of `ascent run`, opened
//! here so that the kit sees and injects on every key), the launcher's own session
//! ([`crate::session::bus::run_over_bus_with`], on a thread, attached to that router) with
//! the other three roles built in, and the node under test, which the kit starts itself (an
//! `external` node for the launcher) so that it sees its exit code.
//!
//! [`fly`] reads as its steps: open the router and watch it, start the launcher, start the
//! node, then watch the flight ([`Watch::tick`]) until the launcher is done — aborting a
//! flight that stalls (the kit's own `Stop`), so that a broken node gives failed checks,
//! never a hang — and wait for the node to exit.

use super::error::{BoxError, KitError};
use super::observe::{Observed, Observer, Seen};
use super::roles::RoleKeys;
use crate::launch_file::role::NodeRole;
use crate::launch_file::Launch;
use crate::session::setup;
use crate::session::supervisor::NodeProcess;
use ascent_msgs::bus::{AliveEvent, AliveWatch, BusConfig, BusError, Mode};
use ascent_msgs::codec::{decode, encode, encoding_string};
use ascent_msgs::keys::{NodeName, SessionName};
use ascent_msgs::{Header, SessionAction, SessionControl, Truth};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use zenoh::Wait;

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

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectionKind {
    Corrupt,
    Resend,
}

/// A sample the kit published.
#[derive(Debug, Clone)]
pub struct Injection {
    pub kind: InjectionKind,
    /// How many samples had arrived when it went out.
    pub index: usize,
    pub at: Instant,
    pub topic: String,
    pub payload: Vec<u8>,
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

/// Publishes on the kit's router, from any thread.
#[derive(Clone)]
struct Injector {
    zenoh: zenoh::Session,
    prefix: String,
    done: Arc<Mutex<Vec<Injection>>>,
}

impl Injector {
    fn put(
        &self,
        kind: InjectionKind,
        index: usize,
        topic: &str,
        encoding: &str,
        payload: &[u8],
    ) -> Result<(), KitError> {
        let key = format!("{}{topic}", self.prefix);
        self.zenoh
            .put(key.clone(), payload.to_vec())
            .encoding(zenoh::bytes::Encoding::from(encoding.to_string()))
            .wait()
            .map_err(|source| {
                KitError::Bus(BusError::Zenoh {
                    action: format!("publish on {key}"),
                    source,
                })
            })?;
        self.done
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(Injection {
                kind,
                index,
                at: Instant::now(),
                topic: topic.to_string(),
                payload: payload.to_vec(),
            });
        Ok(())
    }

    /// The kit's own `Stop` (a flight it aborts), as the launcher would send it.
    fn stop(&self, reason: &str) -> Result<(), KitError> {
        let mut header = Header::new("launcher", 0.0);
        header.sequence = u64::from(u32::MAX);
        let msg = SessionControl {
            header,
            action: SessionAction::Stop {
                reason: reason.to_string(),
            },
        };
        let key = format!("{}session/control", self.prefix);
        self.zenoh
            .put(key.clone(), encode(&msg))
            .encoding(zenoh::bytes::Encoding::from(encoding_string::<
                SessionControl,
            >()))
            .wait()
            .map_err(|source| {
                KitError::Bus(BusError::Zenoh {
                    action: format!("publish on {key}"),
                    source,
                })
            })
    }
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

/// A sample on one of the role's outputs after `index` that is no copy of an earlier one.
pub fn new_output_after(seen: &[Seen], keys: &RoleKeys, index: usize) -> bool {
    seen.iter().enumerate().skip(index + 1).any(|(i, s)| {
        keys.is_output(&s.topic)
            && !seen[..i]
                .iter()
                .any(|e| e.topic == s.topic && e.payload == s.payload)
    })
}

/// The first sample on one of the role's outputs at or after `index` whose bytes are those
/// of a sample of the same key before `index`: the node's answer, sent again.
pub fn copy_after<'a>(seen: &'a [Seen], keys: &RoleKeys, index: usize) -> Option<&'a Seen> {
    let (before, after) = seen.split_at(index.min(seen.len()));
    after.iter().find(|s| {
        keys.is_output(&s.topic)
            && before
                .iter()
                .any(|e| e.topic == s.topic && e.payload == s.payload)
    })
}

/// The kit's watch over a flight: the node's token and exit, the corrupt sample, and
/// the flight's progress (a flight that stalls is stopped by the kit).
struct Watch {
    role: NodeRole,
    limits: Limits,
    probes: Probes,
    node: Option<NodeProcess>,
    alive: AliveWatch,
    injector: Injector,
    spawned_at: Instant,
    alive_at: Option<Instant>,
    exit: Option<NodeExit>,
    corrupted: bool,
    /// How many samples were looked at.
    cursor: usize,
    start_at: Option<Instant>,
    stop_at: Option<Instant>,
    plant_done: bool,
    last_truth: Option<(u64, Instant)>,
    aborted: Option<(String, Instant)>,
    /// When the kit last sent its own `Stop`.
    stop_sent: Instant,
}

impl Watch {
    fn new(plan: &Plan, node: Option<NodeProcess>, alive: AliveWatch, injector: Injector) -> Self {
        Watch {
            role: plan.role,
            limits: plan.limits,
            probes: plan.probes,
            node,
            alive,
            injector,
            spawned_at: Instant::now(),
            alive_at: None,
            exit: None,
            corrupted: false,
            cursor: 0,
            start_at: None,
            stop_at: None,
            plant_done: false,
            last_truth: None,
            aborted: None,
            stop_sent: Instant::now(),
        }
    }

    fn tick(&mut self, seen: &Observed, keys: &RoleKeys) -> Result<(), KitError> {
        self.note_liveliness()?;
        self.note_exit();
        self.note_samples(seen);
        self.corrupt_input(seen, keys)?;
        match &self.aborted {
            None => {
                if let Some(why) = self.stalled() {
                    tracing::warn!(%why, "the kit stops the flight");
                    self.injector.stop(&format!("conformance kit: {why}"))?;
                    self.aborted = Some((why, Instant::now()));
                    self.stop_sent = Instant::now();
                }
            }
            // Again every second, for the nodes that subscribed after the first one.
            Some((why, _)) if self.stop_sent.elapsed() > Duration::from_secs(1) => {
                self.injector.stop(&format!("conformance kit: {why}"))?;
                self.stop_sent = Instant::now();
            }
            Some(_) => {}
        }
        Ok(())
    }

    fn note_liveliness(&mut self) -> Result<(), KitError> {
        let me = NodeName::new(self.role.as_str())?;
        while let Some(ev) = self.alive.recv_timeout(Duration::ZERO)? {
            if matches!(&ev, AliveEvent::Alive(n) if *n == me) {
                self.alive_at.get_or_insert_with(Instant::now);
            }
        }
        Ok(())
    }

    fn note_exit(&mut self) {
        if self.exit.is_some() {
            return;
        }
        let Some(p) = self.node.as_mut() else {
            return;
        };
        if let Ok(Some(status)) = p.child.try_wait() {
            self.exit = Some(NodeExit {
                at: Instant::now(),
                code: status.code(),
                how: p.exited().unwrap_or_else(|| status.to_string()),
                killed_by_kit: false,
            });
        }
    }

    /// Start, Stop, the plant's steps and its end, from the samples that came since the
    /// last look.
    fn note_samples(&mut self, seen: &Observed) {
        let seen = seen.lock();
        for s in &seen[self.cursor..] {
            match s.topic.as_str() {
                "session/control" => match decode::<SessionControl>(&s.payload) {
                    Ok(c) if c.action == SessionAction::Start => {
                        self.start_at.get_or_insert(s.at);
                    }
                    Ok(_) => {
                        self.stop_at.get_or_insert(s.at);
                    }
                    Err(_) => {}
                },
                "plant/truth" => {
                    if let Ok(t) = decode::<Truth>(&s.payload) {
                        self.last_truth = Some((t.step, s.at));
                    }
                }
                "plant/done" => self.plant_done = true,
                _ => {}
            }
        }
        self.cursor = seen.len();
    }

    /// [`Probes::corrupt_after`]: bytes that do not decode, on the node's input key, with
    /// the input's encoding.
    fn corrupt_input(&mut self, seen: &Observed, keys: &RoleKeys) -> Result<(), KitError> {
        let Some(after) = self.probes.corrupt_after else {
            return Ok(());
        };
        if self.corrupted || self.node.is_none() || seen.count(keys.input) < after {
            return Ok(());
        }
        self.corrupted = true;
        let garbage = b"\x01\x00not an ascent message".to_vec();
        self.injector.put(
            InjectionKind::Corrupt,
            seen.len(),
            keys.input,
            &keys.input_encoding,
            &garbage,
        )
    }

    /// Why the flight cannot go on, if it cannot.
    fn stalled(&self) -> Option<String> {
        let role = self.role;
        if self.node.is_some()
            && self.alive_at.is_none()
            && self.spawned_at.elapsed() > self.limits.startup
        {
            return Some(format!(
                "no liveliness token alive/{role} within {:?} of the node's start",
                self.limits.startup
            ));
        }
        if let Some(e) = self.exit.as_ref().filter(|_| self.stop_at.is_none()) {
            return Some(format!("the node under test ended before Stop ({})", e.how));
        }
        if self.plant_done || self.stop_at.is_some() {
            return None;
        }
        match (self.start_at, self.last_truth) {
            (Some(start), None) if start.elapsed() > self.limits.first_step => Some(format!(
                "no step 0 from the plant within {:?} of Start",
                self.limits.first_step
            )),
            (_, Some((k, at))) if at.elapsed() > self.limits.stall => Some(format!(
                "the loop stalled after step {k}: no Truth({}) for {:?}",
                k + 1,
                self.limits.stall
            )),
            _ => None,
        }
    }

    fn abandoned(&self) -> bool {
        self.aborted
            .as_ref()
            .is_some_and(|(_, at)| at.elapsed() > self.limits.session_end)
    }

    /// Wait for the node's exit (bounded by [`Limits::stop`] from now), then kill it.
    fn await_exit(&mut self, seen: &Observed) {
        self.note_samples(seen);
        let deadline = Instant::now() + self.limits.stop;
        while self.exit.is_none() && self.node.is_some() && Instant::now() < deadline {
            self.note_exit();
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.note_liveliness();
        if let (None, Some(p)) = (&self.exit, self.node.as_mut()) {
            tracing::warn!(role = %self.role, "the node under test did not exit: killing it");
            let _ = p.child.kill();
            let _ = p.child.wait();
            self.exit = Some(NodeExit {
                at: Instant::now(),
                code: None,
                how: "killed by the kit".into(),
                killed_by_kit: true,
            });
        }
    }
}
