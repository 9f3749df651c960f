//! The closed-loop guidance session over the bus: the embedded router (or an external one),
//! the four nodes — plant, estimator, tracker, planner — each its own process (`ascent node
//! <name>`), supervised; the launcher records what crosses the bus and scores the flight.
//!
//! The flight ends at the t_f of the reference in force (the newest whose `valid_from` has
//! passed): the launcher interpolates the true state to t_f between the two bracketing
//! steps, stops the session, and keeps the rows up to that step — so the rows do not depend
//! on how quickly `Stop` reaches the plant. A plant that ends first (duration, envelope) ends
//! the session as not completed. A node that exits early ends it with its name, exit code
//! and last log lines — unless its restart policy (`[nodes.<name>] restart`) starts it again,
//! or the launcher killed it on purpose (`[faults] kill`, see [`crate::session::faults`]): then the
//! session goes on and the other nodes' fallbacks act (README, "Faults"). What happened
//! to the nodes is listed in `summary.json` (`faults`).

use crate::launch_file::Launch;
use crate::outputs::summary::{write_run, Summary};
use crate::session::faults::{FaultEvent, KillSchedule};
use crate::session::in_process::{terminal_error, LoopResult, RegenRecord, RegenStatus, StepRow};
use crate::session::scripted::free_loopback_port;
use crate::session::supervisor::{Poll, SpawnSpec, Supervised};
use anyhow::{bail, Context};
use ascent_msgs::bus::{AliveEvent, Bus, BusConfig, Mode};
use ascent_msgs::keys::{NodeName, SessionName, Topic};
use ascent_msgs::{
    Command, Estimate, Header, ModelFactors, PlannerStatus, PlantDone, Reference, SessionAction,
    SessionControl, Truth,
};
use ascent_tracker::node::reference_from_msg;
use ascent_tracker::ReferenceTrajectory;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::launch_file::role::NodeRole;

/// How long the lockstep planning gate may wait for one regeneration [s] (beyond the launch
/// file's `step_timeout_s`).
const GATE_ALLOWANCE_S: f64 = 600.0;

pub fn run_over_bus(
    launch: &Launch,
    run_dir: &Path,
    connect: Option<&str>,
    quiet: bool,
) -> anyhow::Result<Summary> {
    let spec = &launch.spec;
    let name = spec.session.name.clone();
    std::fs::create_dir_all(run_dir)
        .with_context(|| format!("cannot create the run folder {}", run_dir.display()))?;
    let write = |file: &str, text: String| -> anyhow::Result<String> {
        let p = run_dir.join(file);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
        Ok(p.display().to_string())
    };
    let plant_toml = write("plant.toml", toml::to_string(&launch.plant_config())?)?;
    let mut est_cfg = spec.estimator;
    est_cfg.step_s = spec.session.step_s;
    let estimator_toml = write("estimator.toml", toml::to_string(&est_cfg)?)?;
    let mut trk_cfg = spec.tracker;
    trk_cfg.step_s = spec.session.step_s;
    let tracker_toml = write("tracker.toml", toml::to_string(&trk_cfg)?)?;
    let planner_toml = write("planner.toml", toml::to_string(&launch.planner_settings())?)?;

    let session = SessionName::new(name.as_str())?;
    // Access control: a fresh password per node, the router's dictionary and ACL.
    let secure = spec.bus.access_control;
    if secure && connect.is_some() {
        bail!("[bus] access_control configures the embedded router; it cannot be combined with --connect");
    }
    if spec.bus.tls && connect.is_some() {
        bail!("[bus] tls configures the embedded router; it cannot be combined with --connect");
    }
    let mut node_env: BTreeMap<&str, Vec<(String, String)>> = BTreeMap::new();
    let mut router_cfg = BusConfig::new(session.clone()).mode(Mode::Router);
    if secure {
        use rand::Rng;
        let mut rng = rand::rng();
        let mut dict = String::new();
        for node in NodeRole::names() {
            let password: String = (0..24)
                .map(|_| rng.sample(rand::distr::Alphanumeric) as char)
                .collect();
            dict.push_str(&format!("{node}:{password}\n"));
            node_env.insert(
                node,
                vec![
                    (ascent_msgs::bus::ENV_USER.to_string(), node.to_string()),
                    (ascent_msgs::bus::ENV_PASSWORD.to_string(), password),
                ],
            );
        }
        let path = run_dir.join("credentials.txt");
        std::fs::write(&path, dict).with_context(|| format!("cannot write {}", path.display()))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))?;
        }
        router_cfg = router_cfg.accept_credentials_file(path).zenoh_override(
            "access_control",
            ascent_msgs::acl::access_control_json5(&session, &NodeRole::names()),
        );
    }
    // TLS: a fresh CA and router certificate; the nodes get the CA in their environment.
    if spec.bus.tls {
        let files = crate::session::tls::generate(&run_dir.join("tls"), &name)?;
        for node in NodeRole::names() {
            node_env.entry(node).or_default().push((
                ascent_msgs::bus::ENV_TLS_ROOT_CA.to_string(),
                files.ca_certificate.display().to_string(),
            ));
        }
        router_cfg = router_cfg.tls_listen(&files.router_certificate, &files.router_key);
    }
    // Peer links between the nodes of this host (`ENV_PEER_LISTEN`): only on the embedded
    // router of a session without access control or TLS, which the router enforces.
    // Built-in nodes only: a node given as a command or external stays a client of the
    // router, which brokers between it and the peers.
    if connect.is_none() && !secure && !spec.bus.tls {
        let builtin: Vec<&str> = NodeRole::names()
            .into_iter()
            .filter(|n| {
                spec.nodes
                    .get(*n)
                    .is_none_or(|s| !s.external && s.command.is_none())
            })
            .collect();
        for node in &builtin {
            node_env.entry(node).or_default().extend([
                (
                    ascent_msgs::bus::ENV_PEER_LISTEN.to_string(),
                    "tcp/127.0.0.1:0".to_string(),
                ),
                (
                    ascent_msgs::bus::ENV_PEERS.to_string(),
                    (builtin.len() - 1).to_string(),
                ),
            ]);
        }
    }
    let scheme = if spec.bus.tls { "tls" } else { "tcp" };
    let (bus, endpoint) = match connect {
        Some(e) => (
            Bus::connect(
                BusConfig::new(session)
                    .mode(Mode::Client)
                    .connect(e.to_string()),
            )?,
            e.to_string(),
        ),
        None => {
            let endpoint = format!("{scheme}/127.0.0.1:{}", free_loopback_port()?);
            (Bus::connect(router_cfg.listen(endpoint.clone()))?, endpoint)
        }
    };
    // Where the session's bus is (for monitors and tests).
    write(
        "bus.json",
        serde_json::json!({ "endpoint": endpoint, "session": name, "access_control": secure, "tls": spec.bus.tls })
            .to_string(),
    )?;
    let truth_sub = bus.subscriber::<Truth>(Topic::PlantTruth)?;
    let est_sub = bus.subscriber::<Estimate>(Topic::EstimatorEstimate)?;
    let fac_sub = bus.subscriber::<ModelFactors>(Topic::EstimatorFactors)?;
    let cmd_sub = bus.subscriber::<Command>(Topic::TrackerCommand)?;
    let ref_sub = bus.subscriber::<Reference>(Topic::PlannerReference)?;
    let status_sub = bus.subscriber::<PlannerStatus>(Topic::PlannerStatus)?;
    let done_sub = bus.subscriber::<PlantDone>(Topic::PlantDone)?;
    let mut control = bus.publisher(Topic::SessionControl)?;
    let watch = bus.watch_alive()?;
    let recorder = crate::outputs::record::Recorder::start(&bus)?;

    let exe = std::env::current_exe().context("cannot locate the ascent executable")?;
    let realtime =
        (spec.session.mode == crate::launch_file::Mode::Realtime).then_some(spec.session.speed);
    let schedule = launch.schedule();
    let sched_args = |v: &mut Vec<String>| match &schedule {
        Some(s) => {
            v.extend([
                "--period-s".into(),
                s.period_s.to_string(),
                "--delay-s".into(),
                s.delay_s.to_string(),
            ]);
            if let Some(f) = s.first_s {
                v.extend(["--first-s".into(), f.to_string()]);
            }
        }
        None => v.extend(["--period-s".into(), "0".into()]),
    };
    let mut procs: Vec<Supervised> = Vec::new();
    for role in NodeRole::ALL {
        let node = role.as_str();
        let mut args: Vec<String> = vec![
            "node".into(),
            node.into(),
            "--session".into(),
            name.clone(),
            "--connect".into(),
            endpoint.clone(),
        ];
        match role {
            // The plant waits for each command, and the planning gate may hold the loop for a
            // whole solve: a recovery regeneration (the continuation) has taken 90 s here.
            NodeRole::Plant => args.extend([
                "--config".into(),
                plant_toml.clone(),
                "--step-timeout-s".into(),
                (spec.session.step_timeout_s + GATE_ALLOWANCE_S + 20.0).to_string(),
            ]),
            NodeRole::Estimator => args.extend([
                "--config".into(),
                estimator_toml.clone(),
                "--step-timeout-s".into(),
                (spec.session.step_timeout_s + GATE_ALLOWANCE_S + 20.0).to_string(),
            ]),
            NodeRole::Tracker => {
                args.extend([
                    "--config".into(),
                    tracker_toml.clone(),
                    "--step-timeout-s".into(),
                    (spec.session.step_timeout_s + GATE_ALLOWANCE_S).to_string(),
                ]);
                sched_args(&mut args);
            }
            NodeRole::Planner => {
                args.extend(["--config".into(), planner_toml.clone()]);
                sched_args(&mut args);
            }
        }
        if let Some(v) = &launch.vehicle_path {
            args.extend(["--vehicle".into(), v.display().to_string()]);
        }
        args.extend(crate::session::faults::node_options(
            &spec.faults,
            spec.session.seed,
            node,
        ));
        if role == NodeRole::Plant {
            args.extend([
                "--tracker-loss-hold-s".into(),
                spec.plant.tracker_loss_hold_s.to_string(),
            ]);
            if realtime.is_none() {
                args.extend(crate::session::faults::plant_barriers(&spec.faults));
            }
        }
        if let Some(speed) = realtime {
            match role {
                NodeRole::Plant => args.extend(["--realtime-speed".into(), speed.to_string()]),
                NodeRole::Tracker => args.push("--no-gate".into()),
                NodeRole::Estimator | NodeRole::Planner => args.push("--realtime".into()),
            }
        }
        let log = run_dir.join(format!("{node}.log"));
        let env = node_env.get(node).cloned().unwrap_or_default();
        let n = spec.nodes.get(node);
        let (program, args) = match n {
            Some(n) if n.external => {
                tracing::info!(node, "external: waiting for its liveliness token");
                continue;
            }
            // A command in any language: the same options as the built-in node.
            Some(crate::launch_file::NodeSpec {
                command: Some(cmd), ..
            }) => {
                let mut full: Vec<String> = cmd[1..].to_vec();
                full.extend(args[2..].iter().cloned());
                (std::path::PathBuf::from(&cmd[0]), full)
            }
            _ => (exe.clone(), args),
        };
        procs.push(Supervised::start(
            SpawnSpec {
                name: node.to_string(),
                program,
                args,
                env,
                log,
            },
            n.map(|n| n.restart_policy()).unwrap_or_default(),
            n.map_or(1, |n| n.max_restarts),
        )?);
    }
    let mut faults: Vec<FaultEvent> = Vec::new();
    let mut kills = KillSchedule::new(&spec.faults);
    let supervise = |procs: &mut Vec<Supervised>,
                     faults: &mut Vec<FaultEvent>,
                     now: f64|
     -> anyhow::Result<()> {
        for p in procs.iter_mut() {
            match p.poll(now)? {
                Poll::Running => {}
                Poll::Restarted { restart, how } => faults.push(FaultEvent {
                    node: p.spec.name.clone(),
                    event: "restarted".into(),
                    at_s: now,
                    detail: format!(
                        "restart {restart} of at most {} after it ended ({how})",
                        p.max_restarts
                    ),
                }),
                Poll::Gone { how } => faults.push(FaultEvent {
                    node: p.spec.name.clone(),
                    event: "died".into(),
                    at_s: now,
                    detail: format!("{how}; not restarted"),
                }),
            }
        }
        Ok(())
    };
    // Every node's liveliness token.
    let mut alive: Vec<&str> = Vec::new();
    let startup = if spec.nodes.values().any(|n| n.external) {
        300
    } else {
        60
    };
    let deadline = Instant::now() + Duration::from_secs(startup);
    let nodes = NodeRole::names();
    while alive.len() < nodes.len() {
        supervise(&mut procs, &mut faults, 0.0)?;
        if let Some(AliveEvent::Alive(n)) = watch.recv_timeout(Duration::from_millis(20))? {
            if let Some(x) = nodes
                .iter()
                .find(|x| NodeName::new(**x).ok().as_ref() == Some(&n))
            {
                if !alive.contains(x) {
                    alive.push(x);
                }
            }
        }
        if Instant::now() > deadline {
            let missing: Vec<_> = nodes.iter().filter(|n| !alive.contains(n)).collect();
            bail!("nodes {missing:?} did not show their liveliness tokens within {startup} s");
        }
    }

    let wall = Instant::now();
    control.put(SessionControl {
        header: Header::new("launcher", 0.0),
        action: SessionAction::Start,
    })?;
    let mut truths: Vec<Truth> = Vec::new();
    let mut estimates: BTreeMap<u64, Estimate> = BTreeMap::new();
    // By their time's bits (that of the estimate they go with).
    let mut factors: BTreeMap<u64, ModelFactors> = BTreeMap::new();
    let mut commands: BTreeMap<u64, Command> = BTreeMap::new();
    let mut references: Vec<(Reference, ReferenceTrajectory)> = Vec::new();
    let mut regens: Vec<RegenRecord> = Vec::new();
    let mut seen_refs = std::collections::BTreeSet::new();
    let mut seen_statuses = std::collections::BTreeSet::new();
    let mut end: Option<(f64, f64, f64, f64, f64)> = None;
    let ended;
    let mut last_seen = Instant::now();
    let stall = Duration::from_secs_f64(spec.session.step_timeout_s + GATE_ALLOWANCE_S + 40.0);
    let mut last_progress = 0.0;
    let mut pacing = realtime.map(crate::session::pacing::Pacing::new);
    loop {
        let now_sim = truths.last().map_or(0.0, |t| t.header.sim_time_s);
        supervise(&mut procs, &mut faults, now_sim)?;
        // After the start every liveliness change is a fault or a recovery from one.
        while let Some(ev) = watch.recv_timeout(Duration::ZERO)? {
            let (n, event, detail) = match ev {
                AliveEvent::Alive(n) => (n, "alive", "liveliness token appeared (joined)"),
                AliveEvent::Gone(n) => (n, "gone", "liveliness token vanished"),
            };
            faults.push(FaultEvent {
                node: n.to_string(),
                event: event.into(),
                at_s: now_sim,
                detail: detail.into(),
            });
        }
        for kill in kills.due(now_sim) {
            let node = kill.node.clone();
            let killed = procs
                .iter_mut()
                .find(|p| p.spec.name == node)
                .is_some_and(|p| p.kill(kill.restart_at_s()));
            tracing::warn!(%node, t = now_sim, killed, "fault injection: SIGKILL");
            faults.push(FaultEvent {
                node,
                event: "killed".into(),
                at_s: now_sim,
                detail: if killed {
                    "SIGKILL by [faults] kill".into()
                } else {
                    "[faults] kill: the node was not running".into()
                },
            });
        }
        // A lockstep retransmission (`ascent_msgs::bus::RESEND_AFTER`) repeats a message with
        // its sequence number: taken once.
        while let Some(r) = ref_sub.try_recv()? {
            if !seen_refs.insert((r.id, r.header.sequence)) {
                continue;
            }
            match reference_from_msg(&r) {
                Ok(rt) => references.push((r, rt)),
                Err(e) => tracing::warn!(id = r.id, %e, "launcher: reference refused"),
            }
        }
        while let Some(s) = status_sub.try_recv()? {
            if !seen_statuses.insert((s.request_id, s.header.sequence)) {
                continue;
            }
            regens.push(RegenRecord {
                received_at_s: now_sim,
                in_force_from_s: f64::NAN,
                request: s.request_id,
                t_s: s.planned_from_s,
                status: RegenStatus::of_outcome(s.outcome),
                solve_ms: s.solve_time_ms,
                iterations: s.iterations as usize,
                qp_solves: s.qp_solves as usize,
                final_time_s: s.final_time_s,
                final_mass_kg: s.final_mass_kg,
                message: s.message.clone(),
                attempts: s
                    .attempts
                    .iter()
                    .map(ascent_planner::wire::attempt_of_msg)
                    .collect(),
            });
        }
        while let Some(e) = est_sub.try_recv()? {
            estimates.insert(e.step, e);
        }
        while let Some(f) = fac_sub.try_recv()? {
            factors.insert(f.header.sim_time_s.to_bits(), f);
        }
        while let Some(c) = cmd_sub.try_recv()? {
            if let Some(p) = pacing.as_mut() {
                p.command(c.header.sim_time_s);
            }
            commands.insert(c.step, c);
        }
        if let Some(d) = done_sub.try_recv()? {
            ended = format!("the plant ended the flight first: {}", d.reason);
            // Its last frames were published before PlantDone: take them in.
            let settle = Instant::now() + Duration::from_millis(500);
            while truths.last().is_none_or(|t| t.step < d.steps) && Instant::now() < settle {
                if let Some(t) = truth_sub.recv_timeout(Duration::from_millis(20))? {
                    truths.push(t);
                }
            }
            break;
        }
        let Some(t) = truth_sub.recv_timeout(Duration::from_millis(20))? else {
            if last_seen.elapsed() > stall {
                bail!("no Truth from the plant for {stall:?}");
            }
            continue;
        };
        last_seen = Instant::now();
        let now = t.header.sim_time_s;
        if let Some(p) = pacing.as_mut() {
            p.truth(now);
        }
        if !quiet && now >= last_progress + 10.0 {
            last_progress = now;
            eprint!(
                "\r  t = {:>7.2} s  h = {:>8.0} m  v = {:>7.1} m/s  regenerations {}",
                now,
                t.altitude_m,
                t.velocity_mps,
                regens.len()
            );
        }
        let tf = references
            .iter()
            .filter(|(_, r)| r.valid_from_s <= now + 1e-9)
            .max_by_key(|(m, _)| m.id)
            .map(|(_, r)| r.final_s())
            .unwrap_or(f64::INFINITY);
        if now >= tf - 1e-9 {
            let prev = truths.last().unwrap_or(&t);
            let dt = t.header.sim_time_s - prev.header.sim_time_s;
            let w = if dt > 0.0 {
                ((tf - prev.header.sim_time_s) / dt).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let lerp = |a: f64, b: f64| a + w * (b - a);
            end = Some((
                tf,
                lerp(prev.altitude_m, t.altitude_m),
                lerp(prev.velocity_mps, t.velocity_mps),
                lerp(prev.path_angle_rad, t.path_angle_rad),
                lerp(prev.mass_kg, t.mass_kg),
            ));
            ended = format!("reached the reference's final time {tf:.2} s");
            truths.push(t);
            break;
        }
        truths.push(t);
    }
    let wall_s = wall.elapsed().as_secs_f64();
    if !quiet {
        eprintln!();
    }
    // The last step flown by the whole loop: the record ends there.
    let t_end = truths.last().map_or(0.0, |t| t.header.sim_time_s);
    // Lockstep: let the loop answer the last step (its Estimate, ModelFactors and Command)
    // before Stop goes out. Otherwise Stop races the estimator's answer, and the tracker's
    // last Command is computed in one run and held (StaleEstimate) in the next, so two runs'
    // records differ in their final message.
    if let (None, Some(_), Some(last)) = (realtime, end, truths.last()) {
        let deadline = Instant::now() + Duration::from_secs(5);
        while !commands.contains_key(&last.step) && Instant::now() < deadline {
            if let Some(c) = cmd_sub.recv_timeout(Duration::from_millis(10))? {
                commands.insert(c.step, c);
            }
        }
        if !commands.contains_key(&last.step) {
            tracing::warn!(
                step = last.step,
                "no Command for the last step within 5 s; stopping the session anyway"
            );
        }
    }
    control.put(SessionControl {
        header: Header::new("launcher", t_end),
        action: SessionAction::Stop {
            reason: ended.clone(),
        },
    })?;
    // Late samples of the last steps.
    let settle = Instant::now() + Duration::from_millis(300);
    while Instant::now() < settle {
        while let Some(e) = est_sub.try_recv()? {
            estimates.insert(e.step, e);
        }
        while let Some(f) = fac_sub.try_recv()? {
            factors.insert(f.header.sim_time_s.to_bits(), f);
        }
        while let Some(c) = cmd_sub.try_recv()? {
            commands.insert(c.step, c);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    for p in procs.iter_mut() {
        p.finish(Duration::from_secs(10));
    }
    regens.sort_by_key(|r| r.request);
    for g in regens.iter_mut() {
        if let Some((r, _)) = references.iter().find(|(r, _)| r.id == g.request) {
            g.in_force_from_s = r.valid_from_s;
        }
    }
    let record = recorder.finish(&run_dir.join("record.mcap"), end.map(|_| t_end))?;

    // Rows at the control rate (the steps at which the whole loop ran).
    let veh = &launch.vehicle;
    let dt = spec.session.step_s;
    let alpha_rate = veh
        .limits
        .alpha_rate_max_rad_s
        .min(-veh.limits.alpha_rate_min_rad_s);
    let mut rows = Vec::new();
    let mut prev_alpha: Option<f64> = None;
    let (mut max_q, mut limited_n) = (0.0f64, 0usize);
    for t in &truths {
        let k = t.step;
        let (Some(e), Some(c)) = (estimates.get(&k), commands.get(&k)) else {
            continue;
        };
        // ModelFactors go with the estimate of the same time (frames dropped or missed by the
        // estimator have neither).
        let f = factors.get(&t.header.sim_time_s.to_bits());
        let now = t.header.sim_time_s;
        if end.is_some_and(|(tf, ..)| now >= tf - 1e-9) {
            break;
        }
        max_q = max_q.max(t.dynamic_pressure_pa);
        let r = references
            .iter()
            .filter(|(_, r)| r.valid_from_s <= now + 1e-9)
            .max_by_key(|(m, _)| m.id);
        let sample = r.map(|(m, rt)| (m.id as i64, rt.at(now)));
        let limited =
            prev_alpha.is_some_and(|a| (c.alpha_rad - a).abs() >= alpha_rate * dt * (1.0 - 1e-9));
        limited_n += limited as usize;
        prev_alpha = Some(c.alpha_rad);
        rows.push(StepRow {
            t_s: now,
            h_m: t.altitude_m,
            s_m: t.range_m,
            v_mps: t.velocity_mps,
            theta_deg: t.path_angle_rad.to_degrees(),
            m_kg: t.mass_kg,
            mach: t.mach,
            q_pa: t.dynamic_pressure_pa,
            throttle: c.throttle,
            alpha_deg: c.alpha_rad.to_degrees(),
            est_h_m: e.altitude_m,
            est_v_mps: e.velocity_mps,
            est_theta_deg: e.path_angle_rad.to_degrees(),
            est_dist_v_mps2: e.disturbance_v_mps2,
            est_dist_theta_mps2: e.disturbance_theta_mps2,
            k_thrust: f.map_or(f64::NAN, |f| f.k_thrust),
            k_drag: f.map_or(f64::NAN, |f| f.k_drag),
            k_lift: f.map_or(f64::NAN, |f| f.k_lift),
            ref_id: sample.map_or(-1, |s| s.0),
            ref_h_m: sample.map_or(f64::NAN, |s| s.1.h_m),
            ref_v_mps: sample.map_or(f64::NAN, |s| s.1.v_mps),
            ref_theta_deg: sample.map_or(f64::NAN, |s| s.1.theta_rad.to_degrees()),
            tracker: format!("{:?}", c.status),
            alpha_rate_limited: limited,
        });
    }
    let completed = end.is_some();
    let (final_time_s, h, v, th, m) = end.unwrap_or_else(|| {
        let t = truths.last().expect("at least one truth frame");
        (
            t.header.sim_time_s,
            t.altitude_m,
            t.velocity_mps,
            t.path_angle_rad,
            t.mass_kg,
        )
    });
    let n = rows.len().max(1) as f64;
    let result = LoopResult {
        terminal_error: terminal_error(veh, h, v, th),
        rows,
        regenerations: regens,
        ended,
        completed,
        final_time_s,
        final_mass_kg: m,
        max_dynamic_pressure_pa: max_q,
        alpha_rate_limited_share: limited_n as f64 / n,
        throttle_saturated_share: f64::NAN,
    };
    let mode = if realtime.is_some() {
        "realtime"
    } else {
        "lockstep"
    };
    let mut summary = Summary::new(&name, mode, veh.m0, &result, wall_s, run_dir);
    summary.record = Some(record);
    summary.faults = faults;
    summary.pacing = pacing.map(|p| p.report());
    summary.verdict = Some(crate::outputs::verdict::of_run(launch, &result));
    summary.error_budget = crate::outputs::error_budget::error_budget(
        veh,
        &result.rows,
        result.final_time_s,
        result.terminal_error,
    );
    summary.set_schedule(launch.schedule_summary());
    write_run(run_dir, &summary, &result.rows, &result.regenerations)?;
    Ok(summary)
}
