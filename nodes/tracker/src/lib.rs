//! Trajectory tracking of section III.C.2 (Tang, Li & Zhang 2021): the state-tracking law
//! (22) with the dynamic compensation (20) gives the desired accelerations (a_v, a_θ) of
//! (19); [`inversion`] solves (19) for the command (φ, α) within Table 2's values and rates.
//!
//! [`reference`] evaluates the planner's reference at any t with its collocation
//! polynomials. Pure library: no bus.

pub mod inversion;
pub mod law;
#[cfg(feature = "node")]
pub mod node;
pub mod reference;
pub mod tracker;

pub use inversion::{invert, Inversion, InversionError, InversionSettings, InversionStatus};
pub use law::{desired_accelerations, LawError, LawSettings, ReferencePoint};
pub use reference::{ReferenceError, ReferenceSample, ReferenceTrajectory, Validity};
pub use tracker::{Tracker, TrackerOutput, TrackerSettings, TrackerState};
