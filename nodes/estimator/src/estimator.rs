//! The estimator as one object, stepped once per sensor frame: the ESO (17) for the state and
//! the disturbances, RLS (12)-(15) for the scale factors, and the feed of the factors into the
//! observer's model (16). Used as it is by the estimator node and by in-process sessions, so
//! both compute the same numbers.
//!
//! Timing (explicit Euler, [`crate::Eso::step`]): the estimate published at t_k is the observer
//! state advanced from t_{k−1} with the frame y_{k−1} and the command u_{k−1} held over
//! [t_{k−1}, t_k]; the overloads of y_k were measured under u_{k−1} too, so RLS observes
//! (y_k, u_{k−1}).
//!
//! Missing frames: the observer *coasts* — it integrates its model plus the disturbance it has
//! learned, without correction terms — and RLS skips the step; the output says `Coasting` with
//! the number of consecutive frames missed. A non-finite frame counts as missing.

use crate::{
    Eso, EsoError, EsoEstimate, EsoSettings, EsoStatus, Frames, Inertial, InertialSettings,
    Measurement, Rls, RlsError, RlsSettings, RlsStatus,
};
use ascent_model::dynamics::Control;
use ascent_model::{ScaleFactors, SettingError, Vehicle};

/// Settings of the estimator node (validated by [`Estimator::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    pub eso: EsoSettings,
    pub rls: RlsSettings,
    /// Model modification on: identified factors are used in the observer (and published for
    /// tracker and planner). Off: the factors stay at `rls.initial`.
    pub model_modification: bool,
    /// Path angle assumed at the first frame [rad] (θ is not measured). Default 0 (runway).
    pub initial_path_angle_rad: f64,
    /// Frames of RLS data after its batch initialisation before the factors are called
    /// converged and fed to the observer. Default 50 (0.5 s at 100 Hz).
    pub settle_frames: usize,
    /// The inertial altitude channel ([`crate::inertial`]) gives the published h and θ;
    /// `None`: the observer's z1, z3 as in (17).
    pub inertial: Option<InertialSettings>,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        EstimatorSettings {
            eso: EsoSettings::default(),
            rls: RlsSettings::default(),
            model_modification: true,
            initial_path_angle_rad: 0.0,
            settle_frames: 50,
            inertial: Some(InertialSettings::default()),
        }
    }
}

/// What the estimator reports at each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatorHealth {
    /// Waiting for the first valid frame.
    Initialising,
    Ok,
    /// `missed` consecutive frames were missing or invalid: the observer coasts.
    Coasting {
        missed: u64,
    },
}

/// The estimator's output at t_k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorOutput {
    pub estimate: EsoEstimate,
    /// Range and mass as measured (last valid frame).
    pub range_m: f64,
    pub mass_kg: f64,
    /// Factors in use by the observer (and to be used by tracker and planner).
    pub factors: ScaleFactors,
    pub factors_converged: bool,
    pub rls_frames: u64,
    pub health: EstimatorHealth,
    /// The observer's last step used a guard (θ or v clamp).
    pub guarded: bool,
}

#[derive(Debug, Clone)]
pub struct Estimator {
    settings: EstimatorSettings,
    eso: Option<Eso>,
    inertial: Option<Inertial>,
    rls: Rls,
    /// The last valid frame, not yet used by the observer (it advances z_{k-1} → z_k).
    pending: Option<Measurement>,
    last_valid: Option<Measurement>,
    missed: u64,
    /// RLS has settled after its batch initialisation.
    settled: bool,
    /// The factors in use are identified: settled, and the RLS estimate plausible.
    converged: bool,
    guarded: bool,
}

impl Estimator {
    /// The error carries the field's key (as in a launch file's `[estimator]`).
    pub fn new(settings: EstimatorSettings) -> Result<Self, SettingError> {
        settings.eso.validate().map_err(|e| match e {
            EsoError::Settings { field, reason } => SettingError::new(field, reason),
            // `EsoSettings::validate` gives only `Settings`.
            e @ EsoError::InitialEstimate(_) => SettingError::new("eso", e.to_string()),
        })?;
        let rls = Rls::new(settings.rls).map_err(|e| match e {
            RlsError::Settings { field, reason } => SettingError::new(field, reason),
        })?;
        if let Some(i) = &settings.inertial {
            i.validate().map_err(|e| e.within("inertial"))?;
        }
        if !settings.initial_path_angle_rad.is_finite() {
            return Err(SettingError::new(
                "initial_path_angle_rad",
                format!("must be finite, found {}", settings.initial_path_angle_rad),
            ));
        }
        Ok(Estimator {
            settings,
            eso: None,
            inertial: None,
            rls,
            pending: None,
            last_valid: None,
            missed: 0,
            settled: false,
            converged: false,
            guarded: false,
        })
    }

    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// Process frame k: `y` the measurement at t_k (`None` if it did not arrive), `u_prev` the
    /// command held over [t_{k−1}, t_k] (`None` at k = 0). Returns the estimate at t_k, or
    /// `None` while no valid frame has been seen yet.
    pub fn update(
        &mut self,
        veh: &Vehicle,
        y: Option<&Measurement>,
        u_prev: Option<&Control<f64>>,
    ) -> Option<EstimatorOutput> {
        let y = y.filter(|y| y.is_finite() && y.mass_kg > 0.0 && y.velocity_mps > 0.0);
        // 1. Advance the observer (and the inertial channel) to t_k.
        if let (Some(eso), Some(u)) = (self.eso.as_mut(), u_prev) {
            let prev = self.pending.take();
            match &prev {
                Some(prev) => {
                    let st = eso.step(veh, prev, u);
                    self.guarded = matches!(st, EsoStatus::Guarded { .. });
                }
                None => {
                    let m = self.last_valid.map(|y| y.mass_kg).unwrap_or(1.0);
                    eso.coast(veh, m, u);
                }
            }
            // The overloads over [t_{k−1}, t_k] are y_k's; without y_k, the last ones known.
            if let (Some(ch), Some(newest)) =
                (self.inertial.as_mut(), y.or(self.last_valid.as_ref()))
            {
                let frames = Frames {
                    prev: prev.as_ref(),
                    now: y,
                    newest,
                    v_mps: eso.estimate().v_mps,
                };
                ch.step(veh, &eso.factors(), &frames, u);
            }
        }
        // 2. Take in frame k.
        match y {
            Some(y) => {
                self.missed = 0;
                if self.eso.is_none() {
                    let z0 = EsoEstimate::from_measurement(y, self.settings.initial_path_angle_rad);
                    let eso = Eso::new(self.settings.eso, z0, self.settings.rls.initial)
                        .map_err(|e| e.to_string())
                        .ok()?;
                    self.eso = Some(eso);
                    self.inertial = self.settings.inertial.map(|s| {
                        Inertial::new(
                            &s,
                            y,
                            self.settings.initial_path_angle_rad,
                            &self.settings.eso,
                        )
                    });
                }
                if self.settings.model_modification {
                    if let Some(u) = u_prev {
                        if let RlsStatus::Updated { .. } | RlsStatus::Initialised { .. } =
                            self.rls.observe(veh, y, u)
                        {
                            self.feed_factors(veh);
                        }
                    }
                }
                self.pending = Some(*y);
                self.last_valid = Some(*y);
            }
            None => {
                self.missed += 1;
                self.pending = None;
            }
        }
        let eso = self.eso.as_ref()?;
        let last = self.last_valid?;
        let mut estimate = eso.estimate();
        if let Some(ch) = &self.inertial {
            estimate.h_m = ch.altitude_m();
            estimate.theta_rad = ch.path_angle_rad();
            if let Some([d_v, d_theta]) = ch.disturbances() {
                estimate.dist_v_mps2 = d_v;
                estimate.dist_theta_mps2 = d_theta;
            }
        }
        Some(EstimatorOutput {
            estimate,
            range_m: last.range_m,
            mass_kg: last.mass_kg,
            factors: eso.factors(),
            factors_converged: self.converged,
            rls_frames: self.rls.frames() as u64,
            health: if self.missed > 0 {
                EstimatorHealth::Coasting {
                    missed: self.missed,
                }
            } else {
                EstimatorHealth::Ok
            },
            guarded: self.guarded,
        })
    }

    /// Feed the RLS factors to the observer once they have settled (and then at every frame).
    fn feed_factors(&mut self, veh: &Vehicle) {
        if !self.rls.is_initialised() {
            return;
        }
        if !self.settled {
            let after_init = self
                .rls
                .frames()
                .saturating_sub(self.settings.rls.min_batch_frames);
            if after_init < self.settings.settle_frames {
                return;
            }
            self.settled = true;
        }
        // An estimate outside the plausible range is a failed identification: the observer
        // keeps the factors it has, and they are published as not identified.
        let f = self.rls.factors();
        self.converged = f.implausible().is_none();
        if let (true, Some(eso)) = (self.converged, self.eso.as_mut()) {
            eso.set_factors(veh, f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_settings_error_carries_the_key() {
        assert!(Estimator::new(EstimatorSettings::default()).is_ok());
        let mut s = EstimatorSettings::default();
        s.eso.omega_v = 1.5;
        assert_eq!(Estimator::new(s).unwrap_err().key, "omega_v");
        let mut s = EstimatorSettings::default();
        s.rls.forgetting = 0.0;
        assert_eq!(Estimator::new(s).unwrap_err().key, "forgetting");
        let s = EstimatorSettings {
            initial_path_angle_rad: f64::NAN,
            ..Default::default()
        };
        assert_eq!(Estimator::new(s).unwrap_err().key, "initial_path_angle_rad");
    }
}
