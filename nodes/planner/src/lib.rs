//! Onboard trajectory regeneration of the ascent guidance (Tang, Li & Zhang, IEEE Access 9,
//! 2021, section III.A): the segmented (hp) Legendre–Gauss–Radau pseudospectral method.
//!
//! [`lgr`] holds the numerics of one mesh interval on τ ∈ [−1, 1] (points, quadrature
//! weights, barycentric interpolation, differentiation matrix); [`mesh`] holds the hp mesh
//! over the normalised horizon and its recursive initialisation (7)–(9) between cycles.

pub mod cases;
pub mod guess;
pub mod horizon;
#[cfg(feature = "ipopt")]
pub mod ipopt;
pub mod jump;
pub mod lgr;
pub mod mesh;
#[cfg(feature = "node")]
pub mod node;
pub mod problem;
pub mod qp;
pub mod refine;
pub mod replay;
pub mod schedule;
pub mod solution;
pub mod sparse;
pub mod sqp;
pub mod sweep;
pub mod transcription;
#[cfg(feature = "node")]
pub mod wire;
