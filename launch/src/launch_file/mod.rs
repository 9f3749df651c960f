//! Launch files: TOML, validated once, with errors that name the file, line and key.
//!
//! Every section and key, with an example, is in `docs/launch-file.md`. `[planner]` is the
//! planner's own `PlannerSettings`, read over its defaults; `[guidance]` sets its budget.
//! What launch and campaign files share is in [`config_file`]; the node roles in [`role`].

pub mod config_file;
pub mod role;

use ascent_model::vehicle::toml_key_line;
use ascent_model::{Bias, Vehicle};
use ascent_planner::horizon::{Budget, PlannerSettings};
use ascent_plant::{InitialOffset, PlantConfig, SensorNoise};
use config_file::ConfigError;
use role::{NodeRole, UnknownRole};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// Unreadable, not TOML, or a key with a bad value (file, line and key).
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{file}: vehicle: {error}")]
    Vehicle {
        file: PathBuf,
        error: ascent_model::ModelError,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    pub session: SessionSection,
    #[serde(default)]
    pub vehicle: VehicleSection,
    #[serde(default)]
    pub plant: PlantSection,
    pub script: Option<ScriptSection>,
    /// The planner's own settings (`[planner]`, all with defaults), except `budget`, which
    /// `[guidance]` sets.
    #[serde(default)]
    pub planner: PlannerSettings,
    /// Closed-loop guidance (used when there is no `[script]`).
    #[serde(default)]
    pub guidance: GuidanceSection,
    #[serde(default)]
    pub estimator: ascent_estimator::node::EstimatorConfig,
    #[serde(default)]
    pub tracker: ascent_tracker::node::TrackerConfig,
    #[serde(default)]
    pub bus: BusSection,
    /// How each node runs (`[nodes.<name>]`); built in (`ascent node <name>`) if absent.
    #[serde(default)]
    pub nodes: std::collections::BTreeMap<String, NodeSpec>,
    /// Fault injection (`[faults]`).
    #[serde(default)]
    pub faults: FaultsSection,
    /// The mission's success bounds (`[success]`): the flight's verdict.
    #[serde(default)]
    pub success: crate::outputs::verdict::SuccessBounds,
}

/// `[faults]`: faults the launcher injects into a bus session, for testing the guidance's
/// fallbacks. Node kills work in lockstep and realtime sessions; lost Sensors frames in both
/// (in lockstep the first copy of each is lost and the plant's retransmission recovers it,
/// `ascent_msgs::bus::RESEND_AFTER`); late references in realtime ones only.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FaultsSection {
    /// Nodes the launcher kills (SIGKILL) once the plant's simulated time passes `at_s`.
    #[serde(default)]
    pub kill: Vec<KillFault>,
    /// Share of the Sensors frames the estimator loses, in [0, 1): it drops each on receipt
    /// by a seeded hash of the frame's step (the same frames in every run) — in realtime
    /// every copy, in lockstep the first (the plant sends the frame again).
    #[serde(default)]
    pub drop_sensors: f64,
    /// Delay [s of simulated time] with which the tracker applies each regenerated reference
    /// after it arrived (the off-board reference, on board before take-off, is not delayed).
    #[serde(default)]
    pub delay_references_s: f64,
    /// Seed of the dropped frames; the session's seed if absent.
    pub seed: Option<u64>,
}

/// One `[faults] kill` entry.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KillFault {
    pub node: String,
    pub at_s: f64,
    /// How long the node stays down [s of simulated time] before its restart policy may
    /// start it again; `None`: at once. In lockstep the restart then lands at a defined step
    /// too (the plant's `back` barrier), so the whole fault has the same shape in every run.
    #[serde(default)]
    pub down_s: Option<f64>,
}

impl KillFault {
    /// Simulated time at which the node may be started again.
    pub fn restart_at_s(&self) -> Option<f64> {
        self.down_s.map(|d| self.at_s + d)
    }
}

impl FaultsSection {
    pub fn is_empty(&self) -> bool {
        self.kill.is_empty() && self.drop_sensors == 0.0 && self.delay_references_s == 0.0
    }
}

/// `[nodes.<name>]`: a node given as a command to spawn (any language; the launcher appends
/// `--session S --connect ENDPOINT --config FILE` and the node's schedule options, as for
/// the built-in node), or as external (started by someone else: the launcher only waits for
/// its liveliness token `ascent/<session>/alive/<name>`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Program and leading arguments, e.g. `["python3", "python/estimator_node.py"]`.
    pub command: Option<Vec<String>>,
    #[serde(default)]
    pub external: bool,
    /// What the launcher does when the node's process dies before the session ends
    /// (`never` if absent).
    pub restart: Option<RestartPolicy>,
    /// Restarts allowed with `restart = "on-failure"` (1..=10).
    #[serde(default = "one")]
    pub max_restarts: u32,
}

impl NodeSpec {
    pub fn restart_policy(&self) -> RestartPolicy {
        self.restart.unwrap_or_default()
    }
}

/// `[nodes.<name>] restart`: the launcher's restart policy for one node.
///
/// - `never` (default): a node that dies ends the session with its name, exit code and last
///   log lines — unless the launcher killed it itself (`[faults] kill`): then the session
///   goes on without it and the other nodes' fallbacks act.
/// - `on-failure`: a node that dies (non-zero exit or a signal) before the session ends is
///   spawned again with `--rejoin` (it joins mid-flight without waiting for `Start`), at most
///   `max_restarts` times. Built-in planner and estimator only: the plant owns simulated
///   time, a restarted tracker would have no reference, and a `command` node would have to
///   implement `--rejoin`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    #[default]
    Never,
    OnFailure,
}

/// `[bus]`: the embedded router's security.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSection {
    /// TLS on the embedded router: it listens on `tls/127.0.0.1:PORT` with a certificate the
    /// launcher makes at session start (a fresh CA and a server certificate for 127.0.0.1
    /// and localhost, in `<run>/tls/`), and every node connects with TLS, verifying the
    /// router against that CA. Embedded router only. Default off.
    #[serde(default)]
    pub tls: bool,
    /// User/password authentication of every node (fresh random passwords per session,
    /// given to the spawned nodes in their environment) and Zenoh access control on the
    /// router: each node may publish only its own keys (`ascent_msgs::acl`). Embedded
    /// router only. Default off.
    #[serde(default)]
    pub access_control: bool,
}

/// `[guidance]`: regeneration on/off and its schedule (paper: T_r = 5 s).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GuidanceSection {
    #[serde(default = "yes")]
    pub regeneration: bool,
    #[serde(default = "default_period")]
    pub period_s: f64,
    #[serde(default = "one_f")]
    pub delay_s: f64,
    /// Early first regeneration [s] (see `ascent_planner::schedule::Schedule`).
    pub first_s: Option<f64>,
    /// Deadline-faithful regenerations (`ascent_planner::horizon::Budget`): each one ends
    /// within `budget_s` (in realtime budget_s / speed of wall time less
    /// [`BUS_ALLOWANCE_S`]; in lockstep and in-process the work it buys on the reference
    /// machine), and a lockstep plan comes into force when its work would have delivered
    /// it in realtime, after t_r + d if it needs longer (then it is counted late).
    /// `false`: no budget beyond the iteration limits, every plan in force at t_r + d.
    #[serde(default = "yes")]
    pub deadline: bool,
    /// The solve budget of one regeneration [s]; default `delay_s`, so that every plan is
    /// in force by its deadline t_r + d. Up to `period_s`: a plan may then be late but is
    /// still flown.
    pub budget_s: Option<f64>,
    /// Reference QP iterations per second of the flight computer a work budget stands for
    /// (lockstep, in-process): what `budget_s` buys, and when a plan's work would have
    /// delivered it. Default `ascent_planner::horizon::REFERENCE_WORK_PER_S`; `ascent bench
    /// plan` prints a machine's.
    pub work_per_s: Option<f64>,
    /// Each regeneration plans from the state predicted at t_r + d, where its plan comes
    /// into force, instead of from t_r (`RecedingPlanner::delayed_request`).
    #[serde(default = "yes")]
    pub predict_delay: bool,
    /// A regeneration its budget cut short goes on with its carried work in the idle time
    /// up to the next one's due time, less [`IDLE_MARGIN_S`]
    /// (`RecedingPlanner::advance_carried`), so that the next one starts from its optimum.
    #[serde(default = "yes")]
    pub idle_advance: bool,
}

impl GuidanceSection {
    /// The solve budget of one regeneration [s] and the key it comes from.
    pub fn budget(&self) -> (f64, &'static str) {
        match self.budget_s {
            Some(b) => (b, "budget_s"),
            None => (self.delay_s, "delay_s"),
        }
    }

    /// The work rate a work budget is bought at [reference QP iterations / s].
    pub fn work_per_s(&self) -> f64 {
        self.work_per_s
            .unwrap_or(ascent_planner::horizon::REFERENCE_WORK_PER_S)
    }
}

/// The wall time a reference needs on the bus, kept out of a realtime deadline: the
/// realtime pacing check's bound on the sample latency p99 ([`crate::session::pacing`]).
pub const BUS_ALLOWANCE_S: f64 = 0.05;

/// The idle time's margin before the next regeneration is due [s]: its last QP is not
/// interrupted, and the next request must find the planner free.
pub const IDLE_MARGIN_S: f64 = 0.5;

fn yes() -> bool {
    true
}
fn default_period() -> f64 {
    5.0
}
fn one_f() -> f64 {
    1.0
}

impl Default for GuidanceSection {
    fn default() -> Self {
        GuidanceSection {
            regeneration: true,
            period_s: default_period(),
            delay_s: one_f(),
            first_s: None,
            deadline: true,
            budget_s: None,
            work_per_s: None,
            predict_delay: true,
            idle_advance: true,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every node its own process on the bus; the plant waits for each command.
    Lockstep,
    /// The same libraries stepped in one process, no bus (fast; campaigns).
    Inprocess,
    /// Every node its own process; the plant paces simulated time at `speed` × wall time and
    /// never waits; references apply when they arrive (the planner's real latency).
    Realtime,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionSection {
    pub name: String,
    #[serde(default = "default_mode")]
    pub mode: Mode,
    pub duration_s: f64,
    #[serde(default = "default_step")]
    pub step_s: f64,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_timeout")]
    pub step_timeout_s: f64,
    /// Realtime mode: simulated seconds per wall-clock second.
    #[serde(default = "one_f")]
    pub speed: f64,
    /// Bus sessions: the built-in nodes as tasks of one process on one Zenoh session
    /// (`ascent nodes`), rather than a process each. Over the bus all the same.
    #[serde(default)]
    pub one_process: bool,
}

fn default_mode() -> Mode {
    Mode::Lockstep
}
fn default_step() -> f64 {
    0.01
}
fn default_timeout() -> f64 {
    10.0
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSection {
    pub path: Option<PathBuf>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    #[serde(default = "one")]
    pub substeps: u32,
    #[serde(default)]
    pub bias: Bias,
    /// A change of the biases in flight (`ascent_plant::BiasChange`).
    #[serde(default)]
    pub bias_change: Option<ascent_plant::BiasChange>,
    #[serde(default)]
    pub noise: SensorNoise,
    #[serde(default)]
    pub initial_offset: InitialOffset,
    /// When the tracker's liveliness token disappears, the plant holds the last command for
    /// this long [s of simulated time], then ends the session (a tracker that came back
    /// within it is waited for again).
    #[serde(default = "default_tracker_loss_hold")]
    pub tracker_loss_hold_s: f64,
}

fn default_tracker_loss_hold() -> f64 {
    1.0
}

fn one() -> u32 {
    1
}

impl Default for PlantSection {
    fn default() -> Self {
        PlantSection {
            substeps: 1,
            bias: Bias::default(),
            bias_change: None,
            noise: SensorNoise::default(),
            initial_offset: InitialOffset::default(),
            tracker_loss_hold_s: default_tracker_loss_hold(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptSection {
    /// [t_s, throttle, alpha_deg] breakpoints, strictly increasing in t.
    pub points: Vec<[f64; 3]>,
}

/// A validated launch file with its vehicle loaded.
#[derive(Debug, Clone)]
pub struct Launch {
    pub file: PathBuf,
    pub spec: LaunchFile,
    pub vehicle_path: Option<PathBuf>,
    pub vehicle: Vehicle,
}

impl Launch {
    pub fn load(file: &Path) -> Result<Self, LaunchError> {
        let text = config_file::read(file)?;
        Self::parse(file, &text)
    }

    pub fn parse(file: &Path, text: &str) -> Result<Self, LaunchError> {
        // The typed parse refuses unknown keys and wrong types with their lines; `[planner]`
        // is then read again over the planner's defaults (`planner_over_defaults`).
        let mut spec: LaunchFile = config_file::parse(file, text)?;
        spec.planner = planner_over_defaults(file, text)?;
        let invalid = |section: &str, key: &str, message: String| -> LaunchError {
            config_file::invalid(file, text, section, key, message).into()
        };
        // In this order: a file with several errors reports the first of them.
        validate_session(&spec.session, &invalid)?;
        validate_plant(&spec, file, text)?;
        validate_script(&spec, &invalid)?;
        validate_planner(&spec, file, text, &invalid)?;
        validate_nodes(&spec, &invalid)?;
        validate_tracker_loss_hold(&spec, &invalid)?;
        validate_faults(&spec, &invalid)?;
        validate_success_and_bus(&spec, &invalid)?;
        validate_one_process(&spec, &invalid)?;
        validate_guidance(&spec, file, text, &invalid)?;
        validate_node_settings(&spec, file, text)?;
        let (vehicle_path, vehicle) = load_vehicle(&spec, file)?;
        Ok(Launch {
            file: file.to_path_buf(),
            spec,
            vehicle_path,
            vehicle,
        })
    }

    /// `ascent run --one-process`: `[session] one_process` set from the command line, refused
    /// as the key would be.
    pub fn share_one_process(&mut self) -> anyhow::Result<()> {
        if let Some(why) = one_process_conflict(&self.spec) {
            anyhow::bail!("--one-process with {}: {why}", self.file.display());
        }
        self.spec.session.one_process = true;
        Ok(())
    }

    /// The plant's settings for this launch.
    pub fn plant_config(&self) -> PlantConfig {
        let s = &self.spec.session;
        let (phi0, alpha0) = self.script().map(|sc| sc.at(0.0)).unwrap_or((0.0, 0.0));
        PlantConfig {
            step_s: s.step_s,
            substeps: self.spec.plant.substeps,
            duration_s: s.duration_s,
            bias: self.spec.plant.bias,
            bias_change: self.spec.plant.bias_change,
            noise: self.spec.plant.noise,
            seed: s.seed,
            initial_throttle: phi0,
            initial_alpha_deg: alpha0,
            initial_offset: self.spec.plant.initial_offset,
        }
    }

    /// The planner's settings: `[planner]` with the budget and the delay prediction of
    /// `[guidance]`. The deadline of a regeneration ([`GuidanceSection::deadline`]) is wall
    /// time in realtime sessions and work in lockstep and in-process ones, whose results
    /// must not depend on the machine.
    pub fn planner_settings(&self) -> PlannerSettings {
        let g = &self.spec.guidance;
        let (b, _) = g.budget();
        let budget = match self.spec.session.mode {
            _ if !g.deadline => Budget::default(),
            Mode::Realtime => Budget {
                wall_s: Some(b / self.spec.session.speed - BUS_ALLOWANCE_S),
                ..Budget::default()
            },
            Mode::Lockstep | Mode::Inprocess => Budget::work_for(b, g.work_per_s()),
        };
        let mut settings = PlannerSettings {
            budget,
            delay_prediction_s: if g.predict_delay { g.delay_s } else { 0.0 },
            ..self.spec.planner
        };
        // A factor jump's coarse answer is flown until the next regeneration's plan comes
        // into force, T_r + d later (0 in the launch file keeps it off).
        let c = &mut settings.continuation;
        if c.jump_coarse_answer_s > 0.0 {
            c.jump_coarse_answer_s = g.period_s + g.delay_s;
        }
        let idle_budget = g
            .idle_advance
            .then(|| {
                let speed = match self.spec.session.mode {
                    Mode::Realtime => self.spec.session.speed,
                    Mode::Lockstep | Mode::Inprocess => 1.0,
                };
                ascent_planner::horizon::idle_budget(&settings, g.period_s, b, speed, IDLE_MARGIN_S)
            })
            .flatten();
        PlannerSettings {
            idle_budget,
            ..settings
        }
    }

    /// The regeneration schedule, `None` when regeneration is off.
    pub fn schedule(&self) -> Option<ascent_planner::schedule::Schedule> {
        let g = &self.spec.guidance;
        g.regeneration
            .then_some(ascent_planner::schedule::Schedule {
                period_s: g.period_s,
                delay_s: g.delay_s,
                first_s: g.first_s,
            })
    }

    /// The schedule as the summary and Figure 6 show it, with the solve budget.
    pub fn schedule_summary(&self) -> Option<crate::outputs::summary::ScheduleSummary> {
        let g = &self.spec.guidance;
        self.schedule()
            .map(|s| crate::outputs::summary::ScheduleSummary {
                period_s: s.period_s,
                delay_s: s.delay_s,
                budget_s: g.deadline.then(|| g.budget().0),
            })
    }

    /// The in-process closed loop of this launch file.
    pub fn loop_config(&self) -> crate::session::in_process::LoopConfig {
        let estimator = self.spec.estimator.settings();
        let mut tracker = self.spec.tracker.settings();
        tracker.step_s = self.spec.session.step_s;
        crate::session::in_process::LoopConfig {
            plant: self.plant_config(),
            estimator: ascent_estimator::EstimatorSettings {
                eso: ascent_estimator::EsoSettings {
                    step_s: self.spec.session.step_s,
                    ..estimator.eso
                },
                ..estimator
            },
            tracker,
            planner: self.planner_settings(),
            regeneration: self.schedule(),
        }
    }

    pub fn script(&self) -> Option<Script> {
        self.spec.script.as_ref().map(|s| Script {
            points: s.points.clone(),
        })
    }
}

/// `[session]`: a name usable in key expressions, positive times and speed.
fn validate_session(
    s: &SessionSection,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    if s.name.is_empty()
        || !s
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(invalid(
            "session",
            "name",
            format!("`{}`: use letters, digits, `-` and `_`", s.name),
        ));
    }
    for (key, v) in [
        ("duration_s", s.duration_s),
        ("step_s", s.step_s),
        ("step_timeout_s", s.step_timeout_s),
        ("speed", s.speed),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                "session",
                key,
                format!("must be a positive number, found {v}"),
            ));
        }
    }
    Ok(())
}

/// `[plant]` through the plant's own validation.
fn validate_plant(spec: &LaunchFile, file: &Path, text: &str) -> Result<(), LaunchError> {
    let s = &spec.session;
    let plant = PlantConfig {
        step_s: s.step_s,
        substeps: spec.plant.substeps,
        duration_s: s.duration_s,
        bias: spec.plant.bias,
        bias_change: spec.plant.bias_change,
        noise: spec.plant.noise,
        seed: s.seed,
        initial_throttle: 0.0,
        initial_alpha_deg: 0.0,
        initial_offset: spec.plant.initial_offset,
    };
    plant
        .validate()
        .map_err(|e| setting_invalid(file, text, "plant", e))?;
    Ok(())
}

/// `[script]`: at least one point, finite, in strictly increasing time.
fn validate_script(
    spec: &LaunchFile,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    if let Some(script) = &spec.script {
        if script.points.is_empty() {
            return Err(invalid(
                "script",
                "points",
                "needs at least one [t_s, throttle, alpha_deg] point".into(),
            ));
        }
        for (i, p) in script.points.iter().enumerate() {
            if !p.iter().all(|v| v.is_finite()) {
                return Err(invalid(
                    "script",
                    "points",
                    format!("point {i} is not finite: {p:?}"),
                ));
            }
            if i > 0 && p[0] <= script.points[i - 1][0] {
                return Err(invalid(
                    "script",
                    "points",
                    format!(
                        "point {i}: time {} not after {}",
                        p[0],
                        script.points[i - 1][0]
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// `[planner]`: no budget of its own (`[guidance]` sets it), and the planner's validation.
fn validate_planner(
    spec: &LaunchFile,
    file: &Path,
    text: &str,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    if planner_sets(text, "budget") {
        return Err(invalid(
            "planner",
            "budget",
            "is set by [guidance] deadline, budget_s and work_per_s (wall time in realtime, work in lockstep and in-process)".into(),
        ));
    }
    if planner_sets(text, "idle_budget") {
        return Err(invalid(
            "planner",
            "idle_budget",
            "is set by [guidance] idle_advance, period_s and budget_s".into(),
        ));
    }
    if planner_sets(text, "delay_prediction_s") {
        return Err(invalid(
            "planner",
            "delay_prediction_s",
            "is set by [guidance] predict_delay and delay_s".into(),
        ));
    }
    // Sessions set it to T_r + d; a launch file may only turn the coarse answer off.
    let answer_s = spec.planner.continuation.jump_coarse_answer_s;
    if planner_sets(text, "continuation.jump_coarse_answer_s") && answer_s != 0.0 {
        let e = ascent_model::SettingError::new(
            "continuation.jump_coarse_answer_s",
            format!(
                "is set by [guidance] period_s and delay_s (T_r + d); only 0, which turns the coarse answer off, may be given, found {answer_s}"
            ),
        );
        return Err(setting_invalid(file, text, "planner", e));
    }
    spec.planner
        .validate()
        .map_err(|e| setting_invalid(file, text, "planner", e))?;
    Ok(())
}

/// `[nodes.<name>]`: a known role, a command or external (or a restart policy), and a
/// restart only where the node supports one.
fn validate_nodes(
    spec: &LaunchFile,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    for (name, n) in &spec.nodes {
        let role: NodeRole = name.parse().map_err(|e: UnknownRole| {
            invalid(&format!("nodes.{name}"), "command", e.to_string())
        })?;
        let section = format!("nodes.{name}");
        match (&n.command, n.external) {
            (Some(c), false) if !c.is_empty() => {}
            (None, true) => {}
            (None, false) if n.restart.is_some() => {}
            _ => {
                return Err(invalid(
                    &section,
                    if n.external { "external" } else { "command" },
                    "give either a non-empty `command` or `external = true` (or, for the built-in node, a `restart` policy)".into(),
                ))
            }
        }
        if !(1..=10).contains(&n.max_restarts) {
            return Err(invalid(
                &section,
                "max_restarts",
                format!("must be within 1..=10, found {}", n.max_restarts),
            ));
        }
        if n.restart_policy() == RestartPolicy::OnFailure {
            let why = match role {
                _ if n.external => Some("an external node is not started by the launcher"),
                _ if n.command.is_some() => Some("a `command` node does not implement `--rejoin`"),
                NodeRole::Plant => Some("the plant owns simulated time and the truth"),
                NodeRole::Tracker => Some("a restarted tracker would have no reference to fly"),
                NodeRole::Estimator | NodeRole::Planner => None,
            };
            if let Some(why) = why {
                return Err(invalid(
                    &section,
                    "restart",
                    format!("`{name}` cannot be restarted: {why} (planner and estimator can)"),
                ));
            }
        }
    }
    Ok(())
}

/// `[plant] tracker_loss_hold_s`.
fn validate_tracker_loss_hold(
    spec: &LaunchFile,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    if !(spec.plant.tracker_loss_hold_s.is_finite() && spec.plant.tracker_loss_hold_s >= 0.0) {
        return Err(invalid(
            "plant",
            "tracker_loss_hold_s",
            format!(
                "must be a number >= 0, found {}",
                spec.plant.tracker_loss_hold_s
            ),
        ));
    }
    Ok(())
}

/// `[success]` bounds, and one router security at a time in `[bus]`.
fn validate_success_and_bus(
    spec: &LaunchFile,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    if let Some((key, v)) = spec.success.invalid_key() {
        return Err(invalid(
            "success",
            key,
            format!("must be a positive bound, found {v}"),
        ));
    }
    if spec.bus.tls && spec.bus.access_control {
        return Err(invalid(
            "bus",
            "tls",
            "tls and access_control cannot be combined yet (one router security at a time)".into(),
        ));
    }
    Ok(())
}

/// `[session] one_process`: a bus session whose built-in nodes need no process or identity
/// of their own (no kill, no restart, no per-node credentials).
fn validate_one_process(
    spec: &LaunchFile,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    if !spec.session.one_process {
        return Ok(());
    }
    match one_process_conflict(spec) {
        Some(why) => Err(invalid("session", "one_process", why)),
        None => Ok(()),
    }
}

/// Why the built-in nodes of `spec` cannot share one process, if they cannot.
fn one_process_conflict(spec: &LaunchFile) -> Option<String> {
    let builtin = |name: &str| {
        spec.nodes
            .get(name)
            .is_none_or(|n| !n.external && n.command.is_none())
    };
    if spec.session.mode == Mode::Inprocess {
        return Some(
            "mode = \"inprocess\" has no nodes: it steps the libraries without the bus".into(),
        );
    }
    if spec.bus.access_control {
        return Some("[bus] access_control gives each node credentials of its own, and the nodes of one process share one session".into());
    }
    if let Some(k) = spec.faults.kill.iter().find(|k| builtin(&k.node)) {
        return Some(format!(
            "[faults] kill `{}`: a node of the shared process has no process of its own to kill",
            k.node
        ));
    }
    spec.nodes
        .iter()
        .find(|(name, n)| builtin(name) && n.restart_policy() == RestartPolicy::OnFailure)
        .map(|(name, _)| {
            format!("[nodes.{name}] restart: a node of the shared process has no process of its own to restart")
        })
}

/// `[guidance]` of a closed loop that regenerates: the schedule, and a budget that leaves
/// time to solve and fits the period.
fn validate_guidance(
    spec: &LaunchFile,
    file: &Path,
    text: &str,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    let g = &spec.guidance;
    if spec.script.is_none() && g.regeneration {
        if let Err(e) = (ascent_planner::schedule::Schedule {
            period_s: g.period_s,
            delay_s: g.delay_s,
            first_s: g.first_s,
        })
        .validate()
        {
            return Err(setting_invalid(file, text, "guidance", e));
        }
        let (budget, budget_key) = g.budget();
        let wall = if spec.session.mode == Mode::Realtime {
            budget / spec.session.speed
        } else {
            budget
        };
        if g.deadline && !(wall > BUS_ALLOWANCE_S) {
            return Err(invalid(
                "guidance",
                budget_key,
                format!(
                    "a budget of {wall} s of wall time ({budget_key} / speed) leaves no time to solve: the bus alone needs {BUS_ALLOWANCE_S} s"
                ),
            ));
        }
        let rate = g.work_per_s();
        if !(rate.is_finite() && rate > 0.0) {
            return Err(invalid(
                "guidance",
                "work_per_s",
                format!("must be positive (reference QP iterations per second), found {rate}"),
            ));
        }
        if budget > g.period_s {
            return Err(invalid(
                "guidance",
                budget_key,
                format!(
                    "must not exceed period_s ({} s), by which the next regeneration is due; found {budget}",
                    g.period_s
                ),
            ));
        }
        if g.delay_s >= g.period_s {
            return Err(invalid(
                "guidance",
                "delay_s",
                format!(
                    "must be below period_s ({} s), found {}",
                    g.period_s, g.delay_s
                ),
            ));
        }
    }
    Ok(())
}

/// `[tracker]` and `[estimator]` through their libraries' validation.
fn validate_node_settings(spec: &LaunchFile, file: &Path, text: &str) -> Result<(), LaunchError> {
    if let Err(e) = spec.tracker.settings().validate() {
        return Err(setting_invalid(file, text, "tracker", e));
    }
    if let Err(e) = ascent_estimator::Estimator::new(spec.estimator.settings()) {
        return Err(setting_invalid(file, text, "estimator", e));
    }
    Ok(())
}

/// `[vehicle] path` (relative to the launch file), or the default vehicle.
fn load_vehicle(spec: &LaunchFile, file: &Path) -> Result<(Option<PathBuf>, Vehicle), LaunchError> {
    let vehicle_path = spec
        .vehicle
        .path
        .as_ref()
        .map(|p| file.parent().unwrap_or(Path::new(".")).join(p));
    let vehicle = match &vehicle_path {
        Some(p) => Vehicle::load(p).map_err(|error| LaunchError::Vehicle {
            file: file.to_path_buf(),
            error,
        })?,
        None => Vehicle::default_vehicle(),
    };
    Ok((vehicle_path, vehicle))
}

/// The error for a setting of `[section]` that its settings' `validate` refused, at the
/// setting's line. A nested key (`cold.penalty`, `bias.density`) may be written in its own
/// table (`[planner.cold]`), as a dotted key or in an inline table (`cold = { ... }`).
fn setting_invalid(
    file: &Path,
    text: &str,
    section: &str,
    e: ascent_model::SettingError,
) -> LaunchError {
    let parts: Vec<&str> = e.key.split('.').collect();
    // Deepest table first: `penalty` in `[planner.cold]`, then `cold.penalty` in `[planner]`.
    let spelt = (0..parts.len()).rev().map(|i| {
        let table = std::iter::once(section)
            .chain(parts[..i].iter().copied())
            .collect::<Vec<_>>()
            .join(".");
        (table, parts[i..].join("."))
    });
    // Then the line that opens an inline table holding it: `cold = { ... }` in `[planner]`.
    let inline = (1..parts.len()).rev().map(|i| {
        let table = std::iter::once(section)
            .chain(parts[..i - 1].iter().copied())
            .collect::<Vec<_>>()
            .join(".");
        (table, parts[i - 1].to_string())
    });
    let line = spelt
        .chain(inline)
        .map(|(table, key)| toml_key_line(text, &table, &key))
        .find(|&l| l > 0)
        .unwrap_or_else(|| config_file::line_of(text, section, parts[0]));
    LaunchError::Config(ConfigError::Invalid {
        file: file.to_path_buf(),
        line,
        key: format!("{section}.{}", e.key),
        message: e.message,
    })
}

/// `[planner]` as the planner's settings with every key the file leaves out at its value in
/// `PlannerSettings::default()`, inside nested tables too. Serde's `default` takes a nested
/// table's missing keys from its own type's default instead, so a `[planner.warm]` with one
/// key would quietly reset the other warm settings to those of the cold solve.
fn planner_over_defaults(file: &Path, text: &str) -> Result<PlannerSettings, ConfigError> {
    let failed = |message: String| ConfigError::Parse {
        file: file.to_path_buf(),
        message,
    };
    let mut settings = toml::Value::try_from(PlannerSettings::default())
        .map_err(|e| failed(format!("[planner] defaults: {e}")))?;
    let table: toml::Table = toml::from_str(text).map_err(|e| failed(e.to_string()))?;
    if let (toml::Value::Table(base), Some(toml::Value::Table(given))) =
        (&mut settings, table.get("planner"))
    {
        merge(base, given);
    }
    settings
        .try_into()
        .map_err(|e| failed(format!("[planner]: {e}")))
}

/// `over` laid onto `base`, table by table: a key `over` gives replaces `base`'s, except that
/// two tables are merged.
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

/// Whether the launch file sets `[planner] <key>` (a dotted key reaches into nested tables)
/// where `[guidance]` owns it: taking it silently would leave a value the session then
/// replaces.
fn planner_sets(text: &str, key: &str) -> bool {
    let Ok(t) = toml::from_str::<toml::Table>(text) else {
        return false;
    };
    let mut value = t.get("planner");
    for part in key.split('.') {
        value = value.and_then(|v| v.as_table()?.get(part));
    }
    value.is_some()
}

/// `[faults]`: node names, times within the flight, shares and delays; message faults only in
/// realtime sessions.
fn validate_faults(
    spec: &LaunchFile,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    let f = &spec.faults;
    for k in &f.kill {
        validate_kill(spec, k, invalid)?;
    }
    if !(f.drop_sensors.is_finite() && (0.0..1.0).contains(&f.drop_sensors)) {
        return Err(invalid(
            "faults",
            "drop_sensors",
            format!("must be within [0, 1), found {}", f.drop_sensors),
        ));
    }
    if !(f.delay_references_s.is_finite() && f.delay_references_s >= 0.0) {
        return Err(invalid(
            "faults",
            "delay_references_s",
            format!("must be a number >= 0, found {}", f.delay_references_s),
        ));
    }
    if f.delay_references_s > 0.0 && spec.session.mode != Mode::Realtime {
        return Err(invalid(
            "faults",
            "delay_references_s",
            "late references need [session] mode = \"realtime\": in lockstep a reference applies at t_r + d by design".into(),
        ));
    }
    if f.drop_sensors > 0.0 && spec.session.mode == Mode::Inprocess {
        return Err(invalid(
            "faults",
            "drop_sensors",
            "message faults need a bus session (lockstep or realtime), not in-process stepping"
                .into(),
        ));
    }
    Ok(())
}

/// One `[[faults.kill]]`: a node the launcher started, other than the plant, killed within
/// the flight; `down_s` only for a node that restarts.
fn validate_kill(
    spec: &LaunchFile,
    k: &KillFault,
    invalid: &dyn Fn(&str, &str, String) -> LaunchError,
) -> Result<(), LaunchError> {
    let role: NodeRole = k
        .node
        .parse()
        .map_err(|e: UnknownRole| invalid("faults", "kill", e.to_string()))?;
    if role == NodeRole::Plant {
        return Err(invalid(
            "faults",
            "kill",
            "the plant cannot be killed: it owns simulated time (kill estimator, tracker or planner)".into(),
        ));
    }
    if spec.nodes.get(&k.node).is_some_and(|n| n.external) {
        return Err(invalid(
            "faults",
            "kill",
            format!(
                "`{}` is external: the launcher has no process to kill",
                k.node
            ),
        ));
    }
    if let Some(d) = k.down_s {
        let restarts = spec
            .nodes
            .get(&k.node)
            .is_some_and(|n| n.restart_policy() == RestartPolicy::OnFailure);
        if !restarts {
            return Err(invalid(
                "faults",
                "kill",
                format!(
                    "{}: down_s is the time before the restart, but [nodes.{}] restart is not \"on-failure\"",
                    k.node, k.node
                ),
            ));
        }
        if !(d.is_finite() && d > 0.0 && k.at_s + d < spec.session.duration_s) {
            return Err(invalid(
                "faults",
                "kill",
                format!(
                    "{}: down_s must be > 0 and end within duration_s = {}, found {d}",
                    k.node, spec.session.duration_s
                ),
            ));
        }
    }
    if !(k.at_s.is_finite() && k.at_s > 0.0 && k.at_s < spec.session.duration_s) {
        return Err(invalid(
            "faults",
            "kill",
            format!(
                "{}: at_s must be within (0, duration_s = {}), found {}",
                k.node, spec.session.duration_s, k.at_s
            ),
        ));
    }
    Ok(())
}

/// Piecewise-linear open-loop command profile, held constant outside its breakpoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    pub points: Vec<[f64; 3]>,
}

impl Script {
    /// (throttle, alpha_deg) at time t.
    pub fn at(&self, t: f64) -> (f64, f64) {
        let p = &self.points;
        if t <= p[0][0] {
            return (p[0][1], p[0][2]);
        }
        for w in p.windows(2) {
            if t <= w[1][0] {
                let r = (t - w[0][0]) / (w[1][0] - w[0][0]);
                return (
                    w[0][1] + r * (w[1][1] - w[0][1]),
                    w[0][2] + r * (w[1][2] - w[0][2]),
                );
            }
        }
        let last = p[p.len() - 1];
        (last[1], last[2])
    }
}
