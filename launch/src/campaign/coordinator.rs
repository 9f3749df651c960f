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
use ascent_msgs::bus::{AliveEvent, AliveWatch, Bus, BusConfig, Mode, TypedSubscriber};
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
    let (bus, endpoint) = open_bus(plan)?;
    std::fs::write(
        run_dir.join("bus.json"),
        serde_json::json!({ "endpoint": endpoint, "campaign": campaign }).to_string(),
    )?;
    let results_sub =
        bus.subscriber_per_sender::<CaseResult>(keys::campaign_result_wildcard(&name))?;
    let acks_sub = bus.subscriber_per_sender::<CaseAck>(keys::campaign_ack_wildcard(&name))?;
    let watch = bus.watch_alive()?;
    let mut local = LocalWorkers::start(campaign, plan, &endpoint, run_dir)?;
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

    let mut c = Coordinator::new(
        campaign,
        mode,
        time_limit_s,
        cases,
        &endpoint,
        plan.quiet,
        previous,
        run_dir,
    )?;
    let mut last_worker_seen = Instant::now();
    while c.results.len() < cases.len() {
        c.take_liveliness(&watch)?;
        c.take_acks(&acks_sub)?;
        c.take_results(&results_sub, &mut on_result)?;
        let now = Instant::now();
        c.resend_or_requeue(now)?;
        c.hand_out(&bus, &name, now)?;
        local.report_ended();
        if c.alive.is_empty() {
            if last_worker_seen.elapsed() > NO_WORKER_LIMIT {
                bail!(
                    "no worker alive for {} s ({} of {} cases done); start workers with `ascent worker --connect {endpoint}`",
                    NO_WORKER_LIMIT.as_secs(),
                    c.results.len(),
                    cases.len()
                );
            }
        } else {
            last_worker_seen = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut stats = c.stats;
    stats.wall_time_s = c.first_handout.map_or(0.0, |t| t.elapsed().as_secs_f64());
    stats.total_wall_time_s = t_total.elapsed().as_secs_f64();
    stats.workers_seen = c.seen.into_iter().collect();
    for p in local.procs.iter_mut() {
        p.finish(Duration::from_millis(0));
    }
    let _ = bus.close();
    Ok((c.results.into_values().collect(), stats))
}

/// The coordinator's bus (session [`WORKERS_SESSION`]) and the endpoint workers connect to:
/// a client of `plan.connect`, or the embedded router on `plan.listen` (a free loopback
/// port by default).
fn open_bus(plan: &BusPlan) -> anyhow::Result<(Bus, String)> {
    let workers_session = SessionName::new(WORKERS_SESSION)?;
    Ok(match &plan.connect {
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
    })
}

/// The worker processes spawned on this machine (`--local-workers`).
struct LocalWorkers {
    procs: Vec<NodeProcess>,
    /// Whose end has been reported.
    reported: Vec<bool>,
}

impl LocalWorkers {
    fn start(
        campaign: &str,
        plan: &BusPlan,
        endpoint: &str,
        run_dir: &Path,
    ) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().context("cannot locate the ascent executable")?;
        let mut procs: Vec<NodeProcess> = Vec::new();
        for i in 0..plan.local_workers {
            let wname = format!("{campaign}-w{i}-{}", std::process::id());
            let wname: String = wname.chars().take(keys::MAX_NAME_LEN).collect();
            let args = vec![
                "worker".to_string(),
                "--connect".into(),
                endpoint.to_string(),
                "--name".into(),
                wname.clone(),
                "--work-dir".into(),
                run_dir.join("work").join(&wname).display().to_string(),
            ];
            procs.push(NodeProcess::spawn_tied(
                &wname,
                &exe,
                &args,
                &run_dir.join(format!("worker-{i}.log")),
            )?);
        }
        let reported = vec![false; procs.len()];
        Ok(LocalWorkers { procs, reported })
    }

    /// Local workers that died on their own (their tokens vanish too: cases re-queued).
    fn report_ended(&mut self) {
        for (i, p) in self.procs.iter_mut().enumerate() {
            if !self.reported[i] {
                if let Some(how) = p.exited() {
                    self.reported[i] = true;
                    eprintln!(
                        "\n  local worker `{}` ended ({how}): {}",
                        p.name,
                        p.tail().join(" | ")
                    );
                }
            }
        }
    }
}

/// The campaign's state on the coordinator: the queue, who holds which case, the results.
struct Coordinator<'a> {
    campaign: &'a str,
    mode: CaseMode,
    time_limit_s: f64,
    quiet: bool,
    by_id: BTreeMap<u64, &'a Case>,
    pending: VecDeque<u64>,
    attempts: BTreeMap<u64, u32>,
    alive: BTreeSet<NodeName>,
    /// Workers whose case went overdue: no new case until they are heard from again.
    suspect: BTreeSet<NodeName>,
    assigned: BTreeMap<NodeName, Assignment>,
    publishers: BTreeMap<NodeName, TypedPublisher<CampaignCase>>,
    stats: BusStats,
    results: BTreeMap<u64, ResultRecord>,
    seen: BTreeSet<String>,
    jsonl: std::fs::File,
    first_handout: Option<Instant>,
    overdue: Duration,
}

impl<'a> Coordinator<'a> {
    #[allow(clippy::too_many_arguments)]
    fn new(
        campaign: &'a str,
        mode: CaseMode,
        time_limit_s: f64,
        cases: &'a [Case],
        endpoint: &str,
        quiet: bool,
        previous: super::resume::Previous,
        run_dir: &Path,
    ) -> anyhow::Result<Self> {
        let by_id: BTreeMap<u64, &Case> = cases.iter().map(|c| (c.id, c)).collect();
        let pending: VecDeque<u64> = cases
            .iter()
            .map(|c| c.id)
            .filter(|id| !previous.results.contains_key(id))
            .collect();
        let stats = BusStats {
            endpoint: endpoint.to_string(),
            resumed: previous.results.len(),
            ..Default::default()
        };
        let results: BTreeMap<u64, ResultRecord> = previous.results;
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
        Ok(Coordinator {
            campaign,
            mode,
            time_limit_s,
            quiet,
            by_id,
            pending,
            attempts: BTreeMap::new(),
            alive: BTreeSet::new(),
            suspect: BTreeSet::new(),
            assigned: BTreeMap::new(),
            publishers: BTreeMap::new(),
            stats,
            results,
            seen: BTreeSet::new(),
            jsonl,
            first_handout: None,
            overdue: Duration::from_secs_f64(time_limit_s) + OVERDUE_GRACE,
        })
    }

    /// Liveliness: a worker that appears can take a case; one whose token vanished gives
    /// its case back to the front of the queue.
    fn take_liveliness(&mut self, watch: &AliveWatch) -> anyhow::Result<()> {
        while let Some(ev) = watch.recv_timeout(Duration::from_millis(0))? {
            match ev {
                AliveEvent::Alive(w) => {
                    self.seen.insert(w.to_string());
                    self.alive.insert(w);
                }
                AliveEvent::Gone(w) => {
                    self.alive.remove(&w);
                    self.suspect.remove(&w);
                    self.publishers.remove(&w);
                    if let Some(a) = self.assigned.remove(&w) {
                        if !self.results.contains_key(&a.case_id) {
                            self.pending.push_front(a.case_id);
                            self.stats.requeued += 1;
                            tracing::warn!(worker = %w, case = a.case_id, "worker lost: case re-queued");
                            if !self.quiet {
                                eprintln!("\n  worker `{w}` lost: case {} re-queued", a.case_id);
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Acknowledgements of the hand-outs.
    fn take_acks(&mut self, acks_sub: &TypedSubscriber<CaseAck>) -> anyhow::Result<()> {
        while let Some(ack) = acks_sub.try_recv()? {
            let Ok(w) = NodeName::new(ack.header.sender.as_str()) else {
                continue;
            };
            self.suspect.remove(&w);
            if let Some(a) = self.assigned.get_mut(&w) {
                if a.case_id == ack.case_id && a.attempt == ack.attempt {
                    a.acked = true;
                }
            }
        }
        Ok(())
    }

    /// Results: the first per case counts (written to `results.jsonl` at once), later ones
    /// are counted as duplicates.
    fn take_results(
        &mut self,
        results_sub: &TypedSubscriber<CaseResult>,
        on_result: &mut impl FnMut(&ResultRecord),
    ) -> anyhow::Result<()> {
        while let Some(r) = results_sub.try_recv()? {
            let Ok(w) = NodeName::new(r.header.sender.as_str()) else {
                continue;
            };
            self.suspect.remove(&w);
            if self
                .assigned
                .get(&w)
                .is_some_and(|a| a.case_id == r.case_id && a.attempt == r.attempt)
            {
                self.assigned.remove(&w);
            }
            let Some(case) = self.by_id.get(&r.case_id) else {
                tracing::warn!(case = r.case_id, "a result for no case of this campaign");
                continue;
            };
            if self.results.contains_key(&r.case_id) {
                self.stats.duplicate_results += 1;
                continue;
            }
            self.pending.retain(|id| *id != r.case_id);
            let rec = ResultRecord::new(case, &r);
            writeln!(self.jsonl, "{}", serde_json::to_string(&rec)?)?;
            self.jsonl.flush()?;
            on_result(&rec);
            self.results.insert(r.case_id, rec);
        }
        Ok(())
    }

    /// Overdue and unacknowledged hand-outs: re-send a case not acknowledged within
    /// [`ACK_TIMEOUT`], re-queue one overdue and hold its worker as suspect.
    fn resend_or_requeue(&mut self, now: Instant) -> anyhow::Result<()> {
        let mut lost = Vec::new();
        for (w, a) in self.assigned.iter_mut() {
            if now.duration_since(a.first_sent) > self.overdue {
                lost.push(w.clone());
            } else if !a.acked && now.duration_since(a.last_sent) > ACK_TIMEOUT {
                if let Some(p) = self.publishers.get_mut(w) {
                    p.put(case_msg(
                        self.campaign,
                        self.mode,
                        self.time_limit_s,
                        self.by_id[&a.case_id],
                        a.attempt,
                    ))?;
                    a.last_sent = now;
                    self.stats.resent += 1;
                }
            }
        }
        for w in lost {
            let a = self.assigned.remove(&w).expect("listed");
            if !self.results.contains_key(&a.case_id) {
                self.pending.push_front(a.case_id);
                self.stats.requeued += 1;
                tracing::warn!(worker = %w, case = a.case_id, "case overdue: re-queued");
            }
            self.suspect.insert(w);
        }
        Ok(())
    }

    /// Hand out: one case to each live worker that holds none and is not suspect.
    fn hand_out(&mut self, bus: &Bus, name: &SessionName, now: Instant) -> anyhow::Result<()> {
        for w in self.alive.iter() {
            if self.assigned.contains_key(w) || self.suspect.contains(w) {
                continue;
            }
            let Some(id) = self.pending.pop_front() else {
                break;
            };
            let attempt = self.attempts.entry(id).or_insert(0);
            *attempt += 1;
            if !self.publishers.contains_key(w) {
                self.publishers.insert(
                    w.clone(),
                    bus.publisher_on(keys::campaign_case_key(name, w))?,
                );
            }
            let p = self.publishers.get_mut(w).expect("declared");
            p.put(case_msg(
                self.campaign,
                self.mode,
                self.time_limit_s,
                self.by_id[&id],
                *attempt,
            ))?;
            self.first_handout.get_or_insert(now);
            self.assigned.insert(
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
        Ok(())
    }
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
