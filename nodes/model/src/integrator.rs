//! Classical fixed-step fourth-order Runge–Kutta on the point-mass state of (1), the
//! command held constant over the step (zero-order hold).

use crate::dynamics::{derivatives, Control, State};
use crate::{ModelParams, Vehicle};

fn axpy(x: &State<f64>, k: &State<f64>, h: f64) -> State<f64> {
    State {
        h: x.h + h * k.h,
        s: x.s + h * k.s,
        v: x.v + h * k.v,
        theta: x.theta + h * k.theta,
        m: x.m + h * k.m,
    }
}

/// One RK4 step of length `dt` from `x` with the command `u` held.
pub fn rk4_step(
    veh: &Vehicle,
    p: &ModelParams,
    x: &State<f64>,
    u: &Control<f64>,
    dt: f64,
) -> State<f64> {
    let k1 = derivatives(veh, p, x, u);
    let k2 = derivatives(veh, p, &axpy(x, &k1, 0.5 * dt), u);
    let k3 = derivatives(veh, p, &axpy(x, &k2, 0.5 * dt), u);
    let k4 = derivatives(veh, p, &axpy(x, &k3, dt), u);
    let c = dt / 6.0;
    State {
        h: x.h + c * (k1.h + 2.0 * k2.h + 2.0 * k3.h + k4.h),
        s: x.s + c * (k1.s + 2.0 * k2.s + 2.0 * k3.s + k4.s),
        v: x.v + c * (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v),
        theta: x.theta + c * (k1.theta + 2.0 * k2.theta + 2.0 * k3.theta + k4.theta),
        m: x.m + c * (k1.m + 2.0 * k2.m + 2.0 * k3.m + k4.m),
    }
}
