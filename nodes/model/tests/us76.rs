//! Tests of the U.S. Standard Atmosphere 1976 (`ascent_model::us76`) against published
//! tables, for continuity at the layer boundaries, against the project's tabulated file and
//! for its domain errors.
//!
//! Run with `cargo test -p ascent-model --test us76 -- --nocapture` to see the comparison
//! table.
//!
//! ## Where the published numbers come from (only numbers were taken, no code)
//!
//! * **[T1]** NOAA-S/T 76-1562, *U.S. Standard Atmosphere, 1976*, Part 4, Table I
//!   ("Temperature, pressure, and density for geometric altitudes, metric units"), as printed
//!   (T in K, P in mb = 100 Pa, ρ in kg/m³). The rows 0–85 km with their document pages 53–67
//!   were read from a public transcription of the printed table (a golden-data generator
//!   script of a public flight-dynamics project, found through the code index, which checks
//!   each transcribed row against the defining equations and records its document page); the
//!   86 km row (doc. p. 68; pp. 83–88 of the NTRS 19770009539 scan) from a second, independent
//!   public transcription (the USSA-1976 test suite of a public `rocketforge` project, which
//!   reads it from the same scan). Table I prints five figures for P and ρ below 86 km.
//!   Between 80 and 86 km the printed temperature is the T_M-based one (188.893 K at 85 km),
//!   at 86 km the kinetic 186.87 K; the test compares like with like (see `Temp`).
//! * **[ICAO]** ICAO Doc 7488/3, *Manual of the ICAO Standard Atmosphere (extended to 80 km)*,
//!   whose tables below 80 km geopotential follow the same defining constants and temperature
//!   profile as the 1976 standard, at the geometric equivalents of the layer boundaries
//!   11, 20, 32, 47, 51, 71 km' (11 019, 20 063, 32 162, 47 350, 51 412, 71 802 m) and at
//!   81 020 m (80 km'), six figures, as reproduced in the test data of the `ambiance` Python
//!   package (airinnova/ambiance, `tests/table_data.py`). ICAO ignores the molecular-weight
//!   variation, so its 81 020 m temperature is T_M.
//! * **[PDAS]** speed of sound at the [T1] altitudes: the table "Atmosphere to 86 km by 2 km
//!   (SI units)" of R. L. Carmichael's Public Domain Aeronautical Software (atmtabs, pdas.com),
//!   as reproduced in the test suite of the `fluids` Python package (CalebBell/fluids,
//!   `tests/test_atmosphere.py`), and the [ICAO] values at 1, 11, 15 and 25 km. (No public
//!   transcription of the 1976 standard's Table III, which prints the speed of sound, was
//!   found; these two tables print C_s to 0.01 m/s and 0.001 m/s.)

use ascent_model::us76::{
    molecular_weight_ratio, us76, AtmosphereError, Us76, ALTITUDE_MAX_M, ALTITUDE_MIN_M,
    LAYER_BASE_GEOMETRIC_M, LAYER_BASE_GEOPOTENTIAL_M,
};

/// Which temperature a published row prints.
#[derive(Clone, Copy, Debug)]
enum Temp {
    /// Kinetic temperature T (equal to T_M below 80 km).
    Kinetic(f64),
    /// Molecular-scale temperature T_M (Table I between 80 and 86 km, ICAO above 80 km').
    Molecular(f64),
}

#[derive(Clone, Copy, Debug)]
struct Published {
    z_m: f64,
    temperature: Temp,
    pressure_pa: f64,
    density_kg_m3: f64,
    speed_of_sound_mps: Option<f64>,
    source: &'static str,
}

const MB: f64 = 100.0;

fn published() -> Vec<Published> {
    use Temp::*;
    let row =
        |z_m, temperature, pressure_pa, density_kg_m3, speed_of_sound_mps, source| Published {
            z_m,
            temperature,
            pressure_pa,
            density_kg_m3,
            speed_of_sound_mps,
            source,
        };
    let icao = |h: f64| ascent_model::us76::geometric_altitude(h);
    vec![
        // [T1] Table I (geometric), as printed; speed of sound from [PDAS] / [ICAO].
        row(
            0.0,
            Kinetic(288.150),
            1.01325e3 * MB,
            1.2250e0,
            Some(340.29),
            "T1 p.53, a PDAS",
        ),
        row(
            1000.0,
            Kinetic(281.651),
            8.9876e2 * MB,
            1.1117e0,
            Some(336.435),
            "T1 p.53, a ICAO",
        ),
        row(
            2000.0,
            Kinetic(275.154),
            7.9501e2 * MB,
            1.0066e0,
            Some(332.53),
            "T1 p.53, a PDAS",
        ),
        row(
            5000.0,
            Kinetic(255.676),
            5.4048e2 * MB,
            7.3643e-1,
            None,
            "T1 p.55",
        ),
        row(
            10000.0,
            Kinetic(223.252),
            2.6499e2 * MB,
            4.1351e-1,
            Some(299.53),
            "T1 p.57, a PDAS",
        ),
        row(
            11000.0,
            Kinetic(216.774),
            2.2699e2 * MB,
            3.6480e-1,
            Some(295.154),
            "T1 p.59, a ICAO",
        ),
        row(
            15000.0,
            Kinetic(216.650),
            1.2111e2 * MB,
            1.9476e-1,
            Some(295.069),
            "T1 p.59, a ICAO",
        ),
        row(
            20000.0,
            Kinetic(216.650),
            5.5293e1 * MB,
            8.8910e-2,
            Some(295.07),
            "T1 p.61, a PDAS",
        ),
        row(
            25000.0,
            Kinetic(221.552),
            2.5492e1 * MB,
            4.0084e-2,
            Some(298.389),
            "T1 p.61, a ICAO",
        ),
        row(
            30000.0,
            Kinetic(226.509),
            1.1970e1 * MB,
            1.8410e-2,
            Some(301.71),
            "T1 p.63, a PDAS",
        ),
        row(
            32000.0,
            Kinetic(228.490),
            8.8906e0 * MB,
            1.3555e-2,
            Some(303.02),
            "T1 p.63, a PDAS",
        ),
        row(
            36000.0,
            Kinetic(239.282),
            4.9852e0 * MB,
            7.2579e-3,
            Some(310.10),
            "T1 p.63, a PDAS",
        ),
        row(
            40000.0,
            Kinetic(250.350),
            2.8714e0 * MB,
            3.9957e-3,
            Some(317.19),
            "T1 p.65, a PDAS",
        ),
        row(
            45000.0,
            Kinetic(264.164),
            1.4910e0 * MB,
            1.9663e-3,
            None,
            "T1 p.65",
        ),
        row(
            47400.0,
            Kinetic(270.650),
            1.1022e0 * MB,
            1.4187e-3,
            None,
            "T1 p.65",
        ),
        row(
            50000.0,
            Kinetic(270.650),
            7.9779e-1 * MB,
            1.0269e-3,
            Some(329.80),
            "T1 p.65, a PDAS",
        ),
        row(
            55000.0,
            Kinetic(260.771),
            4.2525e-1 * MB,
            5.6810e-4,
            None,
            "T1 p.65",
        ),
        row(
            60000.0,
            Kinetic(247.021),
            2.1958e-1 * MB,
            3.0968e-4,
            Some(315.07),
            "T1 p.67, a PDAS",
        ),
        row(
            65000.0,
            Kinetic(233.292),
            1.0929e-1 * MB,
            1.6321e-4,
            None,
            "T1 p.67",
        ),
        row(
            70000.0,
            Kinetic(219.585),
            5.2209e-2 * MB,
            8.2829e-5,
            Some(297.06),
            "T1 p.67, a PDAS",
        ),
        row(
            75000.0,
            Kinetic(208.399),
            2.3881e-2 * MB,
            3.9921e-5,
            None,
            "T1 p.67",
        ),
        row(
            80000.0,
            Kinetic(198.639),
            1.0524e-2 * MB,
            1.8458e-5,
            Some(282.54),
            "T1 p.67, a PDAS",
        ),
        row(
            85000.0,
            Molecular(188.893),
            4.4568e-3 * MB,
            8.2196e-6,
            None,
            "T1 p.67 (T_M)",
        ),
        row(
            86000.0,
            Kinetic(186.87),
            3.7338e-3 * MB,
            6.958e-6,
            Some(274.10),
            "T1 p.68, a PDAS",
        ),
        // [ICAO] Doc 7488/3 rows tabulated at geopotential H = 11, 20, 32, 47, 51, 71, 80 km'
        // (printed geometric equivalents 11 019, 20 063, 32 162, 47 350, 51 412, 71 802 and
        // 81 020 m), evaluated at z(H) so that the metre rounding of the printed z is not
        // charged to the model.
        row(
            icao(11_000.0),
            Kinetic(216.650),
            2.26320e4,
            3.63918e-1,
            Some(295.069),
            "ICAO H=11 km'",
        ),
        row(
            icao(20_000.0),
            Kinetic(216.650),
            5.47487e3,
            8.80345e-2,
            Some(295.069),
            "ICAO H=20 km'",
        ),
        row(
            icao(32_000.0),
            Kinetic(228.650),
            8.68014e2,
            1.32249e-2,
            Some(303.131),
            "ICAO H=32 km'",
        ),
        row(
            icao(47_000.0),
            Kinetic(270.650),
            1.10906e2,
            1.42752e-3,
            Some(329.799),
            "ICAO H=47 km'",
        ),
        row(
            icao(51_000.0),
            Kinetic(270.650),
            6.69384e1,
            8.61600e-4,
            Some(329.799),
            "ICAO H=51 km'",
        ),
        row(
            icao(71_000.0),
            Kinetic(214.650),
            3.95639e0,
            6.42105e-5,
            Some(293.704),
            "ICAO H=71 km'",
        ),
        row(
            icao(80_000.0),
            Molecular(196.650),
            8.86272e-1,
            1.57004e-5,
            Some(281.120),
            "ICAO H=80 km' (T_M)",
        ),
    ]
}

fn at(z: f64) -> Us76 {
    us76(z).unwrap_or_else(|e| panic!("us76({z}) failed: {e}"))
}

/// T_M = T / (M/M0).
fn molecular_temperature(z: f64) -> f64 {
    at(z).temperature_k / molecular_weight_ratio(z)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn us76_matches_the_published_tables() {
    let rows = published();
    assert!(rows.len() >= 12);
    println!();
    println!(
        "{:>8} | {:>12} {:>12} {:>9} | {:>8} {:>9} {:>7} | {:>9} | {:>8} {:>8} {:>6} | source",
        "z [m]",
        "rho pub",
        "rho ours",
        "rel err",
        "T pub",
        "T ours",
        "dT",
        "p rel err",
        "a pub",
        "a ours",
        "da"
    );
    let mut failures = Vec::new();
    let (mut worst_rho, mut worst_p, mut worst_t, mut worst_a) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for r in &rows {
        let s = at(r.z_m);
        let (t_pub, t_ours) = match r.temperature {
            Temp::Kinetic(t) => (t, s.temperature_k),
            Temp::Molecular(t) => (t, molecular_temperature(r.z_m)),
        };
        let e_rho = rel(s.density_kg_m3, r.density_kg_m3);
        let e_p = rel(s.pressure_pa, r.pressure_pa);
        let d_t = t_ours - t_pub;
        let d_a = r.speed_of_sound_mps.map(|a| s.speed_of_sound_mps - a);
        println!(
            "{:>8.0} | {:>12.5e} {:>12.5e} {:>9.2e} | {:>8.3} {:>9.4} {:>7.4} | {:>9.2e} | {:>8} {:>8.3} {:>6} | {}",
            r.z_m,
            r.density_kg_m3,
            s.density_kg_m3,
            e_rho,
            t_pub,
            t_ours,
            d_t,
            e_p,
            r.speed_of_sound_mps.map_or("-".to_string(), |a| format!("{a:.3}")),
            s.speed_of_sound_mps,
            d_a.map_or("-".to_string(), |d| format!("{d:.3}")),
            r.source
        );
        worst_rho = worst_rho.max(e_rho);
        worst_p = worst_p.max(e_p);
        worst_t = worst_t.max(d_t.abs());
        if let Some(d) = d_a {
            worst_a = worst_a.max(d.abs());
            if d.abs() > 0.1 {
                failures.push(format!("z={}: speed of sound off by {d} m/s", r.z_m));
            }
        }
        if d_t.abs() > 0.01 {
            failures.push(format!("z={}: temperature off by {d_t} K", r.z_m));
        }
        if e_p > 1e-3 {
            failures.push(format!("z={}: pressure off by {e_p:e}", r.z_m));
        }
        if e_rho > 1e-3 {
            failures.push(format!("z={}: density off by {e_rho:e}", r.z_m));
        }
    }
    println!(
        "worst: rho {worst_rho:.2e} rel, p {worst_p:.2e} rel, T {worst_t:.4} K, a {worst_a:.3} m/s \
         (limits 1e-3, 1e-3, 0.01 K, 0.1 m/s)"
    );
    assert!(failures.is_empty(), "{failures:#?}");
    // The rows cover every layer (b = 0 … 6) and its boundaries.
    for b in 0..7 {
        let (lo, hi) = (LAYER_BASE_GEOMETRIC_M[b], LAYER_BASE_GEOMETRIC_M[b + 1]);
        assert!(
            rows.iter().any(|r| r.z_m >= lo && r.z_m <= hi),
            "no row in layer {b}"
        );
    }
}

#[test]
fn temperature_at_86_km_is_the_standards_t7() {
    // The standard's 86 km temperature T7 = 186.8673 K (kinetic; T_M = 186.946 K, Table 4
    // with M7/M0 = 0.999579, Table 8).
    let s = at(86_000.0);
    assert!(
        (s.temperature_k - 186.8673).abs() < 2e-4,
        "{}",
        s.temperature_k
    );
    assert!((molecular_temperature(86_000.0) - 186.946).abs() < 1e-3);
    // Speed of sound and density follow T_M (eqs. 50, 42), identical to γR*T/M and P·M/(R*T).
    let m = 28.9644 * molecular_weight_ratio(86_000.0);
    let a = (1.4 * 8314.32 * s.temperature_k / m).sqrt();
    assert!((a - s.speed_of_sound_mps).abs() < 1e-9);
    let rho = s.pressure_pa * m / (8314.32 * s.temperature_k);
    assert!(rel(rho, s.density_kg_m3) < 1e-12);
}

#[test]
fn layer_boundary_constants_are_the_standards() {
    assert_eq!(
        LAYER_BASE_GEOPOTENTIAL_M,
        [0.0, 11e3, 20e3, 32e3, 47e3, 51e3, 71e3, 84_852.0]
    );
    // Geometric equivalents as tabulated (rounded to the metre) by ICAO Doc 7488/3 and as the
    // standard's "86 km".
    let tabulated = [
        0.0, 11_019.0, 20_063.0, 32_162.0, 47_350.0, 51_412.0, 71_802.0, 86_000.0,
    ];
    for (z, t) in LAYER_BASE_GEOMETRIC_M.iter().zip(tabulated) {
        assert!((z - t).abs() < 0.6, "{z} vs {t}");
    }
    assert_eq!((ALTITUDE_MIN_M, ALTITUDE_MAX_M), (0.0, 86_000.0));
}

/// Relative agreement of two states in T, p, ρ and a.
fn assert_states_agree(a: &Us76, b: &Us76, tol: f64, what: &str) {
    for (name, x, y) in [
        ("T", a.temperature_k, b.temperature_k),
        ("p", a.pressure_pa, b.pressure_pa),
        ("rho", a.density_kg_m3, b.density_kg_m3),
        ("a", a.speed_of_sound_mps, b.speed_of_sound_mps),
    ] {
        assert!(
            rel(x, y) < tol,
            "{what}: {name} {x} vs {y} (rel {:e})",
            rel(x, y)
        );
    }
}

#[test]
fn us76_is_continuous_across_every_layer_boundary() {
    let eps = 1e-6;
    // The six interior temperature-layer boundaries (geometric equivalents of 11 … 71 km'),
    // plus 80 km and the Table 8 nodes, where T = T_M·M/M0 has kinks.
    let mut boundaries: Vec<f64> = LAYER_BASE_GEOMETRIC_M[1..7].to_vec();
    boundaries.extend((0..12).map(|k| 80_000.0 + 500.0 * k as f64));
    for &z in &boundaries {
        let below = at(z - eps);
        let above = at(z + eps);
        let on = at(z);
        assert_states_agree(&below, &above, 1e-9, &format!("z = {z} ± {eps}"));
        assert_states_agree(&below, &on, 1e-9, &format!("z = {z} − {eps} vs z"));
    }
    // The geometric layer bases map back onto the geopotential ones.
    for (z, h) in LAYER_BASE_GEOMETRIC_M.iter().zip(LAYER_BASE_GEOPOTENTIAL_M) {
        assert!((ascent_model::us76::geopotential_altitude(*z) - h).abs() < 1e-8);
    }
}

#[test]
fn us76_temperature_gradient_changes_at_the_boundaries_as_table_4_says() {
    // One-sided slopes dT/dH just below and above each boundary are the lapse rates of
    // Table 4 (geopotential), i.e. the layer is chosen right on each side.
    let lapse = [-6.5e-3, 0.0, 1.0e-3, 2.8e-3, 0.0, -2.8e-3, -2.0e-3];
    let d = 1.0; // m
    for b in 1..7 {
        let z = LAYER_BASE_GEOMETRIC_M[b];
        let h = ascent_model::us76::geopotential_altitude;
        let slope =
            |z0: f64, z1: f64| (at(z1).temperature_k - at(z0).temperature_k) / (h(z1) - h(z0));
        assert!(
            (slope(z - d, z) - lapse[b - 1]).abs() < 1e-9,
            "below boundary {b}"
        );
        assert!(
            (slope(z, z + d) - lapse[b]).abs() < 1e-9,
            "above boundary {b}"
        );
    }
}

#[test]
fn us76_pressure_and_density_decrease_monotonically() {
    let mut prev = at(0.0);
    for k in 1..=8600 {
        let s = at(k as f64 * 10.0);
        assert!(
            s.pressure_pa < prev.pressure_pa && s.density_kg_m3 < prev.density_kg_m3,
            "z = {}",
            k * 10
        );
        prev = s;
    }
}

#[test]
fn us76_agrees_with_the_project_table_file() {
    // data/atmosphere_us76.csv: h_m,T_K,p_Pa,rho_kg_m3,a_m_s every 1 km, 0–90 km, 7 digits.
    // Its T column is the molecular-scale temperature T_M (it equals the kinetic T below
    // 80 km; at 86 km the file has 186.946 K = T_M, the kinetic T is 186.867 K).
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/atmosphere_us76.csv");
    let text = std::fs::read_to_string(path).expect("read atmosphere_us76.csv");
    let mut lines = text.lines();
    assert_eq!(
        lines.next().map(str::trim),
        Some("h_m,T_K,p_Pa,rho_kg_m3,a_m_s")
    );
    let mut compared = 0;
    let (mut worst_rho, mut worst_t, mut worst_a, mut worst_p) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for line in lines.filter(|l| !l.trim().is_empty()) {
        let v: Vec<f64> = line
            .split(',')
            .map(|c| c.trim().parse().expect("number"))
            .collect();
        let (z, t, p, rho, a) = (v[0], v[1], v[2], v[3], v[4]);
        if z > 86_000.0 {
            continue;
        }
        let s = at(z);
        let t_m = molecular_temperature(z);
        worst_rho = worst_rho.max(rel(s.density_kg_m3, rho));
        worst_p = worst_p.max(rel(s.pressure_pa, p));
        worst_t = worst_t.max((t_m - t).abs());
        worst_a = worst_a.max((s.speed_of_sound_mps - a).abs());
        assert!(
            rel(s.density_kg_m3, rho) < 1e-5,
            "z={z}: rho {} vs {rho}",
            s.density_kg_m3
        );
        assert!(
            rel(s.pressure_pa, p) < 1e-5,
            "z={z}: p {} vs {p}",
            s.pressure_pa
        );
        assert!((t_m - t).abs() < 0.01, "z={z}: T_M {t_m} vs {t}");
        assert!(
            (s.speed_of_sound_mps - a).abs() < 0.01,
            "z={z}: a {} vs {a}",
            s.speed_of_sound_mps
        );
        if z < 80_000.0 {
            assert!(
                (s.temperature_k - t).abs() < 0.01,
                "z={z}: T {} vs {t}",
                s.temperature_k
            );
        }
        compared += 1;
    }
    assert_eq!(compared, 87, "rows 0..=86 km");
    println!(
        "atmosphere_us76.csv, 0–86 km ({compared} rows): worst rho {worst_rho:.2e} rel, p {worst_p:.2e} rel, \
         T_M {worst_t:.4} K, a {worst_a:.4} m/s"
    );
}

#[test]
fn us76_accepts_exactly_zero_to_86_km() {
    assert!(us76(0.0).is_ok());
    assert!(us76(-0.0).is_ok());
    assert!(us76(86_000.0).is_ok());
    assert_eq!(us76(0.0).unwrap().pressure_pa, 101_325.0);
    assert_eq!(us76(0.0).unwrap().temperature_k, 288.15);
}

#[test]
fn us76_rejects_altitudes_outside_the_range_naming_them() {
    for z in [
        -1e-9,
        -1.0,
        -5000.0,
        86_000.000_001,
        86_001.0,
        1e6,
        f64::MAX,
        f64::MIN,
    ] {
        match us76(z) {
            Err(AtmosphereError::OutOfRange { altitude_m }) => assert_eq!(altitude_m, z),
            other => panic!("us76({z}) = {other:?}, expected OutOfRange"),
        }
    }
    let msg = us76(-1.5).unwrap_err().to_string();
    assert!(msg.contains("-1.5") && msg.contains("86000"), "{msg}");
    let msg = us76(90_000.0).unwrap_err().to_string();
    assert!(msg.contains("90000"), "{msg}");
}

#[test]
fn us76_rejects_non_finite_altitudes() {
    assert!(
        matches!(us76(f64::NAN), Err(AtmosphereError::NonFinite { altitude_m }) if altitude_m.is_nan())
    );
    assert_eq!(
        us76(f64::INFINITY),
        Err(AtmosphereError::NonFinite {
            altitude_m: f64::INFINITY
        })
    );
    assert_eq!(
        us76(f64::NEG_INFINITY),
        Err(AtmosphereError::NonFinite {
            altitude_m: f64::NEG_INFINITY
        })
    );
    let msg = us76(f64::NAN).unwrap_err().to_string();
    assert!(msg.contains("NaN"), "{msg}");
}
