//! The campaign's report: success rate, percentiles of the terminal errors beside the paper's
//! Table 5 worst case, regeneration-time percentiles, the worst cases with their seeds and
//! files, and histograms of the terminal errors (SVG).

use super::draw::Case;
use super::file::SuccessSection;
use anyhow::Context;
use ascent_msgs::{CaseOutcome, CaseResult, ErrorBudget, TerminalErrors};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Table 5's largest |error| over the eight corners: Δh 0.153 m (+,−,+), Δv 0.720 m/s
/// (+,−,+), Δθ 0.066° (+,+,+).
pub const TABLE5_WORST: [f64; 3] = [0.153, 0.720, 0.066];

/// One case's result as `results.jsonl` lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultRecord {
    pub case_id: u64,
    pub session: String,
    pub seed: u64,
    pub drawn: BTreeMap<String, f64>,
    pub worker: String,
    pub attempt: u32,
    /// completed | incomplete | timed out | failed
    pub outcome: String,
    pub altitude_error_m: f64,
    pub velocity_error_mps: f64,
    pub path_angle_error_deg: f64,
    pub final_time_s: f64,
    pub final_mass_kg: f64,
    pub max_dynamic_pressure_pa: f64,
    pub regenerations: u32,
    pub failed_regenerations: u32,
    pub regeneration_solve_ms: Vec<f64>,
    pub wall_time_s: f64,
    pub message: String,
    /// The terminal error by source (`summary.json`'s `error_budget`); absent in results
    /// written before it was sent, and for cases that did not fly.
    #[serde(default)]
    pub error_budget: Option<BudgetRecord>,
}

/// A terminal error: Δh [m], Δv [m/s], Δθ [deg].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorsRecord {
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub path_angle_deg: f64,
}

impl From<TerminalErrors> for ErrorsRecord {
    fn from(e: TerminalErrors) -> Self {
        ErrorsRecord {
            altitude_m: e.altitude_m,
            velocity_mps: e.velocity_mps,
            path_angle_deg: e.path_angle_deg,
        }
    }
}

impl ErrorsRecord {
    fn get(&self, i: usize) -> f64 {
        [self.altitude_m, self.velocity_mps, self.path_angle_deg][i]
    }
}

/// A case's error budget as `results.jsonl` lists it (see `crate::outputs::error_budget`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BudgetRecord {
    pub last_plan_from_s: f64,
    pub planned_miss: ErrorsRecord,
    pub tracking_at_last_plan: ErrorsRecord,
    pub tracker_after: ErrorsRecord,
    pub rest: ErrorsRecord,
    pub estimator_at_end: ErrorsRecord,
}

impl From<ErrorBudget> for BudgetRecord {
    fn from(b: ErrorBudget) -> Self {
        BudgetRecord {
            last_plan_from_s: b.last_plan_from_s,
            planned_miss: b.planned_miss.into(),
            tracking_at_last_plan: b.tracking_at_last_plan.into(),
            tracker_after: b.tracker_after.into(),
            rest: b.rest.into(),
            estimator_at_end: b.estimator_at_end.into(),
        }
    }
}

impl BudgetRecord {
    /// The sources, in the report's order, with their names.
    fn sources(&self) -> [(&'static str, ErrorsRecord); 5] {
        [
            ("planned miss of the last plan", self.planned_miss),
            (
                "tracking error when the last plan came into force",
                self.tracking_at_last_plan,
            ),
            ("added by the tracker after it", self.tracker_after),
            ("rest (the target speed depends on h)", self.rest),
            (
                "estimator at the end (beside the sum)",
                self.estimator_at_end,
            ),
        ]
    }
}

/// One source of the terminal error over the campaign's completed cases.
#[derive(Debug, Clone, Serialize)]
pub struct BudgetLine {
    pub source: String,
    /// Of |Δh|, |Δv|, |Δθ| from this source: p50, p90, p95, p99, max.
    pub abs_quantiles: [[f64; 5]; 3],
    /// Mean signed Δh, Δv, Δθ from this source (a bias shows here).
    pub mean: [f64; 3],
}

pub fn outcome_name(o: CaseOutcome) -> &'static str {
    match o {
        CaseOutcome::Completed => "completed",
        CaseOutcome::Incomplete => "incomplete",
        CaseOutcome::TimedOut => "timed out",
        CaseOutcome::Failed => "failed",
    }
}

impl ResultRecord {
    pub fn new(case: &Case, r: &CaseResult) -> Self {
        ResultRecord {
            case_id: case.id,
            session: case.session.clone(),
            seed: case.seed,
            drawn: case.drawn.clone(),
            worker: r.header.sender.clone(),
            attempt: r.attempt,
            outcome: outcome_name(r.outcome).into(),
            altitude_error_m: r.altitude_error_m,
            velocity_error_mps: r.velocity_error_mps,
            path_angle_error_deg: r.path_angle_error_deg,
            final_time_s: r.final_time_s,
            final_mass_kg: r.final_mass_kg,
            max_dynamic_pressure_pa: r.max_dynamic_pressure_pa,
            regenerations: r.regenerations,
            failed_regenerations: r.failed_regenerations,
            regeneration_solve_ms: r.regeneration_solve_ms.clone(),
            wall_time_s: r.wall_time_s,
            message: r.message.clone(),
            error_budget: r.error_budget.map(BudgetRecord::from),
        }
    }

    pub fn errors(&self) -> [f64; 3] {
        [
            self.altitude_error_m,
            self.velocity_error_mps,
            self.path_angle_error_deg,
        ]
    }

    /// Completed within the success bounds.
    pub fn succeeded(&self, s: &SuccessSection) -> bool {
        let e = self.errors();
        self.outcome == "completed"
            && e[0].abs() <= s.altitude_m
            && e[1].abs() <= s.velocity_mps
            && e[2].abs() <= s.path_angle_deg
    }

    /// How far outside the success bounds (max of |error| / bound); ∞ if not completed.
    pub fn score(&self, s: &SuccessSection) -> f64 {
        if self.outcome != "completed" {
            return f64::INFINITY;
        }
        let e = self.errors();
        (e[0].abs() / s.altitude_m)
            .max(e[1].abs() / s.velocity_mps)
            .max(e[2].abs() / s.path_angle_deg)
    }
}

/// The p-quantile (0..1) of sorted values, nearest rank.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

const QUANTILES: [(&str, f64); 5] = [
    ("p50", 0.5),
    ("p90", 0.9),
    ("p95", 0.95),
    ("p99", 0.99),
    ("max", 1.0),
];

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub campaign: String,
    pub cases: usize,
    pub succeeded: usize,
    pub success_rate: f64,
    pub outcomes: BTreeMap<String, usize>,
    pub success_bounds: [f64; 3],
    /// Of |Δh|, |Δv|, |Δθ| over the completed cases: p50, p90, p95, p99, max.
    pub abs_error_quantiles: [[f64; 5]; 3],
    /// Signed min and max of each error over the completed cases.
    pub error_range: [[f64; 2]; 3],
    pub table5_worst: [f64; 3],
    /// Solve time of every regeneration of every case [ms]: p50, p90, p95, p99, max.
    pub regeneration_ms_quantiles: [f64; 5],
    pub regenerations: usize,
    pub failed_regenerations: usize,
    /// Wall time per case [s]: p50, p90, p95, p99, max.
    pub case_wall_s_quantiles: [f64; 5],
    pub worst: Vec<ResultRecord>,
    /// The terminal error by source over the completed cases that have a budget.
    pub error_budget: Vec<BudgetLine>,
    /// How many completed cases have one.
    pub error_budget_cases: usize,
    pub bus: super::coordinator::BusStats,
    pub cases_per_minute: f64,
}

pub fn summarize(
    campaign: &str,
    records: &[ResultRecord],
    success: &SuccessSection,
    bus: super::coordinator::BusStats,
    worst_n: usize,
) -> Summary {
    let completed: Vec<&ResultRecord> = records
        .iter()
        .filter(|r| r.outcome == "completed")
        .collect();
    let q = |v: Vec<f64>| {
        let s = sorted(v);
        QUANTILES.map(|(_, p)| percentile(&s, p))
    };
    let abs_error_quantiles =
        [0, 1, 2].map(|i| q(completed.iter().map(|r| r.errors()[i].abs()).collect()));
    let error_range = [0, 1, 2].map(|i| {
        let s = sorted(completed.iter().map(|r| r.errors()[i]).collect());
        [
            s.first().copied().unwrap_or(f64::NAN),
            s.last().copied().unwrap_or(f64::NAN),
        ]
    });
    let all_ms: Vec<f64> = records
        .iter()
        .flat_map(|r| r.regeneration_solve_ms.iter().copied())
        .collect();
    let budgets: Vec<&BudgetRecord> = completed
        .iter()
        .filter_map(|r| r.error_budget.as_ref())
        .collect();
    let error_budget = budget_lines(&budgets);
    let mut outcomes = BTreeMap::new();
    for r in records {
        *outcomes.entry(r.outcome.clone()).or_insert(0) += 1;
    }
    let succeeded = records.iter().filter(|r| r.succeeded(success)).count();
    let mut worst: Vec<ResultRecord> = records.to_vec();
    worst.sort_by(|a, b| b.score(success).total_cmp(&a.score(success)));
    worst.truncate(worst_n);
    // Only the cases flown in this run (not those a resumed run kept).
    let flown = records.len().saturating_sub(bus.resumed);
    let cases_per_minute = flown as f64 / (bus.wall_time_s.max(1e-9) / 60.0);
    Summary {
        campaign: campaign.into(),
        cases: records.len(),
        succeeded,
        success_rate: succeeded as f64 / records.len().max(1) as f64,
        outcomes,
        success_bounds: [
            success.altitude_m,
            success.velocity_mps,
            success.path_angle_deg,
        ],
        abs_error_quantiles,
        error_range,
        table5_worst: TABLE5_WORST,
        regenerations: all_ms.len(),
        regeneration_ms_quantiles: q(all_ms),
        failed_regenerations: records
            .iter()
            .map(|r| r.failed_regenerations as usize)
            .sum(),
        case_wall_s_quantiles: q(records.iter().map(|r| r.wall_time_s).collect()),
        worst,
        error_budget,
        error_budget_cases: budgets.len(),
        bus,
        cases_per_minute,
    }
}

/// The quantiles and means of each source of the terminal error.
fn budget_lines(budgets: &[&BudgetRecord]) -> Vec<BudgetLine> {
    let Some(first) = budgets.first() else {
        return Vec::new();
    };
    (0..first.sources().len())
        .map(|k| {
            let part = |b: &BudgetRecord, i: usize| b.sources()[k].1.get(i);
            let abs_quantiles = [0, 1, 2].map(|i| {
                let s = sorted(budgets.iter().map(|b| part(b, i).abs()).collect());
                QUANTILES.map(|(_, p)| percentile(&s, p))
            });
            let mean = [0, 1, 2]
                .map(|i| budgets.iter().map(|b| part(b, i)).sum::<f64>() / budgets.len() as f64);
            BudgetLine {
                source: first.sources()[k].0.to_string(),
                abs_quantiles,
                mean,
            }
        })
        .collect()
}

impl Summary {
    /// The report as Markdown (also printed).
    pub fn markdown(&self, run_dir: &Path) -> String {
        let mut s = String::new();
        let b = &self.success_bounds;
        let _ = writeln!(s, "# Campaign `{}`\n", self.campaign);
        let _ = writeln!(
            s,
            "Success: {}/{} = {:.1} % (completed, |Δh| ≤ {} m, |Δv| ≤ {} m/s, |Δθ| ≤ {}°). Outcomes: {}.\n",
            self.succeeded,
            self.cases,
            100.0 * self.success_rate,
            b[0],
            b[1],
            b[2],
            self.outcomes
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        if self.abs_error_quantiles[0][0].is_nan() {
            let _ = writeln!(
                s,
                "No case completed: there are no terminal errors to rank."
            );
        } else {
            let _ = writeln!(
                s,
                "| terminal error (completed cases) | p50 | p90 | p95 | p99 | max | signed range | Table 5 worst |"
            );
            let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
            for (i, name) in ["abs Δh [m]", "abs Δv [m/s]", "abs Δθ [°]"]
                .iter()
                .enumerate()
            {
                let q = &self.abs_error_quantiles[i];
                let r = &self.error_range[i];
                let _ = writeln!(
                    s,
                    "| {name} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:+.4} … {:+.4} | {} |",
                    q[0], q[1], q[2], q[3], q[4], r[0], r[1], self.table5_worst[i]
                );
            }
        }
        let q = &self.regeneration_ms_quantiles;
        let _ = if self.regenerations == 0 {
            writeln!(s, "\nRegenerations: none.")
        } else {
            writeln!(
                s,
                "\nRegenerations: {} (failed {}); solve time [ms] p50 {:.0}, p90 {:.0}, p95 {:.0}, p99 {:.0}, max {:.0}.",
                self.regenerations, self.failed_regenerations, q[0], q[1], q[2], q[3], q[4]
            )
        };
        let w = &self.case_wall_s_quantiles;
        let _ = writeln!(
            s,
            "Wall time per case [s]: p50 {:.1}, p90 {:.1}, max {:.1}. Campaign: {:.1} s from the first hand-out ({:.1} s in all), {:.1} cases/min, workers {}; re-queued {}, re-sent {}, duplicate results dropped {}{}.",
            w[0],
            w[1],
            w[4],
            self.bus.wall_time_s,
            self.bus.total_wall_time_s,
            self.cases_per_minute,
            self.bus.workers_seen.len(),
            self.bus.requeued,
            self.bus.resent,
            self.bus.duplicate_results,
            if self.bus.resumed > 0 {
                format!(
                    "; {} results kept from the run this one resumed (not in the wall time or the rate)",
                    self.bus.resumed
                )
            } else {
                String::new()
            }
        );
        self.budget_markdown(&mut s);
        let _ = writeln!(s, "\n## Worst cases\n");
        let _ = writeln!(
            s,
            "| case | outcome | Δh [m] | Δv [m/s] | Δθ [°] | failed regen. | noise seed | drawn | re-run |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        for r in &self.worst {
            let drawn: Vec<String> = r
                .drawn
                .iter()
                .map(|(k, v)| format!("{k} {v:+.4}"))
                .collect();
            // A timed-out or failed case has no numbers (its message says why).
            let flown = r.outcome == "completed" || r.outcome == "incomplete";
            let num = |v: f64, digits: usize| {
                if flown {
                    format!("{v:+.digits$}")
                } else {
                    "—".to_string()
                }
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | `ascent run {}` |",
                r.case_id,
                r.outcome,
                num(r.altitude_error_m, 4),
                num(r.velocity_error_mps, 4),
                num(r.path_angle_error_deg, 5),
                if flown {
                    format!("{}/{}", r.failed_regenerations, r.regenerations)
                } else {
                    "—".to_string()
                },
                r.seed,
                drawn.join(", "),
                run_dir
                    .join("cases")
                    .join(format!("case-{:04}.toml", r.case_id))
                    .display()
            );
        }
        let _ = writeln!(
            s,
            "\nHistograms: `{}`.",
            run_dir.join("histograms.svg").display()
        );
        s
    }
}

impl Summary {
    /// The error budget's table, and which source of the four that sum to the error is the
    /// largest at p99 for each error.
    fn budget_markdown(&self, s: &mut String) {
        if self.error_budget.is_empty() {
            return;
        }
        let _ = writeln!(
            s,
            "\n## Where the terminal error comes from ({} completed cases)\n",
            self.error_budget_cases
        );
        let _ = writeln!(
            s,
            "| source | abs Δh p50 / p99 [m] | mean Δh | abs Δv p50 / p99 [m/s] | mean Δv | abs Δθ p50 / p99 [°] | mean Δθ |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for l in &self.error_budget {
            let q = &l.abs_quantiles;
            let _ = writeln!(
                s,
                "| {} | {:.4} / {:.4} | {:+.4} | {:.4} / {:.4} | {:+.4} | {:.5} / {:.5} | {:+.5} |",
                l.source,
                q[0][0],
                q[0][3],
                l.mean[0],
                q[1][0],
                q[1][3],
                l.mean[1],
                q[2][0],
                q[2][3],
                l.mean[2]
            );
        }
        // The estimator's line is beside the sum, not part of it.
        let summed = &self.error_budget[..self.error_budget.len().min(4)];
        let largest = |i: usize| {
            summed
                .iter()
                .max_by(|a, b| a.abs_quantiles[i][3].total_cmp(&b.abs_quantiles[i][3]))
                .map_or("—", |l| l.source.as_str())
        };
        let _ = writeln!(
            s,
            "\nLargest source at p99: Δh — {}; Δv — {}; Δθ — {}.",
            largest(0),
            largest(1),
            largest(2)
        );
    }
}

/// Write report.md, report.json and histograms.svg into the run folder.
pub fn write(run_dir: &Path, summary: &Summary, records: &[ResultRecord]) -> anyhow::Result<()> {
    std::fs::write(run_dir.join("report.md"), summary.markdown(run_dir))
        .context("cannot write report.md")?;
    std::fs::write(
        run_dir.join("report.json"),
        serde_json::to_string_pretty(summary)?,
    )?;
    let completed: Vec<&ResultRecord> = records
        .iter()
        .filter(|r| r.outcome == "completed")
        .collect();
    histograms(
        &run_dir.join("histograms.svg"),
        &[
            (
                "altitude error Δh [m]",
                completed.iter().map(|r| r.errors()[0]).collect(),
            ),
            (
                "velocity error Δv [m/s]",
                completed.iter().map(|r| r.errors()[1]).collect(),
            ),
            (
                "path-angle error Δθ [deg]",
                completed.iter().map(|r| r.errors()[2]).collect(),
            ),
            (
                "regeneration solve time log10(ms)",
                records
                    .iter()
                    .flat_map(|r| r.regeneration_solve_ms.iter())
                    .filter(|v| **v > 0.0)
                    .map(|v| v.log10())
                    .collect(),
            ),
        ],
    )
}

/// One histogram panel per series, in a 2-column grid.
pub fn histograms(path: &Path, panels: &[(&str, Vec<f64>)]) -> anyhow::Result<()> {
    let e = |e: &dyn std::fmt::Display| anyhow::anyhow!("{}: {e}", path.display());
    let rows = panels.len().div_ceil(2) as u32;
    // Plotters measures text with the registered font, in SVG too.
    crate::outputs::figures::register_font();
    let root = SVGBackend::new(path, (1040, 320 * rows)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    for ((title, values), area) in panels.iter().zip(root.split_evenly((rows as usize, 2))) {
        let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        if finite.is_empty() {
            continue;
        }
        let (lo, hi) = finite
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let width = if hi > lo {
            hi - lo
        } else {
            lo.abs().max(1e-9) * 0.1
        };
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - width, hi + width)
        };
        let bins = (finite.len() as f64).sqrt().ceil().clamp(5.0, 40.0) as usize;
        let w = (hi - lo) / bins as f64;
        let mut counts = vec![0usize; bins];
        for v in &finite {
            let k = (((v - lo) / w) as usize).min(bins - 1);
            counts[k] += 1;
        }
        let top = *counts.iter().max().unwrap_or(&1) as f64;
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!("{title} — {} cases", finite.len()),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(lo..hi, 0.0..top * 1.1)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .y_desc("cases")
            .draw()
            .map_err(|x| e(&x))?;
        chart
            .draw_series(counts.iter().enumerate().map(|(k, c)| {
                let x0 = lo + k as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w, *c as f64)], BLUE.mix(0.6).filled())
            }))
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(id: u64, outcome: &str, e: [f64; 3]) -> ResultRecord {
        ResultRecord {
            case_id: id,
            session: format!("c-case-{id:04}"),
            seed: id,
            drawn: BTreeMap::new(),
            worker: "w".into(),
            attempt: 1,
            outcome: outcome.into(),
            altitude_error_m: e[0],
            velocity_error_mps: e[1],
            path_angle_error_deg: e[2],
            final_time_s: 130.0,
            final_mass_kg: 1e5,
            max_dynamic_pressure_pa: 7e4,
            regenerations: 2,
            failed_regenerations: 0,
            regeneration_solve_ms: vec![100.0 * (id + 1) as f64, 50.0],
            wall_time_s: 3.0,
            message: String::new(),
            error_budget: None,
        }
    }

    #[test]
    fn the_error_budget_is_aggregated_and_its_largest_source_named() {
        let e = |h: f64| ErrorsRecord {
            altitude_m: h,
            velocity_mps: 0.01 * h,
            path_angle_deg: 0.0,
        };
        let records: Vec<ResultRecord> = (0..10)
            .map(|i| {
                let t = i as f64;
                let mut r = rec(i, "completed", [0.02 * t + 0.1, 0.0, 0.0]);
                r.error_budget = Some(BudgetRecord {
                    last_plan_from_s: 250.0,
                    planned_miss: e(0.0),
                    tracking_at_last_plan: e(0.1),
                    tracker_after: e(0.02 * t),
                    rest: e(0.0),
                    estimator_at_end: e(-0.5),
                });
                r
            })
            .chain([rec(10, "completed", [1.0, 0.0, 0.0])]) // no budget: not counted
            .collect();
        let s = summarize(
            "c",
            &records,
            &SuccessSection::default(),
            Default::default(),
            3,
        );
        assert_eq!(s.error_budget_cases, 10);
        let line = |k: usize| &s.error_budget[k];
        assert_eq!(line(1).abs_quantiles[0][0], 0.1);
        assert!((line(2).abs_quantiles[0][3] - 0.18).abs() < 1e-12);
        assert!((line(2).mean[0] - 0.09).abs() < 1e-12);
        assert_eq!(line(4).mean[0], -0.5);
        let md = s.markdown(Path::new("."));
        // The estimator's 0.5 m is beside the sum: the largest summed source is the tracker's.
        assert!(
            md.contains("Largest source at p99: Δh — added by the tracker after it"),
            "{md}"
        );
    }

    #[test]
    fn summary_counts_successes_percentiles_and_worst_cases() {
        let mut records: Vec<ResultRecord> = (0..99)
            .map(|i| rec(i, "completed", [0.001 * i as f64, -0.001, 0.0001]))
            .collect();
        records.push(rec(99, "timed out", [0.0; 3]));
        records.push(rec(100, "completed", [50.0, 0.0, 0.0]));
        let s = summarize(
            "c",
            &records,
            &SuccessSection::default(),
            Default::default(),
            3,
        );
        assert_eq!(s.cases, 101);
        assert_eq!(s.succeeded, 99);
        assert_eq!(s.outcomes["timed out"], 1);
        // The worst: the timed-out case, then the one 50 m off, then the largest of the rest.
        assert_eq!(
            s.worst.iter().map(|r| r.case_id).collect::<Vec<_>>(),
            vec![99, 100, 98]
        );
        assert_eq!(s.abs_error_quantiles[0][4], 50.0);
        assert!((s.abs_error_quantiles[0][0] - 0.050).abs() < 1e-12);
        assert_eq!(s.abs_error_quantiles[1][0], 0.001);
        assert_eq!(s.error_range[1], [-0.001, 0.0]);
        assert_eq!(s.regenerations, 202);
        let dir = std::env::temp_dir().join(format!("ascent-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write(&dir, &s, &records).unwrap();
        let svg = std::fs::read_to_string(dir.join("histograms.svg")).unwrap();
        assert!(svg.contains("<rect") && svg.contains("altitude error"));
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(
            md.contains("99/101") && md.contains("case-0099.toml"),
            "{md}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
