//! The active reference, evaluated at any t consistently with the planner's collocation:
//! inside mesh interval k each channel is the Lagrange polynomial through the interval's
//! N_k + 1 support nodes (its LGR points and the next interval's first node), and its time
//! derivative is that polynomial's derivative, dτ/dt = 2 / (Δs_k (t_f − t_0)).

use ascent_model::mesh::{Mesh, MeshError};
use ascent_model::ScaleFactors;

/// Why a reference cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    #[error("reference mesh: {0}")]
    Mesh(#[from] MeshError),
    #[error("reference channel `{channel}` has {found} values, the mesh has {expected} nodes")]
    Length {
        channel: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("reference times not strictly increasing at node {index} ({value} s)")]
    Times { index: usize, value: f64 },
    #[error("reference value `{channel}`[{index}] is not finite")]
    NonFinite { channel: &'static str, index: usize },
}

/// Where t lies with respect to the reference's validity window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Validity {
    Valid,
    /// Before `valid_from` (a newer reference announced for later).
    NotYet,
    /// After `valid_until` (stale: still evaluated, clamped to its end).
    Stale,
}

/// Channels of a reference at one time, with their polynomial rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSample {
    pub h_m: f64,
    pub v_mps: f64,
    pub theta_rad: f64,
    pub m_kg: f64,
    pub throttle: f64,
    pub alpha_rad: f64,
    pub h_dot_mps: f64,
    pub v_dot_mps2: f64,
    pub theta_dot_rad_s: f64,
    pub validity: Validity,
}

#[derive(Debug, Clone)]
pub struct ReferenceTrajectory {
    pub id: u64,
    mesh: Mesh,
    t_s: Vec<f64>,
    /// h, v, θ, m, φ, α at the nodes.
    channels: [Vec<f64>; 6],
    pub valid_from_s: f64,
    pub valid_until_s: f64,
    /// The scale factors of (16) the plan was made with (for the model feed-forward).
    pub factors: ScaleFactors,
}

impl ReferenceTrajectory {
    /// Build from the collocation data of a plan (as the `Reference` message carries it).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        id: u64,
        mesh_fractions: Vec<f64>,
        mesh_degrees: Vec<usize>,
        t_s: Vec<f64>,
        channels: [Vec<f64>; 6],
        valid_from_s: f64,
        valid_until_s: f64,
    ) -> Result<Self, ReferenceError> {
        let mesh = Mesh::new(mesh_fractions, mesh_degrees)?;
        let n = mesh.node_count();
        const NAMES: [&str; 6] = [
            "altitude_m",
            "velocity_mps",
            "path_angle_rad",
            "mass_kg",
            "throttle",
            "alpha_rad",
        ];
        if t_s.len() != n {
            return Err(ReferenceError::Length {
                channel: "t_s",
                found: t_s.len(),
                expected: n,
            });
        }
        for (i, w) in t_s.windows(2).enumerate() {
            if !(w[1] > w[0]) || !w[0].is_finite() || !w[1].is_finite() {
                return Err(ReferenceError::Times {
                    index: i + 1,
                    value: w[1],
                });
            }
        }
        for (c, ch) in channels.iter().enumerate() {
            if ch.len() != n {
                return Err(ReferenceError::Length {
                    channel: NAMES[c],
                    found: ch.len(),
                    expected: n,
                });
            }
            if let Some(index) = ch.iter().position(|v| !v.is_finite()) {
                return Err(ReferenceError::NonFinite {
                    channel: NAMES[c],
                    index,
                });
            }
        }
        Ok(ReferenceTrajectory {
            id,
            mesh,
            t_s,
            channels,
            valid_from_s,
            valid_until_s,
            factors: ScaleFactors::NOMINAL,
        })
    }

    /// The same reference, planned with `factors`.
    pub fn with_factors(mut self, factors: ScaleFactors) -> Self {
        self.factors = factors;
        self
    }

    pub fn start_s(&self) -> f64 {
        self.t_s[0]
    }
    pub fn final_s(&self) -> f64 {
        *self.t_s.last().expect("at least two nodes")
    }

    /// The reference at t (clamped to its horizon), with its validity there.
    pub fn at(&self, t: f64) -> ReferenceSample {
        let (t0, tf) = (self.start_s(), self.final_s());
        let s = ((t - t0) / (tf - t0)).clamp(0.0, 1.0);
        let (mut k, mut tau) = self.mesh.locate(s);
        if tau > 1.0 - 1e-9 && k + 1 < self.mesh.interval_count() {
            // On an interval boundary (s a rounding below it): the interval that starts there,
            // whose first node is a collocation point, so the rate is the collocated one.
            (k, tau) = (k + 1, -1.0);
        }
        let n = self.mesh.degrees()[k];
        let off = self.mesh.offset(k);
        let lgr = self.mesh.lgr(k);
        let dtau_dt = 2.0 / (self.mesh.fractions()[k] * (tf - t0));
        let value = |c: usize| lgr.interpolate(&self.channels[c][off..=off + n], tau);
        let rate = |c: usize| lgr.derivative_at(&self.channels[c][off..=off + n], tau) * dtau_dt;
        let validity = if t < self.valid_from_s {
            Validity::NotYet
        } else if t > self.valid_until_s {
            Validity::Stale
        } else {
            Validity::Valid
        };
        ReferenceSample {
            h_m: value(0),
            v_mps: value(1),
            theta_rad: value(2),
            m_kg: value(3),
            throttle: value(4),
            alpha_rad: value(5),
            h_dot_mps: rate(0),
            v_dot_mps2: rate(1),
            theta_dot_rad_s: rate(2),
            validity,
        }
    }
}
