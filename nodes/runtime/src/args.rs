//! The options every node takes (`msgs/PROTOCOL.md`, "Arguments"), flattened into each
//! node's own: `#[command(flatten)] pub node: NodeArgs`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::de::DeserializeOwned;

use crate::error::RuntimeError;

#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct NodeArgs {
    /// The ascent session (the `<session>` chunk of every key).
    #[arg(long)]
    pub session: String,
    /// The router endpoint(s) to connect to, e.g. `tcp/127.0.0.1:7447`.
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// The node's settings (TOML: the launch file's section for its role); defaults if
    /// omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The vehicle folder, when the launch file names one.
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// How long to wait for `Start` [s] (default: the node's own).
    #[arg(long)]
    pub start_timeout_s: Option<f64>,
    /// How long to wait for the next step's input [s] (default: the node's own).
    #[arg(long)]
    pub step_timeout_s: Option<f64>,
    /// Join a session already flying (a restart): do not wait for `Start`, drop what was
    /// queued before the liveliness token.
    #[arg(long)]
    pub rejoin: bool,
}

impl NodeArgs {
    /// The node's settings: its `--config` TOML, or `T::default()` without one.
    pub fn load_config<T: DeserializeOwned + Default>(&self) -> Result<T, RuntimeError> {
        self.config
            .as_deref()
            .map(load_toml)
            .transpose()
            .map(Option::unwrap_or_default)
    }

    /// `--start-timeout-s`, or `default_s`.
    pub fn start_timeout(&self, default_s: f64) -> Result<Duration, RuntimeError> {
        seconds(
            "--start-timeout-s",
            self.start_timeout_s.unwrap_or(default_s),
        )
    }

    /// `--step-timeout-s`, or `default_s`.
    pub fn step_timeout(&self, default_s: f64) -> Result<Duration, RuntimeError> {
        seconds("--step-timeout-s", self.step_timeout_s.unwrap_or(default_s))
    }
}

fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, RuntimeError> {
    Ok(ascent_msgs::node::load_toml(path)?)
}

/// A timeout option as a duration: finite and > 0 (`Duration::from_secs_f64` would panic
/// on a negative or NaN one).
fn seconds(option: &'static str, s: f64) -> Result<Duration, RuntimeError> {
    if s.is_finite() && s > 0.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(RuntimeError::Option {
            option,
            reason: format!("must be a number of seconds > 0, found {s}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args() -> NodeArgs {
        NodeArgs {
            session: "s".into(),
            connect: vec!["tcp/127.0.0.1:1".into()],
            config: None,
            vehicle: None,
            start_timeout_s: None,
            step_timeout_s: Some(2.5),
            rejoin: false,
        }
    }

    #[test]
    fn timeouts_default_to_the_nodes_own_and_refuse_nonsense() {
        let mut a = args();
        assert_eq!(a.start_timeout(60.0).unwrap(), Duration::from_secs(60));
        assert_eq!(a.step_timeout(30.0).unwrap(), Duration::from_millis(2500));
        a.step_timeout_s = Some(-1.0);
        let e = a.step_timeout(30.0).unwrap_err().to_string();
        assert!(e.contains("--step-timeout-s"), "{e}");
        a.start_timeout_s = Some(f64::NAN);
        assert!(a.start_timeout(60.0).is_err());
    }

    #[derive(Debug, Default, PartialEq, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Settings {
        gain: f64,
    }

    #[test]
    fn config_is_the_toml_or_the_defaults() {
        let mut a = args();
        assert_eq!(a.load_config::<Settings>().unwrap(), Settings::default());
        let dir = std::env::temp_dir().join(format!("ascent-runtime-args-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("node.toml");
        std::fs::write(&file, "gain = 2.0\n").unwrap();
        a.config = Some(file.clone());
        assert_eq!(a.load_config::<Settings>().unwrap(), Settings { gain: 2.0 });
        std::fs::write(&file, "gian = 2.0\n").unwrap();
        let e = a.load_config::<Settings>().unwrap_err().to_string();
        assert!(e.starts_with(&file.display().to_string()), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
