//! Typed publish/subscribe over a [`zenoh::Session`] (sync API).
//!
//! - [`Bus::connect`] opens a Zenoh session from a [`BusConfig`] for one
//!   ascent session (the `<session>` chunk of every key).
//! - [`Bus::publisher`] / [`Bus::subscriber`] give a [`TypedPublisher`] and a
//!   [`TypedSubscriber`] for a [`Topic`]; the message type must be the one the
//!   topic carries.
//! - [`Bus::declare_alive`], [`Bus::wait_for_alive`], [`Bus::watch_alive`]:
//!   liveliness tokens `ascent/<session>/alive/<node>`.

use std::borrow::BorrowMut;
use std::collections::BTreeSet;
use std::marker::PhantomData;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use thiserror::Error;
use zenoh::bytes::{Encoding, ZBytes};
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use crate::codec;
use crate::error::MsgError;
use crate::header::Message;
use crate::keys::{self, KeyError, NodeName, SessionName, Topic};
use crate::NodeStatus;

/// An error of the bus helpers, naming the key expression or setting involved.
#[derive(Debug, Error)]
pub enum BusError {
    /// A [`BusConfig`] setting is unusable.
    #[error("bus configuration: {field}: {reason}")]
    Config { field: &'static str, reason: String },
    /// Zenoh refused an operation.
    #[error("zenoh: {action}: {source}")]
    Zenoh {
        action: String,
        #[source]
        source: zenoh::Error,
    },
    /// `publisher::<M>` or `subscriber::<M>` on a topic that carries another type.
    #[error("{key_expr} carries {expected}, not {requested}")]
    TopicMismatch {
        key_expr: String,
        expected: &'static str,
        requested: &'static str,
    },
    /// A message to publish failed [`Message::validate`]; nothing was sent.
    #[error("{key_expr}: not publishing an invalid message: {source}")]
    Invalid {
        key_expr: String,
        #[source]
        source: MsgError,
    },
    /// The subscription's channel closed (the session was closed).
    #[error("{key_expr}: subscription closed")]
    Disconnected { key_expr: String },
    /// Not every awaited liveliness token appeared in time.
    #[error("session {session}: no liveliness token after {waited:?} from: {}", missing.join(", "))]
    NodesMissing {
        session: String,
        missing: Vec<String>,
        waited: Duration,
    },
    /// A wait ran out; `what` names what was waited for.
    #[error("no {what} within {waited:?}")]
    Timeout { what: String, waited: Duration },
    /// A session or node name is unusable in a key expression.
    #[error(transparent)]
    Key(#[from] KeyError),
}

fn zenoh_err(action: impl Into<String>) -> impl FnOnce(zenoh::Error) -> BusError {
    let action = action.into();
    move |source| BusError::Zenoh { action, source }
}

/// Role of this process in the Zenoh network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Connects to a router only (a node in the embedded default).
    Client,
    /// Talks to peers and routers directly.
    #[default]
    Peer,
    /// Routes for others (the embedded router of the `ascent` command).
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Client => "client",
            Mode::Peer => "peer",
            Mode::Router => "router",
        }
    }
}

/// Environment variables a node's credentials are read from ([`BusConfig::client`]).
pub const ENV_USER: &str = "ASCENT_BUS_USER";
pub const ENV_PASSWORD: &str = "ASCENT_BUS_PASSWORD";
/// Environment variable naming the CA certificate (PEM file) a node verifies a TLS router
/// with ([`BusConfig::client`]).
pub const ENV_TLS_ROOT_CA: &str = "ASCENT_BUS_TLS_ROOT_CA";
/// Environment variable with a loopback endpoint (e.g. `tcp/127.0.0.1:0`) on which a node
/// listens as a Zenoh *peer* ([`BusConfig::client`]): the nodes of one host then exchange
/// samples over direct links, learnt from the router by gossip, instead of through the
/// router. The launcher sets it for the nodes it spawns on its embedded router when the
/// session has neither access control nor TLS (both are enforced by the router, so those
/// sessions keep every sample going through it). Measured on the nominal lockstep session:
/// the plant's Sensors → Command round trip (three hops) fell from a median 616 µs to
/// 382 µs.
pub const ENV_PEER_LISTEN: &str = "ASCENT_BUS_PEER_LISTEN";
/// With [`ENV_PEER_LISTEN`]: how many other peers the launcher started. A node waits until
/// it has a direct link to each before it declares anything: Zenoh learns the links by
/// gossip, and a sample published while a link is being set up can be lost (the router
/// no longer brokers between the two peers, the new link does not yet carry the
/// subscription) — lockstep allows no loss.
pub const ENV_PEERS: &str = "ASCENT_BUS_PEERS";
/// Lockstep retransmission: a node that has waited this long for the next message of the
/// step sends its own last message again, byte for byte ([`TypedPublisher::put_again`]),
/// and a node that receives again a message it has already answered sends its answer
/// again. So a sample lost on the bus (seen with Zenoh 1.10.2 when a TLS router refused a
/// client: the tracker's token vanished and came back, and one sample of the loop was
/// gone) costs the loop this much wall time instead of stopping it; the record keeps one
/// copy of each message (same key, same sequence number).
pub const RESEND_AFTER: Duration = Duration::from_millis(50);
/// How long [`Bus::connect`] waits for the peer links of [`ENV_PEERS`].
pub const PEER_MESH_TIMEOUT: Duration = Duration::from_secs(10);

/// User name and password for Zenoh's `usrpwd` authentication.
#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    pub user: String,
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("user", &self.user)
            .field("password", &"***")
            .finish()
    }
}

/// How to join the Zenoh network: a flat struct with defaults
/// ([`BusConfig::new`]) and builder methods, checked by [`BusConfig::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct BusConfig {
    /// The ascent session (the `<session>` key chunk).
    pub session: SessionName,
    /// Default [`Mode::Peer`].
    pub mode: Mode,
    /// Endpoints to connect to, e.g. `tcp/127.0.0.1:7447`. Default none.
    pub connect: Vec<String>,
    /// Endpoints to listen on. Always written to the Zenoh configuration, so
    /// the default (none) listens nowhere instead of on every interface.
    pub listen: Vec<String>,
    /// Multicast scouting (UDP discovery). Default off.
    pub multicast_scouting: bool,
    /// Credentials this process presents (`transport/auth/usrpwd/user`,
    /// `password`). Default none.
    pub credentials: Option<Credentials>,
    /// File of `user:password` lines this process accepts from others
    /// (`transport/auth/usrpwd/dictionary_file`; a router with auth). Default none.
    pub accept_credentials_file: Option<PathBuf>,
    /// CA certificate (PEM file) that TLS routers this process connects to must be signed by
    /// (`transport/link/tls/root_ca_certificate`). Default none.
    pub tls_root_ca: Option<PathBuf>,
    /// Certificate and private key (PEM files) of this process's TLS listeners
    /// (`transport/link/tls/listen_certificate`, `listen_private_key`). Default none.
    pub tls_listen: Option<(PathBuf, PathBuf)>,
    /// Further Zenoh settings as `(key, json5 value)`, e.g.
    /// `("transport/link/tx/lease", "2000")`, applied last. Default none.
    pub zenoh_overrides: Vec<(String, String)>,
    /// A peer's expected number of other peers: [`Bus::connect`] waits (bounded) until it
    /// has a direct link to that many before it returns ([`ENV_PEERS`]). Default none.
    pub expect_peers: Option<usize>,
}

impl BusConfig {
    /// A node's configuration: client of the router(s) at `endpoints`, in `session`.
    ///
    /// Credentials come from the environment when both `ASCENT_BUS_USER` and
    /// `ASCENT_BUS_PASSWORD` are set (the launcher sets them for the nodes it spawns when the
    /// session has access control; the environment keeps them off the command line). The
    /// CA of a TLS router comes from `ASCENT_BUS_TLS_ROOT_CA` when set (the launcher sets it
    /// in sessions with `[bus] tls`; the endpoints are then `tls/HOST:PORT`). With
    /// `ASCENT_BUS_PEER_LISTEN` set (and no credentials or CA), the node is a peer listening
    /// there, still connected to the router(s) at `endpoints` ([`ENV_PEER_LISTEN`]).
    pub fn client(session: &str, endpoints: &[String]) -> Result<Self, BusError> {
        Self::client_with_env(session, endpoints, |k| std::env::var(k).ok())
    }

    /// [`BusConfig::client`] with the environment given as a lookup (for tests).
    pub fn client_with_env(
        session: &str,
        endpoints: &[String],
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, BusError> {
        let mut cfg = Self::new(SessionName::new(session)?).mode(Mode::Client);
        for e in endpoints {
            cfg = cfg.connect(e.clone());
        }
        if let (Some(user), Some(password)) = (env(ENV_USER), env(ENV_PASSWORD)) {
            cfg = cfg.credentials(user, password);
        }
        if let Some(ca) = env(ENV_TLS_ROOT_CA) {
            cfg = cfg.tls_root_ca(ca);
        }
        match env(ENV_PEER_LISTEN) {
            Some(listen) if !listen.is_empty() => {
                if cfg.credentials.is_some() || cfg.tls_root_ca.is_some() {
                    return Err(BusError::Config {
                        field: "ASCENT_BUS_PEER_LISTEN",
                        reason: "peer links would bypass the router's access control and TLS; unset it for such a session".into(),
                    });
                }
                cfg = cfg.mode(Mode::Peer).listen(listen);
                if let Some(n) = env(ENV_PEERS) {
                    cfg.expect_peers = Some(n.parse().map_err(|e| BusError::Config {
                        field: "ASCENT_BUS_PEERS",
                        reason: format!("`{n}` is not a count of peers: {e}"),
                    })?);
                }
            }
            _ => {}
        }
        Ok(cfg)
    }

    /// Defaults: peer, no endpoints, multicast scouting off, no credentials:
    /// a session that only talks to itself until endpoints are added.
    pub fn new(session: SessionName) -> Self {
        Self {
            session,
            mode: Mode::default(),
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            credentials: None,
            accept_credentials_file: None,
            tls_root_ca: None,
            tls_listen: None,
            zenoh_overrides: Vec::new(),
            expect_peers: None,
        }
    }

    pub fn tls_root_ca(mut self, path: impl Into<PathBuf>) -> Self {
        self.tls_root_ca = Some(path.into());
        self
    }

    /// The certificate and key of this process's `tls/...` listeners.
    pub fn tls_listen(mut self, certificate: impl Into<PathBuf>, key: impl Into<PathBuf>) -> Self {
        self.tls_listen = Some((certificate.into(), key.into()));
        self
    }

    pub fn mode(mut self, mode: Mode) -> Self {
        self.mode = mode;
        self
    }

    /// Adds a connect endpoint.
    pub fn connect(mut self, endpoint: impl Into<String>) -> Self {
        self.connect.push(endpoint.into());
        self
    }

    /// Adds a listen endpoint.
    pub fn listen(mut self, endpoint: impl Into<String>) -> Self {
        self.listen.push(endpoint.into());
        self
    }

    pub fn multicast_scouting(mut self, enabled: bool) -> Self {
        self.multicast_scouting = enabled;
        self
    }

    pub fn credentials(mut self, user: impl Into<String>, password: impl Into<String>) -> Self {
        self.credentials = Some(Credentials {
            user: user.into(),
            password: password.into(),
        });
        self
    }

    pub fn accept_credentials_file(mut self, path: impl Into<PathBuf>) -> Self {
        self.accept_credentials_file = Some(path.into());
        self
    }

    pub fn zenoh_override(
        mut self,
        key: impl Into<String>,
        json5_value: impl Into<String>,
    ) -> Self {
        self.zenoh_overrides.push((key.into(), json5_value.into()));
        self
    }

    /// Checks the endpoints parse, a client has somewhere to connect, and
    /// credentials are not empty.
    pub fn validate(&self) -> Result<(), BusError> {
        for (field, endpoints) in [("connect", &self.connect), ("listen", &self.listen)] {
            for e in endpoints {
                zenoh::config::EndPoint::from_str(e).map_err(|err| BusError::Config {
                    field,
                    reason: format!("endpoint {e:?}: {err}"),
                })?;
            }
        }
        if self.mode == Mode::Client && self.connect.is_empty() && !self.multicast_scouting {
            return Err(BusError::Config {
                field: "connect",
                reason: "a client needs a router endpoint (or multicast scouting)".into(),
            });
        }
        if let Some(c) = &self.credentials {
            if c.user.is_empty() || c.password.is_empty() {
                return Err(BusError::Config {
                    field: "credentials",
                    reason: "user and password must both be non-empty".into(),
                });
            }
        }
        Ok(())
    }

    /// The Zenoh configuration this describes (after [`validate`](Self::validate)).
    pub fn to_zenoh_config(&self) -> Result<zenoh::Config, BusError> {
        self.validate()?;
        let mut config = zenoh::Config::default();
        let mut set = |key: &str, value: String, field: &'static str| {
            config
                .insert_json5(key, &value)
                .map_err(|e| BusError::Config {
                    field,
                    reason: format!("{key} = {value}: {e}"),
                })
        };
        let json = |items: &[String]| {
            let quoted: Vec<String> = items.iter().map(|s| json_string(s)).collect();
            format!("[{}]", quoted.join(","))
        };
        set("mode", json_string(self.mode.as_str()), "mode")?;
        set("connect/endpoints", json(&self.connect), "connect")?;
        set("listen/endpoints", json(&self.listen), "listen")?;
        set(
            "scouting/multicast/enabled",
            self.multicast_scouting.to_string(),
            "multicast_scouting",
        )?;
        if let Some(c) = &self.credentials {
            set(
                "transport/auth/usrpwd/user",
                json_string(&c.user),
                "credentials",
            )?;
            set(
                "transport/auth/usrpwd/password",
                json_string(&c.password),
                "credentials",
            )?;
        }
        if let Some(path) = &self.accept_credentials_file {
            set(
                "transport/auth/usrpwd/dictionary_file",
                json_string(&path.to_string_lossy()),
                "accept_credentials_file",
            )?;
        }
        if let Some(path) = &self.tls_root_ca {
            set(
                "transport/link/tls/root_ca_certificate",
                json_string(&path.to_string_lossy()),
                "tls_root_ca",
            )?;
        }
        if let Some((cert, key)) = &self.tls_listen {
            set(
                "transport/link/tls/listen_certificate",
                json_string(&cert.to_string_lossy()),
                "tls_listen",
            )?;
            set(
                "transport/link/tls/listen_private_key",
                json_string(&key.to_string_lossy()),
                "tls_listen",
            )?;
        }
        for (key, value) in &self.zenoh_overrides {
            set(key, value.clone(), "zenoh_overrides")?;
        }
        Ok(config)
    }
}

/// `s` as a JSON string literal.
fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// One ascent session on a Zenoh session.
#[derive(Debug, Clone)]
pub struct Bus {
    zenoh: Session,
    session: SessionName,
}

impl Bus {
    /// Opens a Zenoh session as `config` says.
    pub fn connect(config: BusConfig) -> Result<Bus, BusError> {
        let zenoh_config = config.to_zenoh_config()?;
        let zenoh = zenoh::open(zenoh_config).wait().map_err(zenoh_err(format!(
            "opening a {} session",
            config.mode.as_str()
        )))?;
        if let Some(n) = config.expect_peers {
            let deadline = Instant::now() + PEER_MESH_TIMEOUT;
            loop {
                let linked = zenoh.info().peers_zid().wait().count();
                if linked >= n {
                    break;
                }
                if Instant::now() >= deadline {
                    return Err(BusError::Config {
                        field: "ASCENT_BUS_PEERS",
                        reason: format!(
                            "linked to {linked} of {n} peers after {PEER_MESH_TIMEOUT:?}"
                        ),
                    });
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        Ok(Bus {
            zenoh,
            session: config.session,
        })
    }

    /// Uses an open Zenoh session (one Zenoh session may carry many ascent
    /// sessions).
    pub fn from_zenoh(zenoh: Session, session: SessionName) -> Bus {
        Bus { zenoh, session }
    }

    pub fn session_name(&self) -> &SessionName {
        &self.session
    }

    /// The underlying Zenoh session.
    pub fn zenoh(&self) -> &Session {
        &self.zenoh
    }

    fn check_topic<M: Message>(&self, topic: &Topic) -> Result<String, BusError> {
        topic_key_expr::<M>(&self.session, topic)
    }

    /// A publisher of `M` on `topic` (congestion control `Block`: samples are
    /// never dropped under load).
    pub fn publisher<M: Message>(&self, topic: Topic) -> Result<TypedPublisher<M>, BusError> {
        let key_expr = self.check_topic::<M>(&topic)?;
        self.publisher_on(key_expr)
    }

    /// A subscriber of `M` on `topic`.
    ///
    /// Only messages whose header names the topic's one publisher ([`Topic::publisher`]) as
    /// sender are delivered: a well-formed message from anyone else (a mis-wired node, an
    /// intruder on a session without access control) is counted and dropped like bad bytes.
    pub fn subscriber<M: Message>(&self, topic: Topic) -> Result<TypedSubscriber<M>, BusError> {
        let key_expr = self.check_topic::<M>(&topic)?;
        self.subscribe(key_expr, ExpectedSender::Named(topic.publisher()))
    }

    /// A publisher of `M` on any key expression (the campaign keys of [`keys`]), with
    /// congestion control `Block` like [`Bus::publisher`].
    pub fn publisher_on<M: Message>(
        &self,
        key_expr: String,
    ) -> Result<TypedPublisher<M>, BusError> {
        let encoding =
            Encoding::APPLICATION_OCTET_STREAM.with_schema(codec::encoding_schema::<M>());
        let publisher = self
            .zenoh
            .declare_publisher(key_expr.clone())
            .congestion_control(CongestionControl::Block)
            .encoding(encoding)
            .wait()
            .map_err(zenoh_err(format!("declaring a publisher on {key_expr}")))?;
        Ok(TypedPublisher {
            publisher,
            key_expr,
            next_sequence: 1,
            last: None,
            _message: PhantomData,
        })
    }

    /// A subscriber of `M` on any key expression whose messages must all come from `sender`.
    pub fn subscriber_from<M: Message>(
        &self,
        key_expr: String,
        sender: &str,
    ) -> Result<TypedSubscriber<M>, BusError> {
        self.subscribe(key_expr, ExpectedSender::Named(sender.to_string()))
    }

    /// A subscriber of `M` on a key expression ending in `/*` (or a name), each message of
    /// which must come from the sender its key's last chunk names (`.../result/<worker>`).
    pub fn subscriber_per_sender<M: Message>(
        &self,
        key_expr: String,
    ) -> Result<TypedSubscriber<M>, BusError> {
        self.subscribe(key_expr, ExpectedSender::LastKeySegment)
    }

    /// A subscriber of every node's [`NodeStatus`] (`ascent/<session>/status/*`); each
    /// status must come from the node its key names.
    pub fn node_status_subscriber(&self) -> Result<TypedSubscriber<NodeStatus>, BusError> {
        self.subscribe(
            keys::node_status_wildcard(&self.session),
            ExpectedSender::LastKeySegment,
        )
    }

    fn subscribe<M: Message>(
        &self,
        key_expr: String,
        expected_sender: ExpectedSender,
    ) -> Result<TypedSubscriber<M>, BusError> {
        let (tx, rx) = std::sync::mpsc::channel();
        let filter = Arc::new(SampleFilter::new::<M>(expected_sender));
        let f = filter.clone();
        let subscriber = self
            .zenoh
            .declare_subscriber(key_expr.clone())
            .callback(move |sample: Sample| {
                // Checked here, on Zenoh's receiving thread: only valid messages are queued,
                // so a flood of bad samples can neither fill the queue nor hold up the
                // session (and with it every other subscriber of the node).
                if let Some(m) = f.accept::<M>(&sample) {
                    let _ = tx.send(m);
                }
            })
            .wait()
            .map_err(zenoh_err(format!("declaring a subscriber on {key_expr}")))?;
        Ok(TypedSubscriber {
            _subscriber: subscriber,
            rx,
            key_expr,
            filter,
        })
    }

    /// Declares `ascent/<session>/alive/<node>`; alive until the token is
    /// dropped or the process dies.
    pub fn declare_alive(&self, node: &NodeName) -> Result<LivelinessToken, BusError> {
        let key = keys::alive_key(&self.session, node);
        self.zenoh
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(zenoh_err(format!("declaring liveliness token {key}")))
    }

    /// Watches the session's liveliness tokens, starting with those alive now.
    pub fn watch_alive(&self) -> Result<AliveWatch, BusError> {
        let key_expr = keys::alive_wildcard(&self.session);
        let subscriber = self
            .zenoh
            .liveliness()
            .declare_subscriber(key_expr.clone())
            .history(true)
            .wait()
            .map_err(zenoh_err(format!("subscribing to liveliness {key_expr}")))?;
        Ok(AliveWatch {
            subscriber,
            key_expr,
            session: self.session.clone(),
        })
    }

    /// Waits until every node of `nodes` has a liveliness token; the error
    /// names the nodes still missing at `timeout`.
    pub fn wait_for_alive(&self, nodes: &[NodeName], timeout: Duration) -> Result<(), BusError> {
        let deadline = Instant::now() + timeout;
        let watch = self.watch_alive()?;
        let mut missing: BTreeSet<&NodeName> = nodes.iter().collect();
        while !missing.is_empty() {
            match watch.recv_deadline(deadline)? {
                Some(AliveEvent::Alive(node)) => {
                    missing.remove(&node);
                }
                Some(AliveEvent::Gone(_)) => {}
                None => {
                    return Err(BusError::NodesMissing {
                        session: self.session.to_string(),
                        missing: missing.iter().map(|n| n.to_string()).collect(),
                        waited: timeout,
                    })
                }
            }
        }
        Ok(())
    }

    /// Closes the Zenoh session (for every clone of this `Bus`).
    pub fn close(&self) -> Result<(), BusError> {
        self.zenoh
            .close()
            .wait()
            .map_err(zenoh_err("closing the session"))
    }
}

/// The key expression of `topic` in `session`, if the topic carries `M` (the check of
/// [`Bus::publisher`] and [`Bus::subscriber`]).
pub fn topic_key_expr<M: Message>(
    session: &SessionName,
    topic: &Topic,
) -> Result<String, BusError> {
    let key_expr = topic.key_expr(session);
    if topic.message_type() != M::TYPE_NAME {
        return Err(BusError::TopicMismatch {
            key_expr,
            expected: topic.message_type(),
            requested: M::TYPE_NAME,
        });
    }
    Ok(key_expr)
}

/// Publishes messages of type `M` on one key expression.
#[derive(Debug)]
pub struct TypedPublisher<M: Message> {
    publisher: Publisher<'static>,
    key_expr: String,
    next_sequence: u64,
    /// The bytes of the last message sent, for [`TypedPublisher::put_again`] (shared with
    /// the sample sent, not copied).
    last: Option<ZBytes>,
    _message: PhantomData<fn(M)>,
}

impl<M: Message> TypedPublisher<M> {
    /// Sets `header.sequence` to the next number (1, 2, 3, ...), validates,
    /// encodes and sends; returns the sequence number. Accepts the message by
    /// value or as `&mut M` (then the caller's copy shows the sequence sent).
    /// An invalid message is not sent and uses no sequence number.
    pub fn put<B: BorrowMut<M>>(&mut self, mut msg: B) -> Result<u64, BusError> {
        let msg = msg.borrow_mut();
        let sequence = self.next_sequence;
        msg.header_mut().sequence = sequence;
        msg.validate().map_err(|source| BusError::Invalid {
            key_expr: self.key_expr.clone(),
            source,
        })?;
        let bytes = ZBytes::from(codec::encode(msg));
        self.publisher
            .put(bytes.clone())
            .wait()
            .map_err(zenoh_err(format!("publishing on {}", self.key_expr)))?;
        self.last = Some(bytes);
        self.next_sequence += 1;
        Ok(sequence)
    }

    /// Sends the last message again, byte for byte (the same sequence number): the lockstep
    /// retransmission, which receivers and the record can tell from a new message. Returns
    /// whether there was one to send.
    pub fn put_again(&mut self) -> Result<bool, BusError> {
        let Some(bytes) = &self.last else {
            return Ok(false);
        };
        self.publisher
            .put(bytes.clone())
            .wait()
            .map_err(zenoh_err(format!("publishing again on {}", self.key_expr)))?;
        Ok(true)
    }

    /// The sequence number the next [`put`](Self::put) will assign.
    pub fn next_sequence(&self) -> u64 {
        self.next_sequence
    }

    pub fn key_expr(&self) -> &str {
        &self.key_expr
    }
}

/// Receives messages of type `M`; drops (and counts, and logs) every sample
/// that is not a valid `M`.
///
/// Samples are checked as they arrive (wrong encoding, undecodable, wrong version, invalid
/// content), on Zenoh's receiving thread; only valid messages are queued, in an unbounded
/// FIFO. A node that does not read a subscriber for a while (waiting for `Start`, solving)
/// therefore never holds up its Zenoh session, whatever arrives on that key.
#[derive(Debug)]
pub struct TypedSubscriber<M: Message> {
    _subscriber: Subscriber<()>,
    rx: std::sync::mpsc::Receiver<M>,
    key_expr: String,
    filter: Arc<SampleFilter>,
}

/// The check every sample of a subscriber passes, with its counters: shared by
/// [`TypedSubscriber`] and the async node runtime (`ascent-runtime`), so that both drop,
/// count and log the same samples.
#[derive(Debug)]
pub struct SampleFilter {
    expected_encoding: Encoding,
    expected_sender: ExpectedSender,
    dropped: AtomicU64,
    last_error: Mutex<Option<MsgError>>,
}

impl SampleFilter {
    fn new<M: Message>(expected_sender: ExpectedSender) -> Self {
        SampleFilter {
            expected_encoding: Encoding::APPLICATION_OCTET_STREAM
                .with_schema(codec::encoding_schema::<M>()),
            expected_sender,
            dropped: AtomicU64::new(0),
            last_error: Mutex::new(None),
        }
    }

    /// The check of a subscriber of `M` on `topic`: only messages of its one publisher
    /// ([`Topic::publisher`]) pass, as with [`Bus::subscriber`].
    pub fn for_topic<M: Message>(topic: &Topic) -> Self {
        Self::new::<M>(ExpectedSender::Named(topic.publisher()))
    }

    /// Samples dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The message `sample` carries, if it passes; otherwise `None`, and the sample is
    /// counted and logged (the first ten, then every 1000th) with its key and reason.
    pub fn accept<M: Message>(&self, sample: &Sample) -> Option<M> {
        match self.check::<M>(sample) {
            Ok(m) => Some(m),
            Err(error) => {
                let dropped = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
                // The first few, then every 1000th: a flood must not flood the log too.
                if dropped <= 10 || dropped.is_multiple_of(1000) {
                    tracing::warn!(
                        key_expr = %sample.key_expr(),
                        type_name = M::TYPE_NAME,
                        reason = %error,
                        dropped,
                        "dropped a bad sample"
                    );
                }
                if let Ok(mut last) = self.last_error.lock() {
                    *last = Some(error);
                }
                None
            }
        }
    }

    fn check<M: Message>(&self, sample: &Sample) -> Result<M, MsgError> {
        if sample.kind() == SampleKind::Delete {
            return Err(MsgError::Undecodable {
                type_name: M::TYPE_NAME,
                reason: "a delete sample carries no message".into(),
            });
        }
        if sample.encoding() != &self.expected_encoding {
            return Err(MsgError::WrongEncoding {
                type_name: M::TYPE_NAME,
                found: sample.encoding().to_string(),
                expected: self.expected_encoding.to_string(),
            });
        }
        let m = codec::decode::<M>(&sample.payload().to_bytes())?;
        let expected = match &self.expected_sender {
            ExpectedSender::Named(name) => name.as_str(),
            ExpectedSender::LastKeySegment => {
                sample.key_expr().as_str().rsplit('/').next().unwrap_or("")
            }
        };
        if m.header().sender != expected {
            return Err(MsgError::WrongSender {
                type_name: M::TYPE_NAME,
                found: m.header().sender.clone(),
                expected: expected.to_string(),
            });
        }
        Ok(m)
    }
}

/// Whose messages a subscriber delivers.
#[derive(Debug)]
enum ExpectedSender {
    /// The topic's one publisher.
    Named(String),
    /// The node named by the key's last segment (`status/<node>`).
    LastKeySegment,
}

impl<M: Message> TypedSubscriber<M> {
    /// The next valid message, waiting up to `timeout`; `Ok(None)` on timeout.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<M>, BusError> {
        self.recv_deadline(Instant::now() + timeout)
    }

    /// The next valid message, waiting until `deadline`; `Ok(None)` then.
    pub fn recv_deadline(&self, deadline: Instant) -> Result<Option<M>, BusError> {
        let wait = deadline.saturating_duration_since(Instant::now());
        match self.rx.recv_timeout(wait) {
            Ok(m) => Ok(Some(m)),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Ok(None),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => Err(self.disconnected()),
        }
    }

    /// The next valid message already received, without waiting.
    pub fn try_recv(&self) -> Result<Option<M>, BusError> {
        match self.rx.try_recv() {
            Ok(m) => Ok(Some(m)),
            Err(std::sync::mpsc::TryRecvError::Empty) => Ok(None),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => Err(self.disconnected()),
        }
    }

    /// Samples dropped so far (wrong encoding, undecodable, wrong version,
    /// invalid content, delete samples).
    pub fn dropped(&self) -> u64 {
        self.filter.dropped()
    }

    /// Why the most recent sample was dropped.
    pub fn last_error(&self) -> Option<MsgError> {
        self.filter
            .last_error
            .lock()
            .map(|e| e.clone())
            .unwrap_or(None)
    }

    pub fn key_expr(&self) -> &str {
        &self.key_expr
    }

    fn disconnected(&self) -> BusError {
        BusError::Disconnected {
            key_expr: self.key_expr.clone(),
        }
    }
}

/// A liveliness change of a node of the session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AliveEvent {
    /// The node's token appeared (or was already there when watching began).
    Alive(NodeName),
    /// The node's token vanished (undeclared, or the process died).
    Gone(NodeName),
}

/// Liveliness tokens of one session, as events.
#[derive(Debug)]
pub struct AliveWatch {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    key_expr: String,
    session: SessionName,
}

impl AliveWatch {
    /// The next event, waiting up to `timeout`; `Ok(None)` on timeout.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<AliveEvent>, BusError> {
        self.recv_deadline(Instant::now() + timeout)
    }

    /// The next event, waiting until `deadline`; `Ok(None)` then.
    pub fn recv_deadline(&self, deadline: Instant) -> Result<Option<AliveEvent>, BusError> {
        loop {
            let sample =
                self.subscriber
                    .recv_deadline(deadline)
                    .map_err(|_| BusError::Disconnected {
                        key_expr: self.key_expr.clone(),
                    })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            // Keys that are not `alive/<valid node name>` are not ours: skip.
            if let Some(node) = keys::parse_alive_key(&self.session, sample.key_expr().as_str()) {
                return Ok(Some(match sample.kind() {
                    SampleKind::Put => AliveEvent::Alive(node),
                    SampleKind::Delete => AliveEvent::Gone(node),
                }));
            }
        }
    }
}

/// What a node learns while waiting for the session to begin.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StartOutcome {
    Start,
    /// The launcher stopped the session before it began.
    Stopped(String),
}

/// Wait on `session/control` for `Start` (or an early `Stop`); the error names the node
/// and what it waited for.
pub fn wait_for_start(
    control: &TypedSubscriber<crate::SessionControl>,
    node: &str,
    timeout: Duration,
) -> Result<StartOutcome, BusError> {
    let deadline = Instant::now() + timeout;
    match control.recv_deadline(deadline)? {
        Some(crate::SessionControl {
            action: crate::SessionAction::Start,
            ..
        }) => Ok(StartOutcome::Start),
        Some(crate::SessionControl {
            action: crate::SessionAction::Stop { reason },
            ..
        }) => Ok(StartOutcome::Stopped(reason)),
        None => Err(BusError::Timeout {
            what: format!("Start for {node} on {}", control.key_expr()),
            waited: timeout,
        }),
    }
}
