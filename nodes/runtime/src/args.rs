//! The options every node takes (`msgs/PROTOCOL.md`, "Arguments"), flattened into each
//! node's own: `#[command(flatten)] pub node: NodeArgs`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use ascent_model::schedule::Schedule;
use ascent_model::{SettingError, Vehicle};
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

    /// The node's settings as [`NodeArgs::load_config`], checked by `validate`: an error
    /// names the file, the line and the key ([`NodeArgs::setting_error`]).
    pub fn load_settings<T: DeserializeOwned + Default>(
        &self,
        validate: impl FnOnce(&T) -> Result<(), SettingError>,
    ) -> Result<T, RuntimeError> {
        let settings: T = self.load_config()?;
        validate(&settings).map_err(|e| self.setting_error(e))?;
        Ok(settings)
    }

    /// `e`, a setting of the `--config` file, at its line there: a nested key
    /// (`continuation.sqp.max_iterations`) is looked for in its table.
    pub fn setting_error(&self, e: SettingError) -> RuntimeError {
        let line = self
            .config
            .as_deref()
            .and_then(|f| std::fs::read_to_string(f).ok())
            .map_or(0, |text| {
                let (table, key) = e.key.rsplit_once('.').unwrap_or(("", &e.key));
                ascent_model::vehicle::toml_key_line(&text, table, key)
            });
        RuntimeError::Setting {
            file: self.config.clone(),
            line,
            key: e.key.into_owned(),
            message: e.message,
        }
    }

    /// The vehicle of `--vehicle` (a folder or its `vehicle.toml`), or the default one.
    pub fn load_vehicle(&self) -> Result<Vehicle, RuntimeError> {
        Ok(match &self.vehicle {
            Some(p) => Vehicle::load(p)?,
            None => Vehicle::default_vehicle(),
        })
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

/// The regeneration schedule's options, the planner's and the tracker's gate's alike
/// (`msgs/PROTOCOL.md`, "Arguments"): `#[command(flatten)] pub schedule: ScheduleArgs`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct ScheduleArgs {
    /// Regeneration period T_r [s] of simulated time; 0 disables regeneration (the
    /// off-board reference only).
    #[arg(long, default_value_t = 5.0)]
    pub period_s: f64,
    /// Planning delay d [s]: a reference planned from t_r applies from t_r + d.
    #[arg(long, default_value_t = 1.0)]
    pub delay_s: f64,
    /// An early first regeneration at this time [s] (see `ascent_model::schedule`).
    #[arg(long)]
    pub first_s: Option<f64>,
}

impl ScheduleArgs {
    /// The checked schedule (`None` for a period of 0); an error names the option.
    pub fn schedule(&self) -> Result<Option<Schedule>, RuntimeError> {
        Schedule::from_options(self.period_s, self.delay_s, self.first_s)
            .map_err(RuntimeError::from_options)
    }
}

/// `value` of `option` (as spelt on the command line) is a finite number >= 0.
pub fn non_negative(option: &str, value: f64) -> Result<(), RuntimeError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(RuntimeError::option(
            option,
            format!("must be >= 0, found {value}"),
        ))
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
        Err(RuntimeError::option(
            option,
            format!("must be a number of seconds > 0, found {s}"),
        ))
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

    #[derive(Debug, Default, PartialEq, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Nested {
        step_s: f64,
        eso: Settings,
    }

    fn check(s: &Nested) -> Result<(), SettingError> {
        if s.eso.gain < 0.0 {
            return Err(SettingError::new("gain", "must be >= 0").within("eso"));
        }
        Ok(())
    }

    #[test]
    fn a_setting_out_of_range_names_the_file_line_and_nested_key() {
        let mut a = args();
        let dir = std::env::temp_dir().join(format!("ascent-runtime-set-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("node.toml");
        std::fs::write(&file, "step_s = 0.01\n\n[eso]\ngain = -1.0\n").unwrap();
        a.config = Some(file.clone());
        let e = a.load_settings::<Nested>(check).unwrap_err();
        assert!(
            matches!(&e, RuntimeError::Setting { line: 4, key, .. } if key == "eso.gain"),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            format!("{}:4: key `eso.gain`: must be >= 0", file.display())
        );
        std::fs::write(&file, "[eso]\ngain = 3.0\n").unwrap();
        assert_eq!(a.load_settings::<Nested>(check).unwrap().eso.gain, 3.0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_vehicle_is_the_default_or_the_folder_and_a_bad_one_names_its_file() {
        let mut a = args();
        let v = a.load_vehicle().unwrap();
        assert_eq!(v.g0, ascent_model::Vehicle::default_vehicle().g0);
        a.vehicle = Some(PathBuf::from("/nonexistent/vehicle"));
        let e = a.load_vehicle().unwrap_err();
        assert!(matches!(e, RuntimeError::Vehicle(_)), "{e:?}");
        assert!(e.to_string().contains("/nonexistent/vehicle"), "{e}");
    }

    #[test]
    fn option_errors_are_spelt_as_on_the_command_line() {
        let e = RuntimeError::from_options(SettingError::new("period_s", "must be > 0, found -1"));
        assert_eq!(e.to_string(), "--period-s must be > 0, found -1");
    }
}
