//! What the estimator reads from a sensor frame, and the messages it answers with.

use super::SENDER;
use crate::{EstimatorHealth, EstimatorOutput, Measurement};
use ascent_model::dynamics::Control;
use ascent_msgs::{Estimate, EstimatorStatus, Header, ModelFactors, Sensors};

/// The path angle [rad] two frames `dt` apart imply: sin θ = Δh / (v̄ dt), clamped.
pub fn path_angle_between(a: &Sensors, b: &Sensors) -> f64 {
    let dt = b.header.sim_time_s - a.header.sim_time_s;
    let v = 0.5 * (a.velocity_mps + b.velocity_mps);
    if !(dt > 0.0 && v > 0.0) {
        return 0.0;
    }
    ((b.altitude_m - a.altitude_m) / (v * dt))
        .clamp(-1.0, 1.0)
        .asin()
}

/// The command a frame reports as held over [t_{k−1}, t_k].
pub fn applied_command(s: &Sensors) -> Control<f64> {
    Control {
        throttle: s.throttle,
        alpha: s.alpha_rad,
    }
}

pub fn measurement(s: &Sensors) -> Measurement {
    Measurement {
        altitude_m: s.altitude_m,
        velocity_mps: s.velocity_mps,
        mass_kg: s.mass_kg,
        range_m: s.range_m,
        overload_x: s.overload_x,
        overload_y: s.overload_y,
    }
}

/// A rejoining estimator's answer to a frame of its initialisation window: the measured
/// values, the path angle of the window so far, no disturbance, status `Initialising`
/// (nothing to fly on).
pub fn initialising_estimate(first: &Sensors, frame: &Sensors) -> Estimate {
    Estimate {
        header: Header::new(SENDER, frame.header.sim_time_s),
        step: frame.step,
        altitude_m: frame.altitude_m,
        velocity_mps: frame.velocity_mps,
        path_angle_rad: path_angle_between(first, frame),
        range_m: frame.range_m,
        mass_kg: frame.mass_kg,
        disturbance_v_mps2: 0.0,
        disturbance_theta_mps2: 0.0,
        status: EstimatorStatus::Initialising,
    }
}

/// The two messages of one estimator output at step k, time t.
pub fn messages(k: u64, t: f64, out: &EstimatorOutput) -> (ModelFactors, Estimate) {
    let f = out.factors;
    let factors = ModelFactors {
        header: Header::new(SENDER, t),
        k_thrust: f.thrust,
        k_drag: f.drag,
        k_lift: f.lift,
        observations: out.rls_frames,
        converged: out.factors_converged,
    };
    let z = out.estimate;
    let estimate = Estimate {
        header: Header::new(SENDER, t),
        step: k,
        altitude_m: z.h_m,
        velocity_mps: z.v_mps,
        path_angle_rad: z.theta_rad,
        range_m: out.range_m,
        mass_kg: out.mass_kg,
        disturbance_v_mps2: z.dist_v_mps2,
        disturbance_theta_mps2: z.dist_theta_mps2,
        status: match out.health {
            EstimatorHealth::Ok => EstimatorStatus::Ok,
            EstimatorHealth::Initialising => EstimatorStatus::Initialising,
            EstimatorHealth::Coasting { .. } => EstimatorStatus::Coasting,
        },
    };
    (factors, estimate)
}
