//! U.S. Standard Atmosphere, 1976, from 0 to 86 km geometric altitude, evaluated exactly from
//! the standard's defining equations.
//!
//! Reference: NOAA / NASA / USAF, *U.S. Standard Atmosphere, 1976*, NOAA-S/T 76-1562
//! (NASA-TM-X-74335), U.S. Government Printing Office, Washington, D.C., October 1976,
//! Part 1 (defining constants in Tables 2 and 4, the molecular-weight ratio in Table 8) and
//! the equations cited below by their numbers in that document.
//!
//! Below 86 km the standard is a hydrostatic, perfectly mixed ideal gas whose
//! *molecular-scale temperature* `T_M` is piecewise linear in *geopotential* altitude `H`
//! (seven layers, Table 4). From `T_M` alone follow the pressure (eqs. 33a/33b), the density
//! (eq. 42) and the speed of sound (eq. 50). The *kinetic* temperature `T` differs from `T_M`
//! only between 80 and 86 km, where the mean molecular weight starts to drop:
//! `T = T_M · (M/M0)` with `M/M0` from Table 8 (interpolated linearly, as the standard does).
//!
//! This module is the exact, piecewise standard; it has kinks (discontinuous dT/dh) at every
//! layer boundary. The vehicle model uses the C² spline fit of [`crate::atmosphere`] instead.
//!
//! Note on the standard's printed Table I between 80 and 86 km: its temperature column there
//! is the `T_M`-based value (e.g. 188.893 K at 85 km), while at 86 km it prints the kinetic
//! 186.87 K (`T_M` = 186.946 K). [`Us76::temperature_k`] is always the kinetic temperature;
//! divide it by [`molecular_weight_ratio`] to obtain `T_M`.

use std::sync::LazyLock;

/// Effective Earth radius r0 used for the geopotential altitude, eq. (18) [m].
pub const EARTH_RADIUS_M: f64 = 6_356_766.0;
/// Sea-level gravity g0 (the standard's g0' = 9.80665 m²/(s²·m')) [m/s²], Table 2.
pub const G0_M_S2: f64 = 9.806_65;
/// Universal gas constant R* [J/(kmol·K)], Table 2 (the 1976 value 8.31432·10³).
pub const R_STAR_J_KMOL_K: f64 = 8_314.32;
/// Sea-level mean molecular weight M0 [kg/kmol].
pub const M0_KG_KMOL: f64 = 28.9644;
/// Ratio of specific heats of air γ, used by eq. (50).
pub const GAMMA: f64 = 1.4;
/// Sea-level temperature T0 [K], Table 2.
pub const T0_K: f64 = 288.15;
/// Sea-level pressure P0 [Pa], Table 2.
pub const P0_PA: f64 = 101_325.0;

/// Lowest accepted geometric altitude [m].
pub const ALTITUDE_MIN_M: f64 = 0.0;
/// Highest accepted geometric altitude [m] (the top of the standard's lower atmosphere).
pub const ALTITUDE_MAX_M: f64 = 86_000.0;

/// Number of temperature layers below 86 km (Table 4, b = 0 … 6).
pub const LAYER_COUNT: usize = 7;

/// Layer-base geopotential altitudes H_b [m'], b = 0 … 7 (Table 4); the last entry is the top
/// of layer 6, 84 852 m' (≈ 86 km geometric).
pub const LAYER_BASE_GEOPOTENTIAL_M: [f64; LAYER_COUNT + 1] = [
    0.0, 11_000.0, 20_000.0, 32_000.0, 47_000.0, 51_000.0, 71_000.0, 84_852.0,
];

/// Molecular-scale temperature gradients L_M,b [K/m'] of layers b = 0 … 6 (Table 4).
pub const LAYER_LAPSE_RATE_K_PER_M: [f64; LAYER_COUNT] =
    [-0.0065, 0.0, 0.0010, 0.0028, 0.0, -0.0028, -0.0020];

/// Layer-base *geometric* altitudes z_b [m] equivalent to [`LAYER_BASE_GEOPOTENTIAL_M`]
/// through eq. (18) inverted: z = r0·H / (r0 − H): 0, 11 019.07, 20 063.12, 32 161.90,
/// 47 350.09, 51 412.48, 71 801.97 and 85 999.95 m (the last one is the standard's "86 km").
pub const LAYER_BASE_GEOMETRIC_M: [f64; LAYER_COUNT + 1] = [
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[0]),
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[1]),
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[2]),
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[3]),
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[4]),
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[5]),
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[6]),
    geometric_altitude(LAYER_BASE_GEOPOTENTIAL_M[7]),
];

/// Geometric altitude at which the molecular weight starts to vary (Table 8) [m].
pub const MOLECULAR_WEIGHT_VARIATION_START_M: f64 = 80_000.0;
/// Spacing of Table 8 [m].
pub const MOLECULAR_WEIGHT_TABLE_STEP_M: f64 = 500.0;
/// Table 8 of the standard: M/M0 at geometric altitudes 80.0, 80.5, …, 86.0 km.
pub const MOLECULAR_WEIGHT_RATIO: [f64; 13] = [
    1.000000, 0.999996, 0.999989, 0.999971, 0.999941, 0.999909, 0.999870, 0.999829, 0.999786,
    0.999741, 0.999694, 0.999641, 0.999579,
];

/// The state of the standard atmosphere at one geometric altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Us76 {
    /// Kinetic temperature T = T_M·(M/M0) [K] (equals T_M below 80 km).
    pub temperature_k: f64,
    /// Pressure P [Pa], eqs. (33a)/(33b).
    pub pressure_pa: f64,
    /// Mass density ρ = P·M0/(R*·T_M) [kg/m³], eq. (42).
    pub density_kg_m3: f64,
    /// Speed of sound C_s = (γ·R*·T_M/M0)^½ [m/s], eq. (50) (= (γ·R*·T/M)^½).
    pub speed_of_sound_mps: f64,
}

/// Why [`us76`] refused an altitude.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AtmosphereError {
    /// The altitude is NaN or infinite.
    #[error("US76: altitude {altitude_m} m is not a finite number")]
    NonFinite { altitude_m: f64 },
    /// The altitude is outside [0, 86 000] m geometric.
    #[error("US76: altitude {altitude_m} m is outside the standard's lower atmosphere [0, 86000] m (geometric)")]
    OutOfRange { altitude_m: f64 },
}

/// Geopotential altitude H [m'] of a geometric altitude z [m], eq. (18) with Γ = 1 m'/m:
/// H = r0·z / (r0 + z).
#[inline]
pub const fn geopotential_altitude(z_m: f64) -> f64 {
    EARTH_RADIUS_M * z_m / (EARTH_RADIUS_M + z_m)
}

/// Geometric altitude z [m] of a geopotential altitude H [m'] (eq. 18 inverted):
/// z = r0·H / (r0 − H).
#[inline]
pub const fn geometric_altitude(h_m: f64) -> f64 {
    EARTH_RADIUS_M * h_m / (EARTH_RADIUS_M - h_m)
}

/// M/M0 at geometric altitude z [m]: 1 up to 80 km, Table 8 interpolated linearly between
/// 80 and 86 km, held at the 86 km value above. NaN propagates.
pub fn molecular_weight_ratio(z_m: f64) -> f64 {
    if z_m.is_nan() {
        return f64::NAN;
    }
    if z_m <= MOLECULAR_WEIGHT_VARIATION_START_M {
        return 1.0;
    }
    let s = (z_m - MOLECULAR_WEIGHT_VARIATION_START_M) / MOLECULAR_WEIGHT_TABLE_STEP_M;
    let last = MOLECULAR_WEIGHT_RATIO.len() - 1;
    if s >= last as f64 {
        return MOLECULAR_WEIGHT_RATIO[last];
    }
    let i = (s.floor() as usize).min(last - 1);
    let w = s - i as f64;
    MOLECULAR_WEIGHT_RATIO[i] + w * (MOLECULAR_WEIGHT_RATIO[i + 1] - MOLECULAR_WEIGHT_RATIO[i])
}

/// Molecular-scale temperature T_M,b [K] and pressure P_b [Pa] at the base of each layer
/// b = 0 … 7, obtained by chaining eqs. (23) and (33a)/(33b) upward from T0, P0.
#[derive(Debug, Clone, Copy)]
struct LayerBases {
    temperature_k: [f64; LAYER_COUNT + 1],
    pressure_pa: [f64; LAYER_COUNT + 1],
}

/// g0·M0/R* [K/m'], the hydrostatic constant of eqs. (33a)/(33b).
const GMR: f64 = G0_M_S2 * M0_KG_KMOL / R_STAR_J_KMOL_K;

static BASES: LazyLock<LayerBases> = LazyLock::new(|| {
    let mut temperature_k = [0.0; LAYER_COUNT + 1];
    let mut pressure_pa = [0.0; LAYER_COUNT + 1];
    temperature_k[0] = T0_K;
    pressure_pa[0] = P0_PA;
    for b in 0..LAYER_COUNT {
        let dh = LAYER_BASE_GEOPOTENTIAL_M[b + 1] - LAYER_BASE_GEOPOTENTIAL_M[b];
        let (t, p) = layer_state(
            temperature_k[b],
            pressure_pa[b],
            LAYER_LAPSE_RATE_K_PER_M[b],
            dh,
        );
        temperature_k[b + 1] = t;
        pressure_pa[b + 1] = p;
    }
    LayerBases {
        temperature_k,
        pressure_pa,
    }
});

/// T_M and P at height `dh` [m'] above a layer base with T_M,b, P_b and gradient L_M,b.
/// Eq. (23): T_M = T_M,b + L_M,b·(H − H_b).
/// Eq. (33a), L_M,b ≠ 0: P = P_b·[T_M,b / T_M]^(g0·M0/(R*·L_M,b)).
/// Eq. (33b), L_M,b = 0: P = P_b·exp(−g0·M0·(H − H_b)/(R*·T_M,b)).
#[inline]
fn layer_state(t_base: f64, p_base: f64, lapse: f64, dh: f64) -> (f64, f64) {
    if lapse == 0.0 {
        (t_base, p_base * (-GMR * dh / t_base).exp())
    } else {
        let t = t_base + lapse * dh;
        (t, p_base * (t_base / t).powf(GMR / lapse))
    }
}

/// Layer index b (0 … 6) containing geopotential altitude H: H_b ≤ H < H_{b+1}, with the top
/// layer extended to include 86 km geometric (H = 84 852.05 m', a few cm above H_7 = 84 852 m',
/// which the standard rounds to 86 km).
#[inline]
fn layer_of(h_m: f64) -> usize {
    let mut b = 0;
    while b + 1 < LAYER_COUNT && h_m >= LAYER_BASE_GEOPOTENTIAL_M[b + 1] {
        b += 1;
    }
    b
}

/// Molecular-scale temperature T_M,b [K] at each layer base b = 0 … 7, computed from Table 4.
pub fn layer_base_temperatures_k() -> [f64; LAYER_COUNT + 1] {
    BASES.temperature_k
}

/// Pressure P_b [Pa] at each layer base b = 0 … 7, chained from P0 through eqs. (33a)/(33b).
pub fn layer_base_pressures_pa() -> [f64; LAYER_COUNT + 1] {
    BASES.pressure_pa
}

/// The U.S. Standard Atmosphere 1976 at geometric altitude `altitude_m` ∈ [0, 86 000] m.
///
/// Errors: [`AtmosphereError::NonFinite`] for NaN/±∞, [`AtmosphereError::OutOfRange`] outside
/// [0, 86 000] m (both ends included; no tolerance, the model never extrapolates).
pub fn us76(altitude_m: f64) -> Result<Us76, AtmosphereError> {
    if !altitude_m.is_finite() {
        return Err(AtmosphereError::NonFinite { altitude_m });
    }
    if !(ALTITUDE_MIN_M..=ALTITUDE_MAX_M).contains(&altitude_m) {
        return Err(AtmosphereError::OutOfRange { altitude_m });
    }
    let h = geopotential_altitude(altitude_m);
    let b = layer_of(h);
    let bases = &*BASES;
    let (t_m, p) = layer_state(
        bases.temperature_k[b],
        bases.pressure_pa[b],
        LAYER_LAPSE_RATE_K_PER_M[b],
        h - LAYER_BASE_GEOPOTENTIAL_M[b],
    );
    let density = p * M0_KG_KMOL / (R_STAR_J_KMOL_K * t_m);
    let speed_of_sound = (GAMMA * R_STAR_J_KMOL_K * t_m / M0_KG_KMOL).sqrt();
    Ok(Us76 {
        temperature_k: t_m * molecular_weight_ratio(altitude_m),
        pressure_pa: p,
        density_kg_m3: density,
        speed_of_sound_mps: speed_of_sound,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geopotential_and_geometric_altitude_are_inverse() {
        for k in 0..=86 {
            let z = k as f64 * 1000.0;
            let back = geometric_altitude(geopotential_altitude(z));
            assert!((back - z).abs() < 1e-8, "{z} -> {back}");
        }
    }

    #[test]
    fn layer_base_temperatures_follow_table_4() {
        // Table 4: T_M,b = 288.15, 216.65, 216.65, 228.65, 270.65, 270.65, 214.65, 186.946 K.
        let want = [
            288.15, 216.65, 216.65, 228.65, 270.65, 270.65, 214.65, 186.946,
        ];
        for (got, want) in layer_base_temperatures_k().iter().zip(want) {
            assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        }
    }

    #[test]
    fn layer_of_picks_the_layer_whose_base_is_at_or_below() {
        assert_eq!(layer_of(0.0), 0);
        assert_eq!(layer_of(10_999.999), 0);
        assert_eq!(layer_of(11_000.0), 1);
        assert_eq!(layer_of(84_852.046), 6);
    }

    #[test]
    fn molecular_weight_ratio_interpolates_table_8() {
        assert_eq!(molecular_weight_ratio(79_999.0), 1.0);
        assert_eq!(molecular_weight_ratio(86_000.0), 0.999579);
        assert_eq!(molecular_weight_ratio(90_000.0), 0.999579);
        let mid = molecular_weight_ratio(80_250.0);
        assert!((mid - 0.999998).abs() < 1e-12);
        assert!(molecular_weight_ratio(f64::NAN).is_nan());
    }
}
