//! Vehicle physics shared by every node of the ascent guidance system.
//!
//! One implementation of the paper's model (Tang, Li & Zhang, IEEE Access 9, 2021):
//! the U.S. Standard Atmosphere 1976 ([`us76`]), the vehicle's aerodynamic and propulsion
//! tables with C²-smooth interpolation ([`spline`], [`tables`]), the forces (2)(3), the
//! equations of motion (1) and the modified reference model (16) ([`dynamics`]) with their
//! RK4 step ([`integrator`]), and the nondimensionalisation of section II.A ([`scaling`]).
//!
//! It also holds what both the planner and the tracker need to read a reference without
//! the tracker linking the solver: the LGR tables of one interval ([`lgr`]), the hp mesh
//! with its piecewise interpolation and shift (7)–(9) ([`mesh`]), and the regeneration
//! [`schedule`].
//!
//! The plant, the observer, the tracker and the planner all call [`dynamics`]; they differ
//! only in the [`ModelParams`] they pass: the plant applies the true biases of Tables 3/4,
//! the guidance nodes apply the estimated scale factors K_T, K_D, K_L of (16).
//! Every model function is generic over the scalar type ([`Scalar`]), so the
//! planner differentiates exactly the code the plant runs.

pub mod atmosphere;
pub mod dynamics;
pub mod error;
pub mod integrator;
pub mod lgr;
pub mod mesh;
pub mod params;
pub mod scaling;
pub mod schedule;
pub mod spline;
pub mod tables;
pub mod us76;
pub mod vehicle;

pub use atmosphere::Atmosphere;
pub use dynamics::{Control, ExtState, ForceBreakdown, State};
pub use error::{ModelError, SettingError};
pub use params::{Bias, ModelParams, ScaleFactors};
pub use scaling::Scaling;
pub use vehicle::{Limits, Mission, Vehicle};

/// Re-export so downstream crates use the same dual-number types as the model.
pub use num_dual;

/// The scalar every model function is generic over: `f64`, or a dual number over `f64`
/// (num-dual's `Dual64`, `DualVec64`, `Dual2Vec64`, ...) for exact derivatives.
pub trait Scalar: num_dual::DualNum<Primitive = f64> + Copy {}
impl<T: num_dual::DualNum<Primitive = f64> + Copy> Scalar for T {}
