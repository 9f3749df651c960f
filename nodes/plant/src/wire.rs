//! Plant frames to and from the bus contract (`ascent-msgs`).

use crate::sim::{SensorFrame, TruthFrame};
use ascent_msgs::{Header, Sensors, Truth};

pub const SENDER: &str = "plant";

pub fn sensors_msg(f: &SensorFrame) -> Sensors {
    Sensors {
        header: Header::new(SENDER, f.t_s),
        step: f.step,
        altitude_m: f.altitude_m,
        velocity_mps: f.velocity_mps,
        mass_kg: f.mass_kg,
        range_m: f.range_m,
        overload_x: f.overload_x,
        overload_y: f.overload_y,
        throttle: f.command.throttle,
        alpha_rad: f.command.alpha,
    }
}

pub fn truth_msg(f: &TruthFrame) -> Truth {
    Truth {
        header: Header::new(SENDER, f.t_s),
        step: f.step,
        altitude_m: f.state.h,
        range_m: f.state.s,
        velocity_mps: f.state.v,
        path_angle_rad: f.state.theta,
        mass_kg: f.state.m,
        throttle: f.command.throttle,
        alpha_rad: f.command.alpha,
        mach: f.mach,
        dynamic_pressure_pa: f.dynamic_pressure_pa,
    }
}
