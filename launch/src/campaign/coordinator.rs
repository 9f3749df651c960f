//! The coordinator: hands a campaign's cases to the workers on the bus and collects exactly
//! one result per case.
//!
//! Workers are the liveliness tokens `ascent/workers/alive/<worker>`. Each live worker holds
//! at most one case of this campaign at a time: the coordinator publishes it on
//! `ascent/campaign/<name>/case/<worker>`, re-sends it every [`ACK_TIMEOUT`] until the
//! worker's `CaseAck` arrives, and takes the worker's `CaseResult` on
//! `ascent/campaign/<name>/result/<worker>`. A case goes back to the front of the queue (its
//! attempt number + 1) when its worker's token vanishes — a killed process's within
//! milliseconds — or when no result came within the case's time limit plus
//! [`OVERDUE_GRACE`] (a hung worker keeps its token until the lease). Results are
//! de-duplicated by case id: the first one counts, later ones (a case finished twice) are
//! counted and dropped.

use super::draw::Case;
use super::report::ResultRecord;
use crate::session::supervisor::NodeProcess;
use anyhow::{bail, Context};
use ascent_msgs::bus::{AliveEvent, Bus, BusConfig, Mode};
use ascent_msgs::keys::{self, NodeName, SessionName, WORKERS_SESSION};
use ascent_msgs::{
    CampaignCase, CaseAck, CaseMode, CaseResult, Header, TypedPublisher, COORDINATOR,
};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Re-send a case not acknowledged within this.
pub const ACK_TIMEOUT: Duration = Duration::from_secs(5);
/// A case with no result this long past its time limit is handed to another worker.
pub const OVERDUE_GRACE: Duration = Duration::from_secs(120);
/// Give up when no worker has been alive for this long.
pub const NO_WORKER_LIMIT: Duration = Duration::from_secs(300);

/// Where the bus is and who works.
#[derive(Debug, Clone)]
pub struct BusPlan {
    /// Attach to this router instead of opening one.
    pub connect: Option<String>,
    /// The embedded router's endpoints (default: a free loopback port); give a routable
    /// address (e.g. tcp/0.0.0.0:7447) for workers on other machines.
    pub listen: Vec<String>,
    /// Worker processes to spawn on this machine.
    pub local_workers: usize,
    pub quiet: bool,
}

/// What the bus did during a campaign.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BusStats {
    pub endpoint: String,
    /// Every worker that took part (or showed a token).
    pub workers_seen: Vec<String>,
    /// Cases handed out again after their worker was lost or overdue.
    pub requeued: usize,
    /// Case messages re-sent for want of an acknowledgement.
    pub resent: usize,
    /// Results dropped because their case already had one.
    pub duplicate_results: usize,
    /// Results kept from an earlier run of the campaign (`--resume`), not flown in this one.
    pub resumed: usize,
    /// Wall time from the first hand-out to the last result [s].
    pub wall_time_s: f64,
    /// Wall time including start-up (router, workers) [s].
    pub total_wall_time_s: f64,
}

struct Assignment {
    case_id: u64,
    attempt: u32,
    first_sent: Instant,
    last_sent: Instant,
    acked: bool,
}

/// Fly every case on the bus; returns one result per case, in case order.
pub fn run(
    campaign: &str,
    mode: CaseMode,
    time_limit_s: f64,
    cases: &[Case],
    run_dir: &Path,
    plan: &BusPlan,
    previous: super::resume::Previous,
    mut on_result: impl FnMut(&ResultRecord),
) -> anyhow::Result<(Vec<ResultRecord>, BusStats)> {
    let t_total = Instant::now();
    let name = SessionName::new(campaign)?;
    let workers_session = SessionName::new(WORKERS_SESSION)?;
    let (bus, endpoint) = match &plan.connect {
        Some(e) => (
            Bus::connect(
                BusConfig::new(workers_session)
                    .mode(Mode::Client)
                    .connect(e.clone()),
            )?,
            e.clone(),
        ),
        None => {
            let listen = if plan.listen.is_empty() {
                vec![format!(
                    "tcp/127.0.0.1:{}",
                    crate::session::setup::free_loopback_port()?
                )]
            } else {
                plan.listen.clone()
            };
            let mut cfg = BusConfig::new(workers_session).mode(Mode::Router);
            for l in &listen {
                cfg = cfg.listen(l.clone());
            }
            let bus = Bus::connect(cfg)?;
            // Local workers connect to the first endpoint; 0.0.0.0 is reachable as loopback.
            (bus, listen[0].replace("0.0.0.0", "127.0.0.1"))
        }
    };
    std::fs::write(
        run_dir.join("bus.json"),
        serde_json::json!({ "endpoint": endpoint, "campaign": campaign }).to_string(),
    )?;
    let results_sub =
        bus.subscriber_per_sender::<CaseResult>(keys::campaign_result_wildcard(&name))?;
    let acks_sub = bus.subscriber_per_sender::<CaseAck>(keys::campaign_ack_wildcard(&name))?;
    let watch = bus.watch_alive()?;

    let exe = std::env::current_exe().context("cannot locate the ascent executable")?;
    let mut local: Vec<NodeProcess> = Vec::new();
    for i in 0..plan.local_workers {
        let wname = format!("{campaign}-w{i}-{}", std::process::id());
        let wname: String = wname.chars().take(keys::MAX_NAME_LEN).collect();
        let args = vec![
            "worker".to_string(),
            "--connect".into(),
            endpoint.clone(),
            "--name".into(),
            wname.clone(),
            "--work-dir".into(),
            run_dir.join("work").join(&wname).display().to_string(),
        ];
        local.push(NodeProcess::spawn_tied(
            &wname,
            &exe,
            &args,
            &run_dir.join(format!("worker-{i}.log")),
        )?);
    }
    if !plan.quiet {
        eprintln!(
            "campaign `{campaign}`: {} cases on {endpoint}, {} local workers{}",
            cases.len(),
            plan.local_workers,
            if plan.local_workers == 0 {
                " (waiting for `ascent worker --connect ...`)"
            } else {
                ""
            }
        );
    }

    let by_id: BTreeMap<u64, &Case> = cases.iter().map(|c| (c.id, c)).collect();
    let mut pending: VecDeque<u64> = cases
        .iter()
        .map(|c| c.id)
        .filter(|id| !previous.results.contains_key(id))
        .collect();
    let mut attempts: BTreeMap<u64, u32> = BTreeMap::new();
    let mut alive: BTreeSet<NodeName> = BTreeSet::new();
    // Workers whose case went overdue: no new case until they are heard from again.
    let mut suspect: BTreeSet<NodeName> = BTreeSet::new();
    let mut assigned: BTreeMap<NodeName, Assignment> = BTreeMap::new();
    let mut publishers: BTreeMap<NodeName, TypedPublisher<CampaignCase>> = BTreeMap::new();
    let mut stats = BusStats {
        endpoint: endpoint.clone(),
        resumed: previous.results.len(),
        ..Default::default()
    };
    let mut results: BTreeMap<u64, ResultRecord> = previous.results;
    let mut seen: BTreeSet<String> = BTreeSet::new();
    // Written anew: a resumed run's kept results first (an interrupted run's incomplete
    // last line is dropped), then each new one as it arrives.
    let mut jsonl = std::fs::File::create(run_dir.join("results.jsonl"))
        .context("cannot create results.jsonl")?;
    for line in &previous.other_lines {
        writeln!(jsonl, "{line}")?;
    }
    for rec in results.values() {
        writeln!(jsonl, "{}", serde_json::to_string(rec)?)?;
    }
    jsonl.flush()?;
    let mut first_handout: Option<Instant> = None;
    let mut last_worker_seen = Instant::now();
    let overdue = Duration::from_secs_f64(time_limit_s) + OVERDUE_GRACE;
    let mut local_reported = vec![false; local.len()];

    while results.len() < cases.len() {
        // Liveliness.
        while let Some(ev) = watch.recv_timeout(Duration::from_millis(0))? {
            match ev {
                AliveEvent::Alive(w) => {
                    seen.insert(w.to_string());
                    alive.insert(w);
                }
                AliveEvent::Gone(w) => {
                    alive.remove(&w);
                    suspect.remove(&w);
                    publishers.remove(&w);
                    if let Some(a) = assigned.remove(&w) {
                        if !results.contains_key(&a.case_id) {
                            pending.push_front(a.case_id);
                            stats.requeued += 1;
                            tracing::warn!(worker = %w, case = a.case_id, "worker lost: case re-queued");
                            if !plan.quiet {
                                eprintln!("\n  worker `{w}` lost: case {} re-queued", a.case_id);
                            }
                        }
                    }
                }
            }
        }
        // Acknowledgements.
        while let Some(ack) = acks_sub.try_recv()? {
            let Ok(w) = NodeName::new(ack.header.sender.as_str()) else {
                continue;
            };
            suspect.remove(&w);
            if let Some(a) = assigned.get_mut(&w) {
                if a.case_id == ack.case_id && a.attempt == ack.attempt {
                    a.acked = true;
                }
            }
        }
        // Results.
        while let Some(r) = results_sub.try_recv()? {
            let Ok(w) = NodeName::new(r.header.sender.as_str()) else {
                continue;
            };
            suspect.remove(&w);
            if assigned
                .get(&w)
                .is_some_and(|a| a.case_id == r.case_id && a.attempt == r.attempt)
            {
                assigned.remove(&w);
            }
            let Some(case) = by_id.get(&r.case_id) else {
                tracing::warn!(case = r.case_id, "a result for no case of this campaign");
                continue;
            };
            if results.contains_key(&r.case_id) {
                stats.duplicate_results += 1;
                continue;
            }
            pending.retain(|id| *id != r.case_id);
            let rec = ResultRecord::new(case, &r);
            writeln!(jsonl, "{}", serde_json::to_string(&rec)?)?;
            jsonl.flush()?;
            on_result(&rec);
            results.insert(r.case_id, rec);
        }
        // Overdue and unacknowledged hand-outs.
        let now = Instant::now();
        let mut lost = Vec::new();
        for (w, a) in assigned.iter_mut() {
            if now.duration_since(a.first_sent) > overdue {
                lost.push(w.clone());
            } else if !a.acked && now.duration_since(a.last_sent) > ACK_TIMEOUT {
                if let Some(p) = publishers.get_mut(w) {
                    p.put(case_msg(
                        campaign,
                        mode,
                        time_limit_s,
                        by_id[&a.case_id],
                        a.attempt,
                    ))?;
                    a.last_sent = now;
                    stats.resent += 1;
                }
            }
        }
        for w in lost {
            let a = assigned.remove(&w).expect("listed");
            if !results.contains_key(&a.case_id) {
                pending.push_front(a.case_id);
                stats.requeued += 1;
                tracing::warn!(worker = %w, case = a.case_id, "case overdue: re-queued");
            }
            suspect.insert(w);
        }
        // Hand out.
        for w in alive.iter() {
            if assigned.contains_key(w) || suspect.contains(w) {
                continue;
            }
            let Some(id) = pending.pop_front() else {
                break;
            };
            let attempt = attempts.entry(id).or_insert(0);
            *attempt += 1;
            if !publishers.contains_key(w) {
                publishers.insert(
                    w.clone(),
                    bus.publisher_on(keys::campaign_case_key(&name, w))?,
                );
            }
            let p = publishers.get_mut(w).expect("declared");
            p.put(case_msg(campaign, mode, time_limit_s, by_id[&id], *attempt))?;
            first_handout.get_or_insert(now);
            assigned.insert(
                w.clone(),
                Assignment {
                    case_id: id,
                    attempt: *attempt,
                    first_sent: now,
                    last_sent: now,
                    acked: false,
                },
            );
        }
        // Local workers that died on their own (their tokens vanish too: cases re-queued).
        for (i, p) in local.iter_mut().enumerate() {
            if !local_reported[i] {
                if let Some(how) = p.exited() {
                    local_reported[i] = true;
                    eprintln!(
                        "\n  local worker `{}` ended ({how}): {}",
                        p.name,
                        p.tail().join(" | ")
                    );
                }
            }
        }
        if alive.is_empty() {
            if last_worker_seen.elapsed() > NO_WORKER_LIMIT {
                bail!(
                    "no worker alive for {} s ({} of {} cases done); start workers with `ascent worker --connect {endpoint}`",
                    NO_WORKER_LIMIT.as_secs(),
                    results.len(),
                    cases.len()
                );
            }
        } else {
            last_worker_seen = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    stats.wall_time_s = first_handout.map_or(0.0, |t| t.elapsed().as_secs_f64());
    stats.total_wall_time_s = t_total.elapsed().as_secs_f64();
    stats.workers_seen = seen.into_iter().collect();
    for p in local.iter_mut() {
        p.finish(Duration::from_millis(0));
    }
    let _ = bus.close();
    Ok((results.into_values().collect(), stats))
}

fn case_msg(
    campaign: &str,
    mode: CaseMode,
    time_limit_s: f64,
    case: &Case,
    attempt: u32,
) -> CampaignCase {
    CampaignCase {
        header: Header::new(COORDINATOR, 0.0),
        campaign: campaign.to_string(),
        case_id: case.id,
        attempt,
        mode,
        time_limit_s,
        launch_toml: case.launch_toml.clone(),
    }
}

/// The run folder's layout.
pub fn case_path(run_dir: &Path, case: &Case) -> PathBuf {
    run_dir.join("cases").join(case.file_name())
}
