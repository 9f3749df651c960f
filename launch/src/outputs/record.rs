//! The session record: every sample published under `ascent/<session>/**`, written at the end
//! of the session as an MCAP file (the robotics ecosystem's log format; Foxglove and the
//! `mcap` CLI read it).
//!
//! One MCAP channel per key, one schema per message type (named by the type, e.g.
//! `ascent.Sensors`; encoding `ascent-bincode`, its data the pointer to `msgs/WIRE.md`). The
//! payloads are the exact bytes that crossed the bus, undecodable ones included. Messages are
//! written in a canonical order — simulated time, then key, then sequence number (read from
//! the common header, WIRE.md) — with log and publish time = simulated time, so two lockstep
//! runs of one launch file give the same record. `ascent record export`
//! ([`crate::outputs::record_export`]) turns a record into JSON channels that viewers decode.
//!
//! # Where the record ends
//!
//! The record holds the flight up to its last step (the step at which the launcher ended it)
//! and the session's closing messages: `plant/done` and every `status/<node>`, the nodes'
//! final `NodeStatus` included. In lockstep the plant flies one step, rarely two, past the
//! end before the launcher's `Stop` reaches it; those steps (and the other nodes' answers to
//! them) depend on how fast `Stop` travelled and are left out. What they leave in the
//! closing messages is the one part of the record that differs between two lockstep runs:
//!
//! - `PlannerStatus.solve_time_ms` and its attempts' `solve_time_ms`: wall-clock measurements;
//! - `PlantDone.steps`, `PlantDone.final_time_s` and the `header.sim_time_s` of `PlantDone`
//!   and of the plant's final `NodeStatus`: the steps the plant flew before `Stop` reached
//!   it. These two closing messages are logged (MCAP log time, and their place in the
//!   order) at the flight's end rather than at their own stamp, so the order and the log
//!   times of the record do not depend on it; their publish time is their stamp.
//!
//! The other nodes stamp their final `NodeStatus` with time 0 (they keep no simulated time
//! at exit), so those sort at the start of the record.
//!
//! # How each node was started
//!
//! One MCAP metadata record per role, named `ascent.node.<role>` ([`NodeLaunch`]): the
//! options the launcher gave the node (without `--connect` and `--config`, which name this
//! run's router and files) and the text of its config file. `ascent replay` starts a node
//! from them.

use anyhow::Context;
use ascent_msgs::bus::Bus;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::mpsc;
use zenoh::Wait;

struct Sample {
    key: String,
    encoding: String,
    payload: Vec<u8>,
}

pub struct Recorder {
    rx: mpsc::Receiver<Sample>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// (sequence, sim time) of an encoded message, from its header (WIRE.md: u16 schema
/// version, u64 sequence, f64 simulated time, little-endian).
pub fn header_fields(payload: &[u8]) -> Option<(u64, f64)> {
    let seq = u64::from_le_bytes(payload.get(2..10)?.try_into().ok()?);
    let t = f64::from_le_bytes(payload.get(10..18)?.try_into().ok()?);
    Some((seq, t))
}

/// A closing message of a session: `ascent/<session>/plant/done` or
/// `ascent/<session>/status/<node>`.
fn is_closing(key: &str) -> bool {
    let mut chunks = key.splitn(3, '/');
    let (Some(_root), Some(_session), Some(topic)) = (chunks.next(), chunks.next(), chunks.next())
    else {
        return false;
    };
    topic == "plant/done" || topic.starts_with("status/")
}

/// How the launcher started one node: what `ascent replay` needs to start it again.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeLaunch {
    /// The role, as its `ascent node <role>` subcommand names it.
    pub role: String,
    /// The role's options after `--session S` (`--connect` and `--config` left out).
    pub options: Vec<String>,
    /// The config file's text (TOML).
    pub config_toml: String,
}

/// The prefix of a [`NodeLaunch`]'s metadata record name.
pub const NODE_METADATA: &str = "ascent.node.";

impl NodeLaunch {
    /// From the node's whole command line (`node <role> --session S --connect E --config F
    /// …`) and its config text.
    pub fn from_args(role: &str, args: &[String], config_toml: String) -> Self {
        let mut options = Vec::new();
        let mut it = args.iter().skip(2);
        while let Some(a) = it.next() {
            if a == "--connect" || a == "--config" || a == "--session" {
                it.next();
            } else {
                options.push(a.clone());
            }
        }
        NodeLaunch {
            role: role.to_string(),
            options,
            config_toml,
        }
    }

    fn metadata(&self) -> mcap::records::Metadata {
        let options = serde_json::to_string(&self.options).expect("strings serialise");
        mcap::records::Metadata {
            name: format!("{NODE_METADATA}{}", self.role),
            metadata: BTreeMap::from([
                ("options".to_string(), options),
                ("config.toml".to_string(), self.config_toml.clone()),
            ]),
        }
    }

    /// From a metadata record written by [`Recorder::finish`]; `None` for another record.
    pub fn from_metadata(m: &mcap::records::Metadata) -> Option<Result<Self, serde_json::Error>> {
        let role = m.name.strip_prefix(NODE_METADATA)?;
        let options = m.metadata.get("options").map_or("[]", |s| s.as_str());
        Some(serde_json::from_str(options).map(|options| NodeLaunch {
            role: role.to_string(),
            options,
            config_toml: m.metadata.get("config.toml").cloned().unwrap_or_default(),
        }))
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct RecordStats {
    pub messages: usize,
    pub channels: usize,
    pub bytes: u64,
}

impl Recorder {
    /// Start recording every sample of the bus's session.
    pub fn start(bus: &Bus) -> anyhow::Result<Self> {
        let (tx, rx) = mpsc::channel();
        let key = format!("ascent/{}/**", bus.session_name());
        let subscriber = bus
            .zenoh()
            .declare_subscriber(key.clone())
            .callback(move |s: zenoh::sample::Sample| {
                let _ = tx.send(Sample {
                    key: s.key_expr().as_str().to_string(),
                    encoding: s.encoding().to_string(),
                    payload: s.payload().to_bytes().into_owned(),
                });
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("record: cannot subscribe to {key}: {e}"))?;
        Ok(Recorder {
            rx,
            _subscriber: subscriber,
        })
    }

    /// Stop and write the MCAP file. With `until` (the flight's last step), the record ends
    /// with the flight and the closing messages (module doc): other samples stamped later
    /// (the steps the plant flew before `Stop` reached it) are left out, so the record does
    /// not depend on how fast `Stop` travelled.
    pub fn finish(
        self,
        path: &Path,
        until: Option<f64>,
        nodes: &[NodeLaunch],
    ) -> anyhow::Result<RecordStats> {
        drop(self._subscriber);
        let mut samples: Vec<Sample> = self
            .rx
            .try_iter()
            .filter(|s| match (until, header_fields(&s.payload)) {
                (Some(end), Some((_, t))) => t <= end + 1e-9 || is_closing(&s.key),
                _ => true,
            })
            .collect();
        // The time a sample is logged at: its stamp, or the flight's end for a closing
        // message stamped after it (module doc).
        let log_t = |s: &Sample, t: f64| match until {
            Some(end) if t > end && is_closing(&s.key) => end,
            _ => t,
        };
        let key_of = |s: &Sample| {
            let (seq, t) = header_fields(&s.payload).unwrap_or((u64::MAX, f64::INFINITY));
            (log_t(s, t), s.key.clone(), seq)
        };
        samples.sort_by(|a, b| {
            let (ta, ka, sa) = key_of(a);
            let (tb, kb, sb) = key_of(b);
            ta.total_cmp(&tb)
                .then(ka.cmp(&kb))
                .then(sa.cmp(&sb))
                .then(a.payload.cmp(&b.payload))
        });
        // A lockstep retransmission (`ascent_msgs::bus::RESEND_AFTER`) is the same bytes on
        // the same key: one copy is kept, so the record does not depend on how often the
        // loop waited.
        samples.dedup_by(|a, b| a.key == b.key && a.payload == b.payload);
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = mcap::Writer::new(std::io::BufWriter::new(file))
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let mut channels: BTreeMap<(String, String), u16> = BTreeMap::new();
        let mut bytes = 0u64;
        for (i, s) in samples.iter().enumerate() {
            let type_name = s
                .encoding
                .split(';')
                .nth(1)
                .and_then(|schema| schema.split('/').next())
                .unwrap_or("unknown")
                .to_string();
            let id = match channels.get(&(s.key.clone(), type_name.clone())) {
                Some(id) => *id,
                None => {
                    let schema = w
                        .add_schema(
                            &type_name,
                            "ascent-bincode",
                            b"bincode 2.0.1 legacy configuration; see msgs/WIRE.md",
                        )
                        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                    let id = w
                        .add_channel(schema, &s.key, &s.encoding, &BTreeMap::new())
                        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                    channels.insert((s.key.clone(), type_name), id);
                    id
                }
            };
            let (seq, t) = header_fields(&s.payload).unwrap_or((0, 0.0));
            let ns = |t: f64| {
                if t.is_finite() && t >= 0.0 {
                    (t * 1e9).round() as u64
                } else {
                    0
                }
            };
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: (seq & 0xffff_ffff) as u32,
                    log_time: ns(log_t(s, t)),
                    publish_time: ns(t),
                },
                &s.payload,
            )
            .map_err(|e| anyhow::anyhow!("{}: message {i}: {e}", path.display()))?;
            bytes += s.payload.len() as u64;
        }
        for n in nodes {
            w.write_metadata(&n.metadata())
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        }
        w.finish()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(RecordStats {
            messages: samples.len(),
            channels: channels.len(),
            bytes,
        })
    }
}
