//! The launch file's `[estimator]` section (`--config`).

use crate::EstimatorSettings;
use serde::Deserialize;

/// The launch file's `[estimator]` section: gains of section IV and the switches.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// β0..β5 of (17) (SI).
    pub beta: [f64; 6],
    pub omega_v: f64,
    pub omega_theta: f64,
    pub delta0: f64,
    /// RLS forgetting factor λ ∈ (0, 1].
    pub forgetting: f64,
    /// Model modification (RLS factors fed to the observer, tracker and planner).
    pub model_modification: bool,
    /// Sensor period [s] (the observer's integration step).
    pub step_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        let s = EstimatorSettings::default();
        EstimatorConfig {
            beta: s.eso.beta,
            omega_v: s.eso.omega_v,
            omega_theta: s.eso.omega_theta,
            delta0: s.eso.delta0,
            forgetting: s.rls.forgetting,
            model_modification: s.model_modification,
            step_s: s.eso.step_s,
        }
    }
}

impl EstimatorConfig {
    pub fn settings(&self) -> EstimatorSettings {
        let mut s = EstimatorSettings::default();
        s.eso.beta = self.beta;
        s.eso.omega_v = self.omega_v;
        s.eso.omega_theta = self.omega_theta;
        s.eso.delta0 = self.delta0;
        s.eso.step_s = self.step_s;
        s.rls.forgetting = self.forgetting;
        s.model_modification = self.model_modification;
        s
    }
}

pub fn load_config(path: &std::path::Path) -> anyhow::Result<EstimatorConfig> {
    Ok(ascent_msgs::node::load_toml(path)?)
}
