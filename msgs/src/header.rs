//! The header every message starts with, the schema version, and the
//! [`Message`] trait.

use crate::error::MsgError;

/// Version of the wire schema of every message in this crate.
///
/// Bump it on any change to a message's fields, their order or types, or an
/// enum's variants. It is the first two bytes of every encoded message (see
/// `WIRE.md`), so a reader can refuse a foreign version before decoding more.
pub const SCHEMA_VERSION: u16 = 3;

/// Common first field of every message.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct Header {
    /// [`SCHEMA_VERSION`] of the sender.
    pub schema_version: u16,
    /// Per-publisher sequence number, assigned by
    /// [`TypedPublisher::put`](crate::bus::TypedPublisher::put): 1, 2, 3, ...
    /// with no gaps; 0 means "not yet published".
    pub sequence: u64,
    /// Simulated time at which the content is valid (s), ≥ 0.
    pub sim_time_s: f64,
    /// Name of the sending node (e.g. `"plant"`).
    pub sender: String,
}

impl Header {
    /// A header of the current [`SCHEMA_VERSION`] with sequence 0 (the
    /// publisher assigns it).
    pub fn new(sender: impl Into<String>, sim_time_s: f64) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            sequence: 0,
            sim_time_s,
            sender: sender.into(),
        }
    }
}

/// A message type of the bus contract.
pub trait Message:
    bincode::Encode + bincode::Decode<()> + Clone + PartialEq + std::fmt::Debug + Send + 'static
{
    /// Name of the type on the wire, e.g. `"ascent.Sensors"`; part of the Zenoh
    /// encoding schema `"<TYPE_NAME>/<SCHEMA_VERSION>"`.
    const TYPE_NAME: &'static str;

    /// The common header.
    fn header(&self) -> &Header;

    /// The common header, mutable (the publisher sets the sequence number).
    fn header_mut(&mut self) -> &mut Header;

    /// Checks the content: schema version, every float finite (the error names
    /// the field), and the type's own consistency rules. Decoding calls it, so
    /// a message that fails it never reaches a node from the bus.
    fn validate(&self) -> Result<(), MsgError>;
}

/// Validation helpers bound to one message type, so every error names it.
pub(crate) struct Check {
    pub type_name: &'static str,
}

impl Check {
    pub fn new(type_name: &'static str) -> Self {
        Self { type_name }
    }

    /// Header rules: current schema version, finite non-negative time.
    pub fn header(&self, h: &Header) -> Result<(), MsgError> {
        if h.schema_version != SCHEMA_VERSION {
            return Err(MsgError::WrongVersion {
                type_name: self.type_name,
                found: h.schema_version,
                expected: SCHEMA_VERSION,
            });
        }
        self.finite("header.sim_time_s", h.sim_time_s)?;
        self.at_least("header.sim_time_s", h.sim_time_s, 0.0)
    }

    pub fn finite(&self, field: &str, value: f64) -> Result<(), MsgError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(MsgError::NonFinite {
                type_name: self.type_name,
                field: field.to_string(),
                value,
            })
        }
    }

    /// Each `(name, value)` finite, checked in order.
    pub fn all_finite(&self, fields: &[(&str, f64)]) -> Result<(), MsgError> {
        fields.iter().try_for_each(|&(f, v)| self.finite(f, v))
    }

    /// Every element finite; the error names the element, `"t_s[3]"`.
    pub fn finite_elements(&self, field: &str, values: &[f64]) -> Result<(), MsgError> {
        match values.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => Err(MsgError::NonFinite {
                type_name: self.type_name,
                field: format!("{field}[{i}]"),
                value: values[i],
            }),
        }
    }

    pub fn invalid(&self, field: &str, reason: impl Into<String>) -> MsgError {
        MsgError::Invalid {
            type_name: self.type_name,
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    pub fn positive(&self, field: &str, value: f64) -> Result<(), MsgError> {
        if value > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("{value} is not > 0")))
        }
    }

    pub fn at_least(&self, field: &str, value: f64, min: f64) -> Result<(), MsgError> {
        if value >= min {
            Ok(())
        } else {
            Err(self.invalid(field, format!("{value} is below {min}")))
        }
    }
}
