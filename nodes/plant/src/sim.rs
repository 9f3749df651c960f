//! The plant: true state, held command, sensors.

use crate::config::PlantConfig;
use ascent_model::dynamics::{forces, overloads, Control, State};
use ascent_model::integrator::rk4_step;
use ascent_model::{ModelParams, Vehicle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::Arc;

/// What the vehicle measures at step k (at time t_k, with the command held over the step
/// before it): altitude, velocity, mass, range, and the overloads n_x, n_y of (10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    pub step: u64,
    pub t_s: f64,
    pub altitude_m: f64,
    pub velocity_mps: f64,
    pub mass_kg: f64,
    pub range_m: f64,
    pub overload_x: f64,
    pub overload_y: f64,
    /// The command held over [t_{k−1}, t_k], under which the overloads were measured.
    pub command: Control<f64>,
}

/// The true state at step k, for recording and scoring only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthFrame {
    pub step: u64,
    pub t_s: f64,
    pub state: State<f64>,
    pub command: Control<f64>,
    pub mach: f64,
    pub dynamic_pressure_pa: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("invalid plant configuration: {0}")]
    // Not a `source`: chained reports would print it twice.
    Config(ascent_model::SettingError),
    #[error("initial state is not finite or not physical: {0:?}")]
    InitialState(State<f64>),
    /// The flight left the model's domain; the plant stops with this reason.
    #[error("flight ended at t = {t_s:.3} s (step {step}): {reason}")]
    OutOfEnvelope { step: u64, t_s: f64, reason: String },
}

/// Why a command was not applied as given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandOutcome {
    Applied,
    /// Clamped to the actuator limits (Table 2 values).
    Clamped,
    /// Not finite: the previous command is held.
    RejectedNonFinite,
}

pub struct Plant {
    vehicle: Arc<Vehicle>,
    params: ModelParams,
    cfg: PlantConfig,
    state: State<f64>,
    command: Control<f64>,
    step: u64,
    rng: ChaCha8Rng,
    /// Whether `bias_change` is in force.
    bias_changed: bool,
}

impl Plant {
    /// A plant at the mission's initial state (Table 1) with the vehicle's take-off mass.
    pub fn new(vehicle: Arc<Vehicle>, cfg: PlantConfig) -> Result<Self, PlantError> {
        let m = &vehicle.mission;
        let d = cfg.initial_offset;
        let x0 = State {
            h: m.h0_m + d.altitude_m,
            s: m.s0_m,
            v: m.v0_mps + d.velocity_mps,
            theta: m.theta0_rad + d.path_angle_deg.to_radians(),
            m: vehicle.m0 + d.mass_kg,
        };
        Self::with_state(vehicle, cfg, x0)
    }

    /// A plant from a given initial state.
    pub fn with_state(
        vehicle: Arc<Vehicle>,
        cfg: PlantConfig,
        x0: State<f64>,
    ) -> Result<Self, PlantError> {
        cfg.validate().map_err(PlantError::Config)?;
        if !x0.to_array().iter().all(|v| v.is_finite()) || x0.v <= 0.0 || x0.m <= 0.0 {
            return Err(PlantError::InitialState(x0));
        }
        let command = Control {
            throttle: cfg.initial_throttle,
            alpha: cfg.initial_alpha_deg.to_radians(),
        };
        let mut plant = Plant {
            params: ModelParams::truth(cfg.bias),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            vehicle,
            cfg,
            state: x0,
            command,
            step: 0,
            bias_changed: false,
        };
        plant.change_bias_when_due();
        Ok(plant)
    }

    pub fn step(&self) -> u64 {
        self.step
    }
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.cfg.step_s
    }
    pub fn state(&self) -> State<f64> {
        self.state
    }
    pub fn command(&self) -> Control<f64> {
        self.command
    }
    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }
    pub fn vehicle(&self) -> &Arc<Vehicle> {
        &self.vehicle
    }
    /// True once the configured duration is flown.
    pub fn finished(&self) -> bool {
        self.time_s() >= self.cfg.duration_s - 1e-9 * self.cfg.step_s
    }

    /// Sensor frame at the current step. With noise configured, draws six normals in a
    /// fixed order (h, v, m, s, n_x, n_y), so a seed fixes the whole noise sequence.
    pub fn sensors(&mut self) -> SensorFrame {
        let x = self.state;
        let f = forces(&self.vehicle, &self.params, x.h, x.v, &self.command);
        let (nx, ny) = overloads(&self.vehicle, &f, x.m, self.command.alpha);
        let mut frame = SensorFrame {
            step: self.step,
            t_s: self.time_s(),
            altitude_m: x.h,
            velocity_mps: x.v,
            mass_kg: x.m,
            range_m: x.s,
            overload_x: nx,
            overload_y: ny,
            command: self.command,
        };
        let n = self.cfg.noise;
        if n != Default::default() {
            let mut draw = |sigma: f64| -> f64 {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                sigma * z
            };
            frame.altitude_m += draw(n.altitude_m);
            frame.velocity_mps += draw(n.velocity_mps);
            frame.mass_kg += draw(n.mass_kg);
            frame.range_m += draw(n.range_m);
            frame.overload_x += draw(n.overload_g);
            frame.overload_y += draw(n.overload_g);
        }
        frame
    }

    /// The true state at the current step.
    pub fn truth(&self) -> TruthFrame {
        let x = self.state;
        let f = forces(&self.vehicle, &self.params, x.h, x.v, &self.command);
        TruthFrame {
            step: self.step,
            t_s: self.time_s(),
            state: x,
            command: self.command,
            mach: f.mach,
            dynamic_pressure_pa: f.q,
        }
    }

    /// Set the command held over the next step: clamped to the Table 2 values (the
    /// actuator's range); a non-finite command is refused and the previous one held.
    pub fn apply(&mut self, throttle: f64, alpha_rad: f64) -> CommandOutcome {
        if !throttle.is_finite() || !alpha_rad.is_finite() {
            return CommandOutcome::RejectedNonFinite;
        }
        let l = &self.vehicle.limits;
        let c = Control {
            throttle: throttle.clamp(l.throttle_min, l.throttle_max),
            alpha: alpha_rad.clamp(l.alpha_min_rad, l.alpha_max_rad),
        };
        let outcome = if c.throttle != throttle || c.alpha != alpha_rad {
            CommandOutcome::Clamped
        } else {
            CommandOutcome::Applied
        };
        self.command = c;
        outcome
    }

    /// Integrate to the next step with the held command.
    pub fn advance(&mut self) -> Result<(), PlantError> {
        let dt = self.cfg.step_s / self.cfg.substeps as f64;
        let mut x = self.state;
        for _ in 0..self.cfg.substeps {
            x = rk4_step(&self.vehicle, &self.params, &x, &self.command, dt);
        }
        let t_next = (self.step + 1) as f64 * self.cfg.step_s;
        let fail = |reason: String| {
            Err(PlantError::OutOfEnvelope {
                step: self.step + 1,
                t_s: t_next,
                reason,
            })
        };
        if !x.to_array().iter().all(|v| v.is_finite()) {
            return fail(format!("state is not finite: {x:?}"));
        }
        if x.h < -1.0 {
            return fail(format!("ground impact (h = {:.2} m)", x.h));
        }
        if x.v < 1.0 {
            return fail(format!("velocity fell to {:.3} m/s", x.v));
        }
        if x.m <= 0.0 {
            return fail(format!("mass fell to {:.3} kg", x.m));
        }
        let (_, h_max) = self.vehicle.atmosphere.range_m();
        if x.h > h_max {
            return fail(format!(
                "altitude {:.0} m above the atmosphere table ({h_max:.0} m)",
                x.h
            ));
        }
        self.state = x;
        self.step += 1;
        self.change_bias_when_due();
        Ok(())
    }

    /// From the step at `bias_change.at_s` on, the true model has the changed biases.
    fn change_bias_when_due(&mut self) {
        if let Some(c) = self.cfg.bias_change {
            let due = self.time_s() >= c.at_s - 1e-9 * self.cfg.step_s;
            if due && !self.bias_changed {
                self.bias_changed = true;
                tracing::debug!("t = {:.2} s: the true model's biases change", self.time_s());
                self.params = ModelParams::truth(c.bias());
            }
        }
    }
}
