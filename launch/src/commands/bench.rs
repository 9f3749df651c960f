//! `ascent bench plan`: the planner's tail on regenerations recorded from real flights
//! ([`super::bench_tail`]); with `--sweeps` also the cold (off-board) solve and warm
//! regenerations from mid-flight states perturbed from the nominal solution. `bench session` and
//! `bench campaign`: whole sessions and campaign throughput. Benchmarks, not tests: figures
//! depend on the machine, which is named in the output.

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_planner::sweep::{self, Case};
use std::path::Path;
use std::sync::Arc;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// What to benchmark: `plan` (the planner), or `session` (whole lockstep multi-process
    /// sessions of `--launch`, every regeneration included, against in-process stepping).
    /// `campaign`: cases per minute per core of `--campaign` with 1 and 2 local workers,
    /// in process and multi-process.
    #[arg(value_parser = ["plan", "session", "campaign"])]
    pub what: String,
    /// The campaign file of `bench campaign`.
    #[arg(long, default_value = "launch/campaigns/smoke.toml")]
    pub campaign: std::path::PathBuf,
    /// Cases per configuration of `bench campaign`.
    #[arg(long, default_value_t = 4)]
    pub campaign_cases: usize,
    /// The launch file of `bench session`.
    #[arg(long, default_value = "launch/paper/table3.toml")]
    pub launch: std::path::PathBuf,
    /// Sessions per mode for `bench session`.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// `bench plan`: launch files (or directories of them) whose regenerations are recorded
    /// and solved again.
    #[arg(long, default_values_os_t = vec![std::path::PathBuf::from("launch/paper")])]
    pub flights: Vec<std::path::PathBuf>,
    /// `bench plan`: the campaign whose first `--campaign-flights` cases are recorded too.
    #[arg(long, default_value = "launch/campaigns/table4.toml")]
    pub tail_campaign: std::path::PathBuf,
    #[arg(long, default_value_t = 20)]
    pub campaign_flights: usize,
    /// `bench plan`: the recorded regenerations (JSON lines): read if it exists, else
    /// recorded from the flights and written there.
    #[arg(long, default_value = "runs/bench/regenerations.jsonl")]
    pub cases_file: std::path::PathBuf,
    /// `bench plan`: also the synthetic sweeps (perturbed states around the nominal plan).
    #[arg(long)]
    pub sweeps: bool,
    /// Number of warm regenerations per sweep.
    #[arg(long, default_value_t = 50)]
    pub cases: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The plant's round trips as its log states them (`plant.log`, or `nodes.log` of one
/// process): `, round trip p50 … µs`.
fn round_trip_line(run_dir: &Path) -> Option<String> {
    let text = ["plant.log", "nodes.log"]
        .iter()
        .find_map(|f| std::fs::read_to_string(run_dir.join(f)).ok())?;
    let line = text
        .lines()
        .find(|l| l.contains("Sensors → Command round trips"))?;
    let field = |key: &str| {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(key))
            .map(str::to_string)
    };
    Some(format!(
        ", round trip p50 {} µs, p90 {} µs, p99 {} µs",
        field("p50_us=")?,
        field("p90_us=")?,
        field("p99_us=")?
    ))
}

pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k]
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!(
        "{cpu}, {} logical cores",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(0)
    )
}

pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    println!("machine: {}", machine());
    if args.what == "session" {
        return bench_session(args);
    }
    if args.what == "campaign" {
        return crate::campaign::bench::run(&args.campaign, args.campaign_cases, 2).map(|_| ());
    }
    crate::commands::bench_tail::run(&crate::commands::bench_tail::TailOptions {
        flights: &args.flights,
        campaign: &args.tail_campaign,
        campaign_flights: args.campaign_flights,
        cases_file: &args.cases_file,
        deadline_s: 1.0,
    })?;
    if !args.sweeps {
        return Ok(());
    }
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let settings = PlannerSettings::default();
    // Convergence is counted without the wall-time budget (a budget makes it depend on the
    // machine's load); how many solves would overrun the flight budget is printed beside.
    // On time: within the paper's planning delay d = 1 s.
    let budget_s = 1.0;
    let mut planner = RecedingPlanner::new(vehicle.clone(), settings);
    let t = std::time::Instant::now();
    let plan = planner.cold_start(ScaleFactors::NOMINAL)?.clone();
    println!(
        "cold solve: {:.0} ms, {} iterations, {} QPs, final mass {:.1} kg, t_f {:.2} s",
        t.elapsed().as_secs_f64() * 1e3,
        plan.stats.iterations,
        plan.stats.qp_solves,
        plan.trajectory.final_mass_kg(),
        plan.tf_s()
    );
    for (sweep, cases) in sweep::standard(&plan, args.cases, args.seed) {
        let mut times = Vec::new();
        let mut iters = Vec::new();
        let mut qps = Vec::new();
        let mut ips = Vec::new();
        let mut ok = 0;
        let mut failures: Vec<String> = Vec::new();
        for Case { state, factors } in cases {
            let t_k = state.t0_s;
            let t = std::time::Instant::now();
            let result = planner.warm_solve(state, factors);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            times.push(ms);
            match result {
                Ok(p) => {
                    ok += 1;
                    iters.push(p.stats.iterations as f64);
                    qps.push(p.stats.qp_solves as f64);
                    ips.push(p.stats.ip_iterations as f64);
                }
                Err(e) => failures.push(format!("t = {:.1} s: {e}", t_k)),
            }
        }
        times.sort_by(|a, b| a.total_cmp(b));
        iters.sort_by(|a, b| a.total_cmp(b));
        qps.sort_by(|a, b| a.total_cmp(b));
        ips.sort_by(|a, b| a.total_cmp(b));
        let over = times.iter().filter(|&&t| t > budget_s * 1e3).count();
        println!("warm regeneration, {} — {} cases", sweep.name, args.cases);
        println!(
            "  converged {ok}/{} ({:.0} %); wall time ms: median {:.0}, p90 {:.0}, p99 {:.0}, max {:.0}",
            args.cases,
            100.0 * ok as f64 / args.cases as f64,
            percentile(&times, 0.5),
            percentile(&times, 0.9),
            percentile(&times, 0.99),
            times.last().copied().unwrap_or(f64::NAN)
        );
        println!("  over the deadline d = {budget_s} s: {over}");
        println!(
            "  iterations (converged): median {:.0}, p90 {:.0}, max {:.0}; QPs: median {:.0}, p90 {:.0}, max {:.0}",
            percentile(&iters, 0.5),
            percentile(&iters, 0.9),
            iters.last().copied().unwrap_or(f64::NAN),
            percentile(&qps, 0.5),
            percentile(&qps, 0.9),
            qps.last().copied().unwrap_or(f64::NAN)
        );
        println!(
            "  Clarabel IP iterations (converged, independent of load): median {:.0}, p90 {:.0}, total {:.0}",
            percentile(&ips, 0.5),
            percentile(&ips, 0.9),
            ips.iter().sum::<f64>()
        );
        for f in failures.iter().take(5) {
            println!("  failed: {f}");
        }
    }
    Ok(())
}

/// How `bench session` flies the launch file.
#[derive(Clone, Copy)]
enum SessionMode {
    /// Over the bus, every node its own process.
    Processes,
    /// Over the bus, the nodes tasks of one process (`[session] one_process`).
    OneProcess,
    /// The libraries stepped in the launcher, no bus.
    InProcess,
}

impl SessionMode {
    fn label(self) -> &'static str {
        match self {
            SessionMode::Processes => "lockstep, 4 processes",
            SessionMode::OneProcess => "lockstep, 1 process",
            SessionMode::InProcess => "in process",
        }
    }

    /// Its runs' folder.
    fn slug(self) -> &'static str {
        match self {
            SessionMode::Processes => "processes",
            SessionMode::OneProcess => "one-process",
            SessionMode::InProcess => "in-process",
        }
    }
}

/// Wall time and real-time factor of whole sessions: over the bus (lockstep, the embedded
/// router) with the nodes in four processes and in one, and in process; with the plant's
/// Sensors → Command round trip of the bus sessions.
fn bench_session(args: &BenchArgs) -> anyhow::Result<()> {
    let launch = crate::launch_file::Launch::load(&args.launch)?;
    let mut shared = launch.clone();
    shared.share_one_process()?;
    let out = std::env::temp_dir().join(format!("ascent-bench-{}", std::process::id()));
    let modes = [
        SessionMode::Processes,
        SessionMode::OneProcess,
        SessionMode::InProcess,
    ];
    for mode in modes {
        let mut wall = Vec::new();
        let mut line = String::new();
        for i in 0..args.runs {
            let dir = out.join(mode.slug()).join(format!("{i}"));
            let s = match mode {
                SessionMode::InProcess => {
                    crate::commands::run::run_in_process(&launch, &dir, true)?
                }
                SessionMode::Processes => {
                    crate::session::bus::run_over_bus(&launch, &dir, None, true)?
                }
                SessionMode::OneProcess => {
                    crate::session::bus::run_over_bus(&shared, &dir, None, true)?
                }
            };
            wall.push(s.wall_time_s);
            line = format!(
                "flight {:.1} s, {} regenerations (failed {}), solve median {:.0} ms, max {:.0} ms, completed {}",
                s.final_time_s,
                s.regenerations.len().saturating_sub(1),
                s.failed_regenerations,
                s.regeneration_solve_ms_median,
                s.regeneration_solve_ms_max,
                s.completed
            );
            let rtf = s.final_time_s / s.wall_time_s;
            let round_trip = round_trip_line(&dir).unwrap_or_default();
            println!(
                "  {} run {i}: {:.2} s wall ({rtf:.1}x real time){round_trip}",
                mode.label(),
                s.wall_time_s
            );
        }
        wall.sort_by(f64::total_cmp);
        println!(
            "{} — {}: wall time median {:.2} s, min {:.2} s, max {:.2} s over {} runs; {line}",
            launch.spec.session.name,
            mode.label(),
            percentile(&wall, 0.5),
            wall[0],
            wall[wall.len() - 1],
            wall.len()
        );
    }
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}
