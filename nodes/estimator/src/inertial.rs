//! The inertial channel: altitude and path angle integrated from the measured velocity and
//! the accelerometers, and corrected by the altimeter at a low bandwidth (baro-inertial
//! mixing); optionally also the disturbances z4, z5 measured by the accelerometers. It
//! replaces the observer's z1, z3 (and z4, z5) in the published estimate.
//!
//! ```text
//! a_θ = G0 (n_x sin α + n_y cos α)                    path-normal specific force, from (10)
//! e   = ĥ − h_c
//! dĥ/dt = v_c sin θ̂ − k1 e
//! dθ̂/dt = a_θ / v_c − (g / v_c − v_c / r) cos θ̂ − k2 e / (v_c cos θ̂)
//! ```
//!
//! k1 = 2ζω, k2 = ω²: the altitude error closes as s² + k1 s + k2. Why: in (17) θ is seen
//! only through the altimeter, and its h–θ loop (ωn = 5 rad/s) passes much of the
//! altimeter's noise into ĥ (σ ≈ 0.11 m for 0.5 m of noise at 100 Hz, docs/numerics.md).
//! Here the accelerometers carry θ between altimeter frames, so the loop can be ten times
//! slower: its noise bandwidth, and with it ĥ's variance, scale with ω.
//!
//! The disturbances of (19) are the specific forces the accelerometers measure less the
//! reference model's (16) at the estimate, low-passed with time constant τ:
//! z4 = a_v − a_v,model, z5 = a_θ − a_θ,model, a_v = G0 (n_x cos α − n_y sin α). Gravity is
//! the same in the truth and the model, so it cancels.
//!
//! Timing as in [`crate::Eso::step`]: the step from t_{k−1} uses y_{k−1}'s altitude and
//! the velocities and overloads of both ends, y_k's measured under the command u_{k−1} held
//! over the step; trapezoid rule at the observer's period ([`Inertial::step`]).

use crate::Measurement;
use ascent_model::dynamics::{forces, specific_forces, tracking_accelerations, Control};
use ascent_model::{ModelParams, ScaleFactors, SettingError, Vehicle};

/// Settings of the inertial channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertialSettings {
    /// Bandwidth ω of the altimeter correction [rad/s]. Default 0.25: on the first 40
    /// cases of the Table 4 campaign the estimator's altitude error at the end had p99
    /// 0.057 m, against 0.089 m at 0.5 (docs/results.md).
    pub omega_rad_s: f64,
    /// Damping ζ of the altimeter correction. Default 0.8.
    pub zeta: f64,
    /// The disturbances z4, z5 from the accelerometers (true) or the observer's (false).
    /// Default true.
    pub measured_disturbances: bool,
    /// Time constant τ of the measured disturbances' low-pass filter [s]. Default 0.1.
    pub disturbance_tau_s: f64,
}

impl Default for InertialSettings {
    fn default() -> Self {
        InertialSettings {
            omega_rad_s: 0.25,
            zeta: 0.8,
            measured_disturbances: true,
            disturbance_tau_s: 0.1,
        }
    }
}

impl InertialSettings {
    /// Checks every field; the error names the key (`[estimator.inertial]`).
    pub fn validate(&self) -> Result<(), SettingError> {
        for (key, x) in [
            ("omega_rad_s", self.omega_rad_s),
            ("zeta", self.zeta),
            ("disturbance_tau_s", self.disturbance_tau_s),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(SettingError::new(
                    key,
                    format!("must be a positive number, found {x}"),
                ));
            }
        }
        Ok(())
    }
}

/// The channel's state: ĥ [m], θ̂ [rad] and the measured disturbances [m/s²].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    k1: f64,
    k2: f64,
    /// τ of the disturbances' filter; `None`: they are the observer's.
    tau_s: Option<f64>,
    disturbances: Option<[f64; 2]>,
    step_s: f64,
    theta_max_rad: f64,
    v_min_mps: f64,
    h_m: f64,
    theta_rad: f64,
    /// The last step's measured a_θ [m/s²] and its command: the next step's start.
    last: Option<(f64, Control<f64>)>,
}

impl Inertial {
    /// Start at the measured altitude and an assumed path angle. `step_s`, `theta_max_rad`
    /// and `v_min_mps` are the observer's ([`crate::EsoSettings`]).
    pub fn new(
        s: &InertialSettings,
        y: &Measurement,
        theta_rad: f64,
        eso: &crate::EsoSettings,
    ) -> Self {
        Inertial {
            k1: 2.0 * s.zeta * s.omega_rad_s,
            k2: s.omega_rad_s * s.omega_rad_s,
            tau_s: s.measured_disturbances.then_some(s.disturbance_tau_s),
            disturbances: None,
            step_s: eso.step_s,
            theta_max_rad: eso.theta_max_rad,
            v_min_mps: eso.v_min_mps,
            h_m: y.altitude_m,
            theta_rad,
            last: None,
        }
    }

    pub fn altitude_m(&self) -> f64 {
        self.h_m
    }

    pub fn path_angle_rad(&self) -> f64 {
        self.theta_rad
    }

    /// The measured (z4, z5) [m/s²], once there is one and if the channel measures them.
    pub fn disturbances(&self) -> Option<[f64; 2]> {
        self.disturbances
    }

    /// One step from t_{k−1} to t_k under the command `u` held over it, then the
    /// disturbances at t_k against the reference model with `factors`.
    ///
    /// Both states step by the trapezoid rule: θ̂ with the mean of the path-normal specific
    /// force at the step's two ends, ĥ with the step's mean velocity and path angle. At the
    /// end it is y_k's measured one. At the start, y_{k−1}'s was measured under u_{k−2}: the
    /// model's change from u_{k−2} to u_{k−1} is added. With the force at one end only θ̂
    /// runs half a step ahead (dt θ̇ / 2: 4.5e-4 rad in a pull-up at 80 m/s), and the
    /// altimeter loop turns that into half a metre of altitude.
    pub fn step(
        &mut self,
        veh: &Vehicle,
        factors: &ScaleFactors,
        frames: &Frames<'_>,
        u: &Control<f64>,
    ) {
        let model = ModelParams::reference(*factors);
        let m = frames.newest.mass_kg;
        let a_model = |h: f64, v: f64, u: &Control<f64>| {
            let f = forces(veh, &model, h, v, u);
            tracking_accelerations(&f, m, u.alpha)
        };
        let v0 = frames
            .prev
            .map_or(frames.v_mps, |y| y.velocity_mps)
            .max(self.v_min_mps);
        let v1 = frames
            .now
            .map_or(v0, |y| y.velocity_mps)
            .max(self.v_min_mps);
        let v = 0.5 * (v0 + v1);
        let y = frames.newest;
        let measured: [f64; 2] = specific_forces(veh, y.overload_x, y.overload_y, u.alpha).into();
        let a_start = match self.last {
            Some((a, u_last)) if u_last != *u => {
                a + a_model(self.h_m, v0, u).1 - a_model(self.h_m, v0, &u_last).1
            }
            Some((a, _)) => a,
            None => measured[1],
        };
        let a_theta = 0.5 * (a_start + measured[1]);
        let e = frames.prev.map_or(0.0, |y| self.h_m - y.altitude_m);
        let cos_t = self.theta_rad.cos();
        let r = self.h_m + veh.earth_radius;
        let g = veh.gravity(self.h_m);
        let dtheta = a_theta / v - (g / v - v / r) * cos_t - self.k2 * e / (v * cos_t);
        let theta =
            (self.theta_rad + self.step_s * dtheta).clamp(-self.theta_max_rad, self.theta_max_rad);
        let dh = v * (0.5 * (self.theta_rad + theta)).sin() - self.k1 * e;
        let h = self.h_m + self.step_s * dh;
        if !(h.is_finite() && theta.is_finite() && measured.iter().all(|a| a.is_finite())) {
            return;
        }
        self.h_m = h;
        self.theta_rad = theta;
        self.last = Some((measured[1], *u));
        if let Some(tau) = self.tau_s {
            let (av, at) = a_model(h, v1, u);
            let now = [measured[0] - av, measured[1] - at];
            let gain = (self.step_s / tau).min(1.0);
            self.disturbances = Some(match self.disturbances {
                Some(d) => [0, 1].map(|i| d[i] + gain * (now[i] - d[i])),
                None => now,
            });
        }
    }
}

/// The frames around one step: y_{k−1} and y_k as they arrived (`None`: missing), the
/// newest valid one (its overloads and mass), and the velocity to use without y_{k−1}.
#[derive(Debug, Clone, Copy)]
pub struct Frames<'a> {
    pub prev: Option<&'a Measurement>,
    pub now: Option<&'a Measurement>,
    pub newest: &'a Measurement,
    pub v_mps: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_setting_names_its_key() {
        let s = InertialSettings {
            zeta: 0.0,
            ..Default::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "zeta");
        let s = InertialSettings {
            omega_rad_s: f64::NAN,
            ..Default::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "omega_rad_s");
    }
}
