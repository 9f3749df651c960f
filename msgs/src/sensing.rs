//! Plant → bus: what the vehicle measures ([`Sensors`]) and what really
//! happened ([`Truth`], for recording and scoring only).

use crate::header::Header;

/// Measurements of step `step`, published by the plant on `plant/sensors`.
///
/// In lockstep the plant waits for the [`Command`](crate::Command) of the same
/// `step` before integrating to `step + 1`.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct Sensors {
    pub header: Header,
    /// Control step index k (0 at launch); `header.sim_time_s` is t_k.
    pub step: u64,
    /// Altitude h above the reference sphere (m).
    pub altitude_m: f64,
    /// Speed v relative to the air (m/s).
    pub velocity_mps: f64,
    /// Vehicle mass m (kg), > 0.
    pub mass_kg: f64,
    /// Downrange distance s along the surface (m).
    pub range_m: f64,
    /// Axial overload n_x in body axes (g, i.e. per G_0), as in eq. (10):
    /// n_x = (P − D cos α + L sin α) / (m G_0).
    pub overload_x: f64,
    /// Normal overload n_y in body axes (g), eq. (10):
    /// n_y = (D sin α + L cos α) / (m G_0).
    pub overload_y: f64,
    /// Throttle coefficient φ_t held while the overloads were measured, over
    /// [t_{k−1}, t_k] (actuator feedback: what the engine was set to, not what was asked).
    pub throttle: f64,
    /// Angle of attack α (rad) held over [t_{k−1}, t_k], as measured.
    pub alpha_rad: f64,
}

crate::message!(Sensors, "ascent.Sensors", |m, c| {
    c.all_finite(&[
        ("altitude_m", m.altitude_m),
        ("velocity_mps", m.velocity_mps),
        ("mass_kg", m.mass_kg),
        ("range_m", m.range_m),
        ("overload_x", m.overload_x),
        ("overload_y", m.overload_y),
        ("throttle", m.throttle),
        ("alpha_rad", m.alpha_rad),
    ])?;
    c.positive("mass_kg", m.mass_kg)
});

/// The true state at step `step`, published by the plant on `plant/truth`.
/// For records and scoring: no guidance node may read it.
#[derive(Debug, Clone, PartialEq, bincode::Encode, bincode::Decode)]
#[cfg_attr(feature = "json", derive(serde::Serialize, schemars::JsonSchema))]
pub struct Truth {
    pub header: Header,
    /// Control step index k.
    pub step: u64,
    /// Altitude h (m), state of eq. (1).
    pub altitude_m: f64,
    /// Downrange s (m), eq. (1).
    pub range_m: f64,
    /// Speed v (m/s), eq. (1).
    pub velocity_mps: f64,
    /// Flight-path angle θ (rad), eq. (1).
    pub path_angle_rad: f64,
    /// Mass m (kg), eq. (1), > 0.
    pub mass_kg: f64,
    /// Throttle coefficient φ_t actually applied (dimensionless).
    pub throttle: f64,
    /// Angle of attack α actually applied (rad).
    pub alpha_rad: f64,
    /// Mach number (dimensionless), ≥ 0.
    pub mach: f64,
    /// Dynamic pressure q = ½ ρ v² (Pa), eq. (4), ≥ 0.
    pub dynamic_pressure_pa: f64,
}

crate::message!(Truth, "ascent.Truth", |m, c| {
    c.all_finite(&[
        ("altitude_m", m.altitude_m),
        ("range_m", m.range_m),
        ("velocity_mps", m.velocity_mps),
        ("path_angle_rad", m.path_angle_rad),
        ("mass_kg", m.mass_kg),
        ("throttle", m.throttle),
        ("alpha_rad", m.alpha_rad),
        ("mach", m.mach),
        ("dynamic_pressure_pa", m.dynamic_pressure_pa),
    ])?;
    c.positive("mass_kg", m.mass_kg)?;
    c.at_least("mach", m.mach, 0.0)?;
    c.at_least("dynamic_pressure_pa", m.dynamic_pressure_pa, 0.0)
});
