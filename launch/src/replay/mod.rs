//! `ascent replay <record.mcap> --node <role> [-- <command…>]`: one node of a recorded
//! lockstep session fed what the record holds for it, and what it publishes compared with
//! the record, message by message.
//!
//! The replayer opens an embedded router in the record's session and declares the other
//! three roles' liveliness tokens, so that the node sees a whole session. It starts the node
//! with the options and config file the record holds for its role
//! ([`crate::outputs::record::NodeLaunch`]) — the built-in `ascent node <role>`, or the given
//! command with the same options — and sends the recorded `Start`. Then, for each simulated
//! time of the record in turn, it publishes the node's inputs of that time byte for byte as
//! recorded (their headers name their original senders and sequence numbers), and waits for
//! the node's outputs of that time, each compared with the recorded one of the same key and
//! sequence number ([`compare::first_difference`]). In lockstep a node's outputs of a time
//! depend only on inputs of that time and earlier, so this order is causal for every role
//! (msgs/PROTOCOL.md). After the last time it sends the recorded `Stop` and compares the
//! node's status messages (and the plant's `plant/done`). The first difference ends the
//! replay and is the report; a node that stops answering is a difference too, after
//! `timeout`.

mod compare;
mod record;

pub use compare::FieldDifference;
pub use record::{RecordError, Recorded, RecordedMessage};

use crate::launch_file::role::NodeRole;
use crate::outputs::record::NodeLaunch;
use crate::session::supervisor::NodeProcess;
use ascent_msgs::bus::{AliveEvent, Bus, BusConfig, BusError, Mode};
use ascent_msgs::keys::{NodeName, SessionName};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// What to replay.
#[derive(Debug, Clone)]
pub struct ReplayRequest {
    /// A record of a lockstep session over the bus (`<run>/record.mcap`).
    pub record: PathBuf,
    pub role: NodeRole,
    /// An external node's program and arguments; empty for the built-in node.
    pub command: Vec<String>,
    /// Where the node's config file and log go.
    pub out: PathBuf,
    /// The longest wait for one message of the node.
    pub timeout: Duration,
    /// A config file to start the node with instead of the recorded one: the same inputs
    /// fed to the node with other settings.
    pub config: Option<PathBuf>,
}

/// How a replay ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every recorded message of the node was published again as recorded.
    Identical,
    /// The first message that was not.
    Diverged(Divergence),
}

/// The first recorded message of the node that it did not publish again as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    pub key: String,
    pub sequence: u64,
    pub sim_time_s: f64,
    pub kind: DivergenceKind,
}

#[derive(Debug, Clone, PartialEq)]
pub enum DivergenceKind {
    /// Published, with this first differing field.
    Field(FieldDifference),
    /// Two different messages with the recorded sequence number.
    Conflicting(FieldDifference),
    /// Not published within the timeout.
    Missing { waited_s: f64 },
    /// The node exited first.
    Exited {
        status: String,
        log_tail: Vec<String>,
    },
}

/// What a replay did.
#[derive(Debug, Clone)]
pub struct ReplayReport {
    pub role: NodeRole,
    pub session: String,
    /// Simulated times replayed, and messages of the node compared (of them, how many were
    /// the same bytes; the others differed only in the fields left out).
    pub steps: usize,
    pub compared: usize,
    pub same_bytes: usize,
    pub wall_s: f64,
    pub outcome: Outcome,
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("{path}: the record says nothing of how the {role} was started (no `ascent.node.{role}` metadata): replay needs the record of a session over the bus made by this version of ascent")]
    NoLaunch { path: PathBuf, role: NodeRole },
    #[error("{path}: a realtime session's record (`--realtime-speed` in the plant's options); replay needs a lockstep one")]
    Realtime { path: PathBuf },
    #[error("{path}: {what}")]
    Io {
        path: PathBuf,
        what: &'static str,
        source: std::io::Error,
    },
    #[error("the replay's bus")]
    Bus(#[from] BusError),
    #[error("the session `{0}` of the record is not a session name")]
    Session(String),
    #[error("cannot start the {role} node")]
    Start {
        role: NodeRole,
        source: anyhow::Error,
    },
    #[error("the {role} node declared no liveliness token `alive/{role}` within {waited_s:.0} s; its log: {log}")]
    NoToken {
        role: NodeRole,
        waited_s: f64,
        log: String,
    },
}

/// Replay `req.role` of the record `req.record` (module doc).
pub fn replay(req: &ReplayRequest) -> Result<ReplayReport, ReplayError> {
    let started = Instant::now();
    let rec = record::read(&req.record)?;
    let launch = node_launch(req, &rec)?;
    let session = SessionName::new(rec.session.as_str())
        .map_err(|_| ReplayError::Session(rec.session.clone()))?;
    let (bus, endpoint) = open_router(session)?;
    let _others = declare_other_roles(&bus, req.role)?;
    let mut inbox = Inbox::subscribe(&bus, req.role)?;
    let watch = bus.watch_alive()?;
    let mut node = start_node(req, launch, &rec.session, &endpoint)?;
    wait_for_token(req, &watch, &mut node)?;
    let mut run = Run {
        bus: &bus,
        node: &mut node,
        inbox: &mut inbox,
        timeout: req.timeout,
        steps: 0,
        compared: 0,
        same_bytes: 0,
    };
    let outcome = run.replay_all(&rec, req.role);
    let (steps, compared, same_bytes) = (run.steps, run.compared, run.same_bytes);
    if node.finish(Duration::from_secs(10)).is_none() {
        tracing::warn!(
            "the {} node did not exit within 10 s of Stop: killed",
            req.role
        );
    }
    Ok(ReplayReport {
        role: req.role,
        session: rec.session,
        steps,
        compared,
        same_bytes,
        wall_s: started.elapsed().as_secs_f64(),
        outcome,
    })
}

fn is_closing(role: NodeRole, topic: &str) -> bool {
    topic.strip_prefix("status/") == Some(role.as_str())
        || (role == NodeRole::Plant && topic == "plant/done")
}

/// The record's account of how the role was started; a realtime record is refused.
fn node_launch<'a>(req: &ReplayRequest, rec: &'a Recorded) -> Result<&'a NodeLaunch, ReplayError> {
    let of = |role: NodeRole| rec.nodes.iter().find(|n| n.role == role.as_str());
    if of(NodeRole::Plant).is_some_and(|p| p.options.iter().any(|o| o == "--realtime-speed")) {
        return Err(ReplayError::Realtime {
            path: req.record.clone(),
        });
    }
    of(req.role).ok_or(ReplayError::NoLaunch {
        path: req.record.clone(),
        role: req.role,
    })
}

/// An embedded router in the record's session on a free loopback port.
fn open_router(session: SessionName) -> Result<(Bus, String), ReplayError> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|source| ReplayError::Io {
            path: "127.0.0.1".into(),
            what: "no free loopback port",
            source,
        })?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bus = Bus::connect(
        BusConfig::new(session)
            .mode(Mode::Router)
            .listen(endpoint.clone()),
    )?;
    Ok((bus, endpoint))
}

/// The liveliness tokens of the roles the replay stands in for.
fn declare_other_roles(
    bus: &Bus,
    role: NodeRole,
) -> Result<Vec<zenoh::liveliness::LivelinessToken>, ReplayError> {
    NodeRole::ALL
        .into_iter()
        .filter(|r| *r != role)
        .map(|r| {
            let name = NodeName::new(r.as_str()).expect("role names are node names");
            Ok(bus.declare_alive(&name)?)
        })
        .collect()
}

/// Start the node as the launcher did: its config file written anew, its recorded options.
fn start_node(
    req: &ReplayRequest,
    launch: &NodeLaunch,
    session: &str,
    endpoint: &str,
) -> Result<NodeProcess, ReplayError> {
    let io = |path: &std::path::Path, what| {
        let path = path.to_path_buf();
        move |source| ReplayError::Io { path, what, source }
    };
    std::fs::create_dir_all(&req.out).map_err(io(&req.out, "cannot create the folder"))?;
    let config = req.out.join(format!("{}.toml", req.role));
    let text = match &req.config {
        Some(path) => std::fs::read_to_string(path).map_err(io(path, "cannot read"))?,
        None => launch.config_toml.clone(),
    };
    std::fs::write(&config, text).map_err(io(&config, "cannot write"))?;
    let mut args: Vec<String> = Vec::new();
    let program = match req.command.split_first() {
        Some((program, rest)) => {
            args.extend(rest.iter().cloned());
            PathBuf::from(program)
        }
        None => {
            args.extend(["node".to_string(), req.role.as_str().to_string()]);
            std::env::current_exe().map_err(io(&req.out, "cannot locate the ascent executable"))?
        }
    };
    args.extend([
        "--session".to_string(),
        session.to_string(),
        "--connect".to_string(),
        endpoint.to_string(),
        "--config".to_string(),
        config.display().to_string(),
    ]);
    args.extend(launch.options.iter().cloned());
    let log = req.out.join(format!("{}.log", req.role));
    NodeProcess::spawn(req.role.as_str(), &program, &args, Some(&log)).map_err(|source| {
        ReplayError::Start {
            role: req.role,
            source,
        }
    })
}

fn wait_for_token(
    req: &ReplayRequest,
    watch: &ascent_msgs::bus::AliveWatch,
    node: &mut NodeProcess,
) -> Result<(), ReplayError> {
    let deadline = Instant::now() + req.timeout;
    let name = NodeName::new(req.role.as_str()).expect("role names are node names");
    loop {
        if let Some(AliveEvent::Alive(n)) = watch.recv_timeout(Duration::from_millis(20))? {
            if n == name {
                return Ok(());
            }
        }
        let exited = node.exited();
        if exited.is_some() || Instant::now() > deadline {
            return Err(ReplayError::NoToken {
                role: req.role,
                waited_s: req.timeout.as_secs_f64(),
                log: exited
                    .into_iter()
                    .chain(node.tail())
                    .collect::<Vec<_>>()
                    .join(" | "),
            });
        }
    }
}

/// What the node published, by (topic, sequence), the first copy of each.
struct Inbox {
    rx: mpsc::Receiver<(String, Vec<u8>)>,
    got: BTreeMap<(String, u64), Vec<u8>>,
    /// A later copy with the same sequence number and other bytes.
    conflicts: BTreeMap<(String, u64), Vec<u8>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Inbox {
    fn subscribe(bus: &Bus, role: NodeRole) -> Result<Self, ReplayError> {
        let prefix = format!("ascent/{}/", bus.session_name());
        let (tx, rx) = mpsc::channel();
        let key = format!("{prefix}**");
        let subscriber = bus
            .zenoh()
            .declare_subscriber(key.clone())
            .callback(move |s: zenoh::sample::Sample| {
                let Some(topic) = s.key_expr().as_str().strip_prefix(&prefix) else {
                    return;
                };
                if role.step_outputs().contains(&topic) || is_closing(role, topic) {
                    let _ = tx.send((topic.to_string(), s.payload().to_bytes().into_owned()));
                }
            })
            .wait()
            .map_err(|source| BusError::Zenoh {
                action: format!("subscribing to {key}"),
                source,
            })?;
        Ok(Inbox {
            rx,
            got: BTreeMap::new(),
            conflicts: BTreeMap::new(),
            _subscriber: subscriber,
        })
    }

    fn take(&mut self, topic: String, payload: Vec<u8>) {
        let seq = crate::outputs::record::header_fields(&payload).map_or(0, |(s, _)| s);
        let key = (topic, seq);
        match self.got.get(&key) {
            None => {
                self.got.insert(key, payload);
            }
            Some(first) if *first != payload => {
                self.conflicts.entry(key).or_insert(payload);
            }
            Some(_) => {}
        }
    }
}

/// The replay's loop over the record.
struct Run<'a> {
    bus: &'a Bus,
    node: &'a mut NodeProcess,
    inbox: &'a mut Inbox,
    timeout: Duration,
    steps: usize,
    compared: usize,
    same_bytes: usize,
}

impl Run<'_> {
    fn replay_all(&mut self, rec: &Recorded, role: NodeRole) -> Outcome {
        let control: Vec<&RecordedMessage> = rec
            .messages
            .iter()
            .filter(|m| m.topic == "session/control")
            .collect();
        let (start, stop) = (
            control.first(),
            control.last().filter(|_| control.len() > 1),
        );
        if let Some(m) = start {
            self.publish(m);
        }
        let outcome = self.replay_steps(rec, role);
        // Stop in any case, so that the node ends as it would in a session.
        if let Some(m) = stop {
            self.publish(m);
        }
        if outcome != Outcome::Identical {
            return outcome;
        }
        for expected in rec.messages.iter().filter(|m| is_closing(role, &m.topic)) {
            if let Some(d) = self.compare(expected, &[]) {
                return Outcome::Diverged(d);
            }
        }
        Outcome::Identical
    }

    /// Each logged time of the record in turn: the node's inputs, then its outputs.
    fn replay_steps(&mut self, rec: &Recorded, role: NodeRole) -> Outcome {
        for group in rec.messages.chunk_by(|a, b| a.log_time_ns == b.log_time_ns) {
            let ins: Vec<&RecordedMessage> = group
                .iter()
                .filter(|m| role.step_inputs().contains(&m.topic.as_str()))
                .collect();
            ins.iter().for_each(|m| self.publish(m));
            let outs = group
                .iter()
                .filter(|m| role.step_outputs().contains(&m.topic.as_str()));
            for expected in outs {
                if let Some(d) = self.compare(expected, &ins) {
                    return Outcome::Diverged(d);
                }
            }
            self.steps += 1;
        }
        Outcome::Identical
    }

    fn publish(&self, m: &RecordedMessage) {
        let put = self
            .bus
            .zenoh()
            .put(m.key.clone(), m.payload.clone())
            .encoding(zenoh::bytes::Encoding::from(m.encoding.clone()))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait();
        if let Err(e) = put {
            tracing::warn!("replay: cannot publish {} #{}: {e}", m.key, m.sequence);
        }
    }

    /// Wait for the node's copy of `expected` (sending `inputs` again every
    /// [`ascent_msgs::bus::RESEND_AFTER`] meanwhile, as a lockstep peer would) and compare.
    fn compare(
        &mut self,
        expected: &RecordedMessage,
        inputs: &[&RecordedMessage],
    ) -> Option<Divergence> {
        let key = (expected.topic.clone(), expected.sequence);
        let waited = Instant::now();
        let mut resend = Instant::now() + ascent_msgs::bus::RESEND_AFTER;
        let divergence = |kind| Divergence {
            key: expected.key.clone(),
            sequence: expected.sequence,
            sim_time_s: expected.sim_time_s,
            kind,
        };
        while !self.inbox.got.contains_key(&key) {
            match self.inbox.rx.recv_timeout(Duration::from_millis(5)) {
                Ok((topic, payload)) => self.inbox.take(topic, payload),
                Err(_) => {
                    if let Some(status) = self.node.exited() {
                        self.drain();
                        if self.inbox.got.contains_key(&key) {
                            break;
                        }
                        return Some(divergence(DivergenceKind::Exited {
                            status,
                            log_tail: self.node.tail(),
                        }));
                    }
                    if waited.elapsed() > self.timeout {
                        return Some(divergence(DivergenceKind::Missing {
                            waited_s: waited.elapsed().as_secs_f64(),
                        }));
                    }
                    if Instant::now() > resend {
                        inputs.iter().for_each(|m| self.publish(m));
                        resend = Instant::now() + ascent_msgs::bus::RESEND_AFTER;
                    }
                }
            }
        }
        self.drain();
        self.compared += 1;
        let published = &self.inbox.got[&key];
        if *published == expected.payload {
            self.same_bytes += 1;
        } else if let Some(d) =
            compare::first_difference(&expected.topic, &expected.payload, published)
        {
            return Some(divergence(DivergenceKind::Field(d)));
        }
        if let Some(other) = self.inbox.conflicts.get(&key) {
            let d = compare::first_difference(&expected.topic, published, other).unwrap_or(
                FieldDifference {
                    recorded: "one copy".into(),
                    published: "another copy".into(),
                },
            );
            return Some(divergence(DivergenceKind::Conflicting(d)));
        }
        None
    }

    fn drain(&mut self) {
        while let Ok((topic, payload)) = self.inbox.rx.try_recv() {
            self.inbox.take(topic, payload);
        }
    }
}
