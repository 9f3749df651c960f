//! The scripted open-loop session (a launch file with a `[script]`): the plant runs as its own
//! process on the bus, and the launcher itself answers each `Sensors(k)` with the script's
//! command, so every sample crosses the bus without the other nodes. It is set up as the
//! guidance session is ([`super::setup`]: run folder, bus, node command line, liveliness).

use crate::launch_file::{Launch, RestartPolicy, Script};
use crate::session::setup;
use crate::session::supervisor::{SpawnSpec, Supervised};
use anyhow::{bail, Context};
use ascent_msgs::bus::{BusConfig, Mode, TypedPublisher, TypedSubscriber};
use ascent_msgs::keys::{SessionName, Topic};
use ascent_msgs::{
    Command, Header, PlantDone, Sensors, SessionAction, SessionControl, TrackerStatus, Truth,
};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How to run a session.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The executable whose `node <name>` subcommand runs each node (default: this one).
    pub node_exe: Option<PathBuf>,
    /// Run folder; `runs/<session>` if omitted.
    pub out_dir: Option<PathBuf>,
    /// Router endpoint to attach to instead of opening the embedded router.
    pub connect: Option<String>,
    /// How long to wait for the nodes' liveliness tokens.
    pub startup_timeout: Duration,
    /// Print progress to stderr.
    pub progress: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            node_exe: None,
            out_dir: None,
            connect: None,
            startup_timeout: Duration::from_secs(30),
            progress: false,
        }
    }
}

/// Final figures of a session (written as `summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub session: String,
    pub completed: bool,
    pub end_reason: String,
    pub steps: u64,
    pub final_time_s: f64,
    pub final_altitude_m: f64,
    pub final_velocity_mps: f64,
    pub final_path_angle_deg: f64,
    pub final_mach: f64,
    pub final_mass_kg: f64,
    pub fuel_used_kg: f64,
    pub max_dynamic_pressure_pa: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    pub run_dir: PathBuf,
}

/// Run the session a launch file describes and write its run folder.
pub fn run_session(launch: &Launch, opts: &RunOptions) -> anyhow::Result<RunSummary> {
    let spec = &launch.spec;
    let name = spec.session.name.clone();
    let script = launch
        .script()
        .context("this launch file has no [script]: the scripted open-loop session needs one (the closed loop runs through `ascent run`)")?;
    let run_dir = opts
        .out_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&name));
    setup::create_run_folder(&run_dir)?;
    let plant_toml = setup::write_run_file(
        &run_dir,
        "plant.toml",
        toml::to_string(&launch.plant_config())?,
    )?;

    // The bus: embedded router on a free loopback port, or the given one.
    let session = SessionName::new(name.as_str())?;
    let router = BusConfig::new(session.clone()).mode(Mode::Router);
    let (bus, endpoint) = setup::open_bus(session, opts.connect.as_deref(), router, "tcp")?;
    let mut open_loop = OpenLoop {
        sensors: bus.subscriber::<Sensors>(Topic::PlantSensors)?,
        truth: bus.subscriber::<Truth>(Topic::PlantTruth)?,
        done: bus.subscriber::<PlantDone>(Topic::PlantDone)?,
        commands: bus.publisher(Topic::TrackerCommand)?,
        control: bus.publisher(Topic::SessionControl)?,
        last_truth: None,
        max_q: 0.0,
    };

    let mut plant = start_plant(launch, opts, &run_dir, &endpoint, &plant_toml)?;
    let watch = bus.watch_alive()?;
    let deadline = Instant::now() + opts.startup_timeout;
    let missing =
        setup::wait_for_liveliness(&watch, &["plant"], deadline, || plant.poll(0.0).map(|_| ()))?;
    if !missing.is_empty() {
        bail!(
            "node `plant` did not show its liveliness token within {:?}",
            opts.startup_timeout
        );
    }

    let mut csv = truth_csv(&run_dir)?;
    let wall = Instant::now();
    let end = open_loop.fly(&script, &mut plant, &mut csv, spec, opts.progress)?;
    let wall_s = wall.elapsed().as_secs_f64();
    open_loop.control.put(SessionControl {
        header: Header::new("launcher", end.final_time_s),
        action: SessionAction::Stop {
            reason: "session over".into(),
        },
    })?;
    csv.flush()?;
    if opts.progress {
        eprintln!();
    }
    plant.finish(Duration::from_secs(10));
    write_summary(launch, run_dir, &end, &open_loop, wall_s)
}

/// `summary.json`: the plant's end and its last frame.
fn write_summary(
    launch: &Launch,
    run_dir: PathBuf,
    end: &PlantDone,
    open_loop: &OpenLoop,
    wall_s: f64,
) -> anyhow::Result<RunSummary> {
    let t = open_loop
        .last_truth
        .as_ref()
        .context("no Truth frame was received from the plant")?;
    let summary = RunSummary {
        session: launch.spec.session.name.clone(),
        completed: end.reason.starts_with("duration"),
        end_reason: end.reason.clone(),
        steps: end.steps,
        final_time_s: end.final_time_s,
        final_altitude_m: t.altitude_m,
        final_velocity_mps: t.velocity_mps,
        final_path_angle_deg: t.path_angle_rad.to_degrees(),
        final_mach: t.mach,
        final_mass_kg: t.mass_kg,
        fuel_used_kg: launch.vehicle.m0 - t.mass_kg,
        max_dynamic_pressure_pa: open_loop.max_q,
        wall_time_s: wall_s,
        real_time_factor: end.final_time_s / wall_s.max(1e-9),
        run_dir: run_dir.clone(),
    };
    std::fs::write(
        run_dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(summary)
}

/// The plant process, supervised as in the guidance session (no restarts: a plant that dies
/// ends the session with its name, exit code and last log lines).
fn start_plant(
    launch: &Launch,
    opts: &RunOptions,
    run_dir: &Path,
    endpoint: &str,
    plant_toml: &Path,
) -> anyhow::Result<Supervised> {
    let spec = &launch.spec;
    let exe = match &opts.node_exe {
        Some(p) => p.clone(),
        None => std::env::current_exe().context("cannot locate the ascent executable")?,
    };
    let mut args = setup::node_args("plant", &spec.session.name, endpoint);
    args.extend([
        "--config".into(),
        plant_toml.display().to_string(),
        "--step-timeout-s".into(),
        spec.session.step_timeout_s.to_string(),
    ]);
    if let Some(v) = &launch.vehicle_path {
        args.extend(["--vehicle".into(), v.display().to_string()]);
    }
    Supervised::start(
        SpawnSpec {
            name: "plant".into(),
            program: exe,
            args,
            env: Vec::new(),
            log: run_dir.join("plant.log"),
        },
        RestartPolicy::Never,
        0,
    )
}

/// `truth.csv` with its header.
fn truth_csv(run_dir: &Path) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    let mut csv = std::io::BufWriter::new(
        std::fs::File::create(run_dir.join("truth.csv")).context("cannot create truth.csv")?,
    );
    writeln!(csv, "t_s,altitude_m,range_m,velocity_mps,path_angle_deg,mass_kg,mach,dynamic_pressure_pa,throttle,alpha_deg")?;
    Ok(csv)
}

/// The launcher's side of the open loop: the plant's frames in, the script's commands out.
struct OpenLoop {
    sensors: TypedSubscriber<Sensors>,
    truth: TypedSubscriber<Truth>,
    done: TypedSubscriber<PlantDone>,
    commands: TypedPublisher<Command>,
    control: TypedPublisher<SessionControl>,
    last_truth: Option<Truth>,
    max_q: f64,
}

impl OpenLoop {
    /// Start the session and answer every `Sensors(k)` with the script's command until the
    /// plant ends the flight; its `PlantDone`.
    fn fly(
        &mut self,
        script: &Script,
        plant: &mut Supervised,
        csv: &mut impl Write,
        spec: &crate::launch_file::LaunchFile,
        progress: bool,
    ) -> anyhow::Result<PlantDone> {
        self.control.put(SessionControl {
            header: Header::new("launcher", 0.0),
            action: SessionAction::Start,
        })?;
        let step_timeout = Duration::from_secs_f64(spec.session.step_timeout_s);
        let mut last_progress = Instant::now();
        let end: PlantDone = loop {
            if let Some(d) = self.done.try_recv()? {
                break d;
            }
            match self.sensors.recv_timeout(Duration::from_millis(100))? {
                Some(s) => {
                    self.command(script, &s)?;
                    last_progress = Instant::now();
                    if progress && s.step % 1000 == 0 {
                        eprint!(
                            "\r  t = {:>7.2} s  h = {:>8.0} m  v = {:>7.1} m/s",
                            s.header.sim_time_s, s.altitude_m, s.velocity_mps
                        );
                    }
                }
                None => {
                    plant.poll(0.0)?;
                    if last_progress.elapsed() > step_timeout {
                        bail!("no Sensors from the plant within {step_timeout:?}");
                    }
                }
            }
            while let Some(t) = self.truth.try_recv()? {
                self.max_q = self.max_q.max(t.dynamic_pressure_pa);
                write_truth_row(csv, &t)?;
                self.last_truth = Some(t);
            }
        };
        // Drain the last truth frames (published before PlantDone, so already here or arriving).
        let drain = Instant::now() + Duration::from_millis(500);
        while self.last_truth.as_ref().map(|t| t.step) != Some(end.steps) && Instant::now() < drain
        {
            if let Some(t) = self.truth.recv_timeout(Duration::from_millis(20))? {
                self.max_q = self.max_q.max(t.dynamic_pressure_pa);
                self.last_truth = Some(t);
            }
        }
        Ok(end)
    }

    /// The script's command for the frame `s`.
    fn command(&mut self, script: &Script, s: &Sensors) -> anyhow::Result<()> {
        let (throttle, alpha_deg) = script.at(s.header.sim_time_s);
        self.commands.put(Command {
            // The script stands in for the tracker: `tracker/command` has one publisher,
            // and readers drop a Command from any other sender (msgs/WIRE.md).
            header: Header::new("tracker", s.header.sim_time_s),
            step: s.step,
            throttle,
            alpha_rad: alpha_deg.to_radians(),
            status: TrackerStatus::Tracking,
        })?;
        Ok(())
    }
}

/// One row of `truth.csv`.
fn write_truth_row(csv: &mut impl Write, t: &Truth) -> anyhow::Result<()> {
    writeln!(
        csv,
        "{},{},{},{},{},{},{},{},{},{}",
        t.header.sim_time_s,
        t.altitude_m,
        t.range_m,
        t.velocity_mps,
        t.path_angle_rad.to_degrees(),
        t.mass_kg,
        t.mach,
        t.dynamic_pressure_pa,
        t.throttle,
        t.alpha_rad.to_degrees()
    )?;
    Ok(())
}

/// Human-readable report of a summary.
pub fn print_summary(s: &RunSummary) {
    println!("session `{}`: {}", s.session, s.end_reason);
    println!("  steps                {}", s.steps);
    println!("  final time           {:.2} s", s.final_time_s);
    println!("  altitude             {:.1} m", s.final_altitude_m);
    println!(
        "  velocity             {:.2} m/s (Mach {:.3})",
        s.final_velocity_mps, s.final_mach
    );
    println!("  path angle           {:.3} deg", s.final_path_angle_deg);
    println!(
        "  mass                 {:.1} kg (fuel used {:.1} kg)",
        s.final_mass_kg, s.fuel_used_kg
    );
    println!(
        "  max dynamic pressure {:.1} kPa",
        s.max_dynamic_pressure_pa / 1e3
    );
    println!(
        "  wall time            {:.2} s ({:.0}x real time)",
        s.wall_time_s, s.real_time_factor
    );
    println!("  run folder           {}", s.run_dir.display());
}
