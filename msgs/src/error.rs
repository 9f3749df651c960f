//! Why a message was refused: by [`Message::validate`](crate::Message::validate)
//! or by [`decode`](crate::codec::decode).

use thiserror::Error;

/// A message that cannot be accepted, with the message type and the reason.
///
/// Every variant names the message type (`type_name`, e.g. `"ascent.Sensors"`);
/// content errors also name the field (`"t_s[3]"` for element 3 of `t_s`).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MsgError {
    /// The bytes declare a schema version this build does not speak.
    #[error("{type_name}: schema version {found}, expected {expected}")]
    WrongVersion {
        type_name: &'static str,
        found: u16,
        expected: u16,
    },
    /// The bytes end before the message does.
    #[error("{type_name}: truncated: {length} bytes, at least {additional} more needed")]
    Truncated {
        type_name: &'static str,
        length: usize,
        additional: usize,
    },
    /// A whole message was decoded but bytes were left over.
    #[error("{type_name}: {trailing} trailing bytes after a {used}-byte message")]
    TrailingBytes {
        type_name: &'static str,
        used: usize,
        trailing: usize,
    },
    /// The bytes do not follow the wire format (bad enum tag, bad bool, invalid
    /// UTF-8, a length over the size limit, ...).
    #[error("{type_name}: undecodable: {reason}")]
    Undecodable {
        type_name: &'static str,
        reason: String,
    },
    /// A Zenoh sample whose encoding does not name this message type and version.
    #[error("{type_name}: encoding {found:?}, expected {expected:?}")]
    WrongEncoding {
        type_name: &'static str,
        found: String,
        expected: String,
    },
    /// A float field is NaN or infinite.
    #[error("{type_name}: field {field} is not finite ({value})")]
    NonFinite {
        type_name: &'static str,
        field: String,
        value: f64,
    },
    /// A valid message whose header names a sender other than the key's one publisher
    /// (`Topic::publisher`): a mis-wired node or an intruder.
    #[error("{type_name}: sender {found:?}, but only {expected:?} publishes this key")]
    WrongSender {
        type_name: &'static str,
        found: String,
        expected: String,
    },
    /// A field's value is out of its range or inconsistent with other fields.
    #[error("{type_name}: field {field}: {reason}")]
    Invalid {
        type_name: &'static str,
        field: String,
        reason: String,
    },
}
