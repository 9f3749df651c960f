//! Plant settings: one flat struct with documented defaults, validated once.

use ascent_model::{Bias, SettingError};
use serde::{Deserialize, Serialize};

/// Standard deviations of the sensor noise (0 = noiseless).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorNoise {
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub mass_kg: f64,
    pub range_m: f64,
    /// Accelerometer noise, in units of G0 (1e-3 = 1 mg).
    pub overload_g: f64,
}

/// Offset of the true initial state from the mission's (Table 1) initial state: the
/// initial-state dispersion of a campaign (0 = the mission's state). The guidance nodes
/// plan from the mission's state and learn the true one from the sensors.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialOffset {
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub path_angle_deg: f64,
    pub mass_kg: f64,
}

/// A change of the true model in flight: from `at_s` on, the biases are these (relative to
/// the nominal model, as `bias`), so that the estimator must learn the model twice.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BiasChange {
    /// Flight time of the change [s].
    pub at_s: f64,
    pub density: f64,
    pub lift: f64,
    pub drag: f64,
    pub isp: f64,
}

impl BiasChange {
    /// The biases in force after the change.
    pub fn bias(&self) -> Bias {
        Bias {
            density: self.density,
            lift: self.lift,
            drag: self.drag,
            isp: self.isp,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Control (and sensor) period [s]: one step of the lockstep protocol.
    pub step_s: f64,
    /// RK4 sub-steps per control period (the command is held over all of them).
    pub substeps: u32,
    /// Simulated flight time after which the plant ends the flight [s].
    pub duration_s: f64,
    /// True-model biases (Tables 3/4).
    pub bias: Bias,
    /// A change of the biases in flight (none by default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bias_change: Option<BiasChange>,
    pub noise: SensorNoise,
    /// Seed of the sensor noise generator (ChaCha8: same seed, same noise on any machine).
    pub seed: u64,
    /// Command held before the first one arrives: throttle φ and angle of attack [deg].
    pub initial_throttle: f64,
    pub initial_alpha_deg: f64,
    /// The true initial state's offset from the mission's.
    pub initial_offset: InitialOffset,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            step_s: 0.01,
            substeps: 1,
            duration_s: 600.0,
            bias: Bias::default(),
            bias_change: None,
            noise: SensorNoise::default(),
            seed: 0,
            initial_throttle: 0.0,
            initial_alpha_deg: 0.0,
            initial_offset: InitialOffset::default(),
        }
    }
}

impl PlantConfig {
    /// Checks every field; the error carries the field's key (relative to `[plant]`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let pos = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SettingError::new(
                    key,
                    format!("must be a positive number, found {v}"),
                ))
            }
        };
        pos("step_s", self.step_s)?;
        pos("duration_s", self.duration_s)?;
        if self.substeps == 0 {
            return Err(SettingError::new("substeps", "must be at least 1"));
        }
        let change = self.bias_change.unwrap_or_default();
        if !(change.at_s.is_finite() && change.at_s >= 0.0) {
            return Err(SettingError::new(
                "bias_change.at_s",
                format!("must be a flight time >= 0 s, found {}", change.at_s),
            ));
        }
        for (key, v) in [
            ("bias.density", self.bias.density),
            ("bias.lift", self.bias.lift),
            ("bias.drag", self.bias.drag),
            ("bias.isp", self.bias.isp),
            ("bias_change.density", change.density),
            ("bias_change.lift", change.lift),
            ("bias_change.drag", change.drag),
            ("bias_change.isp", change.isp),
        ] {
            if !(v.is_finite() && v > -1.0) {
                return Err(SettingError::new(
                    key,
                    format!("must be a finite relative bias above -1, found {v}"),
                ));
            }
        }
        for (key, v) in [
            ("noise.altitude_m", self.noise.altitude_m),
            ("noise.velocity_mps", self.noise.velocity_mps),
            ("noise.mass_kg", self.noise.mass_kg),
            ("noise.range_m", self.noise.range_m),
            ("noise.overload_g", self.noise.overload_g),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SettingError::new(
                    key,
                    format!("must be a standard deviation >= 0, found {v}"),
                ));
            }
        }
        for (key, v) in [
            ("initial_offset.altitude_m", self.initial_offset.altitude_m),
            (
                "initial_offset.velocity_mps",
                self.initial_offset.velocity_mps,
            ),
            (
                "initial_offset.path_angle_deg",
                self.initial_offset.path_angle_deg,
            ),
            ("initial_offset.mass_kg", self.initial_offset.mass_kg),
            ("initial_throttle", self.initial_throttle),
            ("initial_alpha_deg", self.initial_alpha_deg),
        ] {
            if !v.is_finite() {
                return Err(SettingError::new(key, format!("must be finite, found {v}")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_error_carries_the_key() {
        assert_eq!(PlantConfig::default().validate(), Ok(()));
        let mut c = PlantConfig::default();
        c.bias.density = -1.5;
        assert_eq!(c.validate().unwrap_err().key, "bias.density");
        let c = PlantConfig {
            substeps: 0,
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "substeps");
        let c = PlantConfig {
            initial_alpha_deg: f64::NAN,
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "initial_alpha_deg");
        let c = PlantConfig {
            bias_change: Some(BiasChange {
                at_s: 100.0,
                drag: -1.2,
                ..Default::default()
            }),
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "bias_change.drag");
    }
}
