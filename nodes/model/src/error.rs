//! Errors of the model crate: every one names the file and, where it has one, the line,
//! column or key at fault.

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
