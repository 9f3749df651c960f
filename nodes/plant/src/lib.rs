//! The truth simulator: integrates (1) with the *true* model (the biases of Tables 3/4),
//! holds the last command between steps (zero-order hold), and measures what a vehicle
//! could measure — altitude, velocity, mass, range and the body-axis overloads (10) from the
//! true forces — optionally with seeded Gaussian noise.
//!
//! Pure and deterministic: no bus, no clock. The node binary (`ascent-plant`) wires it to
//! the bus; the same library runs in one process for campaigns.

#[cfg(feature = "node")]
pub mod barrier;
pub mod config;
pub use ascent_model::integrator;
#[cfg(feature = "node")]
pub mod node;
pub mod sim;
#[cfg(feature = "node")]
pub mod wire;

pub use config::{BiasChange, InitialOffset, PlantConfig, SensorNoise};
pub use sim::{Plant, PlantError, SensorFrame, TruthFrame};
