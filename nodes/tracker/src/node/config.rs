//! The tracker's options and the launch file's `[tracker]` section (`--config`), checked
//! before the node connects.

use crate::TrackerSettings;
use ascent_model::schedule::Schedule;
use ascent_model::Vehicle;
use ascent_runtime::{non_negative, NodeArgs, RuntimeError, ScheduleArgs};
use serde::Deserialize;

#[derive(clap::Args, Debug, Clone)]
pub struct TrackerArgs {
    // Session, router, `--config` (the fields of `TrackerConfig`), vehicle, timeouts
    // (`--step-timeout-s`: the wait for an estimate, its factors, or a gated reference).
    #[command(flatten)]
    pub node: NodeArgs,
    /// The gate's schedule, the planner's too.
    #[command(flatten)]
    pub schedule: ScheduleArgs,
    /// Realtime mode: no planning gate.
    #[arg(long)]
    pub no_gate: bool,
    /// Lockstep, estimator gone: how long to wait for each step's estimate before holding the
    /// last command [s of wall time].
    #[arg(long, default_value_t = 0.02)]
    pub estimate_grace_s: f64,
    /// Fault injection (realtime): apply each regenerated reference this long after it
    /// arrived [s of simulated time] (the off-board one is on board before take-off).
    #[arg(long, default_value_t = 0.0)]
    pub reference_delay_s: f64,
}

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

/// The settings (`--config`, or the defaults), the regeneration schedule, the checks of
/// the options, and the vehicle.
pub(super) fn load(
    args: &TrackerArgs,
) -> Result<(TrackerConfig, Option<Schedule>, Vehicle), RuntimeError> {
    let cfg: TrackerConfig = args.node.load_config()?;
    let schedule = args.schedule.schedule()?;
    non_negative("--reference-delay-s", args.reference_delay_s)?;
    non_negative("--estimate-grace-s", args.estimate_grace_s)?;
    Ok((cfg, schedule, args.node.load_vehicle()?))
}
