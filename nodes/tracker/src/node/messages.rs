//! The messages the tracker reads and the command it answers with.

use super::SENDER;
use crate::{ReferenceTrajectory, TrackerOutput, TrackerState};
use ascent_estimator::EsoEstimate;
use ascent_model::dynamics::Control;
use ascent_model::ScaleFactors;
use ascent_msgs::{Command, Estimate, Header, ModelFactors, Reference, TrackerStatus};

/// A `Reference` message as the tracker holds it.
pub fn reference_from_msg(r: &Reference) -> Result<ReferenceTrajectory, crate::ReferenceError> {
    Ok(ReferenceTrajectory::new(
        r.id,
        r.mesh_fractions.clone(),
        r.mesh_degrees.iter().map(|&n| n as usize).collect(),
        r.t_s.clone(),
        [
            r.altitude_m.clone(),
            r.velocity_mps.clone(),
            r.path_angle_rad.clone(),
            r.mass_kg.clone(),
            r.throttle.clone(),
            r.alpha_rad.clone(),
        ],
        r.valid_from_s,
        r.valid_until_s,
    )?
    .with_factors(ScaleFactors {
        thrust: r.k_thrust,
        drag: r.k_drag,
        lift: r.k_lift,
    }))
}

pub fn eso_estimate(e: &Estimate) -> EsoEstimate {
    EsoEstimate {
        h_m: e.altitude_m,
        v_mps: e.velocity_mps,
        theta_rad: e.path_angle_rad,
        dist_v_mps2: e.disturbance_v_mps2,
        dist_theta_mps2: e.disturbance_theta_mps2,
    }
}

pub fn factors(f: &ModelFactors) -> ScaleFactors {
    ScaleFactors {
        thrust: f.k_thrust,
        drag: f.k_drag,
        lift: f.k_lift,
    }
}

pub fn command_msg(k: u64, t: f64, out: &TrackerOutput) -> Command {
    Command {
        header: Header::new(SENDER, t),
        step: k,
        throttle: out.command.throttle,
        alpha_rad: out.command.alpha,
        status: match out.state {
            TrackerState::Tracking => TrackerStatus::Tracking,
            TrackerState::NoReference => TrackerStatus::NoReference,
            TrackerState::StaleReference => TrackerStatus::StaleReference,
            TrackerState::Saturated { .. } => TrackerStatus::Saturated,
            TrackerState::Fault => TrackerStatus::Fault,
        },
    }
}

/// The last command held at a step without an estimate.
pub fn held_command(k: u64, t: f64, u: Control<f64>) -> Command {
    Command {
        header: Header::new(SENDER, t),
        step: k,
        throttle: u.throttle,
        alpha_rad: u.alpha,
        status: TrackerStatus::StaleEstimate,
    }
}
