//! A guidance session over the bus: the embedded router (or an external one), the node
//! processes, the lockstep driver, and the run folder it leaves.
//!
//! Until the estimator, tracker and planner nodes exist, the launcher itself answers each
//! `Sensors(k)` with the launch file's scripted open-loop command: the plant still runs as
//! its own process and every sample crosses the bus.

use crate::launch_file::Launch;
use crate::session::setup::free_loopback_port;
use crate::session::supervisor::NodeProcess;
use anyhow::{bail, Context};
use ascent_msgs::bus::{Bus, BusConfig, Mode};
use ascent_msgs::keys::{NodeName, SessionName, Topic};
use ascent_msgs::{
    Command, Header, PlantDone, Sensors, SessionAction, SessionControl, TrackerStatus, Truth,
};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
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
    std::fs::create_dir_all(&run_dir)
        .with_context(|| format!("cannot create the run folder {}", run_dir.display()))?;
    let plant_toml = run_dir.join("plant.toml");
    std::fs::write(&plant_toml, toml::to_string(&launch.plant_config())?)
        .with_context(|| format!("cannot write {}", plant_toml.display()))?;

    // The bus: embedded router on a free loopback port, or the given one.
    let session = SessionName::new(name.as_str())?;
    let (bus, endpoint) = match &opts.connect {
        Some(e) => (
            Bus::connect(
                BusConfig::new(session)
                    .mode(Mode::Client)
                    .connect(e.clone()),
            )?,
            e.clone(),
        ),
        None => {
            let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port()?);
            (
                Bus::connect(
                    BusConfig::new(session)
                        .mode(Mode::Router)
                        .listen(endpoint.clone()),
                )?,
                endpoint,
            )
        }
    };
    let sensors = bus.subscriber::<Sensors>(Topic::PlantSensors)?;
    let truth = bus.subscriber::<Truth>(Topic::PlantTruth)?;
    let done = bus.subscriber::<PlantDone>(Topic::PlantDone)?;
    let mut commands = bus.publisher(Topic::TrackerCommand)?;
    let mut control = bus.publisher(Topic::SessionControl)?;

    // The nodes.
    let exe = match &opts.node_exe {
        Some(p) => p.clone(),
        None => std::env::current_exe().context("cannot locate the ascent executable")?,
    };
    let mut args = vec![
        "node".into(),
        "plant".into(),
        "--session".into(),
        name.clone(),
        "--connect".into(),
        endpoint.clone(),
        "--config".into(),
        plant_toml.display().to_string(),
        "--step-timeout-s".into(),
        spec.session.step_timeout_s.to_string(),
    ];
    if let Some(v) = &launch.vehicle_path {
        args.extend(["--vehicle".into(), v.display().to_string()]);
    }
    let mut plant = NodeProcess::spawn("plant", &exe, &args, Some(&run_dir.join("plant.log")))?;
    let watch = bus.watch_alive()?;
    let plant_name = NodeName::new("plant")?;
    let deadline = Instant::now() + opts.startup_timeout;
    loop {
        if let Some(e) = plant.death_report() {
            return Err(e);
        }
        match watch.recv_timeout(Duration::from_millis(20))? {
            Some(ascent_msgs::bus::AliveEvent::Alive(n)) if n == plant_name => break,
            _ => {}
        }
        if Instant::now() > deadline {
            bail!(
                "node `plant` did not show its liveliness token within {:?}",
                opts.startup_timeout
            );
        }
    }

    let mut csv = std::io::BufWriter::new(
        std::fs::File::create(run_dir.join("truth.csv")).context("cannot create truth.csv")?,
    );
    writeln!(csv, "t_s,altitude_m,range_m,velocity_mps,path_angle_deg,mass_kg,mach,dynamic_pressure_pa,throttle,alpha_deg")?;

    let wall = Instant::now();
    control.put(SessionControl {
        header: Header::new("launcher", 0.0),
        action: SessionAction::Start,
    })?;
    let step_timeout = Duration::from_secs_f64(spec.session.step_timeout_s);
    let mut last_truth: Option<Truth> = None;
    let mut max_q: f64 = 0.0;
    let mut last_progress = Instant::now();
    let end: PlantDone = loop {
        if let Some(d) = done.try_recv()? {
            break d;
        }
        match sensors.recv_timeout(Duration::from_millis(100))? {
            Some(s) => {
                let (throttle, alpha_deg) = script.at(s.header.sim_time_s);
                commands.put(Command {
                    header: Header::new("launcher", s.header.sim_time_s),
                    step: s.step,
                    throttle,
                    alpha_rad: alpha_deg.to_radians(),
                    status: TrackerStatus::Tracking,
                })?;
                last_progress = Instant::now();
                if opts.progress && s.step % 1000 == 0 {
                    eprint!(
                        "\r  t = {:>7.2} s  h = {:>8.0} m  v = {:>7.1} m/s",
                        s.header.sim_time_s, s.altitude_m, s.velocity_mps
                    );
                }
            }
            None => {
                if let Some(e) = plant.death_report() {
                    return Err(e);
                }
                if last_progress.elapsed() > step_timeout {
                    bail!("no Sensors from the plant within {step_timeout:?}");
                }
            }
        }
        while let Some(t) = truth.try_recv()? {
            max_q = max_q.max(t.dynamic_pressure_pa);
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
            last_truth = Some(t);
        }
    };
    // Drain the last truth frames (published before PlantDone, so already here or arriving).
    let drain = Instant::now() + Duration::from_millis(500);
    while last_truth.as_ref().map(|t| t.step) != Some(end.steps) && Instant::now() < drain {
        if let Some(t) = truth.recv_timeout(Duration::from_millis(20))? {
            max_q = max_q.max(t.dynamic_pressure_pa);
            last_truth = Some(t);
        }
    }
    let wall_s = wall.elapsed().as_secs_f64();
    control.put(SessionControl {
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
    let t = last_truth.context("no Truth frame was received from the plant")?;
    let summary = RunSummary {
        session: name,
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
        max_dynamic_pressure_pa: max_q,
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
