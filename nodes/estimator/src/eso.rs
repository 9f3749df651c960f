//! The extended state observer (17) with the nonlinear gain fal (18).
//!
//! ```text
//! e1 = z1 − h_c,  e2 = z2 − v_c,  e3 = (β0 e1 − e2 sin z3) / (z2 cos z3)
//! ż1 = z2 sin z3 − β1 e1 − e2 sin z3
//! ż2 = f_v(z, u) + z4 − β2 e2
//! ż3 = f_θ(z, u) + z5 / z2 − β3 e3
//! ż4 = −β4 fal(e2, ω_v, δ0)
//! ż5 = −β5 fal(e3, ω_θ, δ0)
//! ```
//!
//! z1, z2, z3 estimate h, v, θ (θ is not measured); z4 [m/s²] and z5 [m/s²] the total
//! disturbances of the v and v·θ channels. f_v, f_θ are the accelerations of the reference
//! model (16) with the current scale factors at (z1, z2, z3), the measured mass and the
//! applied command: `ascent_model::dynamics::derivatives` with `ModelParams::reference`.
//!
//! Units and gains: SI (m, m/s, rad, s). The paper's gains (section IV) are SI values —
//! β0..β3 = 5, β4 = β5 = 100, ω = 0.5, δ0 = 0.2 — giving an h–θ loop
//! s² + β1 s + β0β3 (ωn = 5 rad/s) and a v loop s² + β2 s + β4/δ0^½ (ωn ≈ 15 rad/s).
//! Integration: explicit Euler at the sensor period [`EsoSettings::step_s`].
//!
//! Guards: z3 is kept within ±[`EsoSettings::theta_max_rad`] (so cos z3 ≥ cos θ_max in the
//! division of e3) and the divisor z2 is at least [`EsoSettings::v_min_mps`]; a step that
//! used a guard reports [`EsoStatus::Guarded`].
//!
//! When the factors change ([`Eso::set_factors`]) z4, z5 are shifted by minus the change of
//! the model acceleration, so the part of the disturbance the new model now explains is not
//! counted twice (docs/numerics.md, "Estimator and tracker").

use crate::fal::fal;
use crate::Measurement;
use ascent_model::dynamics::{derivatives, Control, State};
use ascent_model::{ModelParams, ScaleFactors, Vehicle};

/// Observer settings (validated once by [`EsoSettings::validate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EsoSettings {
    /// β0..β5 of (17). Default [5, 5, 5, 5, 100, 100] (paper, section IV; SI).
    pub beta: [f64; 6],
    /// ω_v of fal in ż4. Default 0.5.
    pub omega_v: f64,
    /// ω_θ of fal in ż5. Default 0.5.
    pub omega_theta: f64,
    /// δ0 of fal (same value for e2 [m/s] and e3 [rad], as in the paper). Default 0.2.
    pub delta0: f64,
    /// Integration (sensor) period [s]. Default 0.01.
    pub step_s: f64,
    /// Bound on |z3| [rad]; guards the division by cos z3. Default 88°: above the plan's
    /// 85° path-angle bound with room for the vehicle's overshoot. (At 80° the Table 3 plan,
    /// which climbs at up to 84°, held z3 on the guard for seconds: e3 never closed, z5
    /// wound up to 44 m/s² and the path angle left its reference by 9°.)
    pub theta_max_rad: f64,
    /// Lower bound on the divisor z2 [m/s]. Default 1.
    pub v_min_mps: f64,
}

impl Default for EsoSettings {
    fn default() -> Self {
        EsoSettings {
            beta: [5.0, 5.0, 5.0, 5.0, 100.0, 100.0],
            omega_v: 0.5,
            omega_theta: 0.5,
            delta0: 0.2,
            step_s: 0.01,
            theta_max_rad: 88f64.to_radians(),
            v_min_mps: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EsoError {
    #[error("eso.{field}: {reason}")]
    Settings { field: &'static str, reason: String },
    #[error("eso initial estimate is not finite or v <= 0: {0:?}")]
    InitialEstimate(EsoEstimate),
}

impl EsoSettings {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), EsoError> {
        let bad = |field, reason: String| Err(EsoError::Settings { field, reason });
        for (i, b) in self.beta.iter().enumerate() {
            if !(b.is_finite() && *b >= 0.0) {
                return bad(
                    "beta",
                    format!("beta{i} must be finite and >= 0, found {b}"),
                );
            }
        }
        for (field, w) in [("omega_v", self.omega_v), ("omega_theta", self.omega_theta)] {
            if !(w > 0.0 && w <= 1.0) {
                return bad(field, format!("must be in (0, 1], found {w}"));
            }
        }
        for (field, x) in [
            ("delta0", self.delta0),
            ("step_s", self.step_s),
            ("v_min_mps", self.v_min_mps),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return bad(field, format!("must be a positive number, found {x}"));
            }
        }
        if !(self.theta_max_rad > 0.0 && self.theta_max_rad < std::f64::consts::FRAC_PI_2) {
            return bad(
                "theta_max_rad",
                format!("must be in (0, pi/2), found {}", self.theta_max_rad),
            );
        }
        Ok(())
    }
}

/// The observer's estimate [z1..z5].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EsoEstimate {
    /// z1 ≈ h [m].
    pub h_m: f64,
    /// z2 ≈ v [m/s].
    pub v_mps: f64,
    /// z3 ≈ θ [rad].
    pub theta_rad: f64,
    /// z4: total disturbance of v̇ [m/s²].
    pub dist_v_mps2: f64,
    /// z5: total disturbance of v θ̇ [m/s²].
    pub dist_theta_mps2: f64,
}

impl EsoEstimate {
    /// Start from a measured altitude and velocity, an assumed path angle, no disturbance.
    pub fn from_measurement(y: &Measurement, theta_rad: f64) -> Self {
        EsoEstimate {
            h_m: y.altitude_m,
            v_mps: y.velocity_mps,
            theta_rad,
            dist_v_mps2: 0.0,
            dist_theta_mps2: 0.0,
        }
    }
    fn to_array(self) -> [f64; 5] {
        [
            self.h_m,
            self.v_mps,
            self.theta_rad,
            self.dist_v_mps2,
            self.dist_theta_mps2,
        ]
    }
    fn from_array(z: [f64; 5]) -> Self {
        EsoEstimate {
            h_m: z[0],
            v_mps: z[1],
            theta_rad: z[2],
            dist_v_mps2: z[3],
            dist_theta_mps2: z[4],
        }
    }
}

/// What one observer step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EsoStatus {
    Updated,
    /// Updated, but a guard acted: z3 was clamped to ±θ_max and/or z2 raised to v_min.
    Guarded {
        theta_clamped: bool,
        velocity_clamped: bool,
    },
    /// Not updated: a non-finite input or result, or m ≤ 0.
    Rejected,
}

#[derive(Debug, Clone)]
pub struct Eso {
    settings: EsoSettings,
    z: [f64; 5],
    factors: ScaleFactors,
    last: Option<(Control<f64>, f64)>,
}

impl Eso {
    pub fn new(
        settings: EsoSettings,
        initial: EsoEstimate,
        factors: ScaleFactors,
    ) -> Result<Self, EsoError> {
        settings.validate()?;
        let z = initial.to_array();
        if !z.iter().all(|x| x.is_finite()) || initial.v_mps <= 0.0 {
            return Err(EsoError::InitialEstimate(initial));
        }
        Ok(Eso {
            settings,
            z,
            factors,
            last: None,
        })
    }

    pub fn settings(&self) -> &EsoSettings {
        &self.settings
    }

    /// The current estimate (at the time of the next measurement to be processed).
    pub fn estimate(&self) -> EsoEstimate {
        EsoEstimate::from_array(self.z)
    }

    pub fn factors(&self) -> ScaleFactors {
        self.factors
    }

    /// Reference-model accelerations (f_v [m/s²], f_θ [rad/s]) of (16) at the estimate.
    fn model(&self, veh: &Vehicle, factors: &ScaleFactors, m: f64, u: &Control<f64>) -> (f64, f64) {
        let x = State {
            h: self.z[0],
            s: 0.0,
            v: self.z[1].max(self.settings.v_min_mps),
            theta: self.z[2],
            m,
        };
        let d = derivatives(veh, &ModelParams::reference(*factors), &x, u);
        (d.v, d.theta)
    }

    /// The observer's total rates (v̇ ≈ f_v + z4 [m/s²], θ̇ ≈ f_θ + z5/z2 [rad/s]) at the
    /// estimate with the last step's mass and command, without the correction terms;
    /// `None` before the first step.
    pub fn modelled_rates(&self, veh: &Vehicle) -> Option<(f64, f64)> {
        let (u, m) = self.last?;
        let (fv, ft) = self.model(veh, &self.factors, m, &u);
        Some((
            fv + self.z[3],
            ft + self.z[4] / self.z[1].max(self.settings.v_min_mps),
        ))
    }

    /// One explicit-Euler step of (17): `y` is the measurement at the current time, `u` the
    /// command held from now to the next measurement. Afterwards [`Eso::estimate`] is the
    /// estimate at the next measurement time.
    pub fn step(&mut self, veh: &Vehicle, y: &Measurement, u: &Control<f64>) -> EsoStatus {
        if !y.is_finite() || !u.throttle.is_finite() || !u.alpha.is_finite() || y.mass_kg <= 0.0 {
            return EsoStatus::Rejected;
        }
        let s = &self.settings;
        let b = s.beta;
        let [z1, z2, z3, z4, z5] = self.z;
        let velocity_clamped = z2 < s.v_min_mps;
        let zv = z2.max(s.v_min_mps);
        let e1 = z1 - y.altitude_m;
        let e2 = z2 - y.velocity_mps;
        let (sin3, cos3) = z3.sin_cos();
        let e3 = (b[0] * e1 - e2 * sin3) / (zv * cos3);
        let (fv, ft) = self.model(veh, &self.factors, y.mass_kg, u);
        let dz = [
            z2 * sin3 - b[1] * e1 - e2 * sin3,
            fv + z4 - b[2] * e2,
            ft + z5 / zv - b[3] * e3,
            -b[4] * fal(e2, s.omega_v, s.delta0),
            -b[5] * fal(e3, s.omega_theta, s.delta0),
        ];
        let mut z = self.z;
        for i in 0..5 {
            z[i] += s.step_s * dz[i];
        }
        let theta_clamped = z[2].abs() > s.theta_max_rad;
        z[2] = z[2].clamp(-s.theta_max_rad, s.theta_max_rad);
        if !z.iter().all(|x| x.is_finite()) {
            return EsoStatus::Rejected;
        }
        self.z = z;
        self.last = Some((*u, y.mass_kg));
        if theta_clamped || velocity_clamped {
            EsoStatus::Guarded {
                theta_clamped,
                velocity_clamped,
            }
        } else {
            EsoStatus::Updated
        }
    }

    /// One step with no measurement: the model plus the learned disturbance, no correction
    /// terms (ż1 = z2 sin z3, ż2 = f_v + z4, ż3 = f_θ + z5/z2, ż4 = ż5 = 0), at mass `m`.
    pub fn coast(&mut self, veh: &Vehicle, m: f64, u: &Control<f64>) -> EsoStatus {
        if !(m > 0.0 && u.throttle.is_finite() && u.alpha.is_finite()) {
            return EsoStatus::Rejected;
        }
        let s = &self.settings;
        let zv = self.z[1].max(s.v_min_mps);
        let (fv, ft) = self.model(veh, &self.factors, m, u);
        let mut z = self.z;
        z[0] += s.step_s * self.z[1] * self.z[2].sin();
        z[1] += s.step_s * (fv + self.z[3]);
        z[2] = (z[2] + s.step_s * (ft + self.z[4] / zv)).clamp(-s.theta_max_rad, s.theta_max_rad);
        if !z.iter().all(|x| x.is_finite()) {
            return EsoStatus::Rejected;
        }
        self.z = z;
        self.last = Some((*u, m));
        EsoStatus::Updated
    }

    /// Use new scale factors in f_v, f_θ. z4 and z5 are shifted by minus the change of the
    /// model accelerations at the estimate (with the last step's mass and command), so
    /// f_v + z4 and f_θ + z5/z2 are unchanged at this instant. Before the first step there is
    /// nothing to shift. Non-finite factors are refused (returns false).
    pub fn set_factors(&mut self, veh: &Vehicle, factors: ScaleFactors) -> bool {
        if ![factors.thrust, factors.drag, factors.lift]
            .iter()
            .all(|x| x.is_finite())
        {
            return false;
        }
        if let Some((u, m)) = self.last {
            let (fv0, ft0) = self.model(veh, &self.factors, m, &u);
            let (fv1, ft1) = self.model(veh, &factors, m, &u);
            self.z[3] -= fv1 - fv0;
            self.z[4] -= (ft1 - ft0) * self.z[1].max(self.settings.v_min_mps);
        }
        self.factors = factors;
        true
    }
}
