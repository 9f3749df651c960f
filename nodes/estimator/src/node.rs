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
//! Rejoining (`node/rejoin.rs`) and fault injection (`node/faults.rs`) are modules of their
//! own.

mod config;
mod faults;
mod messages;
mod rejoin;

pub use config::{load_config, EstimatorConfig};
pub use faults::dropped_by_fault;
pub use messages::{
    applied_command, initialising_estimate, measurement, messages, path_angle_between,
};

use faults::SensorFaults;
use rejoin::{Rejoin, WindowFrame};

use ascent_model::dynamics::Control;
use ascent_model::{SettingError, Vehicle};
use ascent_msgs::keys::Topic;
use ascent_msgs::{Estimate, ModelFactors, Sensors};
use ascent_runtime::{
    Finish, InvalidOutput, NodeArgs, Outbox, Output, Reaction, Resend, StepNode, Wiring,
};

pub const SENDER: &str = "estimator";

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

/// The node (`msgs/PROTOCOL.md`, run by `ascent-runtime`): load the settings and the
/// vehicle, then answer every frame from `Start` (or a rejoin) until the launcher's `Stop`.
pub fn run(args: &EstimatorArgs) -> anyhow::Result<()> {
    let (wiring, node) = build(args)?;
    Ok(ascent_runtime::run(&args.node, wiring, node)?)
}

/// The node and its wiring, ready for the runtime (a process of its own, [`run`], or a task
/// of a process that runs several, `ascent_runtime::run_shared`).
pub fn build(
    args: &EstimatorArgs,
) -> anyhow::Result<(Wiring<Sensors>, impl StepNode<Input = Sensors>)> {
    let (cfg, vehicle) = load(args)?;
    let est = crate::Estimator::new(cfg.settings())?;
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

/// The settings (`--config`, or the defaults), the vehicle, and the checks of the options.
fn load(args: &EstimatorArgs) -> anyhow::Result<(EstimatorConfig, Vehicle)> {
    let cfg: EstimatorConfig = args.node.load_config()?;
    let vehicle = match &args.node.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    };
    anyhow::ensure!(
        args.drop_sensors.is_finite() && (0.0..1.0).contains(&args.drop_sensors),
        "--drop-sensors must be within [0, 1), found {}",
        args.drop_sensors
    );
    anyhow::ensure!(
        args.rejoin_window_s.is_finite() && args.rejoin_window_s >= 0.0,
        "--rejoin-window-s must be >= 0, found {}",
        args.rejoin_window_s
    );
    Ok((cfg, vehicle))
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

impl EstimatorNode {
    /// Answer frame k: rejoining, within the initialisation window; otherwise the observer's
    /// update and its `ModelFactors` and `Estimate`.
    fn answer(&mut self, frame: &Sensors, out: &mut Outbox) -> Result<(), StepError> {
        if self.rejoin.is_some() && !self.initialise(frame, out)? {
            return Ok(());
        }
        let k = frame.step;
        // The command held over [t_{k−1}, t_k] is the one the frame's overloads were
        // measured under, as the frame reports it (actuator feedback). Frames that never
        // arrived are coasted through with the last one known.
        let u = (k > 0).then(|| applied_command(frame));
        for _ in self.next_k..k {
            self.est
                .update(&self.vehicle, None, self.last_u.as_ref().or(u.as_ref()));
            self.coasted += 1;
        }
        self.last_u = u;
        let y = measurement(frame);
        if let Some(o) = self.est.update(&self.vehicle, Some(&y), u.as_ref()) {
            let (f, e) = messages(k, frame.header.sim_time_s, &o);
            out.put(&self.factors, f)?;
            out.put(&self.estimates, e)?;
        } else {
            tracing::warn!(k, "no valid frame yet; nothing published");
        }
        self.next_k = k + 1;
        Ok(())
    }

    /// Rejoining: answer the window's frames, then start the observer at its last one.
    /// Whether the observer has started (and so `frame` is to be estimated).
    fn initialise(&mut self, frame: &Sensors, out: &mut Outbox) -> Result<bool, StepError> {
        let Some(rejoin) = self.rejoin.as_mut() else {
            return Ok(true);
        };
        match rejoin.frame(frame) {
            WindowFrame::Initialising(estimate) => {
                out.put(&self.estimates, estimate)?;
                self.next_k = frame.step + 1;
                Ok(false)
            }
            WindowFrame::Complete { theta_rad, since_s } => {
                tracing::warn!(
                    t = frame.header.sim_time_s,
                    theta_deg = theta_rad.to_degrees(),
                    "rejoined: observer initialised from the frames since t = {since_s:.2} s"
                );
                let mut settings = self.cfg.settings();
                settings.initial_path_angle_rad = theta_rad;
                self.est = crate::Estimator::new(settings)?;
                self.rejoin = None;
                self.next_k = frame.step;
                Ok(true)
            }
        }
    }
}
