//! The estimator's options and the launch file's `[estimator]` section (`--config`),
//! checked before the node connects.

use crate::{EstimatorSettings, InertialSettings};
use ascent_model::Vehicle;
use ascent_runtime::{non_negative, NodeArgs, RuntimeError};
use serde::Deserialize;

#[derive(clap::Args, Debug, Clone)]
pub struct EstimatorArgs {
    // Session, router, `--config` (the fields of `EstimatorConfig`), vehicle, timeouts
    // (`--step-timeout-s`: the wait for the next sensor frame, 30 s), `--rejoin`.
    #[command(flatten)]
    pub node: NodeArgs,
    /// Realtime mode: no lockstep retransmission (a frame seen again is not answered again,
    /// and a frame dropped by fault injection is lost in every copy).
    #[arg(long)]
    pub realtime: bool,
    /// Rejoining: the frames [s of simulated time] the initial path angle is taken from.
    #[arg(long, default_value_t = 0.3)]
    pub rejoin_window_s: f64,
    /// Fault injection: share of the Sensors frames dropped on receipt, in [0, 1).
    #[arg(long, default_value_t = 0.0)]
    pub drop_sensors: f64,
    /// Seed of the dropped frames.
    #[arg(long, default_value_t = 0)]
    pub fault_seed: u64,
}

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
    /// Where the published h and θ (and z4, z5) come from.
    pub state: StateSource,
    /// `[estimator.inertial]`: the inertial channel's settings (`crate::inertial`).
    pub inertial: InertialConfig,
}

/// `[estimator] state`: the source of the published state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StateSource {
    /// The inertial channel (default).
    Inertial,
    /// The observer (17) alone, as in the paper.
    Observer,
}

/// `[estimator.inertial]` (`crate::inertial`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct InertialConfig {
    pub omega_rad_s: f64,
    pub zeta: f64,
    pub measured_disturbances: bool,
    pub disturbance_tau_s: f64,
}

impl From<InertialSettings> for InertialConfig {
    fn from(s: InertialSettings) -> Self {
        InertialConfig {
            omega_rad_s: s.omega_rad_s,
            zeta: s.zeta,
            measured_disturbances: s.measured_disturbances,
            disturbance_tau_s: s.disturbance_tau_s,
        }
    }
}

impl From<InertialConfig> for InertialSettings {
    fn from(c: InertialConfig) -> Self {
        InertialSettings {
            omega_rad_s: c.omega_rad_s,
            zeta: c.zeta,
            measured_disturbances: c.measured_disturbances,
            disturbance_tau_s: c.disturbance_tau_s,
        }
    }
}

impl Default for InertialConfig {
    fn default() -> Self {
        InertialSettings::default().into()
    }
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
            state: match s.inertial {
                Some(_) => StateSource::Inertial,
                None => StateSource::Observer,
            },
            inertial: s.inertial.unwrap_or_default().into(),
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
        s.inertial = (self.state == StateSource::Inertial).then(|| self.inertial.into());
        s
    }
}

/// The settings (`--config`, or the defaults), the vehicle, and the checks of the options.
pub(super) fn load(args: &EstimatorArgs) -> Result<(EstimatorConfig, Vehicle), RuntimeError> {
    let cfg: EstimatorConfig = args.node.load_config()?;
    let (drop, window) = (args.drop_sensors, args.rejoin_window_s);
    if !(drop.is_finite() && (0.0..1.0).contains(&drop)) {
        let reason = format!("must be within [0, 1), found {drop}");
        return Err(RuntimeError::option("--drop-sensors", reason));
    }
    non_negative("--rejoin-window-s", window)?;
    Ok((cfg, args.node.load_vehicle()?))
}
