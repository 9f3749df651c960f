//! The node's side of the bus, async: the client session, its declared subscribers and
//! publishers, the liveliness token.

use std::sync::Arc;
use std::time::Duration;

use ascent_msgs::bus::{AliveEvent, BusConfig, BusError, SampleFilter, PEER_MESH_TIMEOUT};
use ascent_msgs::keys::{self, NodeName, SessionName, Topic};
use ascent_msgs::{NodeStatus, SessionAction, SessionControl};
use tokio::sync::mpsc::{self, UnboundedReceiver, UnboundedSender};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use crate::args::NodeArgs;
use crate::error::{zenoh_err, RuntimeError};
use crate::wiring::{AliveWrap, Outbox, Resend, Wiring};

/// Start, step 1: a client of the router(s) of `--connect` ([`BusConfig::client`]:
/// credentials, TLS and peer links from the environment, as every node).
pub(crate) async fn connect(args: &NodeArgs) -> Result<Session, RuntimeError> {
    let config = BusConfig::client(&args.session, &args.connect)?;
    let mode = format!("{:?}", config.mode).to_lowercase();
    let zenoh = zenoh::open(config.to_zenoh_config()?)
        .await
        .map_err(zenoh_err(format!("opening a {mode} session")))?;
    if let Some(n) = config.expect_peers {
        wait_for_peer_links(&zenoh, n).await?;
    }
    Ok(zenoh)
}

/// A peer waits for its direct links to the node's `n` other peers before it declares
/// anything (a sample published while a link is set up can be lost; see `ENV_PEERS`).
async fn wait_for_peer_links(zenoh: &Session, n: usize) -> Result<(), RuntimeError> {
    let deadline = tokio::time::Instant::now() + PEER_MESH_TIMEOUT;
    loop {
        let linked = zenoh.info().peers_zid().await.count();
        if linked >= n {
            return Ok(());
        }
        if tokio::time::Instant::now() >= deadline {
            return Err(BusError::Config {
                field: "ASCENT_BUS_PEERS",
                reason: format!("linked to {linked} of {n} peers after {PEER_MESH_TIMEOUT:?}"),
            }
            .into());
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
}

/// A node's publishers and its outbox: what a step publishes, sent from the thread that
/// stepped (a Zenoh put does not wait on the bus).
pub(crate) struct Publishers {
    pub node: String,
    pub outbox: Outbox,
    /// Answers sent again by the retransmission.
    pub resent: u64,
    publishers: Vec<Publisher<'static>>,
}

/// A node's subscribers: each valid sample is handed to `deliver` on Zenoh's receiving
/// thread (corrupt ones are counted and dropped there), `session/control` to the node's task
/// (and a `Stop` to `on_stop` as well, where it arrives).
pub(crate) struct Subscriptions {
    pub node: String,
    pub control: UnboundedReceiver<SessionControl>,
    pub control_key: String,
    alive_key: String,
    filters: Vec<Arc<SampleFilter>>,
    _subscribers: Vec<Subscriber<()>>,
    _liveliness: Option<Subscriber<()>>,
}

/// What the wiring declared, split for the runtime: the publishers go to the flight, the
/// inputs are subscribed once the flight exists to deliver to.
pub(crate) struct Declared<I> {
    pub publishers: Publishers,
    pub inputs: Inputs<I>,
    /// The node's own inputs (a solve's result), with a sender kept so the stream stays open.
    pub own: (UnboundedSender<I>, UnboundedReceiver<I>),
}

pub(crate) struct Inputs<I> {
    session: SessionName,
    node: NodeName,
    decls: Vec<crate::wiring::InputDecl<I>>,
    alive: Option<AliveWrap<I>>,
}

/// Start, step 1 (first half): the node's publishers and its status publisher.
pub(crate) async fn declare<I: Send + 'static>(
    zenoh: &Session,
    mut wiring: Wiring<I>,
) -> Result<Declared<I>, RuntimeError> {
    let status_topic = Topic::NodeStatus(wiring.node.clone());
    let status = wiring.output::<NodeStatus>(status_topic, Resend::Never)?;
    wiring.outbox.set_status(status);
    let Wiring {
        session,
        node,
        inputs,
        alive,
        outputs,
        outbox,
        stream,
    } = wiring;
    let name = node.to_string();
    let mut publishers = Vec::with_capacity(outputs.len());
    for o in outputs {
        publishers.push(
            zenoh
                .declare_publisher(o.key_expr.clone())
                .congestion_control(CongestionControl::Block)
                .encoding(o.encoding)
                .await
                .map_err(zenoh_err(format!(
                    "declaring a publisher on {}",
                    o.key_expr
                )))?,
        );
    }
    Ok(Declared {
        publishers: Publishers {
            node: name,
            outbox,
            resent: 0,
            publishers,
        },
        inputs: Inputs {
            session,
            node,
            decls: inputs,
            alive,
        },
        own: stream,
    })
}

impl Publishers {
    /// Sends what the step queued, in order.
    pub fn publish_queued(&mut self) -> Result<(), RuntimeError> {
        for (index, bytes) in self.outbox.take_queued() {
            self.send(index, bytes, "publishing on")?;
        }
        Ok(())
    }

    /// The retransmission: the last answers again, byte for byte.
    pub fn resend(&mut self) -> Result<(), RuntimeError> {
        let again = self.outbox.to_resend();
        if !again.is_empty() {
            self.resent += 1;
        }
        for (index, bytes) in again {
            self.send(index, bytes, "publishing again on")?;
        }
        Ok(())
    }

    fn send(
        &self,
        index: usize,
        bytes: zenoh::bytes::ZBytes,
        action: &str,
    ) -> Result<(), RuntimeError> {
        self.publishers[index]
            .put(bytes)
            .wait()
            .map_err(zenoh_err(format!(
                "{action} {}",
                self.outbox.key_expr(index)
            )))
    }

    pub fn step_error(&self, e: impl std::error::Error + Send + Sync + 'static) -> RuntimeError {
        RuntimeError::Step {
            node: self.node.clone(),
            source: Box::new(e),
        }
    }
}

impl<I: Send + 'static> Inputs<I> {
    /// Start, step 1 (second half): the node's subscribers, each valid sample to `deliver`,
    /// and the subscriber of `session/control`.
    pub async fn subscribe(
        self,
        zenoh: &Session,
        deliver: Arc<dyn Fn(I) + Send + Sync>,
        on_stop: impl Fn(String) + Send + Sync + 'static,
    ) -> Result<Subscriptions, RuntimeError> {
        let mut subscribers = Vec::new();
        let mut filters = Vec::new();
        for input in self.decls {
            let accept = input.accept;
            let deliver = deliver.clone();
            subscribers.push(
                subscribe(zenoh, &input.key_expr, move |s| {
                    if let Some(i) = accept(&s) {
                        deliver(i);
                    }
                })
                .await?,
            );
            filters.push(input.filter);
        }
        let mut liveliness = None;
        if let Some(wrap) = self.alive {
            liveliness = Some(watch_alive(zenoh, &self.session, wrap, deliver).await?);
        }
        let control_key = Topic::SessionControl.key_expr(&self.session);
        let control_filter = Arc::new(SampleFilter::for_topic::<SessionControl>(
            &Topic::SessionControl,
        ));
        let (control_tx, control) = mpsc::unbounded_channel();
        let check = control_filter.clone();
        subscribers.push(
            subscribe(zenoh, &control_key, move |s| {
                if let Some(c) = check.accept::<SessionControl>(&s) {
                    if let SessionAction::Stop { reason } = &c.action {
                        on_stop(reason.clone());
                    }
                    let _ = control_tx.send(c);
                }
            })
            .await?,
        );
        filters.push(control_filter);
        Ok(Subscriptions {
            node: self.node.to_string(),
            alive_key: keys::alive_key(&self.session, &self.node),
            control,
            control_key,
            filters,
            _subscribers: subscribers,
            _liveliness: liveliness,
        })
    }
}

impl Subscriptions {
    /// Start, step 2: `ascent/<session>/alive/<node>`, declared after the subscribers.
    pub async fn declare_alive(&self, zenoh: &Session) -> Result<LivelinessToken, RuntimeError> {
        zenoh
            .liveliness()
            .declare_token(self.alive_key.clone())
            .await
            .map_err(zenoh_err(format!(
                "declaring liveliness token {}",
                self.alive_key
            )))
    }

    /// Samples dropped by every subscriber (the final status's `dropped_messages`).
    pub fn dropped(&self) -> u64 {
        self.filters.iter().map(|f| f.dropped()).sum()
    }

    pub fn control_closed(&self) -> RuntimeError {
        RuntimeError::Disconnected {
            key_expr: self.control_key.clone(),
        }
    }
}

async fn subscribe(
    zenoh: &Session,
    key_expr: &str,
    deliver: impl Fn(Sample) + Send + Sync + 'static,
) -> Result<Subscriber<()>, RuntimeError> {
    zenoh
        .declare_subscriber(key_expr.to_string())
        .callback(deliver)
        .await
        .map_err(zenoh_err(format!("declaring a subscriber on {key_expr}")))
}

/// The session's liveliness tokens as inputs, those alive now first (history); keys that are
/// not `alive/<valid node name>` are not ours.
async fn watch_alive<I: Send + 'static>(
    zenoh: &Session,
    session: &SessionName,
    wrap: AliveWrap<I>,
    deliver: Arc<dyn Fn(I) + Send + Sync>,
) -> Result<Subscriber<()>, RuntimeError> {
    let key_expr = keys::alive_wildcard(session);
    let session = session.clone();
    zenoh
        .liveliness()
        .declare_subscriber(key_expr.clone())
        .history(true)
        .callback(move |s: Sample| {
            if let Some(node) = keys::parse_alive_key(&session, s.key_expr().as_str()) {
                deliver(wrap(match s.kind() {
                    SampleKind::Put => AliveEvent::Alive(node),
                    SampleKind::Delete => AliveEvent::Gone(node),
                }));
            }
        })
        .await
        .map_err(zenoh_err(format!("subscribing to liveliness {key_expr}")))
}
