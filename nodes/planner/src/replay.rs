//! Regenerations recorded from real flights and solved again: the plan in force when the
//! request came (enough to rebuild its transcription), the request's state and factors,
//! and the planner settings of the flight. `ascent bench plan` collects them from the
//! paper's cases and from campaign cases, then replays them without a budget to measure
//! the distribution of solve times that a deadline has to cover.

use crate::horizon::{Plan, PlanError, PlannerSettings, RecedingPlanner, Stage};
use crate::mesh::Mesh;
use crate::problem::{InitialState, Ocp};
use crate::solution::Trajectory;
use crate::sqp::{SolveStats, SolveStatus};
use crate::transcription::Transcription;
use ascent_model::ScaleFactors;
use serde::{Deserialize, Serialize};

/// A plan in force, as data: the problem it solved (on top of the mission and the
/// settings' margins) and its solution on its mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanSnapshot {
    pub initial: InitialState,
    pub factors: ScaleFactors,
    pub terminal_penalty: Option<f64>,
    pub path_angle_penalty: Option<f64>,
    pub mesh_fractions: Vec<f64>,
    pub mesh_degrees: Vec<usize>,
    pub w: Vec<f64>,
    pub lambda: Vec<f64>,
    pub mu: Vec<f64>,
}

/// The work a regeneration cut by its budget carried on to the next request (as the idle
/// time left it), which that request starts from instead of the plan in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CarriedSnapshot {
    pub plan: PlanSnapshot,
    pub stage: Stage,
}

/// One regeneration request as it was made in a flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegenerationCase {
    /// The flight it came from (launch file or campaign case) and its request number.
    pub flight: String,
    pub request: u64,
    pub settings: PlannerSettings,
    pub plan: PlanSnapshot,
    /// The carried work the request started from, if any (recordings before it was kept
    /// left such requests out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carried: Option<CarriedSnapshot>,
    pub state: InitialState,
    pub factors: ScaleFactors,
}

/// A file of recorded regenerations (JSON lines) that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum CasesError {
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {source}")]
    Line {
        path: std::path::PathBuf,
        line: usize,
        source: serde_json::Error,
    },
    #[error("{path}: no request {request}")]
    NoRequest {
        path: std::path::PathBuf,
        request: u64,
    },
}

/// The first regeneration numbered `request` in `path` (a file of one flight's requests,
/// `ascent bench plan --flights F --campaign-flights 0`).
pub fn read_case(path: &std::path::Path, request: u64) -> Result<RegenerationCase, CasesError> {
    read_cases(path)?
        .into_iter()
        .find(|c| c.request == request)
        .ok_or_else(|| CasesError::NoRequest {
            path: path.to_path_buf(),
            request,
        })
}

/// The regenerations recorded in `path`, one JSON line each (`ascent bench plan
/// --cases-file`).
pub fn read_cases(path: &std::path::Path) -> Result<Vec<RegenerationCase>, CasesError> {
    use std::io::BufRead;
    let io = |source| CasesError::Io {
        path: path.to_path_buf(),
        source,
    };
    let f = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let mut cases = Vec::new();
    for (i, line) in f.lines().enumerate() {
        let line = line.map_err(io)?;
        // Blank lines (a trailing newline added by an editor) carry no request.
        if line.trim().is_empty() {
            continue;
        }
        let case = serde_json::from_str(&line).map_err(|source| CasesError::Line {
            path: path.to_path_buf(),
            line: i + 1,
            source,
        })?;
        cases.push(case);
    }
    Ok(cases)
}

impl RecedingPlanner {
    /// The plan in force as data (`None` before the off-board solve).
    pub fn snapshot(&self) -> Option<PlanSnapshot> {
        self.current.as_ref().map(plan_snapshot)
    }

    /// The carried work as data (`None` when nothing is carried).
    pub fn carried_snapshot(&self) -> Option<CarriedSnapshot> {
        self.carried.as_ref().map(|(plan, stage)| CarriedSnapshot {
            plan: plan_snapshot(plan),
            stage: *stage,
        })
    }

    /// Make `s` the plan in force (its problem rebuilt from the mission and the margins).
    pub fn restore(&mut self, s: &PlanSnapshot) -> Result<(), PlanError> {
        self.current = Some(self.plan_from(s)?);
        self.clear_deviations();
        Ok(())
    }

    /// The planner as `case` found it: its plan in force and the work it carried.
    pub fn restore_case(&mut self, case: &RegenerationCase) -> Result<(), PlanError> {
        self.restore(&case.plan)?;
        self.carried = match &case.carried {
            Some(c) => Some((self.plan_from(&c.plan)?, c.stage)),
            None => None,
        };
        Ok(())
    }

    /// The plan `s` describes, its problem rebuilt from the mission and the margins.
    fn plan_from(&self, s: &PlanSnapshot) -> Result<Plan, PlanError> {
        let mut ocp = Ocp::from_mission(self.vehicle.clone(), s.factors, &self.settings.margins)?;
        ocp.initial = s.initial;
        ocp.terminal_penalty = s.terminal_penalty;
        ocp.path_angle_penalty = s.path_angle_penalty;
        let tr = Transcription::new(
            ocp,
            Mesh::new(s.mesh_fractions.clone(), s.mesh_degrees.clone())?,
        );
        if s.w.len() != tr.n_var {
            return Err(PlanError::NotConverged {
                status: SolveStatus::Diverged,
                message: format!(
                    "snapshot has {} variables, its mesh {}",
                    s.w.len(),
                    tr.n_var
                ),
                stats: Box::new(SolveStats::not_run(SolveStatus::Diverged, "bad snapshot")),
            });
        }
        let trajectory = Trajectory::from_vector(&tr, &s.w);
        Ok(Plan {
            transcription: tr,
            w: s.w.clone(),
            lambda: s.lambda.clone(),
            mu: s.mu.clone(),
            trajectory,
            factors: s.factors,
            stats: SolveStats::not_run(SolveStatus::Converged, "restored"),
        })
    }
}

/// A plan as data: its problem's own part and its solution on its mesh.
fn plan_snapshot(p: &Plan) -> PlanSnapshot {
    let ocp = &p.transcription.ocp;
    PlanSnapshot {
        initial: ocp.initial,
        factors: p.factors,
        terminal_penalty: ocp.terminal_penalty,
        path_angle_penalty: ocp.path_angle_penalty,
        mesh_fractions: p.mesh().fractions().to_vec(),
        mesh_degrees: p.mesh().degrees().to_vec(),
        w: p.w.clone(),
        lambda: p.lambda.clone(),
        mu: p.mu.clone(),
    }
}

/// The QPs' inexactness (`QpSettings::inexact`) of a recorded request's settings set to
/// `spec`, "JUMP" or "JUMP,WARM": the jump's and the continuation's, and the warm solve's
/// and the refinement's. Recordings made before the setting existed read it as 0; the
/// examples that replay them take it from `QP_INEXACT`.
pub fn set_qp_inexact(
    s: &mut crate::horizon::PlannerSettings,
    spec: &str,
) -> Result<(), std::num::ParseFloatError> {
    let (jump, warm) = spec.split_once(',').unwrap_or((spec, "0"));
    s.continuation.sqp.qp.inexact = jump.parse()?;
    s.warm.qp.inexact = warm.parse()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blank_lines_are_skipped_and_a_bad_line_is_named_by_its_number() {
        let fixture = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/table3_request_at_15s.json"
        );
        let request = std::fs::read_to_string(fixture).unwrap();
        let path = std::env::temp_dir().join(format!("ascent-cases-{}.jsonl", std::process::id()));
        let read_with = |tail: &str| {
            std::fs::write(&path, format!("{}\n\n{tail}", request.trim_end())).unwrap();
            read_cases(&path)
        };
        let blank_at_end = read_with("\n");
        let bad_third = read_with("{\"flight\": 1}\n");
        std::fs::remove_file(&path).unwrap();
        assert_eq!(blank_at_end.unwrap().len(), 1);
        match bad_third {
            Err(CasesError::Line { line, .. }) => assert_eq!(line, 3),
            other => panic!("expected a bad line 3, got {other:?}"),
        }
    }
}
