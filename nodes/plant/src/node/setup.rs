//! The node's settings, its vehicle and the checks of its options, before it connects.

use super::steps::Mode;
use super::PlantArgs;
use crate::config::PlantConfig;
use crate::sim::{Plant, PlantError};
use ascent_runtime::{non_negative, RuntimeError};
use std::sync::Arc;

/// The settings (`--config`, or the defaults), the vehicle — the plant at step 0 — and the
/// checks of the options: an error names the option, or the file, line and key.
pub fn load(args: &PlantArgs) -> Result<(Plant, Mode), RuntimeError> {
    non_negative("--tracker-loss-hold-s", args.tracker_loss_hold_s)?;
    let mode = match args.realtime_speed {
        None => Mode::Lockstep,
        Some(speed) if !(speed.is_finite() && speed > 0.0) => {
            let reason = format!("must be > 0, found {speed}");
            return Err(RuntimeError::option("--realtime-speed", reason));
        }
        Some(_) if !args.fault_barrier.is_empty() => {
            let reason = "is for lockstep sessions (a realtime plant never waits)";
            return Err(RuntimeError::option("--fault-barrier", reason));
        }
        Some(speed) => Mode::Realtime { speed },
    };
    // `Plant::new` checks the settings; its error is put at the file's line and key.
    let cfg: PlantConfig = args.node.load_config()?;
    let vehicle = Arc::new(args.node.load_vehicle()?);
    let plant = Plant::new(vehicle, cfg).map_err(|e| match e {
        PlantError::Config(e) => args.node.setting_error(e),
        e => RuntimeError::Setup {
            node: "plant".into(),
            error: Box::new(e),
        },
    })?;
    Ok((plant, mode))
}
