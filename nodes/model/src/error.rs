//! Errors of the model crate: every one names the file and, where it has one, the line,
//! column or key at fault.

use std::borrow::Cow;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    // The I/O error is part of the message, not a `source`: chained reports (anyhow's
    // `{:#}`) would print it twice.
    #[error("{file}: cannot read: {error}")]
    Io {
        file: PathBuf,
        error: std::io::Error,
    },
    /// A table cell, header or grid value is wrong.
    #[error("{file}:{line}:{column}: {message}")]
    Table {
        file: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// A scalar file (TOML) is malformed or a value is out of range.
    #[error("{file}:{line}: key `{key}`: {message}")]
    Config {
        file: PathBuf,
        line: usize,
        key: String,
        message: String,
    },
    /// The TOML parser's own error (it carries line, column and key).
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
}

/// A setting out of range, in any node's settings: the key as spelt in the TOML table the
/// settings come from, and why. Callers that know the file find the line from the key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{key}` {message}")]
pub struct SettingError {
    /// Relative to the settings' own table, e.g. `bias.density` of the plant's (owned only
    /// when a nesting table's name was put in front, [`SettingError::within`]).
    pub key: Cow<'static, str>,
    /// What is wrong, without the key (e.g. "must be positive, found -1").
    pub message: String,
}

impl SettingError {
    pub fn new(key: &'static str, message: impl Into<String>) -> Self {
        SettingError {
            key: Cow::Borrowed(key),
            message: message.into(),
        }
    }

    /// The same error for settings nested under `table` (`penalty` → `cold.penalty`).
    pub fn within(self, table: &str) -> Self {
        SettingError {
            key: Cow::Owned(format!("{table}.{}", self.key)),
            message: self.message,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setting_error_names_its_key() {
        let e = SettingError::new("step_s", "must be positive, found -1");
        assert_eq!(e.key, "step_s");
        assert_eq!(e.to_string(), "`step_s` must be positive, found -1");
        let nested = e.within("eso").within("estimator");
        assert_eq!(nested.key, "estimator.eso.step_s");
    }
}
