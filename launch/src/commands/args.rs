//! Parsers of command-line values shared by several subcommands.

/// A duration on the command line that is not a finite number of seconds > 0.
#[derive(Debug, thiserror::Error)]
#[error("`{0}` is not a number of seconds > 0")]
pub struct NotSeconds(String);

/// A finite, positive number of seconds (clap's `value_parser`).
pub fn seconds(text: &str) -> Result<f64, NotSeconds> {
    match text.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x < 1e9 => Ok(x),
        _ => Err(NotSeconds(text.to_string())),
    }
}
