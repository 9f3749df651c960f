//! Planner → bus: the reference trajectory ([`Reference`]) and the outcome of
//! each regeneration ([`PlannerStatus`]).

use crate::error::MsgError;
use crate::header::{Check, Header};

/// A reference trajectory: the collocation nodes of an hp-LGR (Legendre–
/// Gauss–Radau) solution of problem (6), published on `planner/reference`.
///
/// # Layout of the nodes
///
/// The horizon [t_0, t_f] = [`t_s[0]`, `t_s[N-1]`] (absolute simulated time)
/// is split into M = `mesh_fractions.len()` intervals; interval k covers the
/// fraction I_k = `mesh_fractions[k]` of it (Σ I_k = 1, as in eqs. (7)-(9)) and
/// has N_k = `mesh_degrees[k]` ≥ 1 LGR collocation points, N_k being also the
/// degree of its state polynomial.
///
/// The nodes are listed interval by interval: the nodes of interval k are its
/// N_k LGR points (the first at the interval's start, none at its end), plus,
/// for the last interval only, the final point t_f. So there are
/// N = Σ N_k + 1 nodes, interval k's first node has index o_k = Σ_{j<k} N_j,
/// and `t_s[o_k]` = t_0 + (t_f − t_0) Σ_{j<k} I_j.
///
/// Every per-node array (`t_s` … `alpha_rate_rad_s`) has length N. The states
/// are x̂ = [h, s, v, θ, m, φ_t, α] and the controls û = [φ̇_t, α̇]; the
/// controls are not collocated at the final node, whose control values are the
/// planner's extrapolation and should not be relied on.
///
/// # Validity
///
/// Computed from the state at `planned_from_s`; takes effect at
/// `valid_from_s` (= planned_from_s + planning delay in lockstep) and should
/// be tracked until `valid_until_s`, with
/// planned_from_s ≤ valid_from_s < valid_until_s and
/// t_0 ≤ valid_from_s, valid_until_s ≤ t_f.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct Reference {
    pub header: Header,
    /// Identifier of this plan, increasing with each regeneration; equal to
    /// the `request_id` of the [`PlannerStatus`] that reports its solve.
    pub id: u64,
    /// Simulated time of the state the plan starts from (s).
    pub planned_from_s: f64,
    /// Simulated time from which the plan applies (s).
    pub valid_from_s: f64,
    /// Simulated time after which the plan is stale (s).
    pub valid_until_s: f64,
    /// K_T the plan was computed with (model (16)).
    pub k_thrust: f64,
    /// K_D the plan was computed with.
    pub k_drag: f64,
    /// K_L the plan was computed with.
    pub k_lift: f64,
    /// I_k: fraction of the horizon covered by mesh interval k; each > 0, sum 1.
    pub mesh_fractions: Vec<f64>,
    /// N_k: number of LGR points of interval k, ≥ 1.
    pub mesh_degrees: Vec<u32>,
    /// Node times (s, absolute simulated time), strictly increasing.
    pub t_s: Vec<f64>,
    /// h at the nodes (m).
    pub altitude_m: Vec<f64>,
    /// s at the nodes (m).
    pub range_m: Vec<f64>,
    /// v at the nodes (m/s).
    pub velocity_mps: Vec<f64>,
    /// θ at the nodes (rad).
    pub path_angle_rad: Vec<f64>,
    /// m at the nodes (kg), > 0.
    pub mass_kg: Vec<f64>,
    /// φ_t at the nodes (dimensionless).
    pub throttle: Vec<f64>,
    /// α at the nodes (rad).
    pub alpha_rad: Vec<f64>,
    /// φ̇_t at the nodes (1/s).
    pub throttle_rate_per_s: Vec<f64>,
    /// α̇ at the nodes (rad/s).
    pub alpha_rate_rad_s: Vec<f64>,
}

/// Tolerance on Σ I_k = 1.
const FRACTION_SUM_TOLERANCE: f64 = 1e-9;
/// Tolerance on interval start times, relative to the horizon length.
const BOUNDARY_TOLERANCE: f64 = 1e-6;

impl Reference {
    /// Number of nodes the mesh implies: Σ N_k + 1.
    pub fn node_count_from_mesh(&self) -> u64 {
        self.mesh_degrees.iter().map(|&n| u64::from(n)).sum::<u64>() + 1
    }

    /// The per-node arrays with their field names, in wire order.
    pub fn channels(&self) -> [(&'static str, &[f64]); 10] {
        [
            ("t_s", &self.t_s),
            ("altitude_m", &self.altitude_m),
            ("range_m", &self.range_m),
            ("velocity_mps", &self.velocity_mps),
            ("path_angle_rad", &self.path_angle_rad),
            ("mass_kg", &self.mass_kg),
            ("throttle", &self.throttle),
            ("alpha_rad", &self.alpha_rad),
            ("throttle_rate_per_s", &self.throttle_rate_per_s),
            ("alpha_rate_rad_s", &self.alpha_rate_rad_s),
        ]
    }

    fn check_content(&self, c: &Check) -> Result<(), MsgError> {
        c.all_finite(&[
            ("planned_from_s", self.planned_from_s),
            ("valid_from_s", self.valid_from_s),
            ("valid_until_s", self.valid_until_s),
            ("k_thrust", self.k_thrust),
            ("k_drag", self.k_drag),
            ("k_lift", self.k_lift),
        ])?;
        if self.planned_from_s > self.valid_from_s {
            return Err(c.invalid(
                "valid_from_s",
                format!(
                    "{} is before planned_from_s {}",
                    self.valid_from_s, self.planned_from_s
                ),
            ));
        }
        if self.valid_from_s >= self.valid_until_s {
            return Err(c.invalid(
                "valid_until_s",
                format!(
                    "validity window reversed or empty: [{}, {}]",
                    self.valid_from_s, self.valid_until_s
                ),
            ));
        }

        // Mesh.
        let m = self.mesh_fractions.len();
        if m == 0 {
            return Err(c.invalid("mesh_fractions", "no mesh interval"));
        }
        if self.mesh_degrees.len() != m {
            return Err(c.invalid(
                "mesh_degrees",
                format!(
                    "{} entries, mesh_fractions has {m}",
                    self.mesh_degrees.len()
                ),
            ));
        }
        c.finite_elements("mesh_fractions", &self.mesh_fractions)?;
        if let Some(k) = self.mesh_fractions.iter().position(|&f| f <= 0.0) {
            return Err(c.invalid(
                &format!("mesh_fractions[{k}]"),
                format!("{} is not > 0", self.mesh_fractions[k]),
            ));
        }
        let sum: f64 = self.mesh_fractions.iter().sum();
        if (sum - 1.0).abs() > FRACTION_SUM_TOLERANCE {
            return Err(c.invalid("mesh_fractions", format!("sum {sum}, expected 1")));
        }
        if let Some(k) = self.mesh_degrees.iter().position(|&n| n == 0) {
            return Err(c.invalid(&format!("mesh_degrees[{k}]"), "0 collocation points"));
        }

        // Per-node arrays: same length, the one the mesh implies, finite.
        let expected = self.node_count_from_mesh();
        for (name, values) in self.channels() {
            if values.len() as u64 != expected {
                return Err(c.invalid(
                    name,
                    format!(
                        "{} nodes, the mesh implies {expected} (sum of mesh_degrees + 1)",
                        values.len()
                    ),
                ));
            }
            c.finite_elements(name, values)?;
        }
        if let Some(i) = self.mass_kg.iter().position(|&v| v <= 0.0) {
            return Err(c.invalid(
                &format!("mass_kg[{i}]"),
                format!("{} is not > 0", self.mass_kg[i]),
            ));
        }

        // Times: strictly increasing, covering the window, meeting the mesh.
        let t = &self.t_s;
        if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
            return Err(c.invalid(
                &format!("t_s[{}]", i + 1),
                format!("{} does not follow t_s[{i}] = {}", t[i + 1], t[i]),
            ));
        }
        let (t0, tf) = (t[0], t[t.len() - 1]);
        if self.valid_from_s < t0 {
            return Err(c.invalid(
                "valid_from_s",
                format!(
                    "{} is before the first node t_s[0] = {t0}",
                    self.valid_from_s
                ),
            ));
        }
        if self.valid_until_s > tf {
            return Err(c.invalid(
                "valid_until_s",
                format!("{} is after the final node {tf}", self.valid_until_s),
            ));
        }
        let tolerance = BOUNDARY_TOLERANCE * (tf - t0);
        let (mut index, mut fraction) = (0usize, 0.0f64);
        for k in 0..m {
            let start = t0 + (tf - t0) * fraction;
            if (t[index] - start).abs() > tolerance {
                return Err(c.invalid(
                    &format!("t_s[{index}]"),
                    format!(
                        "first node of mesh interval {k} at {}, but mesh_fractions put the interval start at {start}",
                        t[index]
                    ),
                ));
            }
            index += self.mesh_degrees[k] as usize;
            fraction += self.mesh_fractions[k];
        }
        Ok(())
    }
}

crate::message!(Reference, "ascent.Reference", |m, c| {
    m.check_content(&c)
});

/// How a regeneration ended (the typed status of the solve).
///
/// Wire tag (u32) in declaration order: Converged = 0, IterationLimit = 1,
/// Infeasible = 2, Diverged = 3, TimeBudget = 4, Skipped = 5, Refused = 6, Acceptable = 7.
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub enum PlanOutcome {
    /// Solved to tolerance; a [`Reference`] with `id == request_id` was published.
    Converged,
    /// Stopped at the iteration limit; no new reference.
    IterationLimit,
    /// The problem (or its subproblem) was found infeasible.
    Infeasible,
    /// The iterates diverged or left the model's domain.
    Diverged,
    /// The regeneration's budget ran out (its reference would not be in force before the
    /// next one is due); the previous reference stands.
    TimeBudget,
    /// No solve was attempted (regeneration off, or no estimate yet).
    Skipped,
    /// The request was refused before any solve: implausible factors, a state outside the
    /// vehicle's tables or the planner's envelope (the reason is in `message`); the
    /// previous reference stands.
    Refused,
    /// The budget ran out at an iterate that meets every constraint and is stationary to
    /// the planner's acceptable tolerance (the message gives both); a [`Reference`] with
    /// `id == request_id` was published, as for `Converged`.
    Acceptable,
}

impl PlanOutcome {
    /// Whether a new [`Reference`] came out of the regeneration.
    pub fn published_reference(self) -> bool {
        matches!(self, PlanOutcome::Converged | PlanOutcome::Acceptable)
    }
}

/// Which rung of the planner's regeneration ladder a solve was.
///
/// Wire tag (u32) in declaration order: Warm = 0, WarmContinued = 1, Jump = 2,
/// LeastMiss = 3, Continuation = 4, FreshMeshContinuation = 5, Refinement = 6.
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
pub enum SolveStage {
    /// From the plan in force, shifted to the new initial state.
    Warm,
    /// The warm solve, nearly feasible at its share of the budget, given the rest.
    WarmContinued,
    /// After a factor jump: from the plan in force stretched to the predicted horizon.
    Jump,
    /// Near t_f: the terminal conditions as penalties, the plan that misses least.
    LeastMiss,
    /// A step of the continuation from the plan in force's problem to the new one, on the
    /// shifted mesh (`blend` is its parameter).
    Continuation,
    /// The same on a fresh uniform mesh.
    FreshMeshContinuation,
    /// A re-solve of the accepted plan on a refined mesh.
    Refinement,
}

/// One solve of a regeneration, in the order they ran.
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
pub struct SolveAttempt {
    pub stage: SolveStage,
    /// How this solve ended (`Converged`, `Acceptable`, `IterationLimit`, `Infeasible`,
    /// `Diverged` or `TimeBudget`).
    pub outcome: PlanOutcome,
    /// The continuation's parameter a ∈ (0, 1] (0: the plan in force's problem, 1: the new
    /// one); 1 for every other stage.
    pub blend: f64,
    /// SQP iterations.
    pub iterations: u32,
    /// Interior-point iterations of its QPs: the work, independent of the machine's load.
    pub qp_iterations: u32,
    /// Largest constraint violation of its last iterate (scaled), ≥ 0; may be +∞.
    #[cfg_attr(feature = "json", schemars(with = "Option<f64>"))]
    pub max_defect: f64,
    /// m(t_f) of its last iterate (kg); 0 if none.
    pub final_mass_kg: f64,
    /// Wall-clock time (ms), ≥ 0.
    pub solve_time_ms: f64,
}

/// Statistics of one regeneration, on `planner/status`; published for every
/// request, whether or not a new reference came out of it (if not, the
/// previous reference stands).
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct PlannerStatus {
    pub header: Header,
    /// Regeneration cycle number; equals the [`Reference::id`] it produced.
    pub request_id: u64,
    /// Simulated time of the state the solve started from (s).
    pub planned_from_s: f64,
    pub outcome: PlanOutcome,
    /// SQP iterations.
    pub iterations: u32,
    /// Convex subproblems (QPs) solved.
    pub qp_solves: u32,
    /// Wall-clock solve time (ms), ≥ 0.
    pub solve_time_ms: f64,
    /// Largest collocation defect of the last iterate (scaled units), ≥ 0;
    /// the only float allowed to be +∞ (no iterate evaluated).
    // JSON has no +∞: serde_json writes it as null, which the schema allows here.
    #[cfg_attr(feature = "json", schemars(with = "Option<f64>"))]
    pub max_defect: f64,
    /// m(t_f) of the last iterate (kg); 0 if none.
    pub final_mass_kg: f64,
    /// t_f of the last iterate (s, absolute); 0 if none.
    pub final_time_s: f64,
    /// The solves of this regeneration, in order (empty if it was refused or skipped).
    pub attempts: Vec<SolveAttempt>,
    /// Human-readable detail (may be empty).
    pub message: String,
}

crate::message!(PlannerStatus, "ascent.PlannerStatus", |m, c| {
    c.all_finite(&[
        ("planned_from_s", m.planned_from_s),
        ("solve_time_ms", m.solve_time_ms),
        ("final_mass_kg", m.final_mass_kg),
        ("final_time_s", m.final_time_s),
    ])?;
    c.at_least("solve_time_ms", m.solve_time_ms, 0.0)?;
    if m.max_defect.is_nan() || m.max_defect == f64::NEG_INFINITY {
        return Err(MsgError::NonFinite {
            type_name: c.type_name,
            field: "max_defect".into(),
            value: m.max_defect,
        });
    }
    c.at_least("max_defect", m.max_defect, 0.0)?;
    for (i, a) in m.attempts.iter().enumerate() {
        let field = |f: &str| format!("attempts[{i}].{f}");
        for (f, v) in [
            ("blend", a.blend),
            ("final_mass_kg", a.final_mass_kg),
            ("solve_time_ms", a.solve_time_ms),
        ] {
            c.finite(&field(f), v)?;
        }
        if a.max_defect.is_nan() || a.max_defect < 0.0 {
            return Err(c.invalid(&field("max_defect"), format!("{} is not ≥ 0", a.max_defect)));
        }
        if !(a.blend > 0.0 && a.blend <= 1.0) {
            return Err(c.invalid(&field("blend"), format!("{} is not in (0, 1]", a.blend)));
        }
        if a.solve_time_ms < 0.0 {
            return Err(c.invalid(&field("solve_time_ms"), "negative"));
        }
        if matches!(a.outcome, PlanOutcome::Skipped | PlanOutcome::Refused) {
            return Err(c.invalid(
                &field("outcome"),
                format!(
                    "{:?} is an outcome of a regeneration, not of a solve",
                    a.outcome
                ),
            ));
        }
    }
    Ok(())
});
