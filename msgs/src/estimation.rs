//! Estimator → bus: the state and disturbance estimate of the extended state
//! observer ([`Estimate`], eq. (17)) and the model scale factors identified by
//! recursive least squares ([`ModelFactors`], eqs. (10)-(15)).

use crate::header::Header;

/// Health of the estimator's output.
///
/// Wire tag (u32) in declaration order: Ok = 0, Initialising = 1,
/// Coasting = 2, Fault = 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub enum EstimatorStatus {
    /// Observer running on fresh measurements.
    Ok,
    /// Not enough data yet; the values are the initial guess.
    Initialising,
    /// Measurements missing; the observer is propagating the model only.
    Coasting,
    /// The estimate must not be used.
    Fault,
}

/// Estimated state at step `step`, on `estimator/estimate`.
///
/// Altitude, velocity and path angle are the ESO states z_1, z_2, z_3 of
/// eq. (17); range and mass are passed through from the measurements.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct Estimate {
    pub header: Header,
    /// Control step index k of the measurements this estimate used.
    pub step: u64,
    /// ẑ_1 ≈ h (m).
    pub altitude_m: f64,
    /// ẑ_2 ≈ v (m/s).
    pub velocity_mps: f64,
    /// ẑ_3 ≈ θ (rad).
    pub path_angle_rad: f64,
    /// Downrange s (m).
    pub range_m: f64,
    /// Mass m (kg), > 0.
    pub mass_kg: f64,
    /// ẑ_4 of eq. (17): total disturbance on v̇ (m/s²).
    pub disturbance_v_mps2: f64,
    /// ẑ_5 of eq. (17): total disturbance on the path-angle channel (m/s²);
    /// it enters θ̇ as ẑ_5 / v.
    pub disturbance_theta_mps2: f64,
    pub status: EstimatorStatus,
}

crate::message!(Estimate, "ascent.Estimate", |m, c| {
    c.all_finite(&[
        ("altitude_m", m.altitude_m),
        ("velocity_mps", m.velocity_mps),
        ("path_angle_rad", m.path_angle_rad),
        ("range_m", m.range_m),
        ("mass_kg", m.mass_kg),
        ("disturbance_v_mps2", m.disturbance_v_mps2),
        ("disturbance_theta_mps2", m.disturbance_theta_mps2),
    ])?;
    c.positive("mass_kg", m.mass_kg)
});

/// Scale factors of the modified model (16), estimated from the overloads by
/// eq. (10) with RLS (13)-(15); on `estimator/factors`. All 1 = the standard
/// model.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct ModelFactors {
    pub header: Header,
    /// Thrust scale factor K_T (dimensionless).
    pub k_thrust: f64,
    /// Drag scale factor K_D (dimensionless).
    pub k_drag: f64,
    /// Lift scale factor K_L (dimensionless).
    pub k_lift: f64,
    /// Number of overload observations (n_x, n_y pairs) used so far.
    pub observations: u64,
    /// Whether the estimate has settled (the estimator's own criterion).
    pub converged: bool,
}

crate::message!(ModelFactors, "ascent.ModelFactors", |m, c| {
    c.all_finite(&[
        ("k_thrust", m.k_thrust),
        ("k_drag", m.k_drag),
        ("k_lift", m.k_lift),
    ])
});
