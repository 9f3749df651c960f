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
//! 3. Built with `--features ipopt`: each request also solved by Ipopt from the same warm
//!    start (7)-(9) on the shifted mesh (P_k itself, without the planner's refinement or
//!    terminal-phase forms), printed beside the planner with the ratio of the two.

use crate::launch_file::Launch;
use crate::session::in_process;
use ascent_model::Vehicle;
use ascent_planner::horizon::{Budget, RecedingPlanner, Regeneration, REFERENCE_WORK_PER_S};
use ascent_planner::replay::RegenerationCase;
use std::io::Write;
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
    /// The same in reference iterations (what the work budget counts).
    pub work: f64,
    pub iterations: usize,
    pub outcome: String,
    /// The planner's final mass [kg], where it converged.
    pub final_mass_kg: Option<f64>,
    /// The same request solved by Ipopt (`--features ipopt`).
    pub ipopt: Option<IpoptReplayed>,
    /// The same request as a flight makes it, with the work budget d buys.
    pub budgeted: Option<BudgetedReplayed>,
}

/// One request solved within the work budget of the deadline d.
#[derive(Debug, Clone)]
pub struct BudgetedReplayed {
    /// Its plan was in force by the deadline (converged, or acceptable at the budget).
    pub in_force: bool,
    /// Accepted at the budget (`SolveStatus::Acceptable`).
    pub acceptable: bool,
    /// Final mass of the plan [kg] where one came.
    pub final_mass_kg: Option<f64>,
    /// Wall time to the answer [ms]: the plan, or the plan in force kept.
    pub ms: f64,
}

/// One request solved by Ipopt.
#[derive(Debug, Clone)]
pub struct IpoptReplayed {
    pub ms: f64,
    pub iterations: usize,
    pub converged: bool,
    pub final_mass_kg: f64,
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
    let replayed = replay(&cases, o.deadline_s)?;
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
    let r = in_process::run_observed(
        vehicle,
        &launch.loop_config(),
        |_| {},
        |planner: &RecedingPlanner, request, state, factors| {
            // A request made while a cut regeneration's work is carried starts from that
            // work: it is recorded with it (these follow the hardest requests).
            if let Some(plan) = planner.snapshot() {
                cases.push(RegenerationCase {
                    flight: name.to_string(),
                    request,
                    settings: planner.settings,
                    plan,
                    carried: planner.carried_snapshot(),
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
    ascent_planner::replay::read_cases(path).map_err(|e| {
        anyhow::anyhow!("{e} (recorded by another version? delete the file to record anew)")
    })
}

/// Each case solved again from its plan in force, without a budget and with the work
/// budget that `deadline_s` buys on the reference machine.
pub fn replay(cases: &[RegenerationCase], deadline_s: f64) -> anyhow::Result<Vec<Replayed>> {
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let mut out = Vec::with_capacity(cases.len());
    for c in cases {
        let settings = ascent_planner::horizon::PlannerSettings {
            budget: Budget::default(),
            ..c.settings
        };
        let mut planner = RecedingPlanner::new(vehicle.clone(), settings);
        planner.restore_case(c)?;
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
        let (ipopt, budgeted) = match r {
            Regeneration::Skipped(_) => (None, None),
            _ => (
                ipopt_replay(&vehicle, c)?,
                Some(budgeted_replay(&vehicle, c, deadline_s)?),
            ),
        };
        out.push(Replayed {
            flight: c.flight.clone(),
            request: c.request,
            t_s: c.state.t0_s,
            ms,
            ip_iterations: stats.as_ref().map_or(0, |s| s.ip_iterations),
            work: stats.as_ref().map_or(0.0, |s| s.work),
            iterations: stats.as_ref().map_or(0, |s| s.iterations),
            final_mass_kg: matches!(r, Regeneration::Updated(_))
                .then(|| planner.current().map(|p| p.trajectory.final_mass_kg()))
                .flatten(),
            outcome,
            ipopt,
            budgeted,
        });
    }
    Ok(out)
}

/// `c` regenerated as a flight with the deadline `deadline_s` would: within its work
/// budget, where a feasible, nearly stationary iterate at the budget is the plan.
fn budgeted_replay(
    vehicle: &Arc<Vehicle>,
    c: &RegenerationCase,
    deadline_s: f64,
) -> anyhow::Result<BudgetedReplayed> {
    let settings = ascent_planner::horizon::PlannerSettings {
        budget: Budget::work_for(deadline_s, REFERENCE_WORK_PER_S),
        ..c.settings
    };
    let mut planner = RecedingPlanner::new(vehicle.clone(), settings);
    planner.restore_case(c)?;
    let t = std::time::Instant::now();
    let status = match planner.regenerate(c.state, c.factors) {
        Regeneration::Updated(s) => Some(s.status),
        _ => None,
    };
    let ms = t.elapsed().as_secs_f64() * 1e3;
    Ok(BudgetedReplayed {
        ms,
        in_force: status.is_some(),
        acceptable: status == Some(ascent_planner::sqp::SolveStatus::Acceptable),
        final_mass_kg: status
            .and(planner.current())
            .map(|p| p.trajectory.final_mass_kg()),
    })
}

/// `c` solved by Ipopt from the planner's warm start (of the plan in force when it was
/// made), with warm-start settings; `None` where the problem cannot be set up.
#[cfg(feature = "ipopt")]
fn ipopt_replay(
    vehicle: &Arc<Vehicle>,
    c: &RegenerationCase,
) -> anyhow::Result<Option<IpoptReplayed>> {
    use ascent_planner::ipopt::{solve, IpoptSettings};
    let mut planner = RecedingPlanner::new(vehicle.clone(), c.settings);
    // From the plan in force, as the warm solve starts: Ipopt does not resume carried work.
    planner.restore(&c.plan)?;
    let Ok(wp) = planner.warm_problem(c.state, c.factors) else {
        return Ok(None);
    };
    let mut tr = wp.transcription;
    let settings = IpoptSettings {
        max_seconds: Some(IPOPT_MAX_SECONDS),
        ..IpoptSettings::warm()
    };
    let multipliers = Some((&wp.lambda0[..], &wp.mu0[..]));
    Ok(match solve(&mut tr, &wp.w0, multipliers, &settings) {
        Ok(r) => Some(IpoptReplayed {
            ms: r.seconds * 1e3,
            iterations: r.iterations,
            converged: r.status.converged(),
            final_mass_kg: ascent_planner::solution::Trajectory::from_vector(&tr, &r.w)
                .final_mass_kg(),
        }),
        Err(e) => {
            tracing::warn!(flight = %c.flight, request = c.request, "{e}");
            None
        }
    })
}

#[cfg(not(feature = "ipopt"))]
fn ipopt_replay(_: &Arc<Vehicle>, _: &RegenerationCase) -> anyhow::Result<Option<IpoptReplayed>> {
    Ok(None)
}

/// This machine's work rate, what `[guidance] work_per_s` calibrates: reference QP iterations
/// per second of wall time over the solves of 50 ms or more (shorter ones are dominated by
/// the evaluations around the QPs). Measured here one solve at a time on an otherwise idle
/// machine; in a flight the planner shares the cores with the other nodes.
fn print_work_rate(solved: &[&Replayed]) {
    let mut rate: Vec<f64> = solved
        .iter()
        .filter(|x| x.ms >= 50.0 && x.work > 0.0)
        .map(|x| x.work / (x.ms * 1e-3))
        .collect();
    if rate.is_empty() {
        return;
    }
    rate.sort_by(f64::total_cmp);
    let p = |q: f64| super::bench::percentile(&rate, q);
    println!(
        "  work rate of this machine, reference QP iterations per second (solves of 50 ms or more, {}): p10 {:.0}, median {:.0}, p90 {:.0}; lockstep buys work at {REFERENCE_WORK_PER_S:.0} unless [guidance] work_per_s says otherwise",
        rate.len(),
        p(0.1),
        p(0.5),
        p(0.9)
    );
}

/// Ipopt's wall-time limit per request in the benchmark.
#[cfg(feature = "ipopt")]
const IPOPT_MAX_SECONDS: f64 = 120.0;

fn print_distribution(r: &[Replayed], deadline_s: f64) {
    let solved: Vec<&Replayed> = r.iter().filter(|x| x.outcome != "skipped").collect();
    let mut ms: Vec<f64> = solved.iter().map(|x| x.ms).collect();
    ms.sort_by(f64::total_cmp);
    let mut ip: Vec<f64> = solved.iter().map(|x| x.ip_iterations as f64).collect();
    ip.sort_by(f64::total_cmp);
    let p = |v: &[f64], q: f64| super::bench::percentile(v, q);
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
    let mut work: Vec<f64> = solved.iter().map(|x| x.work).collect();
    work.sort_by(f64::total_cmp);
    for (what, v) in [
        ("wall time ms", &ms),
        ("QP interior-point iterations", &ip),
        ("work, reference QP iterations", &work),
    ] {
        println!(
            "  {what}: median {:.0}, p90 {:.0}, p99 {:.0}, p99.9 {:.0}, max {:.0}",
            p(v, 0.5),
            p(v, 0.9),
            p(v, 0.99),
            p(v, 0.999),
            v.last().copied().unwrap_or(f64::NAN)
        );
    }
    print_work_rate(&solved);
    // The same share by work, which does not depend on the machine's load: the QP
    // iterations the reference machine does in d.
    let work_d = deadline_s * REFERENCE_WORK_PER_S;
    let on_time_work = solved
        .iter()
        .filter(|x| x.outcome == "converged" && x.work <= work_d)
        .count();
    println!(
        "  on time (converged within d = {deadline_s} s): {on_time} of {} ({:.2} %); by work (≤ {work_d:.0} reference QP iterations): {on_time_work} ({:.2} %)",
        solved.len(),
        100.0 * on_time as f64 / solved.len().max(1) as f64,
        100.0 * on_time_work as f64 / solved.len().max(1) as f64
    );
    print_budgeted(&solved, work_d);
    print_ipopt(&solved, deadline_s);
    let mut worst: Vec<&&Replayed> = solved.iter().collect();
    worst.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    for w in worst.iter().take(5) {
        println!(
            "  slowest: {:.0} ms, {} iterations, {} IP iterations, {} — {} request {} (t = {:.1} s)",
            w.ms, w.iterations, w.ip_iterations, w.outcome, w.flight, w.request, w.t_s
        );
    }
}

/// The requests as flights make them, within the work budget of d: the share whose plan
/// is in force by the deadline, those accepted at the budget, and how far the accepted
/// plans' final masses are from the unbounded optimum.
fn print_budgeted(solved: &[&Replayed], work_d: f64) {
    let b: Vec<(&Replayed, &BudgetedReplayed)> = solved
        .iter()
        .filter_map(|x| x.budgeted.as_ref().map(|b| (*x, b)))
        .collect();
    let in_force = b.iter().filter(|(_, b)| b.in_force).count();
    let accepted: Vec<f64> = b
        .iter()
        .filter(|(_, b)| b.acceptable)
        .filter_map(|(x, b)| Some((b.final_mass_kg? - x.final_mass_kg?).abs()))
        .collect();
    let n_acc = b.iter().filter(|(_, b)| b.acceptable).count();
    println!(
        "  with the budget of d ({work_d:.0} reference QP iterations), as in a flight: in force by the deadline {in_force} of {} ({:.2} %); {n_acc} of them acceptable at the budget, final mass within {:.2} kg of the unbounded optimum",
        b.len(),
        100.0 * in_force as f64 / b.len().max(1) as f64,
        accepted.iter().cloned().fold(0.0, f64::max)
    );
    // How long a flight waits for its answer (a plan, or the plan in force kept) when the
    // work budget bounds it: within d while the machine does 450 reference iterations a
    // second (a realtime flight bounds the wall time itself).
    let mut ms: Vec<f64> = b.iter().map(|(_, b)| b.ms).collect();
    ms.sort_by(f64::total_cmp);
    let p = |q: f64| super::bench::percentile(&ms, q);
    println!(
        "    wall time to the answer at this work rate, ms: median {:.0}, p90 {:.0}, p99 {:.0}, p99.9 {:.0}, max {:.0}",
        p(0.5),
        p(0.9),
        p(0.99),
        p(0.999),
        ms.last().copied().unwrap_or(f64::NAN)
    );
}

/// Ipopt's distribution over the same requests, beside the planner's (`--features ipopt`).
fn print_ipopt(solved: &[&Replayed], deadline_s: f64) {
    let ip: Vec<(&Replayed, &IpoptReplayed)> = solved
        .iter()
        .filter_map(|r| r.ipopt.as_ref().map(|i| (*r, i)))
        .collect();
    if ip.is_empty() {
        return;
    }
    let p = |v: &[f64], q: f64| super::bench::percentile(v, q);
    let mut ms: Vec<f64> = ip.iter().map(|(_, i)| i.ms).collect();
    ms.sort_by(f64::total_cmp);
    let mut planner_ms: Vec<f64> = ip.iter().map(|(r, _)| r.ms).collect();
    planner_ms.sort_by(f64::total_cmp);
    let planner_ms = &planner_ms[..];
    let mut it: Vec<f64> = ip.iter().map(|(_, i)| i.iterations as f64).collect();
    it.sort_by(f64::total_cmp);
    let converged = ip.iter().filter(|(_, i)| i.converged).count();
    let on_time = ip
        .iter()
        .filter(|(_, i)| i.converged && i.ms <= deadline_s * 1e3)
        .count();
    println!(
        "Ipopt on the same {} requests (warm start, barrier 1e-4): {converged} converged, {on_time} ({:.2} %) within d",
        ip.len(),
        100.0 * on_time as f64 / ip.len() as f64
    );
    println!(
        "  {:<22}{:>10}{:>10}{:>10}{:>10}{:>10}",
        "", "median", "p90", "p99", "p99.9", "max"
    );
    let row = |what: &str, v: &[f64]| {
        print!("  {what:<22}");
        for q in [0.5, 0.9, 0.99, 0.999, 1.0] {
            print!("{:>10.0}", p(v, q));
        }
        println!();
    };
    row("Ipopt wall time ms", &ms);
    row("Ipopt iterations", &it);
    row("planner wall time ms", planner_ms);
    print!("  {:<22}", "ratio planner / Ipopt");
    for q in [0.5, 0.9, 0.99, 0.999, 1.0] {
        print!("{:>10.2}", p(planner_ms, q) / p(&ms, q));
    }
    println!();
    let both: Vec<f64> = ip
        .iter()
        .filter_map(|(r, i)| {
            let m = r.final_mass_kg?;
            i.converged
                .then(|| ((m - i.final_mass_kg) / i.final_mass_kg).abs())
        })
        .collect();
    let agree = both.iter().filter(|g| **g <= 5e-4).count();
    println!(
        "  both converged: {}; final mass within 0.05 %: {agree}; largest gap {:.4} %",
        both.len(),
        100.0 * both.iter().cloned().fold(0.0, f64::max)
    );
    // The requests where the two disagree: which optimum each found.
    for (r, i) in &ip {
        let Some(m) = r.final_mass_kg.filter(|_| i.converged) else {
            continue;
        };
        let gap = (m - i.final_mass_kg) / i.final_mass_kg;
        if gap.abs() > 5e-4 {
            println!(
                "    gap {:+.3} %: planner {m:.1} kg, Ipopt {:.1} kg — {} request {} (t = {:.1} s)",
                100.0 * gap,
                i.final_mass_kg,
                r.flight,
                r.request,
                r.t_s
            );
        }
    }
}
