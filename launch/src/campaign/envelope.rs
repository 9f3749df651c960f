//! `ascent envelope <campaign files…>`: the guidance's robustness envelope. Each file is an
//! ordinary campaign whose `[envelope]` section names its family (the dispersion it
//! widens), the family's axis and its level on that axis. Each is flown into
//! `<out>/<campaign name>/` as `ascent campaign` would; then the success rate and the p99
//! errors are tabulated per family against the level, with the failure mode of each
//! failed case (`envelope.md`, `envelope.json`), and plotted (`envelope-<family>.svg`
//! and `.png`).

use super::coordinator::BusPlan;
use super::file::Campaign;
use super::report::{ResultRecord, Summary};
use anyhow::Context;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug, Clone)]
pub struct EnvelopeArgs {
    /// Campaign files with an `[envelope]` section: one per family and level.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Run folder (default: runs/envelope); each level's campaign goes into a folder of its
    /// own there.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Fly only each campaign's first N cases.
    #[arg(long)]
    pub cases: Option<usize>,
    /// Worker processes to start on this machine.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Keep the results already in each level's folder and fly only the cases without one
    /// (`ascent campaign --resume`); with every case done, this only tabulates.
    #[arg(long)]
    pub resume: bool,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
}

/// One level of one family: what its campaign gave.
#[derive(Debug, Clone, Serialize)]
pub struct Level {
    pub family: String,
    pub axis: String,
    pub level: f64,
    pub campaign: String,
    pub cases: usize,
    pub succeeded: usize,
    pub success_rate: f64,
    /// p50, p99 and max of |Δh| [m], |Δv| [m/s], |Δθ| [°] over the completed cases.
    pub p50: [f64; 3],
    pub p99: [f64; 3],
    pub max: [f64; 3],
    /// The success bounds on |Δh|, |Δv|, |Δθ| (the campaign's `[success]`).
    pub bounds: [f64; 3],
    /// Share of the regenerations that were not in force by their deadline.
    pub failed_regeneration_share: f64,
    pub failures: Vec<Failure>,
}

/// A failed case and how it failed.
#[derive(Debug, Clone, Serialize)]
pub struct Failure {
    pub case_id: u64,
    pub mode: String,
    pub drawn: BTreeMap<String, f64>,
}

/// `ascent envelope`: fly every level, then tabulate and plot.
pub fn run(args: &EnvelopeArgs) -> anyhow::Result<Vec<Level>> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/envelope"));
    let campaigns = load_levels(args)?;
    let plan = BusPlan {
        connect: None,
        listen: Vec::new(),
        local_workers: args.workers,
        quiet: args.quiet,
    };
    let mut levels = Vec::new();
    for c in &campaigns {
        let dir = out.join(&c.spec.campaign.name);
        let run = super::fly(c, &dir, &plan, args.resume)?;
        levels.push(level(c, &run.summary, &run.records));
        if !args.quiet {
            let l = levels.last().expect("just pushed");
            tracing::info!(
                "envelope {} at {}: {} of {} succeeded",
                l.family,
                l.level,
                l.succeeded,
                l.cases
            );
        }
    }
    levels.sort_by(|a, b| {
        (a.family.as_str(), a.level)
            .partial_cmp(&(b.family.as_str(), b.level))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    write(&out, &levels)?;
    print!("{}", markdown(&levels, &out));
    Ok(levels)
}

/// Every file, loaded with the command line's case count; each must have `[envelope]`.
fn load_levels(args: &EnvelopeArgs) -> anyhow::Result<Vec<Campaign>> {
    let mut names = BTreeMap::new();
    args.files
        .iter()
        .map(|f| {
            let mut c = Campaign::load(f)?;
            anyhow::ensure!(
                c.spec.envelope.is_some(),
                "{}: no [envelope] section (family, axis, level): an envelope is made of campaigns that name their place in it",
                f.display()
            );
            if let Some(other) = names.insert(c.spec.campaign.name.clone(), f.clone()) {
                anyhow::bail!(
                    "{} and {}: both name the campaign `{}`, whose results would share a folder",
                    other.display(),
                    f.display(),
                    c.spec.campaign.name
                );
            }
            if let Some(n) = args.cases {
                anyhow::ensure!(n > 0, "--cases must be at least 1");
                c.spec.campaign.cases = n;
            }
            Ok(c)
        })
        .collect()
}

/// The row of one level.
fn level(c: &Campaign, s: &Summary, records: &[ResultRecord]) -> Level {
    let e = c.spec.envelope.as_ref().expect("checked on load");
    let failures = records
        .iter()
        .filter(|r| !r.succeeded(&c.spec.success))
        .map(|r| Failure {
            case_id: r.case_id,
            mode: failure_mode(r, &s.success_bounds),
            drawn: r.drawn.clone(),
        })
        .collect();
    Level {
        family: e.family.clone(),
        axis: e.axis.clone(),
        level: e.level,
        campaign: c.spec.campaign.name.clone(),
        cases: s.cases,
        succeeded: s.succeeded,
        success_rate: s.success_rate,
        p50: [0, 1, 2].map(|i| s.abs_error_quantiles[i][0]),
        p99: [0, 1, 2].map(|i| s.abs_error_quantiles[i][3]),
        max: [0, 1, 2].map(|i| s.abs_error_quantiles[i][4]),
        bounds: s.success_bounds,
        failed_regeneration_share: s.failed_regenerations as f64 / s.regenerations.max(1) as f64,
        failures,
    }
}

/// How a case failed: it did not complete (and why), or which terminal errors missed their
/// bounds.
fn failure_mode(r: &ResultRecord, bounds: &[f64; 3]) -> String {
    if r.outcome != "completed" {
        return format!("{}: {}", r.outcome, r.message);
    }
    let names = [("Δh", "m"), ("Δv", "m/s"), ("Δθ", "°")];
    let missed: Vec<String> = r
        .errors()
        .iter()
        .zip(bounds)
        .zip(names)
        .filter(|((e, b), _)| e.abs() > **b)
        .map(|((e, b), (n, u))| format!("{n} {e:+.2} {u} (bound {b} {u})"))
        .collect();
    format!("missed: {}", missed.join(", "))
}

fn write(out: &Path, levels: &[Level]) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("envelope.md"), markdown(levels, out))?;
    std::fs::write(
        out.join("envelope.json"),
        serde_json::to_string_pretty(levels)?,
    )?;
    for (family, rows) in families(levels) {
        figure(&out.join(format!("envelope-{family}.svg")), &rows)?;
    }
    Ok(())
}

fn families(levels: &[Level]) -> BTreeMap<&str, Vec<&Level>> {
    let mut f: BTreeMap<&str, Vec<&Level>> = BTreeMap::new();
    for l in levels {
        f.entry(&l.family).or_default().push(l);
    }
    f
}

/// One figure per family: the success rate, and the p50 and p99 of each terminal error
/// beside its success bound, against the level.
fn figure(path: &Path, rows: &[&Level]) -> anyhow::Result<()> {
    use crate::outputs::figures::{write_panels, Panel};
    let series = |f: &dyn Fn(&Level) -> f64| rows.iter().map(|l| (l.level, f(l))).collect();
    let errors = |i: usize, title, y_label| Panel {
        title,
        y_label,
        series: vec![
            ("p50", series(&|l| l.p50[i])),
            ("p99", series(&|l| l.p99[i])),
            ("success bound", series(&|l| l.bounds[i])),
        ],
    };
    let panels = [
        Panel {
            title: "success",
            y_label: "share of cases [%]",
            series: vec![("success", series(&|l| 100.0 * l.success_rate))],
        },
        errors(0, "altitude error", "|Δh| [m]"),
        errors(1, "velocity error", "|Δv| [m/s]"),
        errors(2, "path-angle error", "|Δθ| [°]"),
    ];
    write_panels(path, &rows[0].axis, &panels, 2)
}

/// The envelope as Markdown: a table per family and the first failures' modes.
pub fn markdown(levels: &[Level], out: &Path) -> String {
    let mut m = String::from("# Robustness envelope\n");
    for (family, rows) in families(levels) {
        let _ = writeln!(m, "\n## {family} ({})\n", rows[0].axis);
        m.push_str("| level | cases | success | p99 abs Δh [m] | p99 abs Δv [m/s] | p99 abs Δθ [°] | max abs Δh [m] | regenerations not in force |\n");
        m.push_str("|---|---|---|---|---|---|---|---|\n");
        for l in &rows {
            let _ = writeln!(
                m,
                "| {} | {} | {:.1} % | {:.3} | {:.4} | {:.4} | {:.3} | {:.1} % |",
                l.level,
                l.cases,
                100.0 * l.success_rate,
                l.p99[0],
                l.p99[1],
                l.p99[2],
                l.max[0],
                100.0 * l.failed_regeneration_share
            );
        }
        match rows.iter().find(|l| !l.failures.is_empty()) {
            None => m.push_str("\nNo case failed at any level.\n"),
            Some(first) => {
                let _ = writeln!(
                    m,
                    "\nThe first failures, at level {} (`{}/{}/cases/`):",
                    first.level,
                    out.display(),
                    first.campaign
                );
                for f in first.failures.iter().take(5) {
                    let _ = writeln!(m, "- case {}: {}", f.case_id, f.mode);
                }
            }
        }
        let _ = writeln!(m, "\nFigure: `{}/envelope-{family}.svg`.", out.display());
    }
    m
}
