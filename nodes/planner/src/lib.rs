//! Onboard trajectory regeneration of the ascent guidance (Tang, Li & Zhang, IEEE Access 9,
//! 2021, section III.A): the segmented (hp) Legendre–Gauss–Radau pseudospectral method.
//!
//! [`lgr`] holds the numerics of one mesh interval on τ ∈ [−1, 1] (points, quadrature
//! weights, barycentric interpolation, differentiation matrix); [`mesh`] holds the hp mesh
//! over the normalised horizon and its recursive initialisation (7)–(9) between cycles.
//! Both live in `ascent-model`, with the regeneration [`schedule`], so that the tracker reads
//! references without linking the solver; they are re-exported here under their old paths.

pub mod cases;
pub mod ceiling;
pub mod guess;
pub mod horizon;
#[cfg(feature = "ipopt")]
pub mod ipopt;
pub mod jump;
#[cfg(feature = "node")]
pub mod node;
pub mod problem;
pub mod qp;
pub mod refine;
pub mod replay;
pub mod settings;
pub mod solution;
pub mod sparse;
pub mod sqp;
pub mod sweep;
pub mod transcription;
#[cfg(feature = "node")]
pub mod wire;

// Moved to ascent-model (the tracker needs them without the solver); the old paths stay.
pub use ascent_model::{lgr, mesh, schedule};
