//! `ascent record export`: a session record (`record.mcap`, bincode payloads, [`crate::outputs::record`])
//! rewritten as an MCAP whose channels viewers decode: message encoding `json`, one schema per
//! message type with encoding `jsonschema`. Foxglove then plots any field, e.g.
//! `/ascent/<session>/plant/truth.altitude_m`.
//!
//! Each payload is decoded with the bus's own decoder ([`ascent_msgs::codec::decode`], which
//! also validates it) and written as the serde form of the same type; the schemas are derived
//! from the types (`schemars`), so the JSON and its schema cannot drift from the wire types.
//! Channels, log and publish times and sequence numbers are those of the input.
//!
//! A payload that does not decode (the fault tests put corrupt bytes on the bus) is left out
//! of the JSON file: it is counted, named (channel, sequence) in a warning and in the
//! summary. The bytes stay in the input record. JSON has no +∞: the one float that may be
//! +∞, `PlannerStatus.max_defect`, is written as `null` (its schema allows it).

use ascent_msgs::codec::decode;
use ascent_msgs::{
    CampaignCase, CaseAck, CaseResult, Command, Estimate, Message, ModelFactors, MsgError,
    NodeStatus, PlannerStatus, PlantDone, Reference, Sensors, SessionControl, Truth,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why an export failed as a whole (a single bad payload does not: it is skipped).
/// The underlying error is the `source` (the CLI prints the chain after the message).
#[derive(Debug, Error)]
pub enum ExportError {
    #[error("cannot read {}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The input is not a readable MCAP file: corrupt or truncated. The mcap crate reports no
    /// byte offset; `messages` says how far the read got.
    #[error("{}: not a readable MCAP record ({bytes} bytes; failed after {messages} messages)", path.display())]
    Corrupt {
        path: PathBuf,
        bytes: usize,
        messages: usize,
        source: mcap::McapError,
    },
    #[error("the output {} is the input record", path.display())]
    OutputIsInput { path: PathBuf },
    #[error("cannot create {}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {}", path.display())]
    Write {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("{type_name}: cannot serialise its JSON schema")]
    Schema {
        type_name: String,
        source: serde_json::Error,
    },
}

/// One channel of the export.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ChannelCount {
    pub topic: String,
    /// The message type (the input channel's schema name), e.g. `ascent.Truth`.
    pub type_name: String,
    /// Messages written as JSON.
    pub messages: usize,
    /// Messages left out (undecodable).
    pub skipped: usize,
}

/// A payload left out of the JSON record.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Skipped {
    pub topic: String,
    /// The MCAP sequence of the message (the low 32 bits of its header's sequence).
    pub sequence: u32,
    pub log_time_ns: u64,
    pub reason: String,
}

/// What an export wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExportSummary {
    pub input: PathBuf,
    pub output: PathBuf,
    /// By topic, in the order of first appearance in the input.
    pub channels: Vec<ChannelCount>,
    pub skipped: Vec<Skipped>,
}

impl ExportSummary {
    pub fn messages(&self) -> usize {
        self.channels.iter().map(|c| c.messages).sum()
    }
}

impl std::fmt::Display for ExportSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} → {}: {} messages on {} channels, {} skipped",
            self.input.display(),
            self.output.display(),
            self.messages(),
            self.channels.len(),
            self.skipped.len()
        )?;
        let width = self
            .channels
            .iter()
            .map(|c| c.topic.len())
            .max()
            .unwrap_or(0);
        for c in &self.channels {
            write!(
                f,
                "  {:<width$}  {:<22} {:>7}",
                c.topic, c.type_name, c.messages
            )?;
            if c.skipped > 0 {
                write!(f, "  ({} skipped)", c.skipped)?;
            }
            writeln!(f)?;
        }
        for s in &self.skipped {
            writeln!(
                f,
                "  skipped: {} sequence {} at {:.3} s: {}",
                s.topic,
                s.sequence,
                s.log_time_ns as f64 * 1e-9,
                s.reason
            )?;
        }
        Ok(())
    }
}

/// The default output beside the input: `record.mcap` → `record.foxglove.mcap`.
pub fn default_output(input: &Path) -> PathBuf {
    let stem = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "record".into());
    input.with_file_name(format!("{stem}.foxglove.mcap"))
}

/// A message type of the bus: its JSON Schema and its payload as JSON.
struct JsonType {
    schema: fn() -> Result<Vec<u8>, serde_json::Error>,
    to_json: fn(&[u8]) -> Result<Vec<u8>, JsonError>,
}

#[derive(Debug, Error)]
enum JsonError {
    #[error(transparent)]
    Decode(#[from] MsgError),
    #[error("cannot write it as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

fn json_type<M: Message + serde::Serialize + schemars::JsonSchema>() -> (&'static str, JsonType) {
    (
        M::TYPE_NAME,
        JsonType {
            // Self-contained (no `$ref` into `$defs`): a viewer needs to resolve nothing.
            schema: || {
                let schema = schemars::generate::SchemaSettings::draft2020_12()
                    .with(|s| s.inline_subschemas = true)
                    .into_generator()
                    .into_root_schema_for::<M>();
                serde_json::to_vec(&schema)
            },
            to_json: |bytes| Ok(serde_json::to_vec(&decode::<M>(bytes)?)?),
        },
    )
}

/// Every message type of `ascent_msgs`, by its wire name.
fn json_types() -> BTreeMap<&'static str, JsonType> {
    BTreeMap::from([
        json_type::<Sensors>(),
        json_type::<Truth>(),
        json_type::<Estimate>(),
        json_type::<ModelFactors>(),
        json_type::<Command>(),
        json_type::<Reference>(),
        json_type::<PlannerStatus>(),
        json_type::<SessionControl>(),
        json_type::<NodeStatus>(),
        json_type::<PlantDone>(),
        json_type::<CampaignCase>(),
        json_type::<CaseAck>(),
        json_type::<CaseResult>(),
    ])
}

/// Export the record `input` as JSON channels into `output` (module doc).
pub fn export(input: &Path, output: &Path) -> Result<ExportSummary, ExportError> {
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize()) {
        if a == b {
            return Err(ExportError::OutputIsInput {
                path: output.to_path_buf(),
            });
        }
    }
    let bytes = std::fs::read(input).map_err(|source| ExportError::Read {
        path: input.to_path_buf(),
        source,
    })?;
    let corrupt = |messages: usize, source: mcap::McapError| ExportError::Corrupt {
        path: input.to_path_buf(),
        bytes: bytes.len(),
        messages,
        source,
    };
    // Read it all before creating the output: a corrupt input leaves no half-written file.
    let mut messages = Vec::new();
    for m in mcap::MessageStream::new(&bytes).map_err(|e| corrupt(0, e))? {
        messages.push(m.map_err(|e| corrupt(messages.len(), e))?);
    }

    let write_err = |source: mcap::McapError| ExportError::Write {
        path: output.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(output).map_err(|source| ExportError::Create {
        path: output.to_path_buf(),
        source,
    })?;
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).map_err(write_err)?;
    let types = json_types();
    let mut schemas: BTreeMap<String, u16> = BTreeMap::new();
    // Input channel id → (output channel id, index into `channels`).
    let mut out_channels: BTreeMap<u16, (u16, usize)> = BTreeMap::new();
    let mut channels: Vec<ChannelCount> = Vec::new();
    let mut skipped: Vec<Skipped> = Vec::new();
    for m in &messages {
        let type_name = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let (out_id, index) = match out_channels.get(&m.channel.id) {
            Some(v) => *v,
            None => {
                let out_id = match types.get(type_name.as_str()) {
                    Some(t) => {
                        let schema = match schemas.get(&type_name) {
                            Some(id) => *id,
                            None => {
                                let data = (t.schema)().map_err(|source| ExportError::Schema {
                                    type_name: type_name.clone(),
                                    source,
                                })?;
                                let id = w
                                    .add_schema(&type_name, "jsonschema", &data)
                                    .map_err(write_err)?;
                                schemas.insert(type_name.clone(), id);
                                id
                            }
                        };
                        w.add_channel(schema, &m.channel.topic, "json", &BTreeMap::new())
                            .map_err(write_err)?
                    }
                    // Not a message type of this build: no channel, its messages are skipped.
                    None => u16::MAX,
                };
                channels.push(ChannelCount {
                    topic: m.channel.topic.clone(),
                    type_name: type_name.clone(),
                    messages: 0,
                    skipped: 0,
                });
                out_channels.insert(m.channel.id, (out_id, channels.len() - 1));
                (out_id, channels.len() - 1)
            }
        };
        let json = match types.get(type_name.as_str()) {
            Some(t) => (t.to_json)(&m.data).map_err(|e| e.to_string()),
            None => Err(format!("unknown message type {type_name:?}")),
        };
        match json {
            Ok(json) => {
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: out_id,
                        sequence: m.sequence,
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                    },
                    &json,
                )
                .map_err(write_err)?;
                channels[index].messages += 1;
            }
            Err(reason) => {
                tracing::warn!(
                    topic = %m.channel.topic,
                    sequence = m.sequence,
                    %reason,
                    "record export: payload skipped"
                );
                channels[index].skipped += 1;
                skipped.push(Skipped {
                    topic: m.channel.topic.clone(),
                    sequence: m.sequence,
                    log_time_ns: m.log_time,
                    reason,
                });
            }
        }
    }
    w.finish().map_err(write_err)?;
    Ok(ExportSummary {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        channels,
        skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ascent_msgs::{Header, NodeState};

    fn status(seq: u64) -> NodeStatus {
        let mut m = NodeStatus {
            header: Header::new("plant", 1.5),
            node: "plant".into(),
            state: NodeState::Finished,
            dropped_messages: 0,
            last_error: String::new(),
        };
        m.header.sequence = seq;
        m
    }

    /// A record as `Recorder::finish` writes it: bincode payloads on one channel, the second
    /// of them corrupt.
    fn record(path: &Path) {
        let mut w = mcap::Writer::new(std::fs::File::create(path).unwrap()).unwrap();
        let schema = w
            .add_schema(NodeStatus::TYPE_NAME, "ascent-bincode", b"")
            .unwrap();
        let ch = w
            .add_channel(schema, "ascent/s/status/plant", "x", &BTreeMap::new())
            .unwrap();
        let good = ascent_msgs::codec::encode(&status(1));
        let bad = good[..good.len() - 3].to_vec();
        let third = ascent_msgs::codec::encode(&status(3));
        for (i, data) in [good, bad, third].iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32 + 1,
                log_time: 1_500_000_000,
                publish_time: 1_500_000_000,
            };
            w.write_to_known_channel(&header, data).unwrap();
        }
        w.finish().unwrap();
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ascent-export-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn corrupt_payloads_are_skipped_and_the_rest_is_json_of_the_type() {
        let d = scratch("skip");
        let input = d.join("record.mcap");
        record(&input);
        let out = default_output(&input);
        assert_eq!(out, d.join("record.foxglove.mcap"));
        let s = export(&input, &out).unwrap();
        assert_eq!(s.messages(), 2);
        assert_eq!(s.skipped.len(), 1);
        assert_eq!(s.skipped[0].sequence, 2);
        assert!(s.skipped[0].reason.contains("truncated"), "{:?}", s.skipped);
        assert_eq!(s.channels[0].skipped, 1);
        assert!(s
            .to_string()
            .contains("skipped: ascent/s/status/plant sequence 2"));
        let bytes = std::fs::read(&out).unwrap();
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(msgs.len(), 2);
        let schema = msgs[0].channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(msgs[0].channel.message_encoding, "json");
        let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert!(
            schema["properties"]["dropped_messages"].is_object(),
            "{schema}"
        );
        let v: serde_json::Value = serde_json::from_slice(&msgs[1].data).unwrap();
        assert_eq!(v["header"]["sequence"], 3);
        assert_eq!(v["header"]["sim_time_s"], 1.5);
        assert_eq!(v["state"], "Finished");
        assert_eq!(msgs[1].sequence, 3);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_truncated_or_foreign_input_is_an_error_naming_the_file() {
        let d = scratch("trunc");
        let input = d.join("record.mcap");
        record(&input);
        let bytes = std::fs::read(&input).unwrap();
        let cut = d.join("cut.mcap");
        for (name, data) in [
            ("half", &bytes[..bytes.len() / 2]),
            ("no end", &bytes[..bytes.len() - 8]),
            ("text", b"not an mcap file at all".as_slice()),
            ("empty", b"".as_slice()),
        ] {
            std::fs::write(&cut, data).unwrap();
            let e = export(&cut, &d.join("out.mcap")).expect_err(name);
            assert!(matches!(e, ExportError::Corrupt { .. }), "{name}: {e}");
            assert!(e.to_string().contains("cut.mcap"), "{name}: {e}");
        }
        let e = export(&d.join("missing.mcap"), &d.join("out.mcap")).unwrap_err();
        assert!(matches!(e, ExportError::Read { .. }), "{e}");
        let e = export(&input, &input).unwrap_err();
        assert!(matches!(e, ExportError::OutputIsInput { .. }), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn every_message_type_has_a_schema_with_its_fields() {
        for (name, t) in json_types() {
            let v: serde_json::Value = serde_json::from_slice(&(t.schema)().unwrap()).unwrap();
            assert!(
                v["properties"]["header"]["properties"]["sim_time_s"].is_object(),
                "{name}: {v}"
            );
            assert!(!v.to_string().contains("$ref"), "{name}: {v}");
        }
    }
}
