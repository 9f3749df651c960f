//! Inversion of (19): the command (φ, α) that yields desired accelerations (a_v, a_θ),
//!
//! ```text
//! a_v = (K_T P(φ, α) cos α − K_D D(α)) / m,   a_θ = (K_T P(φ, α) sin α + K_L L(α)) / m
//! ```
//!
//! at the current (h, v, m) with the reference model (16) and the current factors.
//!
//! Method: projected Newton on the 2×2 system with the model's exact Jacobian (two
//! `Dual64` evaluations of `ascent_model::dynamics::forces`), with backtracking on the
//! residual, inside the box of admissible commands: the Table 2 values intersected with
//! the rate limits over `dt` from the previous command (when given).
//!
//! Saturation priority: when the solution leaves the box in φ (throttle saturated, the
//! paper's situation on the nominal reference), φ is held at its bound and α is solved for
//! a_θ alone — the path-angle channel has priority. When only α leaves the box, α is held
//! and φ is solved for a_v. If the remaining 1-D solve is also out of range, both are
//! clamped. The result says which ([`InversionStatus::Saturated`]).

use ascent_model::dynamics::{forces, tracking_accelerations, Control};
use ascent_model::num_dual::Dual64;
use ascent_model::{ModelParams, Scalar, ScaleFactors, Vehicle};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InversionSettings {
    /// Newton iteration limit. Default 50.
    pub max_iterations: usize,
    /// Convergence: |residual| ≤ tol·(1 + |a|) in both channels [m/s²]. Default 1e-12.
    pub tolerance: f64,
}

impl Default for InversionSettings {
    fn default() -> Self {
        InversionSettings {
            max_iterations: 50,
            tolerance: 1e-12,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InversionStatus {
    /// (19) solved within the tolerance, inside the admissible box.
    Solved,
    /// The desired accelerations are out of reach: the named command(s) sit at a bound.
    Saturated { throttle: bool, alpha: bool },
    /// Newton did not converge and no bound was active (should not happen on the tables).
    IterationLimit,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inversion {
    pub command: Control<f64>,
    pub status: InversionStatus,
    pub iterations: usize,
    /// Achieved minus desired (a_v, a_θ) [m/s²].
    pub residual: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InversionError {
    #[error("inversion input is not finite or not physical (v > 0, m > 0, dt >= 0): {0}")]
    BadInput(String),
}

/// The previous command and the time since it, for the rate limits.
pub type Previous = (Control<f64>, f64);

fn accel<D: Scalar>(
    veh: &Vehicle,
    p: &ModelParams,
    h: f64,
    v: f64,
    m: f64,
    phi: D,
    alpha: D,
) -> (D, D) {
    let u = Control {
        throttle: phi,
        alpha,
    };
    let f = forces(veh, p, D::from(h), D::from(v), &u);
    tracking_accelerations(&f, D::from(m), alpha)
}

/// Solve (19) for (φ, α). `prev` = (previous command, dt) adds the rate limits.
#[allow(clippy::too_many_arguments)]
pub fn invert(
    veh: &Vehicle,
    factors: &ScaleFactors,
    h: f64,
    v: f64,
    m: f64,
    a_v: f64,
    a_theta: f64,
    prev: Option<Previous>,
    settings: &InversionSettings,
) -> Result<Inversion, InversionError> {
    let fin = [
        h,
        v,
        m,
        a_v,
        a_theta,
        factors.thrust,
        factors.drag,
        factors.lift,
    ];
    let prev_ok = prev.is_none_or(|(u, dt)| {
        u.throttle.is_finite() && u.alpha.is_finite() && dt.is_finite() && dt >= 0.0
    });
    if !fin.iter().all(|x| x.is_finite()) || v <= 0.0 || m <= 0.0 || !prev_ok {
        return Err(InversionError::BadInput(format!(
            "h {h}, v {v}, m {m}, a_v {a_v}, a_theta {a_theta}, factors {factors:?}, prev {prev:?}"
        )));
    }
    let l = &veh.limits;
    let (mut plo, mut phi_hi, mut alo, mut ahi) = (
        l.throttle_min,
        l.throttle_max,
        l.alpha_min_rad,
        l.alpha_max_rad,
    );
    if let Some((u, dt)) = prev {
        // Rate-limited box around the previous command (itself clamped to the values).
        let p0 = u.throttle.clamp(plo, phi_hi);
        let a0 = u.alpha.clamp(alo, ahi);
        plo = plo.max(p0 + dt * l.throttle_rate_min_per_s);
        phi_hi = phi_hi.min(p0 + dt * l.throttle_rate_max_per_s);
        alo = alo.max(a0 + dt * l.alpha_rate_min_rad_s);
        ahi = ahi.min(a0 + dt * l.alpha_rate_max_rad_s);
    }
    let params = ModelParams::reference(*factors);
    let target = [a_v, a_theta];
    let tol = [
        settings.tolerance * (1.0 + a_v.abs()),
        settings.tolerance * (1.0 + a_theta.abs()),
    ];
    let resid = |phi: f64, alpha: f64| {
        let (av, at) = accel::<f64>(veh, &params, h, v, m, phi, alpha);
        [av - target[0], at - target[1]]
    };
    let norm = |r: [f64; 2]| (r[0] / tol[0]).hypot(r[1] / tol[1]);
    let converged = |r: [f64; 2]| r[0].abs() <= tol[0] && r[1].abs() <= tol[1];

    let (phi, alpha) = match prev {
        Some((u, _)) => (u.throttle.clamp(plo, phi_hi), u.alpha.clamp(alo, ahi)),
        None => (0.5 * (plo + phi_hi), 0.5 * (alo + ahi)),
    };
    let newton = |mut phi: f64, mut alpha: f64, iterations: &mut usize| {
        let mut r = resid(phi, alpha);
        while !converged(r) && *iterations < settings.max_iterations {
            *iterations += 1;
            let (dv_p, dt_p) = accel(
                veh,
                &params,
                h,
                v,
                m,
                Dual64::from(phi).derivative(),
                Dual64::from(alpha),
            );
            let (dv_a, dt_a) = accel(
                veh,
                &params,
                h,
                v,
                m,
                Dual64::from(phi),
                Dual64::from(alpha).derivative(),
            );
            let j = [[dv_p.eps, dv_a.eps], [dt_p.eps, dt_a.eps]];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !(det.is_finite() && det != 0.0) {
                break;
            }
            let dphi = -(j[1][1] * r[0] - j[0][1] * r[1]) / det;
            let dalpha = -(-j[1][0] * r[0] + j[0][0] * r[1]) / det;
            let n0 = norm(r);
            let mut step = 1.0;
            let mut accepted = false;
            for _ in 0..40 {
                let (pn, an) = (
                    (phi + step * dphi).clamp(plo, phi_hi),
                    (alpha + step * dalpha).clamp(alo, ahi),
                );
                let rn = resid(pn, an);
                if norm(rn) < n0 {
                    (phi, alpha, r) = (pn, an, rn);
                    accepted = true;
                    break;
                }
                step *= 0.5;
            }
            if !accepted {
                break;
            }
        }
        (phi, alpha, r)
    };
    let mut iterations = 0;
    let (mut phi, mut alpha, mut r) = newton(phi, alpha, &mut iterations);
    if !converged(r) {
        // Projected Newton can stall on a bound it overshot to: restart once from mid-throttle
        // with α solved for a_θ there.
        let pm = 0.5 * (plo + phi_hi);
        let (am, _) = bisect(|a| resid(pm, a)[1], alo, ahi);
        let second = newton(pm, am, &mut iterations);
        if converged(second.2) || norm(second.2) < norm(r) {
            (phi, alpha, r) = second;
        }
    }
    if converged(r) {
        return Ok(Inversion {
            command: Control {
                throttle: phi,
                alpha,
            },
            status: InversionStatus::Solved,
            iterations,
            residual: r,
        });
    }
    let phi_at = phi == plo || phi == phi_hi;
    let alpha_at = alpha == alo || alpha == ahi;
    if !phi_at && !alpha_at {
        return Ok(Inversion {
            command: Control {
                throttle: phi,
                alpha,
            },
            status: InversionStatus::IterationLimit,
            iterations,
            residual: r,
        });
    }
    let (sat_phi, sat_alpha);
    if phi_at {
        // a_θ priority: φ held, α from the a_θ equation.
        sat_phi = true;
        let (a, clamped) = bisect(|a| resid(phi, a)[1], alo, ahi);
        alpha = a;
        sat_alpha = clamped;
    } else {
        sat_alpha = true;
        let (p, clamped) = bisect(|p| resid(p, alpha)[0], plo, phi_hi);
        phi = p;
        sat_phi = clamped;
    }
    let r = resid(phi, alpha);
    Ok(Inversion {
        command: Control {
            throttle: phi,
            alpha,
        },
        status: InversionStatus::Saturated {
            throttle: sat_phi,
            alpha: sat_alpha,
        },
        iterations,
        residual: r,
    })
}

/// Root of a monotone f on [lo, hi] by bisection; if f has one sign on the interval, the
/// end with the smaller |f| and `true` (clamped).
fn bisect(f: impl Fn(f64) -> f64, lo: f64, hi: f64) -> (f64, bool) {
    let (flo, fhi) = (f(lo), f(hi));
    if flo == 0.0 {
        return (lo, false);
    }
    if flo.signum() == fhi.signum() || hi <= lo {
        return if flo.abs() <= fhi.abs() {
            (lo, true)
        } else {
            (hi, true)
        };
    }
    let (mut a, mut b, mut fa) = (lo, hi, flo);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        let fm = f(m);
        if fm == 0.0 {
            return (m, false);
        }
        if fm.signum() == fa.signum() {
            (a, fa) = (m, fm);
        } else {
            b = m;
        }
    }
    (0.5 * (a + b), false)
}
