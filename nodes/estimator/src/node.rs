//! The estimator as a bus node. Per sensor frame k (lockstep or realtime alike):
//!
//! 1. frames k' < k that never arrived are coasted through (the observer integrates its
//!    model; the estimate says `Coasting`);
//! 2. the command u_{k−1} held over [t_{k−1}, t_k] is taken from the frame itself, which
//!    reports the throttle and angle of attack its overloads were measured under (the
//!    plant's actuators, not the tracker's request: in realtime the plant holds a command
//!    for a step longer than lockstep does, and before the first command it holds its
//!    initial one — pairing the overloads with the tracker's command instead gave RLS a
//!    first K_D of −6 to −7 at 0.52 s under Table 3);
//! 3. [`Estimator::update`] runs, and `ModelFactors` then `Estimate` are published with the
//!    frame's time (the tracker pairs them by that time).
//!
//! Corrupt samples are counted and dropped by the subscribers; every wait has a timeout that
//! names what it waited for.
//!
//! The steps are `node/steps.rs`; rejoining (`node/rejoin.rs`) and fault injection
//! (`node/faults.rs`) are modules of their own.

mod config;
mod faults;
mod messages;
mod rejoin;
mod steps;

pub use config::{EstimatorArgs, EstimatorConfig};
pub use faults::dropped_by_fault;
pub use messages::{
    applied_command, initialising_estimate, measurement, messages, path_angle_between,
};

use faults::SensorFaults;
use rejoin::Rejoin;

use ascent_model::dynamics::Control;
use ascent_model::{SettingError, Vehicle};
use ascent_msgs::keys::Topic;
use ascent_msgs::{Estimate, ModelFactors, Sensors};
use ascent_runtime::{
    Finish, InvalidOutput, Outbox, Output, Reaction, Resend, RuntimeError, StepNode, Wiring,
};

pub const SENDER: &str = "estimator";

/// The node (`msgs/PROTOCOL.md`, run by `ascent-runtime`): load the settings and the
/// vehicle, then answer every frame from `Start` (or a rejoin) until the launcher's `Stop`.
pub fn run(args: &EstimatorArgs) -> Result<(), RuntimeError> {
    let (wiring, node) = build(args)?;
    ascent_runtime::run(&args.node, wiring, node)
}

/// The node and its wiring, ready for the runtime (a process of its own, [`run`], or a task
/// of a process that runs several, `ascent_runtime::run_shared`).
pub fn build(
    args: &EstimatorArgs,
) -> Result<(Wiring<Sensors>, impl StepNode<Input = Sensors>), RuntimeError> {
    let (cfg, vehicle) = config::load(args)?;
    let est = crate::Estimator::new(cfg.settings()).map_err(|e| args.node.setting_error(e))?;
    let mut wiring = Wiring::new(&args.node, SENDER)?;
    wiring.input(Topic::PlantSensors, |s: Sensors| s)?;
    let node = EstimatorNode {
        // Factors before the estimate: the order the tracker pairs them in, and resends.
        factors: wiring.output(Topic::EstimatorFactors, Resend::WithStep)?,
        estimates: wiring.output(Topic::EstimatorEstimate, Resend::WithStep)?,
        realtime: args.realtime,
        faults: SensorFaults::new(args.drop_sensors, args.fault_seed, args.realtime),
        cfg,
        vehicle,
        est,
        rejoin: args.node.rejoin.then(|| Rejoin::new(args.rejoin_window_s)),
        next_k: 0,
        last_u: None,
        coasted: 0,
    };
    if args.node.rejoin {
        tracing::warn!("rejoining a session in flight: initialising from the next frames");
    }
    Ok((wiring, node))
}

/// What can end the estimator's step.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error(transparent)]
    Publish(#[from] InvalidOutput),
    /// The observer, restarted at the end of a rejoin window.
    #[error("restarting the observer: {0}")]
    Settings(#[from] SettingError),
}

/// The estimator's state between frames, and its outputs.
struct EstimatorNode {
    factors: Output<ModelFactors>,
    estimates: Output<Estimate>,
    realtime: bool,
    faults: SensorFaults,
    cfg: EstimatorConfig,
    vehicle: Vehicle,
    est: crate::Estimator,
    /// Rejoining, until the observer has started.
    rejoin: Option<Rejoin>,
    /// The next step to answer, and the command held over the last step answered.
    next_k: u64,
    last_u: Option<Control<f64>>,
    /// Frames coasted through (the dropped ones among them).
    coasted: u64,
}

impl StepNode for EstimatorNode {
    type Input = Sensors;
    type Error = StepError;
    const START_TIMEOUT_S: f64 = 60.0;
    const STEP_TIMEOUT_S: f64 = 30.0;

    /// A new frame is answered; a copy of the frame just answered is answered again in
    /// lockstep (the plant sent it again, so an answer may have been lost).
    fn on_input(&mut self, s: Sensors, out: &mut Outbox) -> Result<Reaction, StepError> {
        if self.faults.lost(&s) {
            Ok(Reaction::Ignored)
        } else if s.step >= self.next_k {
            self.answer(&s, out)?;
            Ok(Reaction::Stepped)
        } else if !self.realtime && s.step + 1 == self.next_k {
            Ok(Reaction::Repeat)
        } else {
            Ok(Reaction::Ignored)
        }
    }

    fn awaiting(&self) -> Option<String> {
        Some(format!(
            "Sensors frame on plant/sensors (expected step {})",
            self.next_k
        ))
    }

    /// The final status says how many frames were coasted through.
    fn finish(&mut self) -> Finish {
        let (coasted, dropped) = (self.coasted, self.faults.dropped);
        Finish {
            sim_time_s: 0.0,
            last_error: if coasted > 0 {
                format!(
                    "coasted through {coasted} missing frames ({dropped} dropped by fault injection)"
                )
            } else {
                String::new()
            },
            refused: 0,
        }
    }
}
