//! Model modification and state estimation of section III.B–C.1 (Tang, Li & Zhang 2021).
//!
//! * [`rls`]: the scale factors θ = [K_T, K_D, K_L] of the modified model (16), identified
//!   from the accelerometer overloads with the observation model (10) by recursive least
//!   squares (12)–(15), initialised by batch least squares.
//! * [`eso`]: the extended state observer (17) with the nonlinear gain `fal` (18), whose
//!   modelled accelerations come from the reference model (16) with the current factors.
//! * [`inertial`]: h and θ integrated from the accelerometers and corrected by the altimeter
//!   at a low bandwidth, and the disturbances as the accelerometers measure them: by
//!   default the published state in place of the observer's (a quieter altitude).
//!
//! Pure libraries: no bus, no clock, no I/O. Both take a [`Measurement`] (what the sensors
//! give) and the command applied over the step; the physics is `ascent-model`'s.

pub mod eso;
pub mod estimator;
pub mod fal;
pub mod inertial;
#[cfg(feature = "node")]
pub mod node;
pub mod rls;

pub use eso::{Eso, EsoError, EsoEstimate, EsoSettings, EsoStatus};
pub use estimator::{Estimator, EstimatorHealth, EstimatorOutput, EstimatorSettings};
pub use fal::fal;
pub use inertial::{Frames, Inertial, InertialSettings};
pub use rls::{Rls, RlsError, RlsSettings, RlsStatus};

/// One sensor frame as the estimators use it (SI units; overloads in units of G0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub mass_kg: f64,
    /// Downrange distance [m] (passed through to the planner; not used by the observer).
    pub range_m: f64,
    /// Axial body-axis overload n_x of (10) [G0].
    pub overload_x: f64,
    /// Normal body-axis overload n_y of (10) [G0].
    pub overload_y: f64,
}

impl Measurement {
    pub fn is_finite(&self) -> bool {
        [
            self.altitude_m,
            self.velocity_mps,
            self.mass_kg,
            self.range_m,
            self.overload_x,
            self.overload_y,
        ]
        .iter()
        .all(|x| x.is_finite())
    }
}
