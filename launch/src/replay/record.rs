//! Reading a session record (`outputs::record`) for replay: its messages in the record's
//! order, the session they belong to, and how each node was started.

use crate::outputs::record::{header_fields, NodeLaunch};
use std::path::{Path, PathBuf};

/// One recorded sample.
#[derive(Debug, Clone)]
pub struct RecordedMessage {
    /// The whole key, `ascent/<session>/<topic>`.
    pub key: String,
    /// The part after `ascent/<session>/`, e.g. `plant/sensors`.
    pub topic: String,
    /// The Zenoh encoding it was published with.
    pub encoding: String,
    pub payload: Vec<u8>,
    /// From its header (0 for a payload too short to have one).
    pub sequence: u64,
    pub sim_time_s: f64,
    /// The record's log time [ns]: the simulated time, or the flight's end for a closing
    /// message stamped after it (`outputs::record` module doc); the record's order.
    pub log_time_ns: u64,
}

/// A record read whole.
#[derive(Debug)]
pub struct Recorded {
    pub session: String,
    pub messages: Vec<RecordedMessage>,
    pub nodes: Vec<NodeLaunch>,
}

/// Why a record cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot read the record {path}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: corrupt at byte offset {offset} of {bytes}")]
    Corrupt {
        path: PathBuf,
        offset: u64,
        bytes: usize,
        source: mcap::McapError,
    },
    #[error("{path}: metadata record `{name}`")]
    Metadata {
        path: PathBuf,
        name: String,
        source: serde_json::Error,
    },
    #[error("{path}: message {index} has key `{key}`, not `ascent/<session>/<topic>`")]
    Key {
        path: PathBuf,
        index: usize,
        key: String,
    },
    #[error("{path}: no message")]
    Empty { path: PathBuf },
}

/// Read the record at `path`.
pub fn read(path: &Path) -> Result<Recorded, RecordError> {
    let bytes = std::fs::read(path).map_err(|source| RecordError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let corrupt = |source: mcap::McapError| RecordError::Corrupt {
        path: path.to_path_buf(),
        offset: first_bad_record(&bytes),
        bytes: bytes.len(),
        source,
    };
    let mut messages = Vec::new();
    let mut session: Option<String> = None;
    for (index, m) in mcap::MessageStream::new(&bytes)
        .map_err(corrupt)?
        .enumerate()
    {
        let m = m.map_err(corrupt)?;
        let key = m.channel.topic.clone();
        let bad_key = || RecordError::Key {
            path: path.to_path_buf(),
            index,
            key: key.clone(),
        };
        let mut parts = key.splitn(3, '/');
        let (Some("ascent"), Some(s), Some(topic)) = (parts.next(), parts.next(), parts.next())
        else {
            return Err(bad_key());
        };
        match &session {
            None => session = Some(s.to_string()),
            Some(x) if x != s => return Err(bad_key()),
            Some(_) => {}
        }
        let (sequence, sim_time_s) = header_fields(&m.data).unwrap_or((0, 0.0));
        messages.push(RecordedMessage {
            topic: topic.to_string(),
            key: key.clone(),
            encoding: m.channel.message_encoding.clone(),
            payload: m.data.into_owned(),
            sequence,
            sim_time_s,
            log_time_ns: m.log_time,
        });
    }
    let session = session.ok_or_else(|| RecordError::Empty {
        path: path.to_path_buf(),
    })?;
    let nodes = node_launches(&bytes).map_err(|e| match e {
        Launches::Mcap(source) => corrupt(source),
        Launches::Json { name, source } => RecordError::Metadata {
            path: path.to_path_buf(),
            name,
            source,
        },
    })?;
    Ok(Recorded {
        session,
        messages,
        nodes,
    })
}

enum Launches {
    Mcap(mcap::McapError),
    Json {
        name: String,
        source: serde_json::Error,
    },
}

/// The `ascent.node.<role>` metadata records.
fn node_launches(bytes: &[u8]) -> Result<Vec<NodeLaunch>, Launches> {
    let Some(summary) = mcap::Summary::read(bytes).map_err(Launches::Mcap)? else {
        return Ok(Vec::new());
    };
    let mut nodes = Vec::new();
    for index in &summary.metadata_indexes {
        let m = mcap::read::metadata(bytes, index).map_err(Launches::Mcap)?;
        if let Some(n) = NodeLaunch::from_metadata(&m) {
            nodes.push(n.map_err(|source| Launches::Json {
                name: m.name.clone(),
                source,
            })?);
        }
    }
    Ok(nodes)
}

/// The byte offset of the first top-level MCAP record (opcode, u64 length, body) that does
/// not parse or runs past the end: where a corrupt record goes wrong. A file that frames
/// correctly throughout (the fault is inside a chunk) gives the offset of its end.
fn first_bad_record(bytes: &[u8]) -> u64 {
    let magic = mcap::MAGIC.len();
    if bytes.len() < magic || &bytes[..magic] != mcap::MAGIC {
        return 0;
    }
    let mut pos = magic;
    while pos < bytes.len() {
        let Some(len) = bytes
            .get(pos + 1..pos + 9)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        else {
            return pos as u64;
        };
        let end = (pos as u64 + 9).saturating_add(len);
        if end > bytes.len() as u64 {
            return pos as u64;
        }
        let body = &bytes[pos + 9..end as usize];
        if mcap::parse_record(bytes[pos], body).is_err() {
            return pos as u64;
        }
        pos = end as usize;
        // The footer is followed by the closing magic.
        if bytes[pos - body.len() - 9] == mcap::records::op::FOOTER {
            return pos as u64;
        }
    }
    pos as u64
}
