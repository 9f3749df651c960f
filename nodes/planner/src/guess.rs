//! Initial guesses for the off-board (cold) solve, made from the boundary conditions alone:
//! states linear in time between the initial and terminal values (the path angle as a
//! half-sine arch, so the vehicle climbs), a constant throttle and angle of attack, and
//! the range integrated from v cos θ.

use crate::transcription::{Transcription, RATE_UNITS, TIME_UNIT};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ColdGuess {
    /// Guessed flight time t_f − t_0 [s].
    pub horizon_s: f64,
    /// Constant throttle φ.
    pub throttle: f64,
    /// Constant angle of attack [deg].
    pub alpha_deg: f64,
    /// Peak of the path-angle arch [deg].
    pub path_angle_peak_deg: f64,
    /// Guessed final mass as a fraction of the initial mass.
    pub final_mass_fraction: f64,
}

impl Default for ColdGuess {
    fn default() -> Self {
        ColdGuess {
            horizon_s: 150.0,
            throttle: 2.0,
            alpha_deg: 5.0,
            path_angle_peak_deg: 30.0,
            final_mass_fraction: 0.88,
        }
    }
}

impl ColdGuess {
    /// The ten cold guesses of the robustness check (t_f from 60 s to 400 s, different
    /// throttle and angle-of-attack guesses), as (horizon_s, throttle, alpha_deg): flown by
    /// `examples/cold.rs` and `examples/ipopt_compare.rs`.
    pub const ROBUSTNESS_SET: [(f64, f64, f64); 10] = [
        (60.0, 2.0, 5.0),
        (100.0, 2.0, 5.0),
        (150.0, 2.0, 5.0),
        (200.0, 2.0, 5.0),
        (300.0, 2.0, 5.0),
        (400.0, 2.0, 5.0),
        (150.0, 1.0, 5.0),
        (150.0, 1.5, 2.0),
        (120.0, 2.0, 10.0),
        (250.0, 1.0, 8.0),
    ];

    /// The decision vector of `tr` for this guess.
    pub fn vector(&self, tr: &Transcription) -> Vec<f64> {
        let ocp = &tr.ocp;
        let u = tr.state_units();
        let i0 = &ocp.initial;
        let s_nodes = tr.mesh.node_positions();
        let v_f = tr.terminal_velocity_mps();
        let mut w = vec![0.0; tr.n_var];
        let mut range = i0.s_m;
        let mut prev: Option<(f64, f64, f64)> = None;
        for (j, &s) in s_nodes.iter().enumerate() {
            let h = i0.h_m + s * (ocp.terminal.h_m - i0.h_m);
            let v = i0.v_mps + s * (v_f - i0.v_mps);
            let theta = (1.0 - s) * i0.theta_rad
                + s * ocp.terminal.theta_rad
                + self.path_angle_peak_deg.to_radians() * (std::f64::consts::PI * s).sin();
            let m = i0.m_kg * (1.0 - s * (1.0 - self.final_mass_fraction));
            let t = s * self.horizon_s;
            if let Some((tp, vp, thp)) = prev {
                range += 0.5 * (t - tp) * (vp * thp.cos() + v * theta.cos());
            }
            prev = Some((t, v, theta));
            let phi = i0.throttle.unwrap_or(self.throttle);
            let alpha = if j == 0 {
                i0.alpha_rad.unwrap_or(self.alpha_deg.to_radians())
            } else {
                self.alpha_deg.to_radians()
            };
            let x = [
                h / u[0],
                range / u[1],
                v / u[2],
                theta,
                m / u[4],
                phi,
                alpha,
            ];
            for r in 0..7 {
                w[tr.x(j, r)] = x[r];
            }
        }
        for i in 0..tr.n_coll {
            w[tr.u(i, 0)] = 0.0 / RATE_UNITS[0];
            w[tr.u(i, 1)] = 0.0;
        }
        w[tr.t()] = self.horizon_s / TIME_UNIT;
        w
    }
}
