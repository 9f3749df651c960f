//! What a guidance run leaves: `summary.json`, `run.csv` (truth, estimate, factors, command
//! and reference at the control rate) and the analogues of the paper's Figures 3–7 as SVG.
//! In-process and bus sessions both fill a [`Run`] and write it here.

use crate::outputs::figures::{write_panels, Panel};
use crate::session::in_process::{RegenRecord, RegenStatus, StepRow, TerminalError};
use anyhow::Context;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A regeneration as `summary.json` lists it.
#[derive(Debug, Clone, Serialize)]
pub struct RegenSummary {
    pub request: u64,
    pub t_s: f64,
    pub received_at_s: f64,
    /// When its reference came into force (null without one).
    pub in_force_from_s: f64,
    pub solve_ms: f64,
    pub iterations: usize,
    pub status: RegenStatus,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub session: String,
    pub mode: String,
    pub completed: bool,
    pub end_reason: String,
    pub final_time_s: f64,
    pub terminal_error: TerminalError,
    pub final_mass_kg: f64,
    pub fuel_used_kg: f64,
    pub max_dynamic_pressure_pa: f64,
    /// The regenerations (request 0 is the off-board solve).
    pub regenerations: Vec<RegenSummary>,
    pub regeneration_solve_ms_median: f64,
    pub regeneration_solve_ms_max: f64,
    pub failed_regenerations: usize,
    /// Regenerations not in force by their deadline t_r + d: cut short by it (status
    /// `timebudget`, counted among the failed too), or converged but in force later (in
    /// realtime also: received later). See [`Summary::set_schedule`].
    pub late_regenerations: usize,
    /// Regenerations that took the terminal phase's least-miss plan: not failed, but the
    /// plan in force then plans to miss the target (its miss is in the status message).
    pub least_miss_regenerations: usize,
    pub alpha_rate_limited_share: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    pub run_dir: PathBuf,
    /// The MCAP record of every message (bus sessions).
    pub record: Option<crate::outputs::record::RecordStats>,
    /// What happened to the nodes (kills, deaths, restarts, liveliness changes after the
    /// start), in order; empty in a session without faults.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<crate::session::faults::FaultEvent>,
    /// Realtime sessions: whether the machine kept `speed` × wall time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pacing: Option<crate::session::pacing::PacingReport>,
    /// Did the mission succeed (`[success]` bounds, q_max, no loop)?
    pub verdict: Option<crate::outputs::verdict::Verdict>,
    /// The regeneration schedule (T_r, d), if the flight regenerated.
    pub schedule: Option<ScheduleSummary>,
    /// The terminal error by source ([`crate::outputs::error_budget`]).
    pub error_budget: Option<crate::outputs::error_budget::ErrorBudget>,
}

/// The summary's `schedule`.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct ScheduleSummary {
    pub period_s: f64,
    pub delay_s: f64,
    /// The solve budget of one regeneration (`[guidance] budget_s`, default d); `None` when
    /// `[guidance] deadline = false`.
    pub budget_s: Option<f64>,
}

impl Summary {
    pub fn new(
        session: &str,
        mode: &str,
        m0: f64,
        result: &crate::session::in_process::LoopResult,
        wall_time_s: f64,
        run_dir: &Path,
    ) -> Self {
        let regens: Vec<&RegenRecord> = result
            .regenerations
            .iter()
            .filter(|r| r.request > 0 && r.status != RegenStatus::Skipped)
            .collect();
        let mut ms: Vec<f64> = regens.iter().map(|r| r.solve_ms).collect();
        ms.sort_by(f64::total_cmp);
        Summary {
            session: session.into(),
            mode: mode.into(),
            completed: result.completed,
            end_reason: result.ended.clone(),
            final_time_s: result.final_time_s,
            terminal_error: result.terminal_error,
            final_mass_kg: result.final_mass_kg,
            fuel_used_kg: m0 - result.final_mass_kg,
            max_dynamic_pressure_pa: result.max_dynamic_pressure_pa,
            regenerations: result
                .regenerations
                .iter()
                .map(|r| RegenSummary {
                    request: r.request,
                    t_s: r.t_s,
                    received_at_s: r.received_at_s,
                    in_force_from_s: r.in_force_from_s,
                    solve_ms: r.solve_ms,
                    iterations: r.iterations,
                    status: r.status.clone(),
                })
                .collect(),
            regeneration_solve_ms_median: ms.get(ms.len() / 2).copied().unwrap_or(f64::NAN),
            regeneration_solve_ms_max: ms.last().copied().unwrap_or(f64::NAN),
            failed_regenerations: regens.iter().filter(|r| !r.status.published()).count(),
            late_regenerations: 0,
            least_miss_regenerations: regens
                .iter()
                .filter(|r| {
                    r.status.published()
                        && r.message
                            .starts_with(ascent_planner::horizon::LEAST_MISS_MESSAGE)
                })
                .count(),
            alpha_rate_limited_share: result.alpha_rate_limited_share,
            wall_time_s,
            real_time_factor: result.final_time_s / wall_time_s.max(1e-9),
            run_dir: run_dir.to_path_buf(),
            record: None,
            faults: Vec::new(),
            pacing: None,
            verdict: None,
            schedule: None,
            error_budget: None,
        }
    }

    /// Set the schedule, and count the late regenerations: those that spent their budget,
    /// and the converged ones in force after t_r + d or, in realtime, received after it
    /// (one control step of slack: references are taken in at steps). In lockstep the
    /// tracker's gate holds the loop at t_r + d until the request is resolved, so a
    /// reference is never received late there; its `received_at_s` is when the launcher
    /// read it, which trails the loop by however busy the machine is.
    pub fn set_schedule(&mut self, schedule: Option<ScheduleSummary>) {
        let slack = 0.0105;
        let receipt_counts = self.mode == "realtime";
        self.late_regenerations = schedule.map_or(0, |s| {
            let due = |r: &RegenSummary| r.t_s + s.delay_s + slack;
            self.regenerations
                .iter()
                .filter(|r| {
                    r.status == RegenStatus::TimeBudget
                        || (r.request > 0
                            && r.status.published()
                            && ((receipt_counts && r.received_at_s > due(r))
                                || r.in_force_from_s > due(r)))
                })
                .count()
        });
        self.schedule = schedule;
    }

    pub fn print(&self) {
        let e = &self.terminal_error;
        println!(
            "session `{}` ({}): {}",
            self.session, self.mode, self.end_reason
        );
        println!(
            "  terminal error       Δh {:+.3} m   Δv {:+.3} m/s   Δθ {:+.4} deg",
            e.altitude_m, e.velocity_mps, e.path_angle_deg
        );
        println!("  final time           {:.2} s", self.final_time_s);
        println!(
            "  final mass           {:.1} kg (fuel used {:.1} kg)",
            self.final_mass_kg, self.fuel_used_kg
        );
        println!(
            "  max dynamic pressure {:.1} kPa",
            self.max_dynamic_pressure_pa / 1e3
        );
        let n = self
            .regenerations
            .iter()
            .filter(|r| r.request > 0 && r.status != RegenStatus::Skipped)
            .count();
        println!(
            "  regenerations        {n} (failed {}, late {}, least-miss {}), solve time median {:.0} ms, max {:.0} ms",
            self.failed_regenerations,
            self.late_regenerations,
            self.least_miss_regenerations,
            self.regeneration_solve_ms_median,
            self.regeneration_solve_ms_max
        );
        println!(
            "  α at its rate limit  {:.1} % of the steps",
            100.0 * self.alpha_rate_limited_share
        );
        println!(
            "  wall time            {:.2} s ({:.1}x real time)",
            self.wall_time_s, self.real_time_factor
        );
        if let Some(b) = &self.error_budget {
            for (k, line) in b.lines().iter().enumerate() {
                let head = if k == 0 { "error budget" } else { "" };
                println!("  {head:<20} {line}");
            }
        }
        if let Some(v) = &self.verdict {
            println!("  verdict              {}", v.describe());
        }
        if let Some(p) = &self.pacing {
            println!("  pacing               {}", p.describe());
        }
        for f in &self.faults {
            println!(
                "  fault                t = {:>7.2} s  {:<9} {:<9} {}",
                f.at_s, f.node, f.event, f.detail
            );
        }
        if let Some(r) = &self.record {
            println!(
                "  record               record.mcap: {} messages on {} channels, {:.1} MB",
                r.messages,
                r.channels,
                r.bytes as f64 / 1e6
            );
        }
        println!("  run folder           {}", self.run_dir.display());
    }
}

/// Write summary.json, run.csv and the figures.
/// The verdict, the error budget and the schedule into a flight's summary (the same in
/// every session mode), then the run folder's files.
pub fn complete_and_write(
    launch: &crate::launch_file::Launch,
    run_dir: &Path,
    mut summary: Summary,
    result: &crate::session::in_process::LoopResult,
) -> anyhow::Result<Summary> {
    summary.verdict = Some(crate::outputs::verdict::of_run(launch, result));
    summary.error_budget = crate::outputs::error_budget::error_budget(
        &launch.vehicle,
        &result.rows,
        result.final_time_s,
        result.terminal_error,
    );
    summary.set_schedule(launch.schedule_summary());
    write_run(run_dir, &summary, &result.rows, &result.regenerations)?;
    Ok(summary)
}

pub fn write_run(
    dir: &Path,
    summary: &Summary,
    rows: &[StepRow],
    regens: &[RegenRecord],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(summary)?,
    )?;
    let mut w = csv::Writer::from_path(dir.join("run.csv")).context("cannot create run.csv")?;
    for r in rows {
        w.serialize(r)?;
    }
    w.flush()?;
    let mut f = std::fs::File::create(dir.join("regenerations.json"))?;
    f.write_all(serde_json::to_string_pretty(regens)?.as_bytes())?;
    figures(dir, rows, regens, summary.schedule.as_ref())
}

fn series(rows: &[StepRow], f: impl Fn(&StepRow) -> f64) -> Vec<(f64, f64)> {
    // Every 10th row is plenty for a figure (and keeps the SVG small).
    rows.iter()
        .step_by(10)
        .map(|r| (r.t_s, f(r)))
        .filter(|p| p.1.is_finite())
        .collect()
}

/// The paper's Figures 3–7: trajectory, controls, dynamic pressure, planner CPU time,
/// estimation errors.
pub fn figures(
    dir: &Path,
    rows: &[StepRow],
    regens: &[RegenRecord],
    schedule: Option<&ScheduleSummary>,
) -> anyhow::Result<()> {
    write_panels(
        &dir.join("fig3_trajectory.svg"),
        "t [s]",
        &[
            Panel {
                title: "altitude",
                y_label: "h [km]",
                series: vec![
                    ("flown", series(rows, |r| r.h_m / 1e3)),
                    ("reference", series(rows, |r| r.ref_h_m / 1e3)),
                ],
            },
            Panel {
                title: "velocity",
                y_label: "v [m/s]",
                series: vec![
                    ("flown", series(rows, |r| r.v_mps)),
                    ("reference", series(rows, |r| r.ref_v_mps)),
                ],
            },
            Panel {
                title: "flight-path angle",
                y_label: "θ [deg]",
                series: vec![
                    ("flown", series(rows, |r| r.theta_deg)),
                    ("reference", series(rows, |r| r.ref_theta_deg)),
                ],
            },
            Panel {
                title: "mass",
                y_label: "m [t]",
                series: vec![("flown", series(rows, |r| r.m_kg / 1e3))],
            },
        ],
        2,
    )?;
    write_panels(
        &dir.join("fig4_controls.svg"),
        "t [s]",
        &[
            Panel {
                title: "throttle",
                y_label: "φ",
                series: vec![("command", series(rows, |r| r.throttle))],
            },
            Panel {
                title: "angle of attack",
                y_label: "α [deg]",
                series: vec![("command", series(rows, |r| r.alpha_deg))],
            },
        ],
        2,
    )?;
    write_panels(
        &dir.join("fig5_dynamic_pressure.svg"),
        "t [s]",
        &[Panel {
            title: "dynamic pressure",
            y_label: "q [kPa]",
            series: vec![("flown", series(rows, |r| r.q_pa / 1e3))],
        }],
        1,
    )?;
    let cpu: Vec<(f64, f64)> = regens
        .iter()
        .filter(|r| r.request > 0 && r.solve_ms > 0.0)
        .map(|r| (r.t_s, r.solve_ms))
        .collect();
    let marks = schedule.map(solve_time_marks).unwrap_or_default();
    crate::outputs::figures::write_solve_times(&dir.join("fig6_planner_time.svg"), &cpu, &marks)?;
    write_panels(
        &dir.join("fig7_estimation.svg"),
        "t [s]",
        &[
            Panel {
                title: "altitude estimation error",
                y_label: "z1 − h [m]",
                series: vec![("ESO", series(rows, |r| r.est_h_m - r.h_m))],
            },
            Panel {
                title: "velocity estimation error",
                y_label: "z2 − v [m/s]",
                series: vec![("ESO", series(rows, |r| r.est_v_mps - r.v_mps))],
            },
            Panel {
                title: "path-angle estimation error",
                y_label: "z3 − θ [deg]",
                series: vec![("ESO", series(rows, |r| r.est_theta_deg - r.theta_deg))],
            },
            Panel {
                title: "scale factors",
                y_label: "K",
                series: vec![
                    ("K_T", series(rows, |r| r.k_thrust)),
                    ("K_D", series(rows, |r| r.k_drag)),
                    ("K_L", series(rows, |r| r.k_lift)),
                ],
            },
        ],
        2,
    )?;
    Ok(())
}

/// Figure 6's horizontal marks (label, ms): the deadline d, the solve budget where it is
/// not d, and T_r. At 1x: a realtime session at `speed` has 1/speed of these in wall time.
fn solve_time_marks(s: &ScheduleSummary) -> Vec<(String, f64)> {
    let mut marks = Vec::new();
    match s.budget_s {
        Some(b) if b == s.delay_s => marks.push((
            format!("deadline d = solve budget = {} s", s.delay_s),
            s.delay_s * 1e3,
        )),
        budget => {
            marks.push((format!("deadline d = {} s", s.delay_s), s.delay_s * 1e3));
            if let Some(b) = budget {
                marks.push((format!("solve budget_s = {b} s"), b * 1e3));
            }
        }
    }
    marks.push((format!("T_r = {} s", s.period_s), s.period_s * 1e3));
    marks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figure_6_marks_the_deadline_the_budget_and_the_period() {
        let s = ScheduleSummary {
            period_s: 5.0,
            delay_s: 1.0,
            budget_s: Some(1.0),
        };
        let ms = |s: ScheduleSummary| -> Vec<f64> {
            solve_time_marks(&s).into_iter().map(|m| m.1).collect()
        };
        assert_eq!(ms(s), [1e3, 5e3]);
        let b = ScheduleSummary {
            budget_s: Some(4.0),
            ..s
        };
        assert_eq!(ms(b), [1e3, 4e3, 5e3]);
        assert!(solve_time_marks(&b)[1].0.contains("budget_s = 4 s"));
        let off = ScheduleSummary {
            budget_s: None,
            ..s
        };
        assert_eq!(ms(off), [1e3, 5e3]);
    }
    use crate::session::in_process::{LoopResult, RegenRecord, TerminalError};

    fn regen(request: u64, status: RegenStatus, message: &str) -> RegenRecord {
        RegenRecord {
            request,
            t_s: 5.0 * request as f64,
            received_at_s: 5.0 * request as f64,
            in_force_from_s: f64::NAN,
            status,
            solve_ms: 10.0,
            iterations: 3,
            qp_solves: 3,
            final_time_s: 130.0,
            final_mass_kg: 112_000.0,
            message: message.into(),
            attempts: Vec::new(),
        }
    }

    /// A flight that reached its final time with these regenerations.
    fn completed_with(regenerations: Vec<RegenRecord>) -> LoopResult {
        LoopResult {
            rows: Vec::new(),
            regenerations,
            ended: "reached the reference's final time".into(),
            completed: true,
            final_time_s: 130.0,
            terminal_error: TerminalError {
                altitude_m: 1.0,
                velocity_mps: 0.1,
                path_angle_deg: 0.01,
            },
            final_mass_kg: 112_000.0,
            max_dynamic_pressure_pa: 1e5,
            alpha_rate_limited_share: 0.0,
            throttle_saturated_share: 0.0,
        }
    }

    #[test]
    fn the_summary_counts_least_miss_plans_apart_from_failed_regenerations() {
        let least_miss = format!(
            "{}: planned miss Δh +16.885 m, Δv -5.332 m/s, Δθ -0.0000 deg; ",
            ascent_planner::horizon::LEAST_MISS_MESSAGE
        );
        let result = completed_with(vec![
            regen(0, RegenStatus::Converged, ""),
            regen(1, RegenStatus::Acceptable, ""),
            regen(2, RegenStatus::Converged, &least_miss),
            regen(3, RegenStatus::Infeasible, "trust region collapsed"),
            regen(
                4,
                RegenStatus::Skipped,
                "terminal phase: t_f - t = 8.4 s < 10.0 s",
            ),
        ]);
        let s = Summary::new("t", "inprocess", 128_000.0, &result, 1.0, Path::new("."));
        assert_eq!(s.failed_regenerations, 1);
        assert_eq!(s.least_miss_regenerations, 1);
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["least_miss_regenerations"], 1);
    }

    /// A reference the launcher read 7 steps after t_r + d: late in realtime, where the
    /// tracker flies on without it, not in lockstep, where its gate waited for it.
    #[test]
    fn a_reference_read_after_its_deadline_is_late_in_realtime_only() {
        let mut read_late = regen(2, RegenStatus::Converged, "");
        read_late.received_at_s = 11.07;
        read_late.in_force_from_s = 11.0;
        let mut carried = regen(1, RegenStatus::TimeBudget, "budget spent");
        carried.received_at_s = 6.0;
        let result = completed_with(vec![
            regen(0, RegenStatus::Converged, ""),
            carried,
            read_late,
        ]);
        let schedule = ScheduleSummary {
            period_s: 5.0,
            delay_s: 1.0,
            budget_s: Some(1.0),
        };
        let late = |mode: &str| {
            let mut s = Summary::new("t", mode, 128_000.0, &result, 1.0, Path::new("."));
            s.set_schedule(Some(schedule));
            s.late_regenerations
        };
        assert_eq!(late("lockstep"), 1);
        assert_eq!(late("realtime"), 2);
    }
}
