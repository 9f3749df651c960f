//! Dispersion campaigns: the coordinator hands cases to worker processes and collects their
//! results over the bus.
//!
//! - [`CampaignCase`] (coordinator → one worker, `ascent/campaign/<campaign>/case/<worker>`):
//!   one case as a whole launch file, so a worker on another machine needs no shared disk.
//! - [`CaseAck`] (worker → coordinator, `ascent/campaign/<campaign>/ack/<worker>`): the case
//!   reached the worker (the coordinator re-sends a case that is not acknowledged).
//! - [`CaseResult`] (worker → coordinator, `ascent/campaign/<campaign>/result/<worker>`).
//!
//! Workers announce themselves with the liveliness token `ascent/workers/alive/<worker>`
//! (the session `workers` of [`crate::keys`]); the coordinator re-queues the case of a
//! worker whose token vanishes, and keeps the first result of each case.

use crate::header::Header;
use crate::keys::{NodeName, SessionName};

/// The header sender of every [`CampaignCase`].
pub const COORDINATOR: &str = "coordinator";

/// How a worker flies a case.
///
/// Wire tag (u32) in declaration order: InProcess = 0, Bus = 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub enum CaseMode {
    /// The node libraries stepped in one process (fast).
    InProcess,
    /// A full lockstep session: every node its own process, on the campaign's bus.
    Bus,
}

/// One case of a campaign, for one worker.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct CampaignCase {
    pub header: Header,
    /// The campaign's name (a session name: 1-64 of `[A-Za-z0-9_-]`).
    pub campaign: String,
    /// Case number within the campaign, from 0.
    pub case_id: u64,
    /// 1 for the first hand-out, +1 each time the case is re-queued (a lost worker).
    pub attempt: u32,
    pub mode: CaseMode,
    /// Wall-time limit of the case (s), > 0: past it the worker ends the case as timed out.
    pub time_limit_s: f64,
    /// The case as a launch file (TOML), non-empty.
    pub launch_toml: String,
}

crate::message!(CampaignCase, "ascent.CampaignCase", |m, c| {
    SessionName::new(m.campaign.as_str()).map_err(|e| c.invalid("campaign", e.to_string()))?;
    if m.attempt == 0 {
        return Err(c.invalid("attempt", "attempts count from 1"));
    }
    c.finite("time_limit_s", m.time_limit_s)?;
    c.positive("time_limit_s", m.time_limit_s)?;
    if m.launch_toml.trim().is_empty() {
        return Err(c.invalid("launch_toml", "empty"));
    }
    Ok(())
});

/// A worker received a case (sent once per [`CampaignCase`] received, duplicates included).
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct CaseAck {
    pub header: Header,
    pub campaign: String,
    pub case_id: u64,
    pub attempt: u32,
}

crate::message!(CaseAck, "ascent.CaseAck", |m, c| {
    SessionName::new(m.campaign.as_str()).map_err(|e| c.invalid("campaign", e.to_string()))?;
    NodeName::new(m.header.sender.as_str())
        .map_err(|e| c.invalid("header.sender", e.to_string()))?;
    if m.attempt == 0 {
        return Err(c.invalid("attempt", "attempts count from 1"));
    }
    Ok(())
});

/// How a case ended.
///
/// Wire tag (u32) in declaration order: Completed = 0, Incomplete = 1, TimedOut = 2,
/// Failed = 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub enum CaseOutcome {
    /// The flight reached the t_f of the reference in force.
    Completed,
    /// The flight ended first (duration, envelope); the errors are of the last state.
    Incomplete,
    /// The wall-time limit ran out; the numbers are zero.
    TimedOut,
    /// The session could not be flown (`message` says why); the numbers are zero.
    Failed,
}

/// A terminal error: h − h_f (m), v − Ma_f·a(h) (m/s), θ − θ_f (deg).
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Default, bincode::Encode, bincode::Decode)]
pub struct TerminalErrors {
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub path_angle_deg: f64,
}

/// The terminal error of a flight split by source (t_L: when the last reference came into
/// force). The first four sum to the case's terminal error.
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, bincode::Encode, bincode::Decode)]
pub struct ErrorBudget {
    /// t_L (s), ≥ 0.
    pub last_plan_from_s: f64,
    /// The last reference's own terminal state against the terminal conditions.
    pub planned_miss: TerminalErrors,
    /// The truth minus the reference at t_L.
    pub tracking_at_last_plan: TerminalErrors,
    /// The change of the truth minus the reference from t_L to the end.
    pub tracker_after: TerminalErrors,
    /// The terminal error less the three above (the target speed depends on h).
    pub rest: TerminalErrors,
    /// The estimate minus the truth at the end (beside the sum).
    pub estimator_at_end: TerminalErrors,
}

impl ErrorBudget {
    /// Its fields with their names, for validation and reports.
    pub fn parts(&self) -> [(&'static str, TerminalErrors); 5] {
        [
            ("planned_miss", self.planned_miss),
            ("tracking_at_last_plan", self.tracking_at_last_plan),
            ("tracker_after", self.tracker_after),
            ("rest", self.rest),
            ("estimator_at_end", self.estimator_at_end),
        ]
    }
}

/// The result of one case.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct CaseResult {
    /// `sender`: the worker (a node name, also the last chunk of the key).
    pub header: Header,
    pub campaign: String,
    pub case_id: u64,
    pub attempt: u32,
    pub outcome: CaseOutcome,
    /// h − h_f at the end (m).
    pub altitude_error_m: f64,
    /// v − Ma_f·a(h) (m/s).
    pub velocity_error_mps: f64,
    /// θ − θ_f (deg).
    pub path_angle_error_deg: f64,
    /// Simulated time at the end (s), ≥ 0.
    pub final_time_s: f64,
    /// Mass at the end (kg), ≥ 0.
    pub final_mass_kg: f64,
    pub max_dynamic_pressure_pa: f64,
    /// Regenerations after the off-board solve.
    pub regenerations: u32,
    pub failed_regenerations: u32,
    /// Wall time of each regeneration's solve (ms), each ≥ 0.
    pub regeneration_solve_ms: Vec<f64>,
    /// Wall time of the whole case on the worker (s), ≥ 0.
    pub wall_time_s: f64,
    /// The terminal error by source; `None` when the flight ended without a reference in
    /// force, or did not fly.
    pub error_budget: Option<ErrorBudget>,
    /// Why the flight ended, or the error.
    pub message: String,
}

crate::message!(CaseResult, "ascent.CaseResult", |m, c| {
    SessionName::new(m.campaign.as_str()).map_err(|e| c.invalid("campaign", e.to_string()))?;
    NodeName::new(m.header.sender.as_str())
        .map_err(|e| c.invalid("header.sender", e.to_string()))?;
    if m.attempt == 0 {
        return Err(c.invalid("attempt", "attempts count from 1"));
    }
    c.all_finite(&[
        ("altitude_error_m", m.altitude_error_m),
        ("velocity_error_mps", m.velocity_error_mps),
        ("path_angle_error_deg", m.path_angle_error_deg),
        ("final_time_s", m.final_time_s),
        ("final_mass_kg", m.final_mass_kg),
        ("max_dynamic_pressure_pa", m.max_dynamic_pressure_pa),
        ("wall_time_s", m.wall_time_s),
    ])?;
    for (f, v) in [
        ("final_time_s", m.final_time_s),
        ("final_mass_kg", m.final_mass_kg),
        ("max_dynamic_pressure_pa", m.max_dynamic_pressure_pa),
        ("wall_time_s", m.wall_time_s),
    ] {
        c.at_least(f, v, 0.0)?;
    }
    c.finite_elements("regeneration_solve_ms", &m.regeneration_solve_ms)?;
    if let Some(i) = m.regeneration_solve_ms.iter().position(|v| *v < 0.0) {
        return Err(c.invalid(&format!("regeneration_solve_ms[{i}]"), "negative"));
    }
    if let Some(b) = &m.error_budget {
        c.finite("error_budget.last_plan_from_s", b.last_plan_from_s)?;
        c.at_least("error_budget.last_plan_from_s", b.last_plan_from_s, 0.0)?;
        for (name, e) in b.parts() {
            c.all_finite(&[
                (&format!("error_budget.{name}.altitude_m"), e.altitude_m),
                (&format!("error_budget.{name}.velocity_mps"), e.velocity_mps),
                (
                    &format!("error_budget.{name}.path_angle_deg"),
                    e.path_angle_deg,
                ),
            ])?;
        }
    }
    if m.failed_regenerations > m.regenerations {
        return Err(c.invalid(
            "failed_regenerations",
            format!(
                "{} > regenerations {}",
                m.failed_regenerations, m.regenerations
            ),
        ));
    }
    Ok(())
});
