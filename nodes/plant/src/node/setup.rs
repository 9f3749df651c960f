//! The node's settings, its vehicle and the checks of its options, before it connects.

use super::steps::Mode;
use super::PlantArgs;
use crate::config::PlantConfig;
use crate::sim::Plant;
use ascent_model::Vehicle;
use std::path::Path;
use std::sync::Arc;

/// The `[plant]` settings of a TOML file, checked (the error names the file and the key).
pub fn load_config(path: &Path) -> anyhow::Result<PlantConfig> {
    let cfg: PlantConfig = ascent_msgs::node::load_toml(path)?;
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(cfg)
}

/// The settings (`--config`, or the defaults), the vehicle — the plant at step 0 — and the
/// checks of the options.
pub fn load(args: &PlantArgs) -> anyhow::Result<(Plant, Mode)> {
    anyhow::ensure!(
        args.tracker_loss_hold_s.is_finite() && args.tracker_loss_hold_s >= 0.0,
        "--tracker-loss-hold-s must be >= 0, found {}",
        args.tracker_loss_hold_s
    );
    let mode = match args.realtime_speed {
        None => Mode::Lockstep,
        Some(speed) => {
            anyhow::ensure!(
                speed.is_finite() && speed > 0.0,
                "--realtime-speed must be > 0, found {speed}"
            );
            anyhow::ensure!(
                args.fault_barrier.is_empty(),
                "--fault-barrier is for lockstep sessions (a realtime plant never waits)"
            );
            Mode::Realtime { speed }
        }
    };
    let cfg = match &args.node.config {
        Some(p) => load_config(p)?,
        None => PlantConfig::default(),
    };
    let vehicle = Arc::new(match &args.node.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    });
    let plant = Plant::new(vehicle, cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok((plant, mode))
}
