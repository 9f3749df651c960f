//! The estimator as a bus node. Per sensor frame k (lockstep or realtime alike):
//!
//! 1. frames k' < k that never arrived are coasted through (the observer integrates its
//!    model; the estimate says `Coasting`);
//! 2. the command u_{k−1} of step k − 1 is awaited on `tracker/command` (it was published
//!    before the plant integrated to k, so it is here or in flight; bounded wait);
//! 3. [`Estimator::update`] runs, and `ModelFactors` then `Estimate` are published with the
//!    frame's time (the tracker pairs them by that time).
//!
//! Corrupt samples are counted and dropped by the subscribers; every wait has a timeout that
//! names what it waited for.

use crate::{EstimatorHealth, EstimatorOutput, EstimatorSettings, Measurement};
use anyhow::{bail, Context};
use ascent_model::dynamics::Control;
use ascent_model::Vehicle;
use ascent_msgs::bus::{wait_for_start, Bus, BusConfig, StartOutcome};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::{
    Command, Estimate, EstimatorStatus, Header, ModelFactors, NodeState, NodeStatus, Sensors,
    SessionAction, SessionControl,
};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub const SENDER: &str = "estimator";

#[derive(clap::Args, Debug, Clone)]
pub struct EstimatorArgs {
    #[arg(long)]
    pub session: String,
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// Estimator settings (TOML, the fields of [`EstimatorConfig`]); defaults if omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    #[arg(long, default_value_t = 60.0)]
    pub start_timeout_s: f64,
    /// How long to wait for the next sensor frame, and for a step's command [s].
    #[arg(long, default_value_t = 30.0)]
    pub step_timeout_s: f64,
    /// Realtime mode: never wait for a step's command; use the newest one received.
    #[arg(long)]
    pub realtime: bool,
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

pub fn measurement(s: &Sensors) -> Measurement {
    Measurement {
        altitude_m: s.altitude_m,
        velocity_mps: s.velocity_mps,
        mass_kg: s.mass_kg,
        range_m: s.range_m,
        overload_x: s.overload_x,
        overload_y: s.overload_y,
    }
}

/// The two messages of one estimator output at step k, time t.
pub fn messages(k: u64, t: f64, out: &EstimatorOutput) -> (ModelFactors, Estimate) {
    let f = out.factors;
    let factors = ModelFactors {
        header: Header::new(SENDER, t),
        k_thrust: f.thrust,
        k_drag: f.drag,
        k_lift: f.lift,
        observations: out.rls_frames,
        converged: out.factors_converged,
    };
    let z = out.estimate;
    let estimate = Estimate {
        header: Header::new(SENDER, t),
        step: k,
        altitude_m: z.h_m,
        velocity_mps: z.v_mps,
        path_angle_rad: z.theta_rad,
        range_m: out.range_m,
        mass_kg: out.mass_kg,
        disturbance_v_mps2: z.dist_v_mps2,
        disturbance_theta_mps2: z.dist_theta_mps2,
        status: match out.health {
            EstimatorHealth::Ok => EstimatorStatus::Ok,
            EstimatorHealth::Initialising => EstimatorStatus::Initialising,
            EstimatorHealth::Coasting { .. } => EstimatorStatus::Coasting,
        },
    };
    (factors, estimate)
}

pub fn load_config(path: &std::path::Path) -> anyhow::Result<EstimatorConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

pub fn run(args: &EstimatorArgs) -> anyhow::Result<()> {
    let cfg = match &args.config {
        Some(p) => load_config(p)?,
        None => EstimatorConfig::default(),
    };
    let vehicle = match &args.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => Vehicle::default_vehicle(),
    };
    let mut est = crate::Estimator::new(cfg.settings()).map_err(anyhow::Error::msg)?;
    let node = NodeName::new(SENDER)?;
    let bus = Bus::connect(BusConfig::client(&args.session, &args.connect)?)?;
    let mut estimates = bus.publisher(Topic::EstimatorEstimate)?;
    let mut factors = bus.publisher(Topic::EstimatorFactors)?;
    let mut health = bus.publisher(Topic::NodeStatus(node.clone()))?;
    let sensors = bus.subscriber::<Sensors>(Topic::PlantSensors)?;
    let commands = bus.subscriber::<Command>(Topic::TrackerCommand)?;
    let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
    let _alive = bus.declare_alive(&node)?;
    if let StartOutcome::Stopped(_) = wait_for_start(
        &control,
        SENDER,
        Duration::from_secs_f64(args.start_timeout_s),
    )? {
        return Ok(());
    }
    let timeout = Duration::from_secs_f64(args.step_timeout_s);
    let mut cmds: BTreeMap<u64, Control<f64>> = BTreeMap::new();
    let mut next_k = 0u64;
    let mut coasted = 0u64;
    let stopped = |c: Option<SessionControl>| {
        matches!(
            c,
            Some(SessionControl {
                action: SessionAction::Stop { .. },
                ..
            })
        )
    };
    'run: loop {
        // The next frame.
        let deadline = Instant::now() + timeout;
        let frame = loop {
            if stopped(control.try_recv()?) {
                break 'run;
            }
            if Instant::now() >= deadline {
                bail!(
                    "estimator: no Sensors frame on plant/sensors for {} s (expected step {next_k})",
                    args.step_timeout_s
                );
            }
            if let Some(s) = sensors.recv_timeout(Duration::from_millis(20))? {
                if s.step >= next_k {
                    break s;
                }
            }
        };
        let k = frame.step;
        // The commands of steps next_k - 1 ..= k - 1.
        let need = |step: u64,
                    cmds: &mut BTreeMap<u64, Control<f64>>|
         -> anyhow::Result<Option<Control<f64>>> {
            let deadline = Instant::now() + timeout;
            loop {
                while let Some(c) = commands.try_recv()? {
                    cmds.insert(
                        c.step,
                        Control {
                            throttle: c.throttle,
                            alpha: c.alpha_rad,
                        },
                    );
                }
                if let Some(u) = cmds.get(&step) {
                    return Ok(Some(*u));
                }
                if args.realtime {
                    // The newest command at or before `step`, else the newest at all.
                    let u = cmds.range(..=step).next_back().or(cmds.iter().next_back());
                    return Ok(u.map(|(_, u)| *u));
                }
                if Instant::now() >= deadline {
                    bail!(
                        "estimator: no Command for step {step} on tracker/command within {} s",
                        args.step_timeout_s
                    );
                }
                if let Some(c) = commands.recv_timeout(Duration::from_millis(20))? {
                    cmds.insert(
                        c.step,
                        Control {
                            throttle: c.throttle,
                            alpha: c.alpha_rad,
                        },
                    );
                }
            }
        };
        // Missing frames: coast through them.
        for missing in next_k..k {
            let u = if missing == 0 {
                None
            } else {
                need(missing - 1, &mut cmds)?
            };
            est.update(&vehicle, None, u.as_ref());
            coasted += 1;
        }
        let u = if k == 0 {
            None
        } else {
            need(k - 1, &mut cmds)?
        };
        // Keep the newest command even when older than k − 1 (realtime holds it).
        let newest = cmds.keys().next_back().copied();
        cmds.retain(|&s, _| s + 1 >= k || Some(s) == newest);
        let y = measurement(&frame);
        if let Some(out) = est.update(&vehicle, Some(&y), u.as_ref()) {
            let (f, e) = messages(k, frame.header.sim_time_s, &out);
            factors.put(f)?;
            estimates.put(e)?;
        } else {
            tracing::warn!(k, "no valid frame yet; nothing published");
        }
        next_k = k + 1;
    }
    health.put(NodeStatus {
        header: Header::new(SENDER, 0.0),
        node: SENDER.into(),
        state: NodeState::Finished,
        dropped_messages: sensors.dropped() + commands.dropped() + control.dropped(),
        last_error: if coasted > 0 {
            format!("coasted through {coasted} missing frames")
        } else {
            String::new()
        },
    })?;
    Ok(())
}
