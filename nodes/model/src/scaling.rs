//! Nondimensionalisation of section II.A: lengths / R_e, time / √(R_e/G0), velocity /
//! √(R_e G0), mass / m0, forces / (m0 G0). Angles and the throttle are already
//! dimensionless. Only solvers use it, at their boundary; the physics stays in SI.

use crate::dynamics::{extended_derivatives, ExtState};
use crate::params::ModelParams;
use crate::vehicle::Vehicle;
use crate::Scalar;

/// The units of the nondimensional system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// Length unit R_e [m].
    pub length_m: f64,
    /// Time unit √(R_e/G0) [s].
    pub time_s: f64,
    /// Velocity unit √(R_e G0) [m/s].
    pub velocity_mps: f64,
    /// Mass unit m0 [kg].
    pub mass_kg: f64,
    /// Force unit m0 G0 [N].
    pub force_n: f64,
}

impl Scaling {
    pub fn of(veh: &Vehicle) -> Self {
        let re = veh.earth_radius;
        let g0 = veh.g0;
        Scaling {
            length_m: re,
            time_s: (re / g0).sqrt(),
            velocity_mps: (re * g0).sqrt(),
            mass_kg: veh.m0,
            force_n: veh.m0 * g0,
        }
    }

    /// Units of the extended state [h, s, v, θ, m, φ, α].
    pub fn ext_state_units(&self) -> [f64; 7] {
        [
            self.length_m,
            self.length_m,
            self.velocity_mps,
            1.0,
            self.mass_kg,
            1.0,
            1.0,
        ]
    }

    /// SI extended state to nondimensional.
    pub fn to_nd<D: Scalar>(&self, x: &ExtState<D>) -> ExtState<D> {
        let u = self.ext_state_units();
        std::array::from_fn(|i| x[i] / u[i])
    }

    /// Nondimensional extended state to SI.
    pub fn to_si<D: Scalar>(&self, x: &ExtState<D>) -> ExtState<D> {
        let u = self.ext_state_units();
        std::array::from_fn(|i| x[i] * u[i])
    }

    /// Nondimensional time derivative of the extended system, d x̃/d τ with τ = t / time_s:
    /// the SI dynamics evaluated at the SI point, each component times time_s / unit.
    pub fn nd_extended_derivatives<D: Scalar>(
        &self,
        veh: &Vehicle,
        p: &ModelParams,
        x_nd: &ExtState<D>,
        rates_nd: &[D; 2],
    ) -> ExtState<D> {
        let x = self.to_si(x_nd);
        let rates = [rates_nd[0] / self.time_s, rates_nd[1] / self.time_s];
        let d = extended_derivatives(veh, p, &x, &rates);
        let u = self.ext_state_units();
        std::array::from_fn(|i| d[i] * (self.time_s / u[i]))
    }
}
