//! Rejoining (`--rejoin`, a restart by the launcher mid-flight): a restarted planner has no
//! previous solution. It re-solves the off-board reference (the deterministic request 0, not
//! published again) as its warm start, and only then declares its liveliness token — so the
//! tracker's gate awaits only regenerations it will answer — and plans the next regeneration
//! due (from the current estimate, warm from that plan; the recovery continuation covers
//! factors far from nominal). Until then the tracker flies the last reference it has.

use super::StepError;
use crate::horizon::RecedingPlanner;
use ascent_model::ScaleFactors;
use ascent_runtime::RuntimeError;

/// The off-board plan solved again, before the node connects, as the warm start.
pub(super) fn warm_start(planner: &mut RecedingPlanner) -> Result<(), RuntimeError> {
    tracing::warn!(
        "rejoining a session in flight: re-solving the off-board plan as the warm start"
    );
    let plan = planner
        .cold_start(ScaleFactors::NOMINAL)
        .map_err(|e| RuntimeError::Setup {
            node: "planner (rejoining)".into(),
            error: Box::new(StepError::Offboard(e)),
        })?;
    tracing::info!(
        tf = plan.tf_s(),
        "warm start ready; planning from the next regeneration due"
    );
    Ok(())
}
