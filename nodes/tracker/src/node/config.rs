//! The launch file's `[tracker]` section (`--config`).

use crate::TrackerSettings;
use serde::Deserialize;

/// The launch file's `[tracker]` section: the gains of (22) and the filter.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    pub kappa_v1: f64,
    pub kappa_v2: f64,
    pub kappa_theta1: f64,
    pub kappa_theta2: f64,
    pub altitude_damping: f64,
    pub accel_filter_s: f64,
    pub step_s: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        let s = TrackerSettings::default();
        TrackerConfig {
            kappa_v1: s.law.kappa_v1,
            kappa_v2: s.law.kappa_v2,
            kappa_theta1: s.law.kappa_theta1,
            kappa_theta2: s.law.kappa_theta2,
            altitude_damping: s.law.altitude_damping,
            accel_filter_s: s.accel_filter_s,
            step_s: s.step_s,
        }
    }
}

impl TrackerConfig {
    pub fn settings(&self) -> TrackerSettings {
        let mut s = TrackerSettings::default();
        s.law.kappa_v1 = self.kappa_v1;
        s.law.kappa_v2 = self.kappa_v2;
        s.law.kappa_theta1 = self.kappa_theta1;
        s.law.kappa_theta2 = self.kappa_theta2;
        s.law.altitude_damping = self.altitude_damping;
        s.accel_filter_s = self.accel_filter_s;
        s.step_s = self.step_s;
        s
    }
}

pub fn load_config(path: &std::path::Path) -> anyhow::Result<TrackerConfig> {
    Ok(ascent_msgs::node::load_toml(path)?)
}
