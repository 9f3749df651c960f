//! The vehicle: scalars, limits and mission from `vehicle.toml`, the four coefficient
//! tables and the atmosphere. The default vehicle (GHAME3-class TBCC, `data/README.md`
//! gives every source) is compiled into the crate; a user's vehicle loads from a folder
//! or a `vehicle.toml` path with the same layout.

use crate::atmosphere::Atmosphere;
use crate::error::ModelError;
use crate::tables::Table2;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Path constraints of Table 2 and the tables' validity range, SI with angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub alpha_min_rad: f64,
    pub alpha_max_rad: f64,
    pub alpha_rate_min_rad_s: f64,
    pub alpha_rate_max_rad_s: f64,
    pub throttle_min: f64,
    pub throttle_max: f64,
    pub throttle_rate_min_per_s: f64,
    pub throttle_rate_max_per_s: f64,
    pub q_max_pa: f64,
    pub mach_min: f64,
    pub mach_max: f64,
}

/// Boundary conditions of Table 1 (SI, radians). The initial mass is [`Vehicle::m0`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mission {
    pub h0_m: f64,
    pub v0_mps: f64,
    pub theta0_rad: f64,
    pub s0_m: f64,
    pub hf_m: f64,
    pub mach_f: f64,
    pub theta_f_rad: f64,
}

/// Everything the physics needs to know about the vehicle and its environment.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Take-off mass m0 [kg]; also the mass unit of the nondimensionalisation.
    pub m0: f64,
    /// Aerodynamic reference area S_ref [m²] (2).
    pub s_ref: f64,
    /// Engine capture area S_c [m²] (1)(3).
    pub s_c: f64,
    /// Scale coefficient K_s (fuel/air mass ratio) (1)(3).
    pub k_s: f64,
    /// Earth radius R_e [m].
    pub earth_radius: f64,
    /// Standard gravity G0 [m/s²].
    pub g0: f64,
    pub atmosphere: Atmosphere,
    pub cl: Table2,
    pub cd: Table2,
    pub ca: Table2,
    pub isp: Table2,
    pub limits: Limits,
    pub mission: Mission,
    /// Where the vehicle came from (a path, or `<default vehicle>`).
    pub source: PathBuf,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleFile {
    vehicle: VehicleSection,
    environment: EnvironmentSection,
    tables: TablesSection,
    limits: LimitsSection,
    mission: MissionSection,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleSection {
    m0: f64,
    s_ref: f64,
    s_c: f64,
    k_s: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvironmentSection {
    earth_radius: f64,
    g0: f64,
    atmosphere: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TablesSection {
    cl: String,
    cd: String,
    ca: String,
    isp: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsSection {
    alpha_min_deg: f64,
    alpha_max_deg: f64,
    alpha_rate_min_deg_s: f64,
    alpha_rate_max_deg_s: f64,
    phi_min: f64,
    phi_max: f64,
    phi_rate_min: f64,
    phi_rate_max: f64,
    q_max: f64,
    mach_min: f64,
    mach_max: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MissionSection {
    h0: f64,
    v0: f64,
    theta0_deg: f64,
    s0: f64,
    hf: f64,
    mach_f: f64,
    theta_f_deg: f64,
}

const DEFAULT_TOML: &str = include_str!("../data/vehicle.toml");
const DEFAULT_FILES: [(&str, &str); 5] = [
    (
        "atmosphere_us76.csv",
        include_str!("../data/atmosphere_us76.csv"),
    ),
    ("cl.csv", include_str!("../data/cl.csv")),
    ("cd.csv", include_str!("../data/cd.csv")),
    ("ca.csv", include_str!("../data/ca.csv")),
    ("isp.csv", include_str!("../data/isp.csv")),
];

/// The line (1-based) of `key = ...` inside `[section]` of a TOML text, for error messages.
pub fn toml_key_line(text: &str, section: &str, key: &str) -> usize {
    let mut in_section = section.is_empty();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('[') {
            let name = line.trim_start_matches('[').split(']').next().unwrap_or("");
            in_section = name.trim() == section;
            continue;
        }
        if in_section {
            if let Some((k, _)) = line.split_once('=') {
                if k.trim() == key {
                    return i + 1;
                }
            }
        }
    }
    0
}

impl Vehicle {
    /// Local gravity g = G0 (R_e / (R_e + h))² [m/s²] at altitude h [m], as in (1).
    #[inline]
    pub fn gravity<D: crate::Scalar>(&self, h: D) -> D {
        let r = (h + self.earth_radius).recip() * self.earth_radius;
        r * r * self.g0
    }

    /// The default vehicle of the paper's case (data compiled into the crate).
    pub fn default_vehicle() -> Self {
        let resolve = |name: &str| -> Result<(PathBuf, String), ModelError> {
            DEFAULT_FILES
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(n, text)| {
                    (
                        PathBuf::from(format!("<default vehicle>/{n}")),
                        text.to_string(),
                    )
                })
                .ok_or_else(|| ModelError::Io {
                    file: PathBuf::from(name),
                    error: std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "not part of the default vehicle",
                    ),
                })
        };
        Self::from_text(
            Path::new("<default vehicle>/vehicle.toml"),
            DEFAULT_TOML,
            resolve,
        )
        .expect("the default vehicle data compiled into the crate is valid (tested)")
    }

    /// Load a vehicle from a folder holding `vehicle.toml`, or from the path of a TOML file;
    /// table paths in it are relative to the TOML file's folder.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let toml_path = if path.is_dir() {
            path.join("vehicle.toml")
        } else {
            path.to_path_buf()
        };
        let text = std::fs::read_to_string(&toml_path).map_err(|error| ModelError::Io {
            file: toml_path.clone(),
            error,
        })?;
        let dir = toml_path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let resolve = |name: &str| -> Result<(PathBuf, String), ModelError> {
            let file = dir.join(name);
            let text = std::fs::read_to_string(&file).map_err(|error| ModelError::Io {
                file: file.clone(),
                error,
            })?;
            Ok((file, text))
        };
        Self::from_text(&toml_path, &text, resolve)
    }

    /// Build a vehicle from the text of its TOML file and a resolver for the files it names.
    pub fn from_text(
        toml_path: &Path,
        text: &str,
        resolve: impl Fn(&str) -> Result<(PathBuf, String), ModelError>,
    ) -> Result<Self, ModelError> {
        let parsed: VehicleFile = toml::from_str(text).map_err(|e| ModelError::Parse {
            file: toml_path.to_path_buf(),
            message: e.to_string(),
        })?;
        let check =
            |section: &str, key: &str, ok: bool, message: String| -> Result<(), ModelError> {
                if ok {
                    Ok(())
                } else {
                    Err(ModelError::Config {
                        file: toml_path.to_path_buf(),
                        line: toml_key_line(text, section, key),
                        key: format!("{section}.{key}"),
                        message,
                    })
                }
            };
        let positive = |section: &str, key: &str, v: f64| {
            check(
                section,
                key,
                v.is_finite() && v > 0.0,
                format!("must be a positive number, found {v}"),
            )
        };
        let v = &parsed.vehicle;
        positive("vehicle", "m0", v.m0)?;
        positive("vehicle", "s_ref", v.s_ref)?;
        positive("vehicle", "s_c", v.s_c)?;
        positive("vehicle", "k_s", v.k_s)?;
        let e = &parsed.environment;
        positive("environment", "earth_radius", e.earth_radius)?;
        positive("environment", "g0", e.g0)?;
        let l = &parsed.limits;
        let ordered = |lo_key: &str, hi_key: &str, lo: f64, hi: f64| {
            check(
                "limits",
                hi_key,
                lo.is_finite() && hi.is_finite() && lo < hi,
                format!("must exceed `{lo_key}` ({lo}), found {hi}"),
            )
        };
        ordered(
            "alpha_min_deg",
            "alpha_max_deg",
            l.alpha_min_deg,
            l.alpha_max_deg,
        )?;
        ordered(
            "alpha_rate_min_deg_s",
            "alpha_rate_max_deg_s",
            l.alpha_rate_min_deg_s,
            l.alpha_rate_max_deg_s,
        )?;
        ordered("phi_min", "phi_max", l.phi_min, l.phi_max)?;
        ordered(
            "phi_rate_min",
            "phi_rate_max",
            l.phi_rate_min,
            l.phi_rate_max,
        )?;
        ordered("mach_min", "mach_max", l.mach_min, l.mach_max)?;
        check(
            "limits",
            "phi_min",
            l.phi_min >= 0.0,
            format!("throttle cannot be negative, found {}", l.phi_min),
        )?;
        positive("limits", "q_max", l.q_max)?;
        let m = &parsed.mission;
        for (key, val) in [
            ("h0", m.h0),
            ("v0", m.v0),
            ("theta0_deg", m.theta0_deg),
            ("s0", m.s0),
            ("hf", m.hf),
            ("mach_f", m.mach_f),
            ("theta_f_deg", m.theta_f_deg),
        ] {
            check(
                "mission",
                key,
                val.is_finite(),
                format!("must be finite, found {val}"),
            )?;
        }
        positive("mission", "v0", m.v0)?;
        check(
            "mission",
            "theta0_deg",
            m.theta0_deg.abs() < 90.0,
            format!("must be within (-90, 90) deg, found {}", m.theta0_deg),
        )?;
        check(
            "mission",
            "theta_f_deg",
            m.theta_f_deg.abs() < 90.0,
            format!("must be within (-90, 90) deg, found {}", m.theta_f_deg),
        )?;
        check(
            "mission",
            "mach_f",
            m.mach_f > l.mach_min && m.mach_f <= l.mach_max,
            format!(
                "must lie within the tables' Mach range ({}, {}], found {}",
                l.mach_min, l.mach_max, m.mach_f
            ),
        )?;

        let (atm_file, atm_text) = resolve(&e.atmosphere)?;
        let atmosphere = Atmosphere::parse(&atm_file, &atm_text)?;
        let (h_lo, h_hi) = atmosphere.range_m();
        for (key, h) in [("h0", m.h0), ("hf", m.hf)] {
            check(
                "mission",
                key,
                h >= h_lo && h <= h_hi,
                format!("altitude {h} m is outside the atmosphere table [{h_lo}, {h_hi}] m"),
            )?;
        }
        let table = |name: &str, file: &str, col: &str| -> Result<Table2, ModelError> {
            let (path, text) = resolve(file)?;
            Table2::parse(name, &path, &text, col)
        };
        let deg = std::f64::consts::PI / 180.0;
        Ok(Vehicle {
            m0: v.m0,
            s_ref: v.s_ref,
            s_c: v.s_c,
            k_s: v.k_s,
            earth_radius: e.earth_radius,
            g0: e.g0,
            cl: table("cl", &parsed.tables.cl, "alpha_deg")?,
            cd: table("cd", &parsed.tables.cd, "alpha_deg")?,
            ca: table("ca", &parsed.tables.ca, "alpha_deg")?,
            isp: table("isp", &parsed.tables.isp, "phi")?,
            atmosphere,
            limits: Limits {
                alpha_min_rad: l.alpha_min_deg * deg,
                alpha_max_rad: l.alpha_max_deg * deg,
                alpha_rate_min_rad_s: l.alpha_rate_min_deg_s * deg,
                alpha_rate_max_rad_s: l.alpha_rate_max_deg_s * deg,
                throttle_min: l.phi_min,
                throttle_max: l.phi_max,
                throttle_rate_min_per_s: l.phi_rate_min,
                throttle_rate_max_per_s: l.phi_rate_max,
                q_max_pa: l.q_max,
                mach_min: l.mach_min,
                mach_max: l.mach_max,
            },
            mission: Mission {
                h0_m: m.h0,
                v0_mps: m.v0,
                theta0_rad: m.theta0_deg * deg,
                s0_m: m.s0,
                hf_m: m.hf,
                mach_f: m.mach_f,
                theta_f_rad: m.theta_f_deg * deg,
            },
            source: toml_path.to_path_buf(),
        })
    }

    /// Terminal velocity of Table 1: Mach_f times the speed of sound at h_f [m/s].
    pub fn terminal_velocity_mps(&self) -> f64 {
        self.mission.mach_f * self.atmosphere.speed_of_sound(self.mission.hf_m)
    }
}
