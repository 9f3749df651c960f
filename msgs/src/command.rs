//! Tracker → bus: the guidance command ([`Command`]).

use crate::header::Header;

/// What the tracker is doing.
///
/// Wire tag (u32) in declaration order: Tracking = 0, NoReference = 1,
/// StaleReference = 2, Saturated = 3, Fault = 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub enum TrackerStatus {
    /// Tracking a valid reference with the law (22) and compensation (20).
    Tracking,
    /// No valid reference received yet; the command is a hold value.
    NoReference,
    /// The newest reference is past its validity window; still tracked.
    StaleReference,
    /// Tracking, but a value or rate limit (Table 2) clipped the command.
    Saturated,
    /// The command must not be trusted.
    Fault,
    /// No estimate for this step (the estimator is gone or re-initialising): the last
    /// command is held.
    StaleEstimate,
}

/// Guidance command for step `step`, on `tracker/command`: the solution of
/// eq. (19) for throttle and angle of attack, clamped to the path
/// constraints (4). The plant holds it (zero-order) until the next one.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct Command {
    pub header: Header,
    /// Control step index k of the Sensors this command answers.
    pub step: u64,
    /// Throttle coefficient φ_t (dimensionless).
    pub throttle: f64,
    /// Angle of attack α (rad).
    pub alpha_rad: f64,
    pub status: TrackerStatus,
}

crate::message!(Command, "ascent.Command", |m, c| {
    c.all_finite(&[("throttle", m.throttle), ("alpha_rad", m.alpha_rad)])
});
