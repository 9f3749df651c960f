//! `ascent worker --connect <endpoint>`: takes cases from the bus, flies them, returns the
//! results on the bus.
//!
//! The worker subscribes to `ascent/campaign/*/case/<worker>` (the cases of any campaign
//! handed to it), then declares its liveliness token `ascent/workers/alive/<worker>` — the
//! coordinators see it and hand it cases. Each case received is acknowledged at once (so the
//! coordinator stops re-sending it) and queued; cases are flown one at a time, each as a child
//! process `ascent run <case.toml> --out <dir>` — in process, or for `CaseMode::Bus` a full
//! lockstep session whose nodes attach to the worker's router, in the case's own session
//! namespace — and killed (with its nodes: the child leads a process group) when the case's
//! wall-time limit runs out, which is reported as `TimedOut`. The child dies with the worker
//! (Linux: `PR_SET_PDEATHSIG`).

use crate::session::supervisor::NodeProcess;
use anyhow::Context;
use ascent_msgs::bus::{Bus, BusConfig};
use ascent_msgs::keys::{self, NodeName, SessionName, WORKERS_SESSION};
use ascent_msgs::{
    CampaignCase, CaseAck, CaseMode, CaseOutcome, CaseResult, ErrorBudget, Header, TerminalErrors,
    TypedPublisher, COORDINATOR,
};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug, Clone)]
pub struct WorkerArgs {
    /// The router to attach to (the campaign's, e.g. tcp/10.0.0.2:7447).
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// The worker's name on the bus (default: <host>-<pid>); unique among the workers.
    #[arg(long)]
    pub name: Option<String>,
    /// Where the cases' run folders go (default: a folder under the system's temp dir).
    #[arg(long)]
    pub work_dir: Option<PathBuf>,
    /// Keep each case's whole run folder (run.csv, figures: ~5 MB a case); by default only
    /// its case.toml, summary.json and log stay.
    #[arg(long)]
    pub keep_runs: bool,
    /// Exit (code 0) after this many seconds with no case to fly: a batch job's worker
    /// (a Slurm array task, a Kubernetes Job's pod) then ends with the campaign. By default
    /// a worker waits for cases until it is stopped.
    #[arg(long, value_parser = crate::commands::args::seconds)]
    pub idle_exit_s: Option<f64>,
}

/// `<host>-<pid>`, cut to a node name.
fn default_name() -> String {
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "worker".into());
    let host: String = host
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(40)
        .collect();
    format!("{host}-{}", std::process::id())
}

/// The case a worker is flying.
struct Running {
    case: CampaignCase,
    child: NodeProcess,
    out: PathBuf,
    started: Instant,
}

type CaseKey = (String, u64, u32);

pub fn run(args: &WorkerArgs) -> anyhow::Result<()> {
    let name = NodeName::new(args.name.clone().unwrap_or_else(default_name))
        .context("--name must be a node name")?;
    let work = args
        .work_dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("ascent-worker-{name}")));
    std::fs::create_dir_all(&work)
        .with_context(|| format!("cannot create the work folder {}", work.display()))?;
    let bus = Bus::connect(BusConfig::client(WORKERS_SESSION, &args.connect)?)?;
    let cases =
        bus.subscriber_from::<CampaignCase>(keys::campaign_case_wildcard(&name), COORDINATOR)?;
    let _alive = bus.declare_alive(&name)?;
    tracing::info!("worker `{name}` on {}", args.connect.join(", "));
    let exe = std::env::current_exe().context("cannot locate the ascent executable")?;
    let mut acks: BTreeMap<String, TypedPublisher<CaseAck>> = BTreeMap::new();
    let mut results: BTreeMap<String, TypedPublisher<CaseResult>> = BTreeMap::new();
    let mut seen: BTreeSet<CaseKey> = BTreeSet::new();
    let mut queue: VecDeque<CampaignCase> = VecDeque::new();
    let mut running: Option<Running> = None;
    let mut idle_since = Instant::now();
    loop {
        while let Some(case) = cases.recv_timeout(Duration::from_millis(if running.is_some() {
            50
        } else {
            20
        }))? {
            let campaign = SessionName::new(case.campaign.as_str())?;
            if !acks.contains_key(&case.campaign) {
                let p = bus.publisher_on(keys::campaign_ack_key(&campaign, &name))?;
                acks.insert(case.campaign.clone(), p);
                let r = bus.publisher_on(keys::campaign_result_key(&campaign, &name))?;
                results.insert(case.campaign.clone(), r);
            }
            acks.get_mut(&case.campaign)
                .expect("declared")
                .put(CaseAck {
                    header: Header::new(name.as_str(), 0.0),
                    campaign: case.campaign.clone(),
                    case_id: case.case_id,
                    attempt: case.attempt,
                })?;
            // A re-sent case (its acknowledgement was late) is flown once.
            if seen.insert((case.campaign.clone(), case.case_id, case.attempt)) {
                queue.push_back(case);
            }
        }
        if let Some(r) = running.as_mut() {
            let done = r.child.exited().is_some();
            let late = r.started.elapsed().as_secs_f64() > r.case.time_limit_s;
            if done || late {
                let r = running.take().expect("running");
                let result = finish(r, late, &name, args.keep_runs);
                tracing::info!(
                    campaign = %result.campaign,
                    case = result.case_id,
                    outcome = ?result.outcome,
                    "case done"
                );
                results
                    .get_mut(&result.campaign)
                    .expect("declared with the ack publisher")
                    .put(result)?;
            }
        }
        if running.is_none() {
            if let Some(case) = queue.pop_front() {
                running = Some(start(&exe, &work, &args.connect, case)?);
            }
        }
        if running.is_some() || !queue.is_empty() {
            idle_since = Instant::now();
        } else if args
            .idle_exit_s
            .is_some_and(|s| idle_since.elapsed().as_secs_f64() >= s)
        {
            tracing::info!(
                "worker `{name}`: no case for {:.0} s, exiting",
                idle_since.elapsed().as_secs_f64()
            );
            return Ok(());
        }
    }
}

/// Write the case's launch file and start `ascent run` on it.
fn start(
    exe: &Path,
    work: &Path,
    connect: &[String],
    case: CampaignCase,
) -> anyhow::Result<Running> {
    let dir = work
        .join(&case.campaign)
        .join(format!("case-{:04}-a{}", case.case_id, case.attempt));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    // Each attempt in its own session namespace: a lost attempt's nodes (if any linger)
    // never talk to the next one's.
    let mut toml_text = case.launch_toml.clone();
    if case.attempt > 1 {
        if let Ok(mut t) = toml::from_str::<toml::Table>(&toml_text) {
            if let Some(s) = t.get_mut("session").and_then(|s| s.as_table_mut()) {
                let n = s.get("name").and_then(|n| n.as_str()).unwrap_or("case");
                let n = format!("{n}-a{}", case.attempt);
                s.insert("name".into(), toml::Value::String(n));
            }
            toml_text = toml::to_string(&t).unwrap_or(toml_text);
        }
    }
    let file = dir.join("case.toml");
    std::fs::write(&file, &toml_text)
        .with_context(|| format!("cannot write {}", file.display()))?;
    let out = dir.join("run");
    let mut args = vec![
        "run".to_string(),
        file.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    match case.mode {
        CaseMode::InProcess => args.push("--in-process".into()),
        CaseMode::Bus => args.extend(["--connect".into(), connect[0].clone()]),
    }
    let child = NodeProcess::spawn_case(
        &format!("case {}", case.case_id),
        exe,
        &args,
        &dir.join("run.log"),
    )?;
    Ok(Running {
        case,
        child,
        out,
        started: Instant::now(),
    })
}

/// The result of a finished (or timed-out) case, from its `summary.json`.
fn finish(mut r: Running, late: bool, worker: &NodeName, keep_runs: bool) -> CaseResult {
    let wall_time_s = r.started.elapsed().as_secs_f64();
    let mut result = CaseResult {
        header: Header::new(worker.as_str(), 0.0),
        campaign: r.case.campaign.clone(),
        case_id: r.case.case_id,
        attempt: r.case.attempt,
        outcome: CaseOutcome::Failed,
        altitude_error_m: 0.0,
        velocity_error_mps: 0.0,
        path_angle_error_deg: 0.0,
        final_time_s: 0.0,
        final_mass_kg: 0.0,
        max_dynamic_pressure_pa: 0.0,
        regenerations: 0,
        failed_regenerations: 0,
        regeneration_solve_ms: Vec::new(),
        wall_time_s,
        error_budget: None,
        message: String::new(),
    };
    if late && r.child.exited().is_none() {
        r.child.kill_group();
        result.outcome = CaseOutcome::TimedOut;
        result.message = format!(
            "timed out: the wall-time limit of {} s ran out",
            r.case.time_limit_s
        );
        return result;
    }
    let status = r.child.exited().unwrap_or_default();
    let summary = r.out.join("summary.json");
    match read_summary(&summary) {
        Ok(s) => {
            fill(&mut result, &s);
            if !keep_runs {
                if let Some(dir) = r.out.parent() {
                    let _ = std::fs::copy(&summary, dir.join("summary.json"));
                }
                let _ = std::fs::remove_dir_all(&r.out);
            }
        }
        Err(e) => {
            let tail = r.child.tail();
            result.message = format!(
                "the session failed ({status}): {e:#}; last log lines: {}",
                tail.join(" | ")
            );
        }
    }
    result
}

fn read_summary(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("no {}", path.display()))?;
    Ok(serde_json::from_str(&text)?)
}

/// The numbers of a `summary.json` (see `report::Summary`).
fn fill(r: &mut CaseResult, s: &serde_json::Value) {
    let num = |v: &serde_json::Value| v.as_f64().filter(|x| x.is_finite()).unwrap_or(0.0);
    let e = &s["terminal_error"];
    r.outcome = if s["completed"].as_bool() == Some(true) {
        CaseOutcome::Completed
    } else {
        CaseOutcome::Incomplete
    };
    r.altitude_error_m = num(&e["altitude_m"]);
    r.velocity_error_mps = num(&e["velocity_mps"]);
    r.path_angle_error_deg = num(&e["path_angle_deg"]);
    r.final_time_s = num(&s["final_time_s"]).max(0.0);
    r.final_mass_kg = num(&s["final_mass_kg"]).max(0.0);
    r.max_dynamic_pressure_pa = num(&s["max_dynamic_pressure_pa"]).max(0.0);
    let regens: Vec<&serde_json::Value> = s["regenerations"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|g| {
                    g["request"].as_u64().unwrap_or(0) > 0
                        && !g["status"].as_str().unwrap_or("").starts_with("skipped")
                })
                .collect()
        })
        .unwrap_or_default();
    r.regenerations = regens.len() as u32;
    r.failed_regenerations = regens
        .iter()
        .filter(|g| !matches!(g["status"].as_str(), Some("converged" | "acceptable")))
        .count() as u32;
    r.regeneration_solve_ms = regens
        .iter()
        .map(|g| num(&g["solve_ms"]).max(0.0))
        .collect();
    r.error_budget = error_budget(&s["error_budget"]);
    r.message = s["end_reason"].as_str().unwrap_or("").to_string();
}

/// `summary.json`'s `error_budget` (see `crate::outputs::error_budget::ErrorBudget`), if complete.
fn error_budget(b: &serde_json::Value) -> Option<ErrorBudget> {
    let errors = |part: &str| -> Option<TerminalErrors> {
        let e = &b[part];
        let f = |k: &str| e[k].as_f64().filter(|x| x.is_finite());
        Some(TerminalErrors {
            altitude_m: f("altitude_m")?,
            velocity_mps: f("velocity_mps")?,
            path_angle_deg: f("path_angle_deg")?,
        })
    };
    Some(ErrorBudget {
        last_plan_from_s: b["last_plan_from_s"].as_f64().filter(|t| *t >= 0.0)?,
        planned_miss: errors("planned_miss")?,
        tracking_at_last_plan: errors("tracking_at_last_plan")?,
        tracker_after: errors("tracker_after")?,
        rest: errors("rest")?,
        estimator_at_end: errors("estimator_at_end")?,
    })
}
