//! The node's side of the bus, async: the client session, its declared subscribers and
//! publishers, the liveliness token.

use std::sync::Arc;
use std::time::Duration;

use ascent_msgs::bus::{AliveEvent, BusConfig, BusError, SampleFilter, PEER_MESH_TIMEOUT};
use ascent_msgs::keys::{self, SessionName, Topic};
use ascent_msgs::{NodeStatus, SessionControl};
use tokio::sync::mpsc::{self, UnboundedReceiver, UnboundedSender};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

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

/// A node's declared subscribers and publishers. Samples are checked on Zenoh's receiving
/// thread and only valid messages are queued (unbounded), as with the blocking
/// `TypedSubscriber`: a node busy with a step never holds up its session.
pub(crate) struct NodeIo<I> {
    pub node: String,
    pub inputs: UnboundedReceiver<I>,
    pub control: UnboundedReceiver<SessionControl>,
    pub control_key: String,
    pub outbox: Outbox,
    /// Answers sent again by the retransmission.
    pub resent: u64,
    alive_key: String,
    input_keys: Vec<String>,
    publishers: Vec<Publisher<'static>>,
    filters: Vec<Arc<SampleFilter>>,
    _subscribers: Vec<Subscriber<()>>,
    _liveliness: Option<Subscriber<()>>,
}

impl<I: Send + 'static> NodeIo<I> {
    /// Start, step 1: the node's publishers, its status publisher, its subscribers and the
    /// subscriber of `session/control`.
    pub async fn declare(zenoh: &Session, mut wiring: Wiring<I>) -> Result<Self, RuntimeError> {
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
            stream: (tx, inputs_rx),
        } = wiring;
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
        let mut subscribers = Vec::new();
        let mut filters = Vec::new();
        let mut input_keys = Vec::new();
        for input in inputs {
            let tx = tx.clone();
            let accept = input.accept;
            subscribers.push(
                subscribe(zenoh, &input.key_expr, move |s| {
                    if let Some(i) = accept(&s) {
                        let _ = tx.send(i);
                    }
                })
                .await?,
            );
            filters.push(input.filter);
            input_keys.push(input.key_expr);
        }
        let mut liveliness = None;
        if let Some(wrap) = alive {
            liveliness = Some(watch_alive(zenoh, &session, wrap, tx.clone()).await?);
            input_keys.push(keys::alive_wildcard(&session));
        }
        let control_key = Topic::SessionControl.key_expr(&session);
        let control_filter = Arc::new(SampleFilter::for_topic::<SessionControl>(
            &Topic::SessionControl,
        ));
        let (control_tx, control) = mpsc::unbounded_channel();
        let check = control_filter.clone();
        subscribers.push(
            subscribe(zenoh, &control_key, move |s| {
                if let Some(c) = check.accept::<SessionControl>(&s) {
                    let _ = control_tx.send(c);
                }
            })
            .await?,
        );
        filters.push(control_filter);
        Ok(NodeIo {
            alive_key: keys::alive_key(&session, &node),
            node: node.to_string(),
            inputs: inputs_rx,
            control,
            control_key,
            outbox,
            resent: 0,
            input_keys,
            publishers,
            filters,
            _subscribers: subscribers,
            _liveliness: liveliness,
        })
    }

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

    /// Rejoining: what the inputs received before the token is dropped.
    pub fn drop_queued_inputs(&mut self) {
        while self.inputs.try_recv().is_ok() {}
    }

    /// Sends what the step queued, in order.
    pub async fn publish_queued(&mut self) -> Result<(), RuntimeError> {
        for (index, bytes) in self.outbox.take_queued() {
            self.send(index, bytes, "publishing on").await?;
        }
        Ok(())
    }

    /// The retransmission: the last answers again, byte for byte.
    pub async fn resend(&mut self) -> Result<(), RuntimeError> {
        let again = self.outbox.to_resend();
        if !again.is_empty() {
            self.resent += 1;
        }
        for (index, bytes) in again {
            self.send(index, bytes, "publishing again on").await?;
        }
        Ok(())
    }

    async fn send(
        &self,
        index: usize,
        bytes: zenoh::bytes::ZBytes,
        action: &str,
    ) -> Result<(), RuntimeError> {
        self.publishers[index]
            .put(bytes)
            .await
            .map_err(zenoh_err(format!(
                "{action} {}",
                self.outbox.key_expr(index)
            )))
    }

    /// Samples dropped by every subscriber (the final status's `dropped_messages`).
    pub fn dropped(&self) -> u64 {
        self.filters.iter().map(|f| f.dropped()).sum()
    }

    pub fn inputs_closed(&self) -> RuntimeError {
        RuntimeError::Disconnected {
            key_expr: self.input_keys.join(", "),
        }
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
    tx: UnboundedSender<I>,
) -> Result<Subscriber<()>, RuntimeError> {
    let key_expr = keys::alive_wildcard(session);
    let session = session.clone();
    zenoh
        .liveliness()
        .declare_subscriber(key_expr.clone())
        .history(true)
        .callback(move |s: Sample| {
            if let Some(node) = keys::parse_alive_key(&session, s.key_expr().as_str()) {
                let _ = tx.send(wrap(match s.kind() {
                    SampleKind::Put => AliveEvent::Alive(node),
                    SampleKind::Delete => AliveEvent::Gone(node),
                }));
            }
        })
        .await
        .map_err(zenoh_err(format!("subscribing to liveliness {key_expr}")))
}
