//! Forces (2)(3), equations of motion (1), the modified reference model (16), the
//! accelerometer overloads (10) and the extended system of section II.B — written once,
//! generic over the scalar type so that dual numbers give exact derivatives of the very
//! code the plant integrates.

use crate::params::ModelParams;
use crate::vehicle::Vehicle;
use crate::Scalar;

const RAD_TO_DEG: f64 = 180.0 / std::f64::consts::PI;

/// Point-mass state x = [h, s, v, θ, m] of (1), SI units, θ in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State<D> {
    /// Altitude h [m].
    pub h: D,
    /// Range s [m].
    pub s: D,
    /// Velocity v [m/s].
    pub v: D,
    /// Flight-path angle θ [rad].
    pub theta: D,
    /// Mass m [kg].
    pub m: D,
}

/// Guidance command u = [φ_t, α] of (1): throttle coefficient and angle of attack [rad].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control<D> {
    pub throttle: D,
    pub alpha: D,
}

/// Extended state x̂ = [h, s, v, θ, m, φ_t, α] of section II.B (the controls are their rates).
pub type ExtState<D> = [D; 7];

/// Every intermediate quantity of one model evaluation (what `ascent vehicle` prints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceBreakdown<D> {
    /// Density ρ [kg/m³] (true density under a density bias).
    pub rho: D,
    /// Speed of sound a [m/s].
    pub speed_of_sound: D,
    pub mach: D,
    /// Dynamic pressure q = ½ρv² [Pa] (4).
    pub q: D,
    pub cl: D,
    pub cd: D,
    pub ca: D,
    /// Specific impulse [s].
    pub isp: D,
    /// Lift L [N] (2), times K_L under (16).
    pub lift: D,
    /// Drag D [N] (2), times K_D under (16).
    pub drag: D,
    /// Thrust P [N] (3), times K_T under (16).
    pub thrust: D,
    /// Fuel mass flow K_s φ ρ v C_A S_c [kg/s] (1), last line.
    pub fuel_flow: D,
    /// Local gravity g = G0 (R_e/(R_e+h))² [m/s²].
    pub gravity: D,
}

/// Forces (2)(3) and the quantities they are made of, at altitude h, velocity v, command u.
/// Table inputs are clamped to the tables' grids (the model is total: it never extrapolates).
#[inline]
pub fn forces<D: Scalar>(
    veh: &Vehicle,
    p: &ModelParams,
    h: D,
    v: D,
    u: &Control<D>,
) -> ForceBreakdown<D> {
    let rho = veh.atmosphere.density(h) * (1.0 + p.bias.density);
    let a = veh.atmosphere.speed_of_sound(h);
    let mach = v / a;
    let alpha_deg = u.alpha * RAD_TO_DEG;
    let cl = veh.cl.eval(mach, alpha_deg) * (1.0 + p.bias.lift);
    let cd = veh.cd.eval(mach, alpha_deg) * (1.0 + p.bias.drag);
    let ca = veh.ca.eval(mach, alpha_deg);
    let isp = veh.isp.eval(mach, u.throttle) * (1.0 + p.bias.isp);
    let q = rho * v * v * 0.5;
    let lift = q * cl * (veh.s_ref * p.factors.lift);
    let drag = q * cd * (veh.s_ref * p.factors.drag);
    let fuel_flow = u.throttle * rho * v * ca * (veh.k_s * veh.s_c);
    let thrust = fuel_flow * isp * (veh.g0 * p.factors.thrust);
    let gravity = veh.gravity(h);
    ForceBreakdown {
        rho,
        speed_of_sound: a,
        mach,
        q,
        cl,
        cd,
        ca,
        isp,
        lift,
        drag,
        thrust,
        fuel_flow,
        gravity,
    }
}

/// Equations of motion (1); with scale factors in `p` this is the reference model (16).
#[inline]
pub fn derivatives<D: Scalar>(
    veh: &Vehicle,
    p: &ModelParams,
    x: &State<D>,
    u: &Control<D>,
) -> State<D> {
    let f = forces(veh, p, x.h, x.v, u);
    derivatives_with(veh, &f, x, u)
}

/// (1)/(16) from already-evaluated forces.
#[inline]
pub fn derivatives_with<D: Scalar>(
    veh: &Vehicle,
    f: &ForceBreakdown<D>,
    x: &State<D>,
    u: &Control<D>,
) -> State<D> {
    let (sin_t, cos_t) = x.theta.sin_cos();
    let (sin_a, cos_a) = u.alpha.sin_cos();
    let radius = x.h + veh.earth_radius;
    State {
        h: x.v * sin_t,
        s: x.v * cos_t * veh.earth_radius / radius,
        v: (f.thrust * cos_a - f.drag) / x.m - f.gravity * sin_t,
        theta: (f.thrust * sin_a + f.lift) / (x.m * x.v) - (f.gravity / x.v - x.v / radius) * cos_t,
        m: -f.fuel_flow,
    }
}

/// The accelerations a_v, a_θ of (19): (K_T P cos α − K_D D)/m and (K_T P sin α + K_L L)/m.
#[inline]
pub fn tracking_accelerations<D: Scalar>(f: &ForceBreakdown<D>, m: D, alpha: D) -> (D, D) {
    let (sin_a, cos_a) = alpha.sin_cos();
    (
        (f.thrust * cos_a - f.drag) / m,
        (f.thrust * sin_a + f.lift) / m,
    )
}

/// Accelerometer overloads in body axes (10), in units of G0:
/// n_x = (P − D cos α + L sin α)/(m G0), n_y = (D sin α + L cos α)/(m G0).
#[inline]
pub fn overloads<D: Scalar>(veh: &Vehicle, f: &ForceBreakdown<D>, m: D, alpha: D) -> (D, D) {
    let (sin_a, cos_a) = alpha.sin_cos();
    let w = m * veh.g0;
    (
        (f.thrust - f.drag * cos_a + f.lift * sin_a) / w,
        (f.drag * sin_a + f.lift * cos_a) / w,
    )
}

/// The inverse of [`overloads`]: the specific forces (a_v, a_θ) of (19) [m/s²] along the
/// velocity and its normal, from overloads (n_x, n_y) measured in body axes under α:
/// a_v = G0 (n_x cos α − n_y sin α), a_θ = G0 (n_x sin α + n_y cos α).
#[inline]
pub fn specific_forces<D: Scalar>(veh: &Vehicle, nx: D, ny: D, alpha: D) -> (D, D) {
    let (sin_a, cos_a) = alpha.sin_cos();
    (
        (nx * cos_a - ny * sin_a) * veh.g0,
        (nx * sin_a + ny * cos_a) * veh.g0,
    )
}

/// Extended system of section II.B: x̂ = [h, s, v, θ, m, φ, α], û = [φ̇, α̇].
#[inline]
pub fn extended_derivatives<D: Scalar>(
    veh: &Vehicle,
    p: &ModelParams,
    x: &ExtState<D>,
    u: &[D; 2],
) -> ExtState<D> {
    let state = State {
        h: x[0],
        s: x[1],
        v: x[2],
        theta: x[3],
        m: x[4],
    };
    let control = Control {
        throttle: x[5],
        alpha: x[6],
    };
    let d = derivatives(veh, p, &state, &control);
    [d.h, d.s, d.v, d.theta, d.m, u[0], u[1]]
}

impl<D: Copy> State<D> {
    pub fn to_array(&self) -> [D; 5] {
        [self.h, self.s, self.v, self.theta, self.m]
    }
    pub fn from_array(a: [D; 5]) -> Self {
        State {
            h: a[0],
            s: a[1],
            v: a[2],
            theta: a[3],
            m: a[4],
        }
    }
}
