//! hp-LGR transcription of problem (6) into a nonlinear program over scaled variables.
//!
//! Variables w = [X̃ (7 per node, all Σ N_k + 1 nodes), Ũ (2 per collocation node), T̃]:
//! the extended state [h, s, v, θ, m, φ, α] of section II.B at every node, the rates
//! [φ̇, α̇] at the collocation nodes, and the horizon T̃ = (t_f − t_0)/T_UNIT. Every
//! quantity is divided by a typical magnitude (the section II.A units would leave
//! altitude near 0.007, so each variable gets its own unit — this is the
//! nondimensionalisation, done here at the solver boundary only).
//!
//! Constraints: the Radau defects Σ_l D_il X̃_l − (Δs_k/2) T̃ F(X̃_i, Ũ_i) = 0 at every
//! collocation node, the terminal conditions (5) in km / Mach / 10°, and the dynamic
//! pressure q/q_max − 1 ≤ 0 (4) at every node. Bounds hold φ, α, v, m, θ, h, the rates and
//! T̃ so that no trial point leaves the model's domain. In the soft form of the path-angle
//! bound (`Ocp::path_angle_penalty`) the rows θ − e − θ_max ≤ 0 follow the q rows — one
//! per node after the first and one per midpoint between neighbouring nodes, where θ is the
//! interval's polynomial (linear in its node values) — and their slacks e follow the
//! terminal slacks.

use crate::mesh::Mesh;
use crate::problem::{Ocp, INITIAL_PATH_ANGLE_MAX_RAD};
use crate::sparse::PatternMatrix;
use ascent_model::dynamics::{derivatives, Control, State};
use ascent_model::num_dual::{hessian, jacobian, Dual2SVec64, DualSVec64};
use ascent_model::{ModelParams, Scalar};
use nalgebra::SVector;

/// Units of the extended state [h, s, v, θ, m, φ, α] (m0 is set per vehicle).
pub const STATE_UNITS: [f64; 7] = [1.0e4, 1.0e5, 1.0e3, 1.0, 0.0, 1.0, 1.0];
/// Units of the rates [φ̇ (1/s), α̇ (rad/s)].
pub const RATE_UNITS: [f64; 2] = [0.1, std::f64::consts::PI / 180.0];
/// Unit of time [s].
pub const TIME_UNIT: f64 = 100.0;
/// Units of the terminal-condition rows: 1 km, Mach 1 (speed of sound at h_f), 10°.
pub const TERMINAL_ALTITUDE_UNIT: f64 = 1.0e3;
pub const TERMINAL_ANGLE_UNIT: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The nonlinear variables of a node's dynamics, in the order of the Hessian blocks.
const NL: [usize; 6] = [0, 2, 3, 4, 5, 6]; // h, v, θ, m, φ, α

/// Largest σ of the augmented Hessian; beyond it only the shift τ I grows.
const SIGMA_MAX: f64 = 1e4;
/// Range of the inertia shift τ.
const TAU_MIN: f64 = 1e-4;
const TAU_MAX: f64 = 1e6;

/// How the per-node Hessian blocks are made positive semidefinite for the QP solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Convexify {
    /// Replace every eigenvalue λ of each block by max(|λ|, δ).
    Mirror,
    /// Replace every eigenvalue λ of each block by max(λ, δ).
    Clip,
    /// Keep the exact Hessian H and add σ (J_EᵀJ_E + Σ_active e_i e_iᵀ): on the null space
    /// of the equality constraints (and the active bounds) the QP's curvature is then
    /// exactly the reduced Hessian, so the QP step is the exact-Hessian SQP step whenever
    /// the reduced Hessian is positive definite (the SQP centres the term, ½σ|c_E + J_E d|²).
    /// σ grows until an LDLᵀ factorisation shows P positive definite; with the inertia
    /// shift, σ stops at 1e4 and τ I grows instead; if nothing works the blocks are clipped.
    Augmented,
}

/// What the Hessian assembly did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HessianInfo {
    /// Blocks whose eigenvalues were modified (Mirror/Clip, or the Augmented fallback).
    pub modified_blocks: usize,
    /// σ of the augmentation (0 when not used).
    pub sigma: f64,
    /// The augmentation failed and the blocks were clipped.
    pub fallback: bool,
    /// Inertia shift τ added to the diagonal (δ when none was needed).
    pub tau: f64,
}

#[derive(Debug, Clone)]
pub struct Transcription {
    pub ocp: Ocp,
    pub mesh: Mesh,
    params: ModelParams,
    units: [f64; 7],
    pub n_nodes: usize,
    pub n_coll: usize,
    pub n_var: usize,
    pub n_eq: usize,
    pub n_ineq: usize,
    /// Interval of each collocation node and its local index.
    coll_interval: Vec<(usize, usize)>,
    pub jac_eq: PatternMatrix,
    pub jac_ineq: PatternMatrix,
    /// The Hessian's pattern: the node blocks and the diagonal, and in the augmented mode
    /// also J_EᵀJ_E ([`Transcription::use_augmented_pattern`]).
    pub hess: PatternMatrix,
    augmented_pattern: bool,
    /// The soft path-angle rows: θ at a node or midpoint as weights on node values.
    path_rows: Vec<Vec<(usize, f64)>>,
    /// The bound of each soft path-angle row [rad].
    path_bounds: Vec<f64>,
    /// Per equality row, the (column, slot in jac_eq.csc.nzval) of its entries.
    jac_rows: Vec<Vec<(usize, usize)>>,
    /// σ of the last successful augmentation (the next assembly starts from σ/10).
    sigma: f64,
    /// τ of the last successful inertia shift (0: none was needed).
    tau: f64,
    /// Terminal velocity [m/s] and speed of sound at h_f [m/s].
    v_f: f64,
    a_f: f64,
}

/// What a variable of the transcription is ([`Transcription::variable`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variable {
    /// State `state` (h, s, v, θ, m, φ, α) of node `node`.
    State { node: usize, state: usize },
    /// Rate `rate` (φ̇, α̇) of collocation node `node`.
    Rate { node: usize, rate: usize },
    /// The horizon T̃.
    Horizon,
    /// An elastic slack of terminal row `row` (terminal-phase form): p, or n if `negative`.
    TerminalSlack { row: usize, negative: bool },
    /// The slack of soft path-angle row r.
    PathAngleSlack(usize),
}

impl std::fmt::Display for Variable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Variable::State { node, state } => write!(f, "x{state} at {node}"),
            Variable::Rate { node, rate } => write!(f, "u{rate} at {node}"),
            Variable::Horizon => write!(f, "T"),
            Variable::TerminalSlack { row, negative } => {
                let side = if negative { "n" } else { "p" };
                write!(f, "terminal slack {side} of row {row}")
            }
            Variable::PathAngleSlack(r) => write!(f, "path-angle slack {r}"),
        }
    }
}

/// What an equality row of the transcription is ([`Transcription::equality_row`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EqualityRow {
    /// The collocation defect of state `state` at collocation node `node`.
    Defect { node: usize, state: usize },
    /// Terminal condition r (0 h, 1 v, 2 θ).
    Terminal(usize),
}

impl std::fmt::Display for EqualityRow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            EqualityRow::Defect { node, state } => {
                write!(f, "defect of state {state} at node {node}")
            }
            EqualityRow::Terminal(r) => write!(f, "terminal row {r}"),
        }
    }
}

/// Function values at one iterate.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub objective: f64,
    pub c_eq: Vec<f64>,
    pub c_ineq: Vec<f64>,
}

impl Transcription {
    pub fn new(ocp: Ocp, mesh: Mesh) -> Self {
        let n_nodes = mesh.node_count();
        let n_coll = n_nodes - 1;
        // States, rates, T̃, the six terminal slacks of the terminal-phase form and the
        // path-angle slacks of its soft form (one per node after the first).
        let n_slack = if ocp.terminal_penalty.is_some() { 6 } else { 0 };
        let (path_rows, path_at) = if ocp.path_angle_penalty.is_some() {
            path_angle_rows(&mesh)
        } else {
            (Vec::new(), Vec::new())
        };
        let path_bounds = path_row_bounds(&ocp, &path_at);
        let n_path = path_rows.len();
        let n_var = 7 * n_nodes + 2 * n_coll + 1 + n_slack + n_path;
        let n_eq = 7 * n_coll + 3;
        let n_ineq = n_nodes + n_path;
        let mut units = STATE_UNITS;
        units[4] = ocp.vehicle.m0;
        let mut coll_interval = Vec::with_capacity(n_coll);
        for k in 0..mesh.interval_count() {
            for j in 0..mesh.degrees()[k] {
                coll_interval.push((k, j));
            }
        }
        let a_f = ocp.vehicle.atmosphere.speed_of_sound(ocp.terminal.h_m);
        let v_f = ocp.terminal_velocity_mps();
        let params = ModelParams::reference(ocp.factors);
        let mut t = Transcription {
            ocp,
            mesh,
            params,
            units,
            n_nodes,
            n_coll,
            n_var,
            n_eq,
            n_ineq,
            coll_interval,
            jac_eq: PatternMatrix::new(0, 0, &[], false),
            jac_ineq: PatternMatrix::new(0, 0, &[], false),
            hess: PatternMatrix::new(0, 0, &[], true),
            augmented_pattern: false,
            path_rows,
            path_bounds,
            jac_rows: Vec::new(),
            sigma: 1.0,
            tau: 0.0,
            v_f,
            a_f,
        };
        let mut eq = Vec::new();
        t.emit_jac_eq(None, &mut |r, c, _| eq.push((r, c)));
        t.jac_eq = PatternMatrix::new(n_eq, n_var, &eq, false);
        let mut rows = vec![Vec::new(); n_eq];
        for c in 0..n_var {
            for k in t.jac_eq.csc.colptr[c]..t.jac_eq.csc.colptr[c + 1] {
                rows[t.jac_eq.csc.rowval[k]].push((c, k));
            }
        }
        t.jac_rows = rows;
        let mut ineq = Vec::new();
        for j in 0..n_nodes {
            ineq.push((j, t.x(j, 0)));
            ineq.push((j, t.x(j, 2)));
        }
        for (r, row) in t.path_rows.iter().enumerate() {
            for &(j, _) in row {
                ineq.push((n_nodes + r, t.x(j, 3)));
            }
            ineq.push((n_nodes + r, t.path_angle_slack(r).expect("soft form")));
        }
        t.jac_ineq = PatternMatrix::new(n_ineq, n_var, &ineq, false);
        t.augmented_pattern = true;
        t.use_augmented_pattern(false);
        t
    }

    /// Index of state r of node j.
    #[inline]
    pub fn x(&self, j: usize, r: usize) -> usize {
        7 * j + r
    }
    /// Index of rate c of collocation node i.
    #[inline]
    pub fn u(&self, i: usize, c: usize) -> usize {
        7 * self.n_nodes + 2 * i + c
    }
    /// Index of the horizon T̃.
    #[inline]
    pub fn t(&self) -> usize {
        7 * self.n_nodes + 2 * self.n_coll
    }
    /// What variable k of w is (the inverse of [`Transcription::x`], [`Transcription::u`],
    /// [`Transcription::t`] and the slacks' indices).
    pub fn variable(&self, k: usize) -> Variable {
        let (u0, t) = (self.u(0, 0), self.t());
        if k < u0 {
            Variable::State {
                node: k / 7,
                state: k % 7,
            }
        } else if k < t {
            Variable::Rate {
                node: (k - u0) / 2,
                rate: (k - u0) % 2,
            }
        } else if k == t {
            Variable::Horizon
        } else if let Some(r) = (0..3).find(|&r| {
            self.terminal_slacks(r)
                .is_some_and(|(p, n)| k == p || k == n)
        }) {
            Variable::TerminalSlack {
                row: r,
                negative: self.terminal_slacks(r).is_some_and(|(_, n)| k == n),
            }
        } else {
            Variable::PathAngleSlack(k - self.path_slack_base())
        }
    }
    /// Equality row of the defect of state r at collocation node i.
    #[inline]
    pub fn defect_row(&self, i: usize, r: usize) -> usize {
        7 * i + r
    }
    /// Equality row of terminal condition r (0 h, 1 v, 2 θ): they follow the defects.
    #[inline]
    pub fn terminal_row(&self, r: usize) -> usize {
        7 * self.n_coll + r
    }
    /// What equality row k is (the inverse of [`Transcription::defect_row`] and
    /// [`Transcription::terminal_row`]).
    pub fn equality_row(&self, k: usize) -> EqualityRow {
        let terminal = self.terminal_row(0);
        if k >= terminal {
            EqualityRow::Terminal(k - terminal)
        } else {
            EqualityRow::Defect {
                node: k / 7,
                state: k % 7,
            }
        }
    }
    /// Indices (p, n) of the elastic slacks of terminal row r (0 h, 1 v, 2 θ), in the
    /// terminal-phase form (`Ocp::terminal_penalty`).
    #[inline]
    pub fn terminal_slacks(&self, r: usize) -> Option<(usize, usize)> {
        self.ocp
            .terminal_penalty
            .map(|_| (self.t() + 1 + 2 * r, self.t() + 2 + 2 * r))
    }
    /// Index of the slack of soft path-angle row r (`Ocp::path_angle_penalty`).
    #[inline]
    pub fn path_angle_slack(&self, r: usize) -> Option<usize> {
        (r < self.path_rows.len()).then(|| self.path_slack_base() + r)
    }
    /// Index of the first path-angle slack: after T̃ and the terminal slacks.
    #[inline]
    fn path_slack_base(&self) -> usize {
        self.t()
            + 1
            + if self.ocp.terminal_penalty.is_some() {
                6
            } else {
                0
            }
    }
    /// θ of soft path-angle row r at w [rad].
    fn path_row_theta(&self, r: usize, w: &[f64]) -> f64 {
        self.path_rows[r]
            .iter()
            .map(|&(j, c)| c * w[self.x(j, 3)])
            .sum()
    }
    /// Largest θ − θ_max over the nodes after the first and, in the soft form, the
    /// midpoints between nodes [rad] (≤ 0 where the bound holds).
    pub fn path_angle_excess(&self, w: &[f64]) -> f64 {
        let nodes = (1..self.n_nodes).map(|j| w[self.x(j, 3)]);
        let rows = (0..self.path_rows.len()).map(|r| self.path_row_theta(r, w));
        nodes
            .chain(rows)
            .map(|th| th - self.ocp.limits.path_angle_max_rad)
            .fold(f64::NEG_INFINITY, f64::max)
    }
    /// Sets every path-angle slack to its least feasible value max(0, θ − θ_max), the start
    /// of a solve (a warm start comes from a plan without them).
    pub fn complete_slacks(&self, w: &mut [f64]) {
        for r in 0..self.path_rows.len() {
            let e = self.path_angle_slack(r).expect("soft form");
            let over = self.path_row_theta(r, w) - self.path_bounds[r];
            w[e] = w[e].max(over);
        }
    }
    /// The terminal rows' scaled misses c_f (h in km, v in a(h_f), θ in 10°) at w.
    pub fn terminal_miss(&self, w: &[f64]) -> [f64; 3] {
        let last = self.n_nodes - 1;
        [
            (w[self.x(last, 0)] * self.units[0] - self.ocp.terminal.h_m) / TERMINAL_ALTITUDE_UNIT,
            (w[self.x(last, 2)] * self.units[2] - self.v_f) / self.a_f,
            (w[self.x(last, 3)] - self.ocp.terminal.theta_rad) / TERMINAL_ANGLE_UNIT,
        ]
    }
    pub fn state_units(&self) -> [f64; 7] {
        self.units
    }
    pub fn terminal_velocity_mps(&self) -> f64 {
        self.v_f
    }

    /// Simple bounds (scaled). Fixed initial values have lb = ub.
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let l = &self.ocp.limits;
        let u = &self.units;
        let mut lb = vec![f64::NEG_INFINITY; self.n_var];
        let mut ub = vec![f64::INFINITY; self.n_var];
        let state_lo = [
            l.altitude_min_m / u[0],
            f64::NEG_INFINITY,
            l.velocity_min_mps / u[2],
            -l.path_angle_max_rad,
            l.mass_min_kg / u[4],
            l.throttle_min,
            l.alpha_min_rad,
        ];
        let state_hi = [
            l.altitude_max_m / u[0],
            f64::INFINITY,
            l.velocity_max_mps / u[2],
            l.path_angle_max_rad,
            self.ocp.vehicle.m0 * 1.5 / u[4],
            l.throttle_max,
            l.alpha_max_rad,
        ];
        for j in 0..self.n_nodes {
            for r in 0..7 {
                lb[self.x(j, r)] = state_lo[r];
                ub[self.x(j, r)] = state_hi[r];
            }
            // The soft form: the rows with slacks hold θ_max, the bound only the cap.
            if j >= 1 && !self.path_rows.is_empty() {
                ub[self.x(j, 3)] = l.path_angle_soft_cap_rad.min(INITIAL_PATH_ANGLE_MAX_RAD);
            }
        }
        for r in 0..self.path_rows.len() {
            let e = self.path_angle_slack(r).expect("soft form");
            lb[e] = 0.0;
            // Between nodes the cap holds through the slack.
            ub[e] = (l.path_angle_soft_cap_rad - self.path_bounds[r]).max(0.0);
        }
        // The margined rates, but the vehicle's full ones over the plan's first
        // `Ocp::full_rate_share`: the state there was reached at them.
        let full = &self.ocp.vehicle.limits;
        let full_rates = [
            full.throttle_rate_min_per_s,
            full.throttle_rate_max_per_s,
            full.alpha_rate_min_rad_s,
            full.alpha_rate_max_rad_s,
        ];
        let margined = [
            l.throttle_rate_min,
            l.throttle_rate_max,
            l.alpha_rate_min_rad_s,
            l.alpha_rate_max_rad_s,
        ];
        let at = self.mesh.node_positions();
        for i in 0..self.n_coll {
            let [phi_lo, phi_hi, alpha_lo, alpha_hi] = if at[i] < self.ocp.full_rate_share {
                full_rates
            } else {
                margined
            };
            lb[self.u(i, 0)] = phi_lo / RATE_UNITS[0];
            ub[self.u(i, 0)] = phi_hi / RATE_UNITS[0];
            lb[self.u(i, 1)] = alpha_lo / RATE_UNITS[1];
            ub[self.u(i, 1)] = alpha_hi / RATE_UNITS[1];
        }
        lb[self.t()] = l.horizon_min_s / TIME_UNIT;
        ub[self.t()] = l.horizon_max_s / TIME_UNIT;
        for r in 0..3 {
            if let Some((p, n)) = self.terminal_slacks(r) {
                lb[p] = 0.0;
                lb[n] = 0.0;
            }
        }
        let i0 = &self.ocp.initial;
        let fixed = [
            Some(i0.h_m / u[0]),
            Some(i0.s_m / u[1]),
            Some(i0.v_mps / u[2]),
            Some(i0.theta_rad),
            Some(i0.m_kg / u[4]),
            i0.throttle,
            i0.alpha_rad,
        ];
        for (r, f) in fixed.iter().enumerate() {
            if let Some(v) = f {
                lb[self.x(0, r)] = *v;
                ub[self.x(0, r)] = *v;
            }
        }
        (lb, ub)
    }

    /// Scaled rates F(ỹ) of the point-mass states [h, s, v, θ, m] per unit of scaled time,
    /// from the nonlinear variables ỹ = [h̃, ṽ, θ, m̃, φ, α]: the model's own (16).
    #[inline]
    fn rates<D: Scalar>(&self, y: &[D; 6]) -> [D; 5] {
        let u = &self.units;
        let x = State {
            h: y[0] * u[0],
            s: D::from(0.0),
            v: y[1] * u[2],
            theta: y[2],
            m: y[3] * u[4],
        };
        let c = Control {
            throttle: y[4],
            alpha: y[5],
        };
        let d = derivatives(&self.ocp.vehicle, &self.params, &x, &c);
        [
            d.h * (TIME_UNIT / u[0]),
            d.s * (TIME_UNIT / u[1]),
            d.v * (TIME_UNIT / u[2]),
            d.theta * TIME_UNIT,
            d.m * (TIME_UNIT / u[4]),
        ]
    }

    /// q/q_max − 1 from scaled h̃, ṽ.
    #[inline]
    fn q_scaled<D: Scalar>(&self, h: D, v: D) -> D {
        let hv = h * self.units[0];
        let vv = v * self.units[2];
        self.ocp.vehicle.atmosphere.density(hv) * vv * vv * (0.5 / self.ocp.limits.q_max_pa) - 1.0
    }

    fn y_of(&self, w: &[f64], j: usize) -> [f64; 6] {
        std::array::from_fn(|a| w[self.x(j, NL[a])])
    }

    /// Objective −m(t_f)/m0 and every constraint.
    pub fn evaluate(&self, w: &[f64]) -> Evaluation {
        let mut c_eq = vec![0.0; self.n_eq];
        let tt = w[self.t()];
        for i in 0..self.n_coll {
            let (k, jl) = self.coll_interval[i];
            let n = self.mesh.degrees()[k];
            let off = self.mesh.offset(k);
            let lgr = self.mesh.lgr(k);
            let half = 0.5 * self.mesh.fractions()[k];
            let f = self.rates(&self.y_of(w, i));
            for r in 0..7 {
                let mut acc = 0.0;
                for l in 0..=n {
                    acc += lgr.diff[jl * (n + 1) + l] * w[self.x(off + l, r)];
                }
                let rate = if r < 5 {
                    f[r]
                } else {
                    TIME_UNIT * RATE_UNITS[r - 5] * w[self.u(i, r - 5)]
                };
                c_eq[self.defect_row(i, r)] = acc - half * tt * rate;
            }
        }
        let last = self.n_nodes - 1;
        let base = self.terminal_row(0);
        let mut penalty = 0.0;
        for (r, miss) in self.terminal_miss(w).into_iter().enumerate() {
            c_eq[base + r] = miss;
            // Terminal-phase form: c_f − p + n = 0, W (p + n) in the objective.
            if let (Some((p, n)), Some(weight)) =
                (self.terminal_slacks(r), self.ocp.terminal_penalty)
            {
                c_eq[base + r] += w[n] - w[p];
                penalty += weight * (w[p] + w[n]);
            }
        }
        let mut c_ineq: Vec<f64> = (0..self.n_nodes)
            .map(|j| self.q_scaled(w[self.x(j, 0)], w[self.x(j, 2)]))
            .collect();
        if let Some(weight) = self.ocp.path_angle_penalty {
            for r in 0..self.path_rows.len() {
                let e = self.path_angle_slack(r).expect("soft form");
                c_ineq.push(self.path_row_theta(r, w) - w[e] - self.path_bounds[r]);
                penalty += weight * w[e];
            }
        }
        Evaluation {
            objective: -w[self.x(last, 4)] + penalty,
            c_eq,
            c_ineq,
        }
    }

    /// Gradient of the objective (dense).
    pub fn objective_gradient(&self) -> Vec<f64> {
        let mut g = vec![0.0; self.n_var];
        g[self.x(self.n_nodes - 1, 4)] = -1.0;
        for r in 0..3 {
            if let (Some((p, n)), Some(weight)) =
                (self.terminal_slacks(r), self.ocp.terminal_penalty)
            {
                g[p] = weight;
                g[n] = weight;
            }
        }
        if let Some(weight) = self.ocp.path_angle_penalty {
            for r in 0..self.path_rows.len() {
                g[self.path_angle_slack(r).expect("soft form")] = weight;
            }
        }
        g
    }

    /// Emit the equality Jacobian's contributions (row, col, value) in the fixed order;
    /// with `w = None` the values are placeholders (pattern only).
    fn emit_jac_eq(&self, w: Option<&[f64]>, out: &mut dyn FnMut(usize, usize, f64)) {
        let tt = w.map(|w| w[self.t()]).unwrap_or(1.0);
        for i in 0..self.n_coll {
            let (k, jl) = self.coll_interval[i];
            let n = self.mesh.degrees()[k];
            let off = self.mesh.offset(k);
            let lgr = self.mesh.lgr(k);
            let half = 0.5 * self.mesh.fractions()[k];
            let (f, jac) = match w {
                Some(w) => {
                    let y = SVector::<f64, 6>::from(self.y_of(w, i));
                    let (f, jac) = jacobian(
                        |y: SVector<DualSVec64<6>, 6>| {
                            let r = self.rates(&[y[0], y[1], y[2], y[3], y[4], y[5]]);
                            SVector::<DualSVec64<6>, 5>::from(r)
                        },
                        &y,
                    );
                    (f, jac)
                }
                None => (SVector::zeros(), nalgebra::SMatrix::<f64, 5, 6>::zeros()),
            };
            for r in 0..7 {
                let row = self.defect_row(i, r);
                for l in 0..=n {
                    out(row, self.x(off + l, r), lgr.diff[jl * (n + 1) + l]);
                }
                if r < 5 {
                    for a in 0..6 {
                        out(row, self.x(i, NL[a]), -half * tt * jac[(r, a)]);
                    }
                    out(row, self.t(), -half * f[r]);
                } else {
                    let c = r - 5;
                    let scale = TIME_UNIT * RATE_UNITS[c];
                    out(row, self.u(i, c), -half * tt * scale);
                    out(
                        row,
                        self.t(),
                        -half * scale * w.map(|w| w[self.u(i, c)]).unwrap_or(0.0),
                    );
                }
            }
        }
        let last = self.n_nodes - 1;
        let base = self.terminal_row(0);
        out(
            base,
            self.x(last, 0),
            self.units[0] / TERMINAL_ALTITUDE_UNIT,
        );
        out(base + 1, self.x(last, 2), self.units[2] / self.a_f);
        out(base + 2, self.x(last, 3), 1.0 / TERMINAL_ANGLE_UNIT);
        for r in 0..3 {
            if let Some((p, n)) = self.terminal_slacks(r) {
                out(base + r, p, -1.0);
                out(base + r, n, 1.0);
            }
        }
    }

    /// Both Jacobians at w (values written into their fixed patterns).
    pub fn jacobians(&mut self, w: &[f64]) {
        let mut vals = Vec::with_capacity(self.jac_eq.contributions());
        self.emit_jac_eq(Some(w), &mut |_, _, v| vals.push(v));
        self.jac_eq.assemble(&vals);
        let mut vi = Vec::with_capacity(2 * self.n_nodes);
        for j in 0..self.n_nodes {
            let (_, g) = ascent_model::num_dual::gradient(
                |y: SVector<DualSVec64<2>, 2>| self.q_scaled(y[0], y[1]),
                &SVector::<f64, 2>::new(w[self.x(j, 0)], w[self.x(j, 2)]),
            );
            vi.push(g[0]);
            vi.push(g[1]);
        }
        for row in &self.path_rows {
            vi.extend(row.iter().map(|&(_, c)| c));
            vi.push(-1.0);
        }
        self.jac_ineq.assemble(&vi);
    }

    /// Variables of a collocation node's Hessian block: h, v, θ, m, φ, α, φ̇, α̇, T̃.
    fn block_indices(&self, j: usize) -> [usize; 9] {
        [
            self.x(j, 0),
            self.x(j, 2),
            self.x(j, 3),
            self.x(j, 4),
            self.x(j, 5),
            self.x(j, 6),
            self.u(j, 0),
            self.u(j, 1),
            self.t(),
        ]
    }

    /// Switches the Hessian's pattern. J_EᵀJ_E couples every variable of an interval with
    /// every other: the augmented pattern holds about six times the entries of the blocks
    /// alone, and the QP solver pays for each — stored as zeros too — in its products and
    /// its factorisation fill. The clipped and mirrored modes need only the blocks.
    pub fn use_augmented_pattern(&mut self, on: bool) {
        if on == self.augmented_pattern {
            return;
        }
        let mut h = Vec::new();
        self.emit_hess_pattern(&mut h, on);
        self.hess = PatternMatrix::new(self.n_var, self.n_var, &h, true);
        self.augmented_pattern = on;
    }

    fn emit_hess_pattern(&self, out: &mut Vec<(usize, usize)>, augmented: bool) {
        for j in 0..self.n_nodes {
            let (idx, dim): (Vec<usize>, usize) = if j < self.n_coll {
                (self.block_indices(j).to_vec(), 9)
            } else {
                (vec![self.x(j, 0), self.x(j, 2)], 2)
            };
            for a in 0..dim {
                for b in a..dim {
                    out.push((idx[a], idx[b]));
                }
            }
        }
        // J_EᵀJ_E (for the augmented mode), then the diagonal.
        if augmented {
            for row in &self.jac_rows {
                for a in 0..row.len() {
                    for b in a..row.len() {
                        out.push((row[a].0, row[b].0));
                    }
                }
            }
        }
        for i in 0..self.n_var {
            out.push((i, i));
        }
    }

    /// The convexified Hessian of the Lagrangian L = f + λᵀc_eq + μᵀc_ineq at w, written
    /// into its fixed pattern: per collocation node a 9×9 block over
    /// (h, v, θ, m, φ, α, φ̇, α̇, T̃) — the arrowhead, T̃ shared by all blocks — and for the
    /// final node a 2×2 block from q. The dynamics' curvature is c T̃ Σ λ_r ∇²F_r with
    /// c = −Δs_k/2, the cross terms with T̃ are c Σ λ_r ∇F_r, and the rate rows add the
    /// bilinear T̃·Ũ terms c·TIME_UNIT·RATE_UNIT·λ. In the augmented mode `prox` is added
    /// to the diagonal of the rate variables. Returns the number of blocks whose curvature
    /// had to be modified.
    pub fn hessian(
        &mut self,
        w: &[f64],
        lambda: &[f64],
        mu: &[f64],
        mode: Convexify,
        delta: f64,
        active: &[bool],
        inertia_shift: bool,
        prox: f64,
    ) -> HessianInfo {
        if mode == Convexify::Augmented {
            self.use_augmented_pattern(true);
            let exact = self.hessian_blocks(w, lambda, mu, None, delta);
            let block_vals = exact.0;
            let mut jtj = Vec::new();
            for row in &self.jac_rows {
                for a in 0..row.len() {
                    for b in a..row.len() {
                        jtj.push(self.jac_eq.csc.nzval[row[a].1] * self.jac_eq.csc.nzval[row[b].1]);
                    }
                }
            }
            // P = H + σ (J_EᵀJ_E + Σ_active e_i e_iᵀ) + τ I, tried first for growing σ with
            // τ = δ, then (inertia correction) for a moderate σ and growing τ.
            let mut attempts: Vec<(f64, f64)> = Vec::new();
            let mut sigma = (self.sigma * 0.1).max(1e-2);
            if inertia_shift {
                // Inertia control: σ only up to SIGMA_MAX (beyond it P is so badly scaled
                // that the QP solver fails), then τ I grows from a tenth of the last τ
                // that worked. A reduced Hessian that is indefinite on the null space of
                // J_E needs τ > 0 whatever σ is; clipping each block instead discards
                // curvature the step needs (the iterations crawl).
                while sigma <= SIGMA_MAX {
                    attempts.push((sigma, delta));
                    sigma *= 10.0;
                }
                let mut tau = (self.tau * 0.1).max(TAU_MIN);
                while tau <= TAU_MAX {
                    attempts.push((SIGMA_MAX, tau));
                    tau *= 4.0;
                }
            } else {
                for _ in 0..8 {
                    attempts.push((sigma, delta));
                    sigma *= 10.0;
                }
            }
            for (sigma, tau) in attempts {
                let mut vals = block_vals.clone();
                vals.extend(jtj.iter().map(|v| sigma * v));
                // Diagonal: σ on the active bounds, τ, and the proximal weight on the rates.
                let rates = self.u(0, 0)..self.t();
                vals.extend((0..self.n_var).map(|i| {
                    let p = if rates.contains(&i) { prox } else { 0.0 };
                    if active[i] {
                        sigma + tau + p
                    } else {
                        tau + p
                    }
                }));
                self.hess.assemble(&vals);
                if positive_definite(&self.hess.csc) {
                    self.sigma = sigma;
                    // Only a successful shift is remembered: the next assembly starts
                    // from a tenth of it, so τ decays back to δ once curvature is fine.
                    self.tau = if tau > delta { tau } else { 0.0 };
                    return HessianInfo {
                        modified_blocks: 0,
                        sigma,
                        fallback: false,
                        tau,
                    };
                }
            }
            let (mut vals, modified) =
                self.hessian_blocks(w, lambda, mu, Some(Convexify::Clip), delta);
            vals.extend(std::iter::repeat_n(0.0, jtj.len() + self.n_var));
            self.hess.assemble(&vals);
            return HessianInfo {
                modified_blocks: modified,
                sigma: 0.0,
                fallback: true,
                tau: 0.0,
            };
        }
        let (mut vals, modified) = self.hessian_blocks(w, lambda, mu, Some(mode), delta);
        let extra = self.hess.contributions() - vals.len();
        vals.extend(std::iter::repeat_n(0.0, extra));
        self.hess.assemble(&vals);
        HessianInfo {
            modified_blocks: modified,
            sigma: 0.0,
            fallback: false,
            tau: 0.0,
        }
    }

    /// The exact (unmodified) Hessian of the Lagrangian in the pattern (for checks).
    pub fn exact_hessian(&mut self, w: &[f64], lambda: &[f64], mu: &[f64]) {
        let (mut vals, _) = self.hessian_blocks(w, lambda, mu, None, 0.0);
        let extra = self.hess.contributions() - vals.len();
        vals.extend(std::iter::repeat_n(0.0, extra));
        self.hess.assemble(&vals);
    }

    /// The per-node block values in pattern order; `mode` None keeps them exact.
    fn hessian_blocks(
        &self,
        w: &[f64],
        lambda: &[f64],
        mu: &[f64],
        mode: Option<Convexify>,
        delta: f64,
    ) -> (Vec<f64>, usize) {
        let tt = w[self.t()];
        let mut vals = Vec::with_capacity(self.hess.contributions());
        let mut modified = 0;
        for j in 0..self.n_nodes {
            if j < self.n_coll {
                let (k, _) = self.coll_interval[j];
                let c = -0.5 * self.mesh.fractions()[k];
                let lam: [f64; 5] = std::array::from_fn(|r| lambda[self.defect_row(j, r)]);
                let mu_j = mu[j];
                let y = SVector::<f64, 6>::from(self.y_of(w, j));
                let (_, grad, hess6) = hessian(
                    |y: SVector<Dual2SVec64<6>, 6>| {
                        let yy = [y[0], y[1], y[2], y[3], y[4], y[5]];
                        let f = self.rates(&yy);
                        let mut psi = f[0] * (lam[0] * c * tt);
                        for r in 1..5 {
                            psi += f[r] * (lam[r] * c * tt);
                        }
                        psi + self.q_scaled(yy[0], yy[1]) * mu_j
                    },
                    &y,
                );
                // Cross terms with T̃: ∂²L/∂ỹ∂T̃ = c Σ λ_r ∂F_r/∂ỹ = (∇ψ − μ∇q̃)/T̃.
                let (_, gq) = ascent_model::num_dual::gradient(
                    |y: SVector<DualSVec64<2>, 2>| self.q_scaled(y[0], y[1]),
                    &SVector::<f64, 2>::new(y[0], y[1]),
                );
                let mut block = nalgebra::SMatrix::<f64, 9, 9>::zeros();
                for a in 0..6 {
                    for b in 0..6 {
                        block[(a, b)] = hess6[(a, b)];
                    }
                    let mut g = grad[a];
                    if a < 2 {
                        g -= mu_j * gq[a];
                    }
                    let cross = if tt.abs() > 0.0 { g / tt } else { 0.0 };
                    block[(a, 8)] = cross;
                    block[(8, a)] = cross;
                }
                for cc in 0..2 {
                    let cross = c * TIME_UNIT * RATE_UNITS[cc] * lambda[self.defect_row(j, 5 + cc)];
                    block[(6 + cc, 8)] = cross;
                    block[(8, 6 + cc)] = cross;
                }
                if let Some(mode) = mode {
                    if make_psd(&mut block, mode, delta) {
                        modified += 1;
                    }
                }
                for a in 0..9 {
                    for b in a..9 {
                        vals.push(block[(a, b)]);
                    }
                }
            } else {
                let (_, _, h2) = hessian(
                    |y: SVector<Dual2SVec64<2>, 2>| self.q_scaled(y[0], y[1]) * mu[j],
                    &SVector::<f64, 2>::new(w[self.x(j, 0)], w[self.x(j, 2)]),
                );
                let mut block = nalgebra::SMatrix::<f64, 2, 2>::from_fn(|a, b| h2[(a, b)]);
                if let Some(mode) = mode {
                    if make_psd(&mut block, mode, delta) {
                        modified += 1;
                    }
                }
                vals.extend([block[(0, 0)], block[(0, 1)], block[(1, 1)]]);
            }
        }
        (vals, modified)
    }
}

/// Whether a symmetric matrix (upper triangle) is positive definite: an LDLᵀ
/// factorisation without regularisation has only positive pivots.
fn positive_definite(upper: &clarabel::algebra::CscMatrix<f64>) -> bool {
    use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};
    let Ok(settings) = QDLDLSettingsBuilder::default()
        .regularize_enable(false)
        .build()
    else {
        return false;
    };
    match QDLDLFactorisation::new(upper, Some(settings)) {
        Ok(f) => f.positive_inertia() == upper.n && f.D.iter().all(|d| d.is_finite() && *d > 0.0),
        Err(_) => false,
    }
}

/// Make a symmetric block positive semidefinite by modifying its eigenvalues; returns
/// whether any eigenvalue was changed.
fn make_psd<const N: usize>(
    block: &mut nalgebra::SMatrix<f64, N, N>,
    mode: Convexify,
    delta: f64,
) -> bool {
    let scale = block.amax().max(1.0);
    let floor = delta * scale;
    let dynamic = nalgebra::DMatrix::from_fn(N, N, |a, b| block[(a, b)]);
    let eig = nalgebra::SymmetricEigen::new(dynamic);
    let mut changed = false;
    let mut vals = eig.eigenvalues.clone();
    for v in vals.iter_mut() {
        let new = match mode {
            Convexify::Mirror => v.abs().max(floor),
            Convexify::Clip | Convexify::Augmented => v.max(floor),
        };
        if new != *v {
            changed = true;
            *v = new;
        }
    }
    if changed {
        let m = &eig.eigenvectors
            * nalgebra::DMatrix::from_diagonal(&vals)
            * eig.eigenvectors.transpose();
        *block = nalgebra::SMatrix::<f64, N, N>::from_fn(|a, b| 0.5 * (m[(a, b)] + m[(b, a)]));
    }
    changed
}

/// The soft path-angle rows of `mesh`: every node after the first, then every midpoint
/// between neighbouring nodes, each as the weights of the node values that give θ there (the
/// interval's Lagrange polynomial). A coarse interval can climb past the bound between its
/// nodes: under Table 5 (+,+,−) a plan on a fresh uniform mesh (22.8 s per interval) kept
/// 85° at its nodes and reached 91.5° between them, and the vehicle that flew it went over
/// the vertical, where its altitude no longer tells the observer θ from 180° − θ.
fn path_angle_rows(mesh: &Mesh) -> (Vec<Vec<(usize, f64)>>, Vec<f64>) {
    let n = mesh.node_count();
    let mut rows: Vec<Vec<(usize, f64)>> = (1..n).map(|j| vec![(j, 1.0)]).collect();
    let s = mesh.node_positions();
    let mut at: Vec<f64> = s[1..].to_vec();
    let mut unit = vec![0.0; n];
    for k in 0..mesh.interval_count() {
        let (o, nk) = (mesh.offset(k), mesh.degrees()[k]);
        for l in 0..nk {
            let mid = 0.5 * (s[o + l] + s[o + l + 1]);
            let mut row = Vec::with_capacity(nk + 1);
            for j in o..=o + nk {
                unit[j] = 1.0;
                row.push((j, mesh.interpolate(&unit, mid)));
                unit[j] = 0.0;
            }
            rows.push(row);
            at.push(mid);
        }
    }
    (rows, at)
}

/// The default share of the horizon over which a plan that starts above the path-angle
/// bound is let down to it (`Ocp::path_angle_funnel`): an overshoot the state forces is
/// not priced in fuel (`docs/numerics.md`, the start above the path-angle bound).
pub const PATH_ANGLE_FUNNEL: f64 = 0.05;

/// The bound of each soft path-angle row at mesh position `at` (0 to 1) [rad]: θ_max, and
/// where the plan starts above θ_max, a line from θ_0 down to it over the funnel.
fn path_row_bounds(ocp: &Ocp, at: &[f64]) -> Vec<f64> {
    let max = ocp.limits.path_angle_max_rad;
    let over = (ocp.initial.theta_rad - max).max(0.0);
    let funnel = ocp.path_angle_funnel;
    let bound = |s: f64| {
        if funnel > 0.0 {
            max + over * (1.0 - s / funnel).max(0.0)
        } else {
            max
        }
    };
    at.iter().map(|&s| bound(s)).collect()
}
