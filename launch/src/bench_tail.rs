//! `ascent bench plan`: the planner's tail on regenerations recorded from real flights.
//!
//! 1. Collect: fly the launch files of `--flights` (default the paper's cases) and the first
//!    `--campaign-flights` cases of `--tail-campaign` in process, and record every
//!    regeneration request with the plan in force when it came
//!    ([`ascent_planner::replay::RegenerationCase`]); the factor jumps after the first
//!    identification are among them. Written to `--cases-file` (JSON lines) and read from
//!    there on the next run.
//! 2. Replay each request without a budget, from its plan in force, and print the
//!    distribution of solve times and of QP interior-point iterations (the machine- and
//!    load-independent measure of the work), with the share that would be in force by
//!    the deadline d.

use crate::closed_loop;
use crate::launchfile::Launch;
use ascent_model::Vehicle;
use ascent_planner::horizon::{Budget, RecedingPlanner, Regeneration};
use ascent_planner::replay::RegenerationCase;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the tail benchmark needs from the command line.
pub struct TailOptions<'a> {
    pub flights: &'a [PathBuf],
    pub campaign: &'a Path,
    pub campaign_flights: usize,
    pub cases_file: &'a Path,
    pub deadline_s: f64,
}

/// One regeneration solved again.
#[derive(Debug, Clone)]
pub struct Replayed {
    pub flight: String,
    pub request: u64,
    pub t_s: f64,
    pub ms: f64,
    pub ip_iterations: usize,
    pub iterations: usize,
    pub outcome: String,
}

pub fn run(o: &TailOptions) -> anyhow::Result<Vec<Replayed>> {
    let cases = if o.cases_file.exists() {
        let cases = read_cases(o.cases_file)?;
        println!(
            "{} recorded regenerations from {}",
            cases.len(),
            o.cases_file.display()
        );
        cases
    } else {
        let cases = collect(o)?;
        write_cases(o.cases_file, &cases)?;
        println!(
            "{} regenerations recorded from the flights, written to {}",
            cases.len(),
            o.cases_file.display()
        );
        cases
    };
    let replayed = replay(&cases)?;
    print_distribution(&replayed, o.deadline_s);
    Ok(replayed)
}

/// The launch files of `paths` (files, or the `*.toml` under directories), sorted.
fn launch_files(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            for e in std::fs::read_dir(p)? {
                let e = e?.path();
                if e.is_dir() {
                    files.extend(launch_files(&[e])?);
                } else if e.extension().is_some_and(|x| x == "toml") {
                    files.push(e);
                }
            }
        } else {
            files.push(p.clone());
        }
    }
    files.sort();
    Ok(files)
}

/// Fly `launch` in process and record its regeneration requests.
fn record_flight(launch: &Launch, name: &str) -> anyhow::Result<Vec<RegenerationCase>> {
    let mut cases = Vec::new();
    let vehicle = Arc::new(launch.vehicle.clone());
    let r = closed_loop::run_observed(
        vehicle,
        &launch.loop_config(),
        |_| {},
        |planner: &RecedingPlanner, request, state, factors| {
            // A request made while a late regeneration's work is carried starts from that
            // work, which the snapshot does not hold: such requests are left out.
            if planner.carried().is_some() {
                return;
            }
            if let Some(plan) = planner.snapshot() {
                cases.push(RegenerationCase {
                    flight: name.to_string(),
                    request,
                    settings: planner.settings,
                    plan,
                    state,
                    factors,
                });
            }
        },
    )?;
    tracing::info!(
        flight = name,
        regenerations = cases.len(),
        completed = r.completed,
        "flight recorded"
    );
    Ok(cases)
}

fn collect(o: &TailOptions) -> anyhow::Result<Vec<RegenerationCase>> {
    let mut cases = Vec::new();
    for f in launch_files(o.flights)? {
        let launch = Launch::load(&f)?;
        if launch.schedule().is_none() || launch.vehicle_path.is_some() {
            continue;
        }
        cases.extend(record_flight(&launch, &f.display().to_string())?);
    }
    if o.campaign_flights > 0 {
        let campaign = crate::campaign::file::Campaign::load(o.campaign)?;
        let dir = o
            .cases_file
            .parent()
            .unwrap_or(Path::new("."))
            .join("campaign-cases");
        std::fs::create_dir_all(&dir)?;
        for id in 0..o.campaign_flights as u64 {
            let case = crate::campaign::draw::draw_case(&campaign, id)?;
            let file = dir.join(case.file_name());
            std::fs::write(&file, &case.launch_toml)?;
            let launch = Launch::load(&file)?;
            cases.extend(record_flight(&launch, &case.session)?);
        }
    }
    Ok(cases)
}

fn write_cases(path: &Path, cases: &[RegenerationCase]) -> anyhow::Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d)?;
    }
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    for c in cases {
        serde_json::to_writer(&mut w, c)?;
        writeln!(w)?;
    }
    Ok(())
}

fn read_cases(path: &Path) -> anyhow::Result<Vec<RegenerationCase>> {
    let f = std::io::BufReader::new(std::fs::File::open(path)?);
    f.lines()
        .enumerate()
        .map(|(i, l)| {
            let l = l?;
            serde_json::from_str(&l)
                .map_err(|e| anyhow::anyhow!("{}:{}: {e}", path.display(), i + 1))
        })
        .collect()
}

/// Each case solved again from its plan in force, without a budget.
pub fn replay(cases: &[RegenerationCase]) -> anyhow::Result<Vec<Replayed>> {
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let mut out = Vec::with_capacity(cases.len());
    for c in cases {
        let settings = ascent_planner::horizon::PlannerSettings {
            budget: Budget::default(),
            ..c.settings
        };
        let mut planner = RecedingPlanner::new(vehicle.clone(), settings);
        planner.restore(&c.plan)?;
        let t = std::time::Instant::now();
        let r = planner.regenerate(c.state, c.factors);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let (outcome, stats) = match &r {
            Regeneration::Updated(s) => ("converged".to_string(), Some(s.clone())),
            Regeneration::Kept(ascent_planner::horizon::PlanError::NotConverged {
                status,
                stats,
                ..
            }) => (
                format!("{status:?}").to_lowercase(),
                Some((**stats).clone()),
            ),
            Regeneration::Kept(e) => (format!("kept: {e}"), None),
            Regeneration::Skipped(_) => ("skipped".to_string(), None),
        };
        out.push(Replayed {
            flight: c.flight.clone(),
            request: c.request,
            t_s: c.state.t0_s,
            ms,
            ip_iterations: stats.as_ref().map_or(0, |s| s.ip_iterations),
            iterations: stats.as_ref().map_or(0, |s| s.iterations),
            outcome,
        });
    }
    Ok(out)
}

fn print_distribution(r: &[Replayed], deadline_s: f64) {
    let solved: Vec<&Replayed> = r.iter().filter(|x| x.outcome != "skipped").collect();
    let mut ms: Vec<f64> = solved.iter().map(|x| x.ms).collect();
    ms.sort_by(f64::total_cmp);
    let mut ip: Vec<f64> = solved.iter().map(|x| x.ip_iterations as f64).collect();
    ip.sort_by(f64::total_cmp);
    let p = |v: &[f64], q: f64| super::cmd_bench::percentile(v, q);
    let converged = solved.iter().filter(|x| x.outcome == "converged").count();
    let on_time = solved
        .iter()
        .filter(|x| x.outcome == "converged" && x.ms <= deadline_s * 1e3)
        .count();
    println!(
        "recorded regenerations: {} solved ({} skipped: terminal phase), {converged} converged",
        solved.len(),
        r.len() - solved.len()
    );
    for (what, v) in [("wall time ms", &ms), ("QP interior-point iterations", &ip)] {
        println!(
            "  {what}: median {:.0}, p90 {:.0}, p99 {:.0}, p99.9 {:.0}, max {:.0}",
            p(v, 0.5),
            p(v, 0.9),
            p(v, 0.99),
            p(v, 0.999),
            v.last().copied().unwrap_or(f64::NAN)
        );
    }
    println!(
        "  on time (converged within d = {deadline_s} s): {on_time} of {} ({:.2} %)",
        solved.len(),
        100.0 * on_time as f64 / solved.len().max(1) as f64
    );
    let mut worst: Vec<&&Replayed> = solved.iter().collect();
    worst.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    for w in worst.iter().take(5) {
        println!(
            "  slowest: {:.0} ms, {} iterations, {} IP iterations, {} — {} request {} (t = {:.1} s)",
            w.ms, w.iterations, w.ip_iterations, w.outcome, w.flight, w.request, w.t_s
        );
    }
}
