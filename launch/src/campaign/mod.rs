//! Dispersion campaigns over the bus: `ascent campaign <file>` draws N cases from a campaign
//! file ([`file`], [`draw`]), writes each as an ordinary launch file, hands them to worker
//! processes over the bus ([`coordinator`], [`worker`]) and reports on the results
//! ([`report`]). `ascent bench campaign` measures the throughput ([`bench`]).

pub mod bench;
pub mod coordinator;
pub mod draw;
pub mod envelope;
pub mod file;
pub mod report;
pub mod resume;
pub mod worker;

use anyhow::Context;
use ascent_msgs::CaseMode;
use file::{Campaign, CampaignMode};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug, Clone)]
pub struct CampaignArgs {
    /// The campaign file (TOML).
    pub file: PathBuf,
    /// Run folder (default: runs/campaign/<name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker processes to start on this machine.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Start no local workers: only external ones (`ascent worker --connect ...`) work.
    #[arg(long)]
    pub no_local_workers: bool,
    /// Attach to this router instead of opening the embedded one.
    #[arg(long)]
    pub connect: Option<String>,
    /// The embedded router's endpoint(s), e.g. tcp/0.0.0.0:7447 for workers on other hosts
    /// (default: a free loopback port).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Fly only the first N cases (the same cases as the whole campaign's first N).
    #[arg(long)]
    pub cases: Option<usize>,
    /// Override the file's seed: other cases from the same dispersions.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the file's mode: `inprocess` or `bus`.
    #[arg(long, value_parser = ["inprocess", "bus"])]
    pub mode: Option<String>,
    /// Override the file's per-case wall-time limit [s].
    #[arg(long)]
    pub time_limit_s: Option<f64>,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Continue the campaign in the run folder: keep its results (same campaign file, same
    /// build of ascent) and fly only the cases without one.
    #[arg(long)]
    pub resume: bool,
}

/// What a campaign run returns.
pub struct CampaignRun {
    pub run_dir: PathBuf,
    pub cases: Vec<draw::Case>,
    pub records: Vec<report::ResultRecord>,
    pub summary: report::Summary,
}

/// The campaign file with the command line's overrides applied.
pub fn load(args: &CampaignArgs) -> anyhow::Result<Campaign> {
    let mut c = Campaign::load(&args.file)?;
    if let Some(n) = args.cases {
        anyhow::ensure!(n > 0, "--cases must be at least 1");
        c.spec.campaign.cases = n;
    }
    if let Some(seed) = args.seed {
        c.spec.campaign.seed = seed;
    }
    if let Some(m) = &args.mode {
        c.spec.campaign.mode = if m == "bus" {
            CampaignMode::Bus
        } else {
            CampaignMode::Inprocess
        };
    }
    if let Some(t) = args.time_limit_s {
        anyhow::ensure!(t.is_finite() && t > 0.0, "--time-limit-s must be positive");
        c.spec.campaign.time_limit_s = t;
    }
    Ok(c)
}

/// `ascent campaign`: draw, fly over the bus, report.
pub fn run(args: &CampaignArgs) -> anyhow::Result<CampaignRun> {
    let c = load(args)?;
    let run_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/campaign").join(&c.spec.campaign.name));
    let plan = coordinator::BusPlan {
        connect: args.connect.clone(),
        listen: args.listen.clone(),
        local_workers: if args.no_local_workers {
            0
        } else {
            args.workers
        },
        quiet: args.quiet,
    };
    let out = fly(&c, &run_dir, &plan, args.resume)?;
    print!("{}", out.summary.markdown(&out.run_dir));
    Ok(out)
}

/// Write the cases into the run folder, fly them, write the report. With `resume`, the
/// results already in the run folder are kept and their cases not flown again.
pub fn fly(
    c: &Campaign,
    run_dir: &Path,
    plan: &coordinator::BusPlan,
    resume: bool,
) -> anyhow::Result<CampaignRun> {
    let cases = draw::draw_cases(c)?;
    let previous = if resume {
        resume::previous_results(run_dir, &c.text, &cases)?
    } else {
        resume::Previous::default()
    };
    std::fs::create_dir_all(run_dir)
        .with_context(|| format!("cannot create {}", run_dir.display()))?;
    std::fs::write(
        run_dir.join(resume::BUILD_FILE),
        resume::build_fingerprint()?.to_string(),
    )?;
    let cases_dir = run_dir.join("cases");
    let _ = std::fs::remove_dir_all(&cases_dir);
    std::fs::create_dir_all(&cases_dir)
        .with_context(|| format!("cannot create {}", cases_dir.display()))?;
    std::fs::write(run_dir.join("campaign.toml"), &c.text)?;
    for case in &cases {
        let p = coordinator::case_path(run_dir, case);
        std::fs::write(&p, &case.launch_toml)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    let n = cases.len();
    let mut done = previous.results.len();
    if resume && !plan.quiet {
        eprintln!(
            "campaign `{}`: resuming with {done} of {n} cases done",
            c.spec.campaign.name
        );
    }
    let quiet = plan.quiet;
    let name = &c.spec.campaign.name;
    let mode = match c.spec.campaign.mode {
        CampaignMode::Inprocess => CaseMode::InProcess,
        CampaignMode::Bus => CaseMode::Bus,
    };
    let (records, stats) = coordinator::run(
        name,
        mode,
        c.spec.campaign.time_limit_s,
        &cases,
        run_dir,
        plan,
        previous,
        |r| {
            done += 1;
            if !quiet {
                eprintln!(
                    "  [{done}/{n}] case {:>4} {:<10} Δh {:+.3} m  Δv {:+.3} m/s  Δθ {:+.4}°  {:.1} s on {}",
                    r.case_id,
                    r.outcome,
                    r.altitude_error_m,
                    r.velocity_error_mps,
                    r.path_angle_error_deg,
                    r.wall_time_s,
                    r.worker
                );
            }
        },
    )?;
    let summary = report::summarize(name, &records, &c.spec.success, stats, 10);
    report::write(run_dir, &summary, &records)?;
    Ok(CampaignRun {
        run_dir: run_dir.to_path_buf(),
        cases,
        records,
        summary,
    })
}
