//! What the project's TOML files (launch files, campaign files) share: reading them,
//! parsing them, and errors that name the file, the line and the key.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // Causes are part of the messages, not `source`s, so chained reports print them once.
    #[error("{file}: cannot read: {error}")]
    Io {
        file: PathBuf,
        error: std::io::Error,
    },
    /// The TOML parser's message carries the line, column and key.
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}:{line}: key `{key}`: {message}")]
    Invalid {
        file: PathBuf,
        line: usize,
        key: String,
        message: String,
    },
}

/// The text of `file`.
pub fn read(file: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(file).map_err(|error| ConfigError::Io {
        file: file.to_path_buf(),
        error,
    })
}

/// `text` (the contents of `file`) parsed as `T`; unknown keys are refused by `T`'s serde
/// attributes.
pub fn parse<T: serde::de::DeserializeOwned>(file: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: file.to_path_buf(),
        message: e.to_string(),
    })
}

/// The error for `section.key` of `file` (whose contents are `text`), at its line.
pub fn invalid(file: &Path, text: &str, section: &str, key: &str, message: String) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        line: line_of(text, section, key),
        key: format!("{section}.{key}"),
        message,
    }
}

/// The line of `section.key`: `key = ...` in `[section]`, or `[section.key]`'s header, or
/// `[section]`'s header; 0 if none.
pub fn line_of(text: &str, section: &str, key: &str) -> usize {
    let header = |name: &str| {
        text.lines()
            .position(|l| l.trim() == format!("[{name}]"))
            .map_or(0, |i| i + 1)
    };
    match ascent_model::vehicle::toml_key_line(text, section, key) {
        0 => match header(&format!("{section}.{key}")) {
            0 => header(section),
            n => n,
        },
        n => n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "[session]\nname = \"x\"\n\n[plant.bias]\ndensity = 0.1\n";

    #[test]
    fn line_of_finds_the_key_then_the_table_then_the_section() {
        assert_eq!(line_of(TEXT, "session", "name"), 2);
        assert_eq!(line_of(TEXT, "plant", "bias"), 4);
        assert_eq!(line_of(TEXT, "session", "mode"), 1);
        assert_eq!(line_of(TEXT, "planner", "mesh"), 0);
    }

    #[test]
    fn errors_name_the_file_line_and_key() {
        let e = invalid(
            Path::new("a.toml"),
            TEXT,
            "session",
            "name",
            "too short".into(),
        );
        assert_eq!(e.to_string(), "a.toml:2: key `session.name`: too short");
        let e = parse::<toml::Table>(Path::new("b.toml"), "x = ").unwrap_err();
        assert!(e.to_string().starts_with("b.toml: "), "{e}");
        let e = read(Path::new("/nonexistent/c.toml")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/c.toml: cannot read"),
            "{e}"
        );
    }
}
