//! Scale-factor identification: observation model (10)–(11), recursive least squares
//! (12)–(15), batch least-squares initialisation.
//!
//! θ = [K_T, K_D, K_L]. Each sensor frame gives two rows, Y = [n_x, n_y] = H θ + V, with H
//! built from the *standard-model* forces (factors 1, no bias) at the measured altitude,
//! velocity and mass and the command applied when the overloads were measured:
//!
//! ```text
//! H = 1/(m G0) [ P   −D cos α   L sin α ]
//!             [ 0    D sin α   L cos α ]
//! ```
//!
//! Until the filter is initialised, frames are accumulated in the normal equations
//! ΣHᵀH, ΣHᵀY; once at least [`RlsSettings::min_batch_frames`] frames (≥ 2, i.e. 4 rows
//! for 3 parameters) are in and ΣHᵀH is well conditioned, P = (ΣHᵀH)⁻¹ (12) and
//! θ = P ΣHᵀY. From then on (13)–(15) with E = I (the paper's choice: both overload
//! channels weighted equally, unit variance), generalised by a forgetting factor λ:
//!
//! ```text
//! K = P Hᵀ (λ I + H P Hᵀ)⁻¹,   θ ← θ + K (Y − H θ),   P ← (I − K H) P / λ
//! ```
//!
//! λ = 1 (the default) is the paper's filter exactly: the estimate is the least-squares fit
//! to every frame so far. λ < 1 discounts old frames (memory ≈ 1/(1−λ) frames) so a factor
//! that changes in flight is tracked; without excitation P then grows as λ⁻ᵏ, so keep λ
//! close to 1.

use crate::Measurement;
use ascent_model::dynamics::{forces, Control};
use ascent_model::{ModelParams, ScaleFactors, Vehicle};

/// RLS settings (validated once by [`RlsSettings::validate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RlsSettings {
    /// Forgetting factor λ ∈ (0, 1]; 1 = none (the paper's (13)–(15)). Default 1.
    pub forgetting: f64,
    /// Frames accumulated before the batch initialisation is tried (≥ 2). Default 2.
    pub min_batch_frames: usize,
    /// Smallest reciprocal condition number (1-norm, of the Jacobi-scaled ΣHᵀH) accepted
    /// for the batch initialisation; below it more frames are awaited. Default 1e-10.
    pub min_rcond: f64,
    /// Factors reported before initialisation. Default: the standard model (all 1).
    pub initial: ScaleFactors,
}

impl Default for RlsSettings {
    fn default() -> Self {
        RlsSettings {
            forgetting: 1.0,
            min_batch_frames: 2,
            min_rcond: 1e-10,
            initial: ScaleFactors::NOMINAL,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RlsError {
    #[error("rls.{field}: {reason}")]
    Settings { field: &'static str, reason: String },
}

impl RlsSettings {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), RlsError> {
        let bad = |field, reason: String| Err(RlsError::Settings { field, reason });
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return bad(
                "forgetting",
                format!("must be in (0, 1], found {}", self.forgetting),
            );
        }
        if self.min_batch_frames < 2 {
            return bad(
                "min_batch_frames",
                format!(
                    "must be at least 2 (4 rows for 3 parameters), found {}",
                    self.min_batch_frames
                ),
            );
        }
        if !(self.min_rcond.is_finite() && self.min_rcond > 0.0 && self.min_rcond < 1.0) {
            return bad(
                "min_rcond",
                format!("must be in (0, 1), found {}", self.min_rcond),
            );
        }
        let f = self.initial;
        if ![f.thrust, f.drag, f.lift].iter().all(|x| x.is_finite()) {
            return bad("initial", format!("factors must be finite, found {f:?}"));
        }
        Ok(())
    }
}

/// What one frame did to the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RlsStatus {
    /// Accumulating frames for the batch initialisation. `rcond` is the reciprocal condition
    /// number of ΣHᵀH when the initialisation was tried and refused (singular: more data
    /// is awaited), `None` before it is tried.
    Collecting { frames: usize, rcond: Option<f64> },
    /// This frame completed the batch initialisation (12).
    Initialised { frames: usize, rcond: f64 },
    /// A recursive update (13)–(15); `residual` is Y − Hθ before the update [G0].
    Updated { residual: [f64; 2] },
    /// The frame was ignored: a non-finite input, v ≤ 0 or m ≤ 0, or a non-finite result.
    Rejected,
}

/// Observation matrix H of (10) from the standard-model forces at (h, v, m) and command u.
pub fn observation_matrix(
    veh: &Vehicle,
    h: f64,
    v: f64,
    m: f64,
    u: &Control<f64>,
) -> [[f64; 3]; 2] {
    let f = forces(veh, &ModelParams::NOMINAL, h, v, u);
    let w = m * veh.g0;
    let (sa, ca) = u.alpha.sin_cos();
    [
        [f.thrust / w, -f.drag * ca / w, f.lift * sa / w],
        [0.0, f.drag * sa / w, f.lift * ca / w],
    ]
}

type M3 = [[f64; 3]; 3];

/// The recursive least-squares identifier of the scale factors.
#[derive(Debug, Clone)]
pub struct Rls {
    settings: RlsSettings,
    theta: [f64; 3],
    p: M3,
    // Normal equations for the batch initialisation.
    hth: M3,
    hty: [f64; 3],
    frames: usize,
    initialised: bool,
}

impl Rls {
    pub fn new(settings: RlsSettings) -> Result<Self, RlsError> {
        settings.validate()?;
        let f = settings.initial;
        Ok(Rls {
            settings,
            theta: [f.thrust, f.drag, f.lift],
            p: [[0.0; 3]; 3],
            hth: [[0.0; 3]; 3],
            hty: [0.0; 3],
            frames: 0,
            initialised: false,
        })
    }

    pub fn settings(&self) -> &RlsSettings {
        &self.settings
    }

    /// Process one sensor frame: `u` is the command under which the overloads were measured.
    pub fn observe(&mut self, veh: &Vehicle, y: &Measurement, u: &Control<f64>) -> RlsStatus {
        if !y.is_finite()
            || !u.throttle.is_finite()
            || !u.alpha.is_finite()
            || y.velocity_mps <= 0.0
            || y.mass_kg <= 0.0
        {
            return RlsStatus::Rejected;
        }
        let h = observation_matrix(veh, y.altitude_m, y.velocity_mps, y.mass_kg, u);
        self.update(&h, [y.overload_x, y.overload_y])
    }

    /// One observation Y = H θ + V (two rows).
    pub fn update(&mut self, h: &[[f64; 3]; 2], y: [f64; 2]) -> RlsStatus {
        if !h.iter().flatten().chain(y.iter()).all(|x| x.is_finite()) {
            return RlsStatus::Rejected;
        }
        if !self.initialised {
            return self.accumulate(h, y);
        }
        let lambda = self.settings.forgetting;
        let p = self.p;
        // P Hᵀ (3×2) and S = λI + H P Hᵀ (2×2).
        let mut pht = [[0.0; 2]; 3];
        for i in 0..3 {
            for r in 0..2 {
                pht[i][r] = (0..3).map(|j| p[i][j] * h[r][j]).sum();
            }
        }
        let mut s = [[0.0; 2]; 2];
        for a in 0..2 {
            for b in 0..2 {
                s[a][b] = (0..3).map(|j| h[a][j] * pht[j][b]).sum::<f64>()
                    + if a == b { lambda } else { 0.0 };
            }
        }
        let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
        if !(det.is_finite() && det > 0.0) {
            return RlsStatus::Rejected;
        }
        let si = [
            [s[1][1] / det, -s[0][1] / det],
            [-s[1][0] / det, s[0][0] / det],
        ];
        // K = P Hᵀ S⁻¹ (14).
        let mut k = [[0.0; 2]; 3];
        for i in 0..3 {
            for b in 0..2 {
                k[i][b] = pht[i][0] * si[0][b] + pht[i][1] * si[1][b];
            }
        }
        let resid = [
            y[0] - (0..3).map(|j| h[0][j] * self.theta[j]).sum::<f64>(),
            y[1] - (0..3).map(|j| h[1][j] * self.theta[j]).sum::<f64>(),
        ];
        let mut theta = self.theta;
        for i in 0..3 {
            theta[i] += k[i][0] * resid[0] + k[i][1] * resid[1];
        }
        // P ← (P − K H P)/λ (15), with H P = (P Hᵀ)ᵀ; symmetrised.
        let mut pn = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                pn[i][j] = (p[i][j] - k[i][0] * pht[j][0] - k[i][1] * pht[j][1]) / lambda;
            }
        }
        for i in 0..3 {
            for j in 0..i {
                let m = 0.5 * (pn[i][j] + pn[j][i]);
                pn[i][j] = m;
                pn[j][i] = m;
            }
        }
        if !theta
            .iter()
            .chain(pn.iter().flatten())
            .all(|x| x.is_finite())
        {
            return RlsStatus::Rejected;
        }
        self.theta = theta;
        self.p = pn;
        self.frames += 1;
        RlsStatus::Updated { residual: resid }
    }

    fn accumulate(&mut self, h: &[[f64; 3]; 2], y: [f64; 2]) -> RlsStatus {
        for row in 0..2 {
            for i in 0..3 {
                self.hty[i] += h[row][i] * y[row];
                for j in 0..3 {
                    self.hth[i][j] += h[row][i] * h[row][j];
                }
            }
        }
        self.frames += 1;
        if self.frames < self.settings.min_batch_frames {
            return RlsStatus::Collecting {
                frames: self.frames,
                rcond: None,
            };
        }
        match inverse_spd(&self.hth) {
            Some((inv, rcond)) if rcond >= self.settings.min_rcond => {
                let mut theta = [0.0; 3];
                for i in 0..3 {
                    theta[i] = (0..3).map(|j| inv[i][j] * self.hty[j]).sum();
                }
                if !theta.iter().all(|x| x.is_finite()) {
                    return RlsStatus::Collecting {
                        frames: self.frames,
                        rcond: Some(rcond),
                    };
                }
                self.theta = theta;
                self.p = inv;
                self.initialised = true;
                RlsStatus::Initialised {
                    frames: self.frames,
                    rcond,
                }
            }
            Some((_, rcond)) => RlsStatus::Collecting {
                frames: self.frames,
                rcond: Some(rcond),
            },
            None => RlsStatus::Collecting {
                frames: self.frames,
                rcond: Some(0.0),
            },
        }
    }

    /// The current factors; [`RlsSettings::initial`] until initialised.
    pub fn factors(&self) -> ScaleFactors {
        ScaleFactors {
            thrust: self.theta[0],
            drag: self.theta[1],
            lift: self.theta[2],
        }
    }

    /// P of (12)/(15) once initialised (the parameter covariance per unit observation variance).
    pub fn covariance(&self) -> Option<[[f64; 3]; 3]> {
        self.initialised.then_some(self.p)
    }

    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Frames processed (accumulated or recursively used).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Back to the state of [`Rls::new`].
    pub fn reset(&mut self) {
        *self = Rls::new(self.settings).expect("settings were validated");
    }
}

/// Inverse of a symmetric positive semi-definite 3×3 matrix by Cholesky on its Jacobi
/// scaling D⁻½ A D⁻½, with the 1-norm reciprocal condition number of the scaled matrix.
/// `None` if a diagonal entry or a pivot is not positive.
fn inverse_spd(a: &M3) -> Option<(M3, f64)> {
    let d: Vec<f64> = (0..3).map(|i| a[i][i]).collect();
    if !d.iter().all(|x| x.is_finite() && *x > 0.0) {
        return None;
    }
    let s: Vec<f64> = d.iter().map(|x| 1.0 / x.sqrt()).collect();
    let mut b = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            b[i][j] = a[i][j] * s[i] * s[j];
        }
    }
    // Cholesky b = L Lᵀ.
    let mut l = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..=i {
            let sum: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            if i == j {
                let piv = b[i][i] - sum;
                if !(piv > 0.0) {
                    return None;
                }
                l[i][i] = piv.sqrt();
            } else {
                l[i][j] = (b[i][j] - sum) / l[j][j];
            }
        }
    }
    // b⁻¹ column by column.
    let mut binv = [[0.0; 3]; 3];
    for c in 0..3 {
        let mut z = [0.0; 3];
        for i in 0..3 {
            let rhs = if i == c { 1.0 } else { 0.0 };
            z[i] = (rhs - (0..i).map(|k| l[i][k] * z[k]).sum::<f64>()) / l[i][i];
        }
        let mut x = [0.0; 3];
        for i in (0..3).rev() {
            x[i] = (z[i] - (i + 1..3).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
        }
        for i in 0..3 {
            binv[i][c] = x[i];
        }
    }
    let norm1 = |m: &M3| {
        (0..3)
            .map(|j| (0..3).map(|i| m[i][j].abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let rcond = 1.0 / (norm1(&b) * norm1(&binv));
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inv[i][j] = binv[i][j] * s[i] * s[j];
        }
    }
    Some((inv, rcond))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_init_waits_while_the_normal_equations_are_singular() {
        let mut rls = Rls::new(RlsSettings::default()).unwrap();
        // The same row pair twice: rank 2 < 3 parameters.
        let h = [[0.5, -0.05, 0.03], [0.0, 0.004, 0.6]];
        let y = [
            0.5 * 0.665 - 0.05 * 0.91 + 0.03 * 0.91,
            0.004 * 0.91 + 0.6 * 0.91,
        ];
        assert!(matches!(
            rls.update(&h, y),
            RlsStatus::Collecting { rcond: None, .. }
        ));
        assert!(matches!(
            rls.update(&h, y),
            RlsStatus::Collecting { rcond: Some(_), .. }
        ));
        assert!(!rls.is_initialised());
        assert_eq!(rls.factors(), ScaleFactors::NOMINAL);
        // A different row pair makes it solvable.
        let h2 = [[0.4, -0.08, 0.1], [0.0, 0.01, 0.5]];
        let y2 = [
            0.4 * 0.665 - 0.08 * 0.91 + 0.1 * 0.91,
            0.01 * 0.91 + 0.5 * 0.91,
        ];
        assert!(matches!(
            rls.update(&h2, y2),
            RlsStatus::Initialised { frames: 3, .. }
        ));
        let f = rls.factors();
        assert!(
            (f.thrust - 0.665).abs() < 1e-9
                && (f.drag - 0.91).abs() < 1e-9
                && (f.lift - 0.91).abs() < 1e-9,
            "{f:?}"
        );
    }

    #[test]
    fn non_finite_frames_are_rejected_and_leave_the_filter_unchanged() {
        let mut rls = Rls::new(RlsSettings::default()).unwrap();
        let h = [[f64::NAN, 0.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(rls.update(&h, [1.0, 1.0]), RlsStatus::Rejected);
        assert_eq!(rls.frames(), 0);
    }

    #[test]
    fn settings_errors_name_the_field() {
        let s = RlsSettings {
            forgetting: 1.5,
            ..Default::default()
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("rls.forgetting"));
        let s = RlsSettings {
            min_batch_frames: 1,
            ..Default::default()
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("min_batch_frames"));
    }
}
