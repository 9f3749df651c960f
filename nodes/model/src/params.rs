//! What distinguishes one user of the model from another.
//!
//! The plant flies the *true* vehicle: the nominal tables with the relative biases of
//! Tables 3/4 applied to density, C_L, C_D and Isp. The guidance nodes fly the *reference*
//! model (16): nominal tables, with the estimated scale factors K_T, K_D, K_L multiplying
//! thrust, drag and lift. Both are a [`ModelParams`]; the physics code is the same.

use serde::{Deserialize, Serialize};

/// Relative biases of the true vehicle (Tables 3 and 4): ρ_true = (1 + Δρ) ρ, etc.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bias {
    /// Δρ, relative bias of the atmospheric density.
    pub density: f64,
    /// ΔC_L, relative bias of the lift coefficient.
    pub lift: f64,
    /// ΔC_D, relative bias of the drag coefficient.
    pub drag: f64,
    /// ΔI_sp, relative bias of the specific impulse.
    pub isp: f64,
}

impl Bias {
    /// Table 3 of the paper: Δρ = −30 %, ΔC_L = +30 %, ΔC_D = +30 %, ΔIsp = −5 %.
    pub const TABLE3: Bias = Bias {
        density: -0.30,
        lift: 0.30,
        drag: 0.30,
        isp: -0.05,
    };

    /// The scale factors of (16) that reproduce this bias exactly in thrust, drag and lift:
    /// K_T = (1+Δρ)(1+ΔIsp), K_D = (1+Δρ)(1+ΔC_D), K_L = (1+Δρ)(1+ΔC_L).
    /// (The fuel flow, (1) last line, also scales with 1+Δρ; (16) does not model that.)
    pub fn implied_factors(&self) -> ScaleFactors {
        let r = 1.0 + self.density;
        ScaleFactors {
            thrust: r * (1.0 + self.isp),
            drag: r * (1.0 + self.drag),
            lift: r * (1.0 + self.lift),
        }
    }
}

/// Scale factors of the modified model (16).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScaleFactors {
    /// K_T, thrust scale factor.
    pub thrust: f64,
    /// K_D, drag scale factor.
    pub drag: f64,
    /// K_L, lift scale factor.
    pub lift: f64,
}

impl ScaleFactors {
    /// The standard model: (16) with all factors 1 is (1).
    pub const NOMINAL: ScaleFactors = ScaleFactors {
        thrust: 1.0,
        drag: 1.0,
        lift: 1.0,
    };

    /// The range a physically meaningful factor lies in: five times the standard model's
    /// force at most, a fifth at least. The paper's dispersions (Table 4) span 0.49-1.69
    /// and the envelope campaigns ±50 % biases; a factor outside it is a failed
    /// identification, not a vehicle, and is neither published as identified nor planned
    /// with.
    pub const PLAUSIBLE: (f64, f64) = (0.2, 5.0);

    /// The first factor (name, value) outside [`ScaleFactors::PLAUSIBLE`] or not finite.
    pub fn implausible(&self) -> Option<(&'static str, f64)> {
        let (lo, hi) = Self::PLAUSIBLE;
        [("K_T", self.thrust), ("K_D", self.drag), ("K_L", self.lift)]
            .into_iter()
            .find(|&(_, v)| !(lo..=hi).contains(&v))
    }
}

impl Default for ScaleFactors {
    fn default() -> Self {
        Self::NOMINAL
    }
}

/// The parameters one model evaluation uses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelParams {
    pub bias: Bias,
    pub factors: ScaleFactors,
}

impl ModelParams {
    /// The nominal model (1): no bias, unit factors.
    pub const NOMINAL: ModelParams = ModelParams {
        bias: Bias {
            density: 0.0,
            lift: 0.0,
            drag: 0.0,
            isp: 0.0,
        },
        factors: ScaleFactors::NOMINAL,
    };

    /// The true vehicle as the plant flies it.
    pub fn truth(bias: Bias) -> Self {
        ModelParams {
            bias,
            factors: ScaleFactors::NOMINAL,
        }
    }

    /// The reference model (16) as the guidance nodes use it.
    pub fn reference(factors: ScaleFactors) -> Self {
        ModelParams {
            bias: Bias::default(),
            factors,
        }
    }
}
