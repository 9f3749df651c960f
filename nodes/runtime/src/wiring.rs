//! What a node declares before it joins: its typed inputs (merged into one stream of the
//! node's `Input` type) and its typed outputs, and the [`Outbox`] its step publishes into.

use std::marker::PhantomData;
use std::sync::Arc;

use ascent_msgs::bus::{topic_key_expr, AliveEvent, SampleFilter};
use ascent_msgs::keys::{NodeName, SessionName, Topic};
use ascent_msgs::{codec, Message, NodeStatus};
use tokio::sync::mpsc::{self, UnboundedReceiver, UnboundedSender};
use zenoh::bytes::{Encoding, ZBytes};
use zenoh::sample::Sample;

use crate::args::NodeArgs;
use crate::error::{InvalidOutput, RuntimeError};

/// Whether an output is sent again by the lockstep retransmission (`PROTOCOL.md`,
/// "Retransmission"): a node's answers are, its status and side records are not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resend {
    /// The last message is sent again, byte for byte, on [`Reaction::Repeat`] and (for a
    /// node that resends while waiting) every `RESEND_AFTER` without a step.
    ///
    /// [`Reaction::Repeat`]: crate::Reaction::Repeat
    WithStep,
    Never,
}

/// The handle of one declared output: what the step names in [`Outbox::put`].
#[derive(Debug)]
pub struct Output<M> {
    index: usize,
    _message: PhantomData<fn(M)>,
}

impl<M> Clone for Output<M> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<M> Copy for Output<M> {}

/// How a sample of one input becomes the node's `Input` (`None`: dropped by the check).
type Accept<I> = Box<dyn Fn(&Sample) -> Option<I> + Send + Sync>;

/// One input: its key, the check its samples pass (with its drop counter), and how a
/// message that passes becomes the node's `Input`.
pub(crate) struct InputDecl<I> {
    pub key_expr: String,
    pub filter: Arc<SampleFilter>,
    pub accept: Accept<I>,
}

pub(crate) struct OutputDecl {
    pub key_expr: String,
    pub encoding: Encoding,
}

/// How a liveliness change becomes the node's `Input`.
pub(crate) type AliveWrap<I> = Box<dyn Fn(AliveEvent) -> I + Send + Sync>;

/// A node's inputs and outputs, declared on the bus in this order by the runtime; the
/// node's status output (`status/<node>`) is added last.
pub struct Wiring<I> {
    pub(crate) session: SessionName,
    pub(crate) node: NodeName,
    pub(crate) inputs: Vec<InputDecl<I>>,
    pub(crate) alive: Option<AliveWrap<I>>,
    pub(crate) outputs: Vec<OutputDecl>,
    pub(crate) outbox: Outbox,
    /// The one stream every input is merged into.
    pub(crate) stream: (UnboundedSender<I>, UnboundedReceiver<I>),
}

/// Puts an input of the node's own making (a solve's result from its thread) on the node's
/// input stream, after those already queued.
#[derive(Debug)]
pub struct InputSender<I>(UnboundedSender<I>);

impl<I> Clone for InputSender<I> {
    fn clone(&self) -> Self {
        InputSender(self.0.clone())
    }
}

impl<I> InputSender<I> {
    /// `false` once the node has ended (the input is dropped).
    pub fn send(&self, input: I) -> bool {
        self.0.send(input).is_ok()
    }
}

impl<I: Send + 'static> Wiring<I> {
    /// The wiring of node `node` in the session of `args`.
    pub fn new(args: &NodeArgs, node: &str) -> Result<Self, RuntimeError> {
        let node = NodeName::new(node)?;
        Ok(Wiring {
            session: SessionName::new(args.session.as_str())?,
            outbox: Outbox::new(node.as_str()),
            node,
            inputs: Vec::new(),
            alive: None,
            outputs: Vec::new(),
            stream: mpsc::unbounded_channel(),
        })
    }

    /// The session's liveliness tokens (`alive/*`, those alive at the start first), each
    /// change as `wrap(event)` on the input stream; declared after the topic inputs.
    pub fn liveliness(&mut self, wrap: impl Fn(AliveEvent) -> I + Send + Sync + 'static) {
        self.alive = Some(Box::new(wrap));
    }

    /// A handle that puts inputs of the node's own on its stream: a background task's result
    /// is then one more input, taken in order with the bus's.
    pub fn sender(&self) -> InputSender<I> {
        InputSender(self.stream.0.clone())
    }

    /// Subscribes to `topic` (messages of its one publisher only); each message becomes
    /// `wrap(m)` on the node's input stream, in the order samples arrive across inputs.
    pub fn input<M: Message>(
        &mut self,
        topic: Topic,
        wrap: impl Fn(M) -> I + Send + Sync + 'static,
    ) -> Result<(), RuntimeError> {
        let key_expr = topic_key_expr::<M>(&self.session, &topic)?;
        let filter = Arc::new(SampleFilter::for_topic::<M>(&topic));
        let check = filter.clone();
        self.inputs.push(InputDecl {
            key_expr,
            filter,
            accept: Box::new(move |sample| check.accept::<M>(sample).map(&wrap)),
        });
        Ok(())
    }

    /// Declares a publisher of `M` on `topic`.
    pub fn output<M: Message>(
        &mut self,
        topic: Topic,
        resend: Resend,
    ) -> Result<Output<M>, RuntimeError> {
        let key_expr = topic_key_expr::<M>(&self.session, &topic)?;
        let encoding =
            Encoding::APPLICATION_OCTET_STREAM.with_schema(codec::encoding_schema::<M>());
        let output = self.outbox.add::<M>(&key_expr, resend);
        self.outputs.push(OutputDecl { key_expr, encoding });
        Ok(output)
    }
}

/// The sending side of one output: sequence numbers and the last bytes sent.
#[derive(Debug)]
struct Slot {
    key_expr: String,
    type_name: &'static str,
    resend: Resend,
    next_sequence: u64,
    last: Option<ZBytes>,
}

/// Where a step puts what it publishes. Each message is numbered (1, 2, 3, … per output),
/// checked and encoded at once; the runtime sends the queue, in order, once the step has
/// returned (the step itself never waits on the bus).
#[derive(Debug)]
pub struct Outbox {
    node: String,
    slots: Vec<Slot>,
    queued: Vec<(usize, ZBytes)>,
    status: Option<Output<NodeStatus>>,
}

impl Outbox {
    fn new(node: &str) -> Self {
        Outbox {
            node: node.to_string(),
            slots: Vec::new(),
            queued: Vec::new(),
            status: None,
        }
    }

    fn add<M: Message>(&mut self, key_expr: &str, resend: Resend) -> Output<M> {
        self.slots.push(Slot {
            key_expr: key_expr.to_string(),
            type_name: M::TYPE_NAME,
            resend,
            next_sequence: 1,
            last: None,
        });
        Output {
            index: self.slots.len() - 1,
            _message: PhantomData,
        }
    }

    pub(crate) fn set_status(&mut self, status: Output<NodeStatus>) {
        self.status = Some(status);
    }

    /// Queues `msg` on `output` with the output's next sequence number; returns it. An
    /// invalid message is not queued and uses no number.
    pub fn put<M: Message>(
        &mut self,
        output: &Output<M>,
        mut msg: M,
    ) -> Result<u64, InvalidOutput> {
        let slot = &mut self.slots[output.index];
        assert_eq!(slot.type_name, M::TYPE_NAME, "an output of another wiring");
        let sequence = slot.next_sequence;
        msg.header_mut().sequence = sequence;
        msg.validate().map_err(|source| InvalidOutput {
            key_expr: slot.key_expr.clone(),
            source,
        })?;
        let bytes = ZBytes::from(codec::encode(&msg));
        slot.last = Some(bytes.clone());
        slot.next_sequence += 1;
        self.queued.push((output.index, bytes));
        Ok(sequence)
    }

    /// Queues `NodeStatus { state: Running }` at `sim_time_s` (the plant's, once `Start` has
    /// come).
    pub fn running(&mut self, sim_time_s: f64) -> Result<u64, InvalidOutput> {
        let status = self.status.expect("the runtime declares the status output");
        self.put(&status, NodeStatus::running(&self.node, sim_time_s))
    }

    pub(crate) fn status(&mut self, status: NodeStatus) -> Result<u64, InvalidOutput> {
        let output = self.status.expect("the runtime declares the status output");
        self.put(&output, status)
    }

    /// The queue, in the order it was filled: (output index, bytes).
    pub(crate) fn take_queued(&mut self) -> Vec<(usize, ZBytes)> {
        std::mem::take(&mut self.queued)
    }

    /// The last message of each output sent again by the retransmission, in declaration
    /// order.
    pub(crate) fn to_resend(&self) -> Vec<(usize, ZBytes)> {
        self.slots
            .iter()
            .enumerate()
            .filter(|(_, s)| s.resend == Resend::WithStep)
            .filter_map(|(i, s)| s.last.clone().map(|b| (i, b)))
            .collect()
    }

    pub(crate) fn key_expr(&self, index: usize) -> &str {
        &self.slots[index].key_expr
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ascent_msgs::{Estimate, EstimatorStatus, Header, ModelFactors};

    fn estimate(t: f64) -> Estimate {
        Estimate {
            header: Header::new("estimator", t),
            step: 0,
            altitude_m: 25e3,
            velocity_mps: 1500.0,
            path_angle_rad: 0.0,
            range_m: 0.0,
            mass_kg: 1e5,
            disturbance_v_mps2: 0.0,
            disturbance_theta_mps2: 0.0,
            status: EstimatorStatus::Ok,
        }
    }

    fn factors(t: f64) -> ModelFactors {
        ModelFactors {
            header: Header::new("estimator", t),
            k_thrust: 1.0,
            k_drag: 1.0,
            k_lift: 1.0,
            observations: 0,
            converged: false,
        }
    }

    #[test]
    fn each_output_numbers_its_messages_and_the_queue_keeps_their_order() {
        let mut out = Outbox::new("estimator");
        let f = out.add::<ModelFactors>("f", Resend::WithStep);
        let e = out.add::<Estimate>("e", Resend::WithStep);
        assert_eq!(out.put(&f, factors(0.0)).unwrap(), 1);
        assert_eq!(out.put(&e, estimate(0.0)).unwrap(), 1);
        assert_eq!(out.put(&e, estimate(0.1)).unwrap(), 2);
        let queued = out.take_queued();
        assert_eq!(queued.iter().map(|q| q.0).collect::<Vec<_>>(), [0, 1, 1]);
        let last: Estimate = codec::decode(&queued[2].1.to_bytes()).unwrap();
        assert_eq!((last.header.sequence, last.header.sim_time_s), (2, 0.1));
        assert!(out.take_queued().is_empty());
    }

    #[test]
    fn an_invalid_message_is_not_queued_and_uses_no_number() {
        let mut out = Outbox::new("estimator");
        let e = out.add::<Estimate>("e", Resend::WithStep);
        let mut bad = estimate(0.0);
        bad.altitude_m = f64::NAN;
        let err = out.put(&e, bad).unwrap_err().to_string();
        assert!(err.starts_with("e: not publishing"), "{err}");
        assert!(out.take_queued().is_empty());
        assert_eq!(out.put(&e, estimate(0.0)).unwrap(), 1);
    }

    #[test]
    fn retransmission_resends_the_last_bytes_of_answers_only() {
        let mut out = Outbox::new("estimator");
        let f = out.add::<ModelFactors>("f", Resend::WithStep);
        let e = out.add::<Estimate>("e", Resend::WithStep);
        let s = out.add::<NodeStatus>("s", Resend::Never);
        out.set_status(s);
        assert!(out.to_resend().is_empty());
        out.put(&e, estimate(0.0)).unwrap();
        out.put(&e, estimate(0.1)).unwrap();
        out.running(0.0).unwrap();
        let queued = out.take_queued();
        let again = out.to_resend();
        assert_eq!(again.len(), 1, "no factors yet, and never the status");
        assert_eq!(again[0].0, 1);
        assert_eq!(again[0].1.to_bytes(), queued[1].1.to_bytes());
        out.put(&f, factors(0.1)).unwrap();
        let order: Vec<usize> = out.to_resend().iter().map(|r| r.0).collect();
        assert_eq!(order, [0, 1], "in declaration order");
    }
}
