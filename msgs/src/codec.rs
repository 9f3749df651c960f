//! The wire codec: bincode 2 with its `legacy` configuration (little-endian,
//! fixed-width integers, u64 lengths, u32 enum tags), specified byte by byte
//! in `WIRE.md`.

use bincode::error::DecodeError;

use crate::error::MsgError;
use crate::header::{Message, SCHEMA_VERSION};

/// Largest encoded message [`decode`] accepts (16 MiB). It also bounds what a
/// garbage length prefix can make the decoder allocate.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// Zenoh encoding of every message: this prefix, `;`, then
/// [`encoding_schema`], e.g. `application/octet-stream;ascent.Sensors/3`.
pub const ZENOH_ENCODING_PREFIX: &str = "application/octet-stream";

/// The Zenoh encoding schema of `M`: `"<TYPE_NAME>/<SCHEMA_VERSION>"`.
pub fn encoding_schema<M: Message>() -> String {
    format!("{}/{}", M::TYPE_NAME, SCHEMA_VERSION)
}

/// The full Zenoh encoding string of `M`, e.g.
/// `"application/octet-stream;ascent.Sensors/3"`.
pub fn encoding_string<M: Message>() -> String {
    format!("{ZENOH_ENCODING_PREFIX};{}", encoding_schema::<M>())
}

/// Encodes `m` as is (no validation: a publisher validates before sending).
pub fn encode<M: Message>(m: &M) -> Vec<u8> {
    // Writing into a Vec cannot fail, and the message types hold only
    // integers, floats, bools, strings, vectors and enums.
    bincode::encode_to_vec(m, bincode::config::legacy())
        .unwrap_or_else(|e| unreachable!("encoding {} into a Vec failed: {e}", M::TYPE_NAME))
}

/// Decodes one whole message of type `M` from `bytes` and validates it.
///
/// Refuses, with a typed error: more than [`MAX_MESSAGE_BYTES`]; a schema
/// version other than [`SCHEMA_VERSION`] (read from the first two bytes,
/// before anything else); bytes that end early; bytes left over after the
/// message; anything else bincode rejects; and content that fails
/// [`Message::validate`]. Never panics.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, MsgError> {
    let type_name = M::TYPE_NAME;
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(MsgError::Undecodable {
            type_name,
            reason: format!(
                "{} bytes exceed the {MAX_MESSAGE_BYTES}-byte limit",
                bytes.len()
            ),
        });
    }
    if let [a, b, ..] = *bytes {
        let found = u16::from_le_bytes([a, b]);
        if found != SCHEMA_VERSION {
            return Err(MsgError::WrongVersion {
                type_name,
                found,
                expected: SCHEMA_VERSION,
            });
        }
    }
    let config = bincode::config::legacy().with_limit::<MAX_MESSAGE_BYTES>();
    let (message, used): (M, usize) =
        bincode::decode_from_slice(bytes, config).map_err(|e| match e {
            DecodeError::UnexpectedEnd { additional } => MsgError::Truncated {
                type_name,
                length: bytes.len(),
                additional,
            },
            other => MsgError::Undecodable {
                type_name,
                reason: other.to_string(),
            },
        })?;
    if used != bytes.len() {
        return Err(MsgError::TrailingBytes {
            type_name,
            used,
            trailing: bytes.len() - used,
        });
    }
    message.validate()?;
    Ok(message)
}
