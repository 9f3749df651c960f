//! The planner's options and settings: what the launcher passes (`msgs/PROTOCOL.md`,
//! "Arguments"), checked before the node connects.

use crate::horizon::PlannerSettings;
use crate::schedule::Schedule;
use ascent_model::Vehicle;
use ascent_runtime::{NodeArgs, RuntimeError, ScheduleArgs};
use std::sync::Arc;

#[derive(clap::Args, Debug, Clone)]
pub struct PlannerArgs {
    // Session, router, `--config` (the fields of `PlannerSettings`), vehicle, timeouts
    // (`--step-timeout-s`: the wait for the factors and the command that go with a due
    // estimate, 30 s), `--rejoin` (re-solve the off-board plan as the warm start without
    // publishing it, then plan the regenerations due from the first estimate seen on).
    #[command(flatten)]
    pub node: NodeArgs,
    #[command(flatten)]
    pub schedule: ScheduleArgs,
    /// Realtime mode: plan from the newest estimate with the newest factors and command,
    /// without waiting for those of its step.
    #[arg(long)]
    pub realtime: bool,
}

/// The settings (`--config`, or the defaults), the vehicle and the regeneration schedule
/// (none when `--period-s` is 0), checked: an error names the file, line and key, or the
/// option.
pub(super) fn load(
    args: &PlannerArgs,
) -> Result<(PlannerSettings, Arc<Vehicle>, Option<Schedule>), RuntimeError> {
    let settings: PlannerSettings = args.node.load_settings(PlannerSettings::validate)?;
    let schedule = args.schedule.schedule()?;
    let vehicle = Arc::new(args.node.load_vehicle()?);
    Ok((settings, vehicle, schedule))
}
