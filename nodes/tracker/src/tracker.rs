//! The tracker as one object, stepped once per control period: it holds the newest valid
//! reference, evaluates it at t, applies the law (22) with the compensation (20), and inverts
//! (19) for the command within Table 2's values and rates. The tracker node and in-process
//! sessions both use it, so they compute the same commands.
//!
//! References: [`Tracker::offer`] queues a reference until its `valid_from`; at each step the
//! newest (highest id) reference whose `valid_from` has passed becomes active. Past its
//! `valid_until` the active one is still flown (clamped to its end) and the status says
//! `Stale`. With no reference at all the last command is held (`NoReference`).
//!
//! Feed-forward: v̇_ref and θ̇_ref are the model rates (16) at the reference point with the
//! factors the reference was planned with — smoother than the polynomial derivative
//! (docs/numerics.md). The desired accelerations of (20) pass a first-order low-pass of time
//! constant [`TrackerSettings::accel_filter_s`]: with sensor noise the observer's high gains
//! put noise on z2..z5, and unfiltered it drives α into its rate limit most of the flight
//! (87 % with σ_h = 1 m, σ_v = 0.1 m/s; filtering z4, z5 alone did not help: the θ loop
//! reacts to the noise of z3).
//!
//! Faults (a non-finite estimate, an inversion that cannot be posed) give `Fault` and the last
//! valid command, clamped — never a panic.

use crate::inversion::{invert, InversionSettings, InversionStatus};
use crate::law::{desired_accelerations, LawError, LawSettings, ReferencePoint};
use crate::reference::{ReferenceSample, ReferenceTrajectory, Validity};
use ascent_estimator::EsoEstimate;
use ascent_model::dynamics::{derivatives, Control, State};
use ascent_model::{ModelParams, ScaleFactors, SettingError, Vehicle};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSettings {
    pub law: LawSettings,
    pub inversion: InversionSettings,
    /// Control period [s] (the rate limits act over it). Default 0.01.
    pub step_s: f64,
    /// Time constant of the low-pass on the desired accelerations (a_v, a_θ) [s];
    /// 0 = unfiltered. Default 0.3.
    pub accel_filter_s: f64,
    /// Command held before any reference arrives. Default φ = 1, α = 0. The first command
    /// computed from a reference starts from the reference's (φ, α) instead.
    pub initial_command: Control<f64>,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings {
            law: LawSettings::default(),
            inversion: InversionSettings::default(),
            step_s: 0.01,
            accel_filter_s: 0.3,
            initial_command: Control {
                throttle: 1.0,
                alpha: 0.0,
            },
        }
    }
}

impl TrackerSettings {
    /// The error carries the field's key (as in a launch file's `[tracker]`).
    pub fn validate(&self) -> Result<(), SettingError> {
        self.law.validate().map_err(|e| match e {
            LawError::Settings { field, reason } => SettingError::new(field, reason),
            // `LawSettings::validate` gives only `Settings`.
            LawError::NonFinite(m) => SettingError::new("law", m),
        })?;
        if !(self.step_s.is_finite() && self.step_s > 0.0) {
            return Err(SettingError::new(
                "step_s",
                format!("must be > 0, found {}", self.step_s),
            ));
        }
        if !(self.accel_filter_s.is_finite() && self.accel_filter_s >= 0.0) {
            return Err(SettingError::new(
                "accel_filter_s",
                format!("must be >= 0, found {}", self.accel_filter_s),
            ));
        }
        if !(self.initial_command.throttle.is_finite() && self.initial_command.alpha.is_finite()) {
            return Err(SettingError::new("initial_command", "must be finite"));
        }
        Ok(())
    }
}

/// What the tracker did at one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackerState {
    Tracking,
    NoReference,
    StaleReference,
    /// Tracking, but the inversion hit a bound (values or rates).
    Saturated {
        throttle: bool,
        alpha: bool,
    },
    Fault,
}

impl TrackerState {
    /// The name the wire's `TrackerStatus` gives this state (records use it).
    pub fn name(&self) -> &'static str {
        match self {
            TrackerState::Tracking => "Tracking",
            TrackerState::NoReference => "NoReference",
            TrackerState::StaleReference => "StaleReference",
            TrackerState::Saturated { .. } => "Saturated",
            TrackerState::Fault => "Fault",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerOutput {
    pub command: Control<f64>,
    pub state: TrackerState,
    /// The active reference's id and its sample at t.
    pub reference: Option<(u64, ReferenceSample)>,
    /// Desired (a_v, a_θ) [m/s²] and what the command achieves minus them.
    pub desired: [f64; 2],
    pub residual: [f64; 2],
}

#[derive(Debug, Clone)]
pub struct Tracker {
    settings: TrackerSettings,
    active: Option<ReferenceTrajectory>,
    queued: Vec<ReferenceTrajectory>,
    last: Control<f64>,
    /// A command has been computed from a reference (before that `last` is the hold value).
    commanded: bool,
    filtered: Option<[f64; 2]>,
}

impl Tracker {
    pub fn new(settings: TrackerSettings) -> Result<Self, SettingError> {
        settings.validate()?;
        Ok(Tracker {
            settings,
            active: None,
            queued: Vec::new(),
            last: settings.initial_command,
            commanded: false,
            filtered: None,
        })
    }

    /// The last command computed (or the hold value before any): what the tracker node holds
    /// at a step without an estimate.
    pub fn last_command(&self) -> Control<f64> {
        self.last
    }

    pub fn settings(&self) -> &TrackerSettings {
        &self.settings
    }

    /// The id of the reference in force, if any.
    pub fn active_id(&self) -> Option<u64> {
        self.active.as_ref().map(|r| r.id)
    }

    /// Queue a reference. Refused (false) if it is not newer than every one already held.
    pub fn offer(&mut self, r: ReferenceTrajectory) -> bool {
        let newest = self
            .queued
            .iter()
            .map(|q| q.id)
            .chain(self.active_id())
            .max();
        if newest.is_some_and(|id| r.id <= id) {
            return false;
        }
        self.queued.push(r);
        true
    }

    fn promote(&mut self, t: f64) {
        if let Some(i) = self
            .queued
            .iter()
            .enumerate()
            .filter(|(_, r)| r.valid_from_s <= t + 1e-9)
            .max_by_key(|(_, r)| r.id)
            .map(|(i, _)| i)
        {
            let r = self.queued.swap_remove(i);
            let id = r.id;
            self.active = Some(r);
            self.queued.retain(|q| q.id > id);
        }
    }

    /// The command for [t, t + step] from the estimate at t, the measured mass and the
    /// current factors.
    pub fn step(
        &mut self,
        veh: &Vehicle,
        t: f64,
        est: &EsoEstimate,
        mass_kg: f64,
        factors: &ScaleFactors,
    ) -> TrackerOutput {
        self.promote(t);
        let hold = |last, state, reference| TrackerOutput {
            command: last,
            state,
            reference,
            desired: [f64::NAN; 2],
            residual: [f64::NAN; 2],
        };
        let Some(r) = self.active.as_ref() else {
            return hold(self.last, TrackerState::NoReference, None);
        };
        let sample = r.at(t);
        let plan_factors = r.factors;
        let reference = Some((r.id, sample));
        if !self.commanded {
            // The first command starts from the reference's own controls: the off-board plan
            // leaves (φ, α) at t0 free, so the rate limits apply from there.
            self.last = Control {
                throttle: sample.throttle,
                alpha: sample.alpha_rad,
            };
            self.commanded = true;
        }
        let est_ok = [
            est.h_m,
            est.v_mps,
            est.theta_rad,
            est.dist_v_mps2,
            est.dist_theta_mps2,
            mass_kg,
        ]
        .iter()
        .all(|x| x.is_finite());
        if !est_ok || est.v_mps <= 0.0 || mass_kg <= 0.0 {
            return hold(self.last, TrackerState::Fault, reference);
        }
        // Model feed-forward at the reference point (16) with the plan's factors.
        let xr = State {
            h: sample.h_m,
            s: 0.0,
            v: sample.v_mps,
            theta: sample.theta_rad,
            m: sample.m_kg,
        };
        let ur = Control {
            throttle: sample.throttle,
            alpha: sample.alpha_rad,
        };
        let rates = derivatives(veh, &ModelParams::reference(plan_factors), &xr, &ur);
        let point = ReferencePoint {
            h_m: sample.h_m,
            v_mps: sample.v_mps,
            theta_rad: sample.theta_rad,
            v_dot_mps2: rates.v,
            theta_dot_rad_s: rates.theta,
        };
        let Ok((a_v, a_theta)) = desired_accelerations(veh, &self.settings.law, est, &point) else {
            return hold(self.last, TrackerState::Fault, reference);
        };
        // Low-pass on the desired accelerations (the observer's noise, amplified by its high
        // gains, reaches them through z2..z5).
        let tau = self.settings.accel_filter_s;
        let [a_v, a_theta] = match self.filtered {
            Some(f) if tau > 0.0 => {
                let a = self.settings.step_s / (tau + self.settings.step_s);
                [f[0] + a * (a_v - f[0]), f[1] + a * (a_theta - f[1])]
            }
            _ => [a_v, a_theta],
        };
        self.filtered = Some([a_v, a_theta]);
        let prev = Some((self.last, self.settings.step_s));
        let inv = match invert(
            veh,
            factors,
            est.h_m,
            est.v_mps,
            mass_kg,
            a_v,
            a_theta,
            prev,
            &self.settings.inversion,
        ) {
            Ok(inv) => inv,
            Err(_) => return hold(self.last, TrackerState::Fault, reference),
        };
        self.last = inv.command;
        let state = match (sample.validity, inv.status) {
            (Validity::Stale, _) => TrackerState::StaleReference,
            (_, InversionStatus::Saturated { throttle, alpha }) => {
                TrackerState::Saturated { throttle, alpha }
            }
            _ => TrackerState::Tracking,
        };
        TrackerOutput {
            command: inv.command,
            state,
            reference,
            desired: [a_v, a_theta],
            residual: inv.residual,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_settings_error_carries_the_key() {
        assert!(Tracker::new(TrackerSettings::default()).is_ok());
        let mut s = TrackerSettings::default();
        s.law.kappa_v1 = -0.1;
        assert_eq!(Tracker::new(s).unwrap_err().key, "kappa_v1");
        let s = TrackerSettings {
            accel_filter_s: -1.0,
            ..Default::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "accel_filter_s");
        let s = TrackerSettings {
            step_s: 0.0,
            ..Default::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "step_s");
    }
}
