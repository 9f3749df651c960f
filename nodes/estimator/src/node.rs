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
//! Rejoining (`--rejoin`, a restart by the launcher mid-flight): the new estimator starts
//! from nothing — no observer state, factors back to nominal, RLS re-identifying them. It
//! ignores the frames queued before its liveliness token, then collects `--rejoin-window-s`
//! of frames and initialises the observer at the last one with the path angle the altitude
//! and velocity imply (sin θ = Δh / (v̄ Δt) over the window) instead of the launch value, and
//! publishes from there on. It answers each frame of the window with an `Initialising`
//! estimate (the measured values): the tracker holds its last command at those steps, and
//! knows from them that the estimator is back, so it waits for the first real estimate.
//!
//! Fault injection (`--drop-sensors F`): the share F of the Sensors frames is dropped on
//! receipt, frame k when a hash of (`--fault-seed`, k) falls below F — the same frames in
//! every run; the observer coasts through them as through frames that never arrived.

use crate::{EstimatorHealth, EstimatorOutput, EstimatorSettings, Measurement};
use anyhow::{bail, Context};
use ascent_model::dynamics::Control;
use ascent_model::Vehicle;
use ascent_msgs::bus::{wait_for_start, Bus, BusConfig, StartOutcome};
use ascent_msgs::keys::{NodeName, Topic};
use ascent_msgs::{
    Estimate, EstimatorStatus, Header, ModelFactors, NodeState, NodeStatus, Sensors, SessionAction,
    SessionControl,
};
use serde::Deserialize;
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
    /// How long to wait for the next sensor frame [s].
    #[arg(long, default_value_t = 30.0)]
    pub step_timeout_s: f64,
    /// Realtime mode: no lockstep retransmission (a frame seen again is not answered again,
    /// and a frame dropped by fault injection is lost in every copy).
    #[arg(long)]
    pub realtime: bool,
    /// Join a session already flying (a restart): do not wait for `Start`, initialise from
    /// the frames that arrive from now on.
    #[arg(long)]
    pub rejoin: bool,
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

/// Is frame `step` one of the `share` dropped by the fault injection with `seed`?
/// (splitmix64 of seed and step, as a fraction of 2^64.)
pub fn dropped_by_fault(seed: u64, step: u64, share: f64) -> bool {
    if share <= 0.0 {
        return false;
    }
    let mut z = seed ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z as f64) < share * (u64::MAX as f64)
}

/// The path angle [rad] two frames `dt` apart imply: sin θ = Δh / (v̄ dt), clamped.
pub fn path_angle_between(a: &Sensors, b: &Sensors) -> f64 {
    let dt = b.header.sim_time_s - a.header.sim_time_s;
    let v = 0.5 * (a.velocity_mps + b.velocity_mps);
    if !(dt > 0.0 && v > 0.0) {
        return 0.0;
    }
    ((b.altitude_m - a.altitude_m) / (v * dt))
        .clamp(-1.0, 1.0)
        .asin()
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

/// The command a frame reports as held over [t_{k−1}, t_k].
pub fn applied_command(s: &Sensors) -> Control<f64> {
    Control {
        throttle: s.throttle,
        alpha: s.alpha_rad,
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

/// A rejoining estimator's answer to a frame of its initialisation window: the measured
/// values, the path angle of the window so far, no disturbance, status `Initialising`
/// (nothing to fly on).
pub fn initialising_estimate(first: &Sensors, frame: &Sensors) -> Estimate {
    Estimate {
        header: Header::new(SENDER, frame.header.sim_time_s),
        step: frame.step,
        altitude_m: frame.altitude_m,
        velocity_mps: frame.velocity_mps,
        path_angle_rad: path_angle_between(first, frame),
        range_m: frame.range_m,
        mass_kg: frame.mass_kg,
        disturbance_v_mps2: 0.0,
        disturbance_theta_mps2: 0.0,
        status: EstimatorStatus::Initialising,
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
    let mut est = crate::Estimator::new(cfg.settings())?;
    let node = NodeName::new(SENDER)?;
    let bus = Bus::connect(BusConfig::client(&args.session, &args.connect)?)?;
    let mut estimates = bus.publisher(Topic::EstimatorEstimate)?;
    let mut factors = bus.publisher(Topic::EstimatorFactors)?;
    let mut health = bus.publisher(Topic::NodeStatus(node.clone()))?;
    let sensors = bus.subscriber::<Sensors>(Topic::PlantSensors)?;
    let control = bus.subscriber::<SessionControl>(Topic::SessionControl)?;
    let _alive = if args.rejoin {
        tracing::warn!("rejoining a session in flight: initialising from the next frames");
        while sensors.try_recv()?.is_some() {}
        bus.declare_alive(&node)?
    } else {
        let alive = bus.declare_alive(&node)?;
        if let StartOutcome::Stopped(_) = wait_for_start(
            &control,
            SENDER,
            Duration::from_secs_f64(args.start_timeout_s),
        )? {
            return Ok(());
        }
        alive
    };
    // Rejoining: the first frame of the initialisation window, until the observer starts.
    let mut window_start: Option<Sensors> = None;
    let mut initialising = args.rejoin;
    let mut dropped = 0u64;
    let mut lost_once: Option<u64> = None;
    let mut resent = 0u64;
    let timeout = Duration::from_secs_f64(args.step_timeout_s);
    let mut last_u: Option<Control<f64>> = None;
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
                // The fault: a frame lost on receipt. In lockstep only its first copy is lost
                // (the plant sends it again), in realtime every copy.
                if dropped_by_fault(args.fault_seed, s.step, args.drop_sensors)
                    && (args.realtime || lost_once != Some(s.step))
                {
                    lost_once = Some(s.step);
                    dropped += 1;
                    continue;
                }
                if s.step >= next_k {
                    break s;
                }
                // Lockstep retransmission: the plant sent the frame just answered again, so
                // an answer may have been lost; send it again (byte for byte).
                if !args.realtime && s.step + 1 == next_k {
                    factors.put_again()?;
                    if estimates.put_again()? {
                        resent += 1;
                    }
                }
            }
        };
        let k = frame.step;
        if initialising {
            // Rejoining: collect the window, then start the observer at its last frame.
            let first = window_start.get_or_insert_with(|| frame.clone());
            if frame.header.sim_time_s - first.header.sim_time_s + 1e-9 < args.rejoin_window_s {
                // Each frame of the window is answered, marked `Initialising`: the tracker
                // holds these steps and knows the estimator is back (no factors yet).
                estimates.put(initialising_estimate(first, &frame))?;
                next_k = k + 1;
                continue;
            }
            let theta = path_angle_between(first, &frame);
            tracing::warn!(
                t = frame.header.sim_time_s,
                theta_deg = theta.to_degrees(),
                "rejoined: observer initialised from the frames since t = {:.2} s",
                first.header.sim_time_s
            );
            let mut settings = cfg.settings();
            settings.initial_path_angle_rad = theta;
            est = crate::Estimator::new(settings)?;
            initialising = false;
            next_k = k;
        }
        // The command held over [t_{k−1}, t_k] is the one the frame's overloads were
        // measured under, as the frame reports it (actuator feedback). Frames that never
        // arrived are coasted through with the last one known.
        let u = (k > 0).then(|| applied_command(&frame));
        for _ in next_k..k {
            est.update(&vehicle, None, last_u.as_ref().or(u.as_ref()));
            coasted += 1;
        }
        last_u = u;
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
    if resent > 0 {
        tracing::info!(resent, "estimates sent again (lockstep retransmission)");
    }
    health.put(NodeStatus {
        header: Header::new(SENDER, 0.0),
        node: SENDER.into(),
        state: NodeState::Finished,
        dropped_messages: sensors.dropped() + control.dropped(),
        last_error: if coasted > 0 {
            format!(
                "coasted through {coasted} missing frames ({dropped} dropped by fault injection)"
            )
        } else {
            String::new()
        },
    })?;
    Ok(())
}
