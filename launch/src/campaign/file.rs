//! Campaign files: TOML, validated once, with errors that name the file, line and key.
//!
//! ```toml
//! [campaign]
//! name = "table4"                  # 1-50 of [A-Za-z0-9_-]: keys ascent/campaign/<name>/...
//! base = "table4-base.toml"        # the launch file every case starts from (relative to this file)
//! cases = 200
//! seed = 1                         # same seed => same cases => same results
//! mode = "inprocess"               # or "bus": every case a full lockstep multi-process session
//! time_limit_s = 900.0             # wall time per case; past it the case is "timed out"
//!
//! [bias]                           # relative biases of the true model; default bounds: Table 4
//! density = { dist = "uniform", min = -0.30, max = 0.30 }
//! lift    = { dist = "normal", sigma = 0.15 }          # truncated to Table 4's ±30 %
//! drag    = { dist = "uniform" }                       # Table 4's bounds
//! isp     = { dist = "fixed", value = -0.05 }
//!
//! [bias_change]                    # optional: the biases change in flight, at at_s, to
//! at_s = { dist = "uniform", min = 60.0, max = 120.0 }  # these (Table 4's bounds by
//! density = { dist = "uniform" }                        # default; at_s is required)
//!
//! [noise]                          # sensor noise std devs of every case (a fresh seed per case)
//! altitude_m = 1.0
//! velocity_mps = 0.05
//!
//! [initial]                        # offset of the true initial state from Table 1's;
//! altitude_m = { dist = "uniform", min = 0.0, max = 2.0 }  # Table 1 starts on the ground:
//! velocity_mps = { dist = "normal", sigma = 1.0 }          # h0 + offset must stay >= 0,
//! path_angle_deg = { dist = "uniform", min = 0.0, max = 0.1 }   # v0 and m0 + offset > 0
//! mass_kg = { dist = "normal", sigma = 50.0, min = -150.0, max = 150.0 }
//!
//! [gains]                          # factors on the base file's gains
//! kappa_v1 = { dist = "uniform", min = 0.9, max = 1.1 }   # also kappa_v2, kappa_theta1, kappa_theta2
//! beta = { dist = "uniform", min = 0.9, max = 1.1 }       # all six ESO gains β0..β5
//!
//! [success]                        # a completed case within these |terminal errors| succeeds
//! altitude_m = 10.0
//! velocity_mps = 1.0
//! path_angle_deg = 0.1
//! ```
//!
//! A normal draw with `min`/`max` (for biases, Table 4's bounds by default) is redrawn until
//! it falls inside them.

use crate::launch_file::config_file::{self, ConfigError};
use crate::launch_file::{Launch, LaunchError};
use ascent_model::SettingError;
use ascent_plant::SensorNoise;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Longest campaign name: the cases' session names `<name>-case-NNNN-aNN` stay within 64.
pub const MAX_NAME_LEN: usize = 50;

/// Table 4 of the paper: (parameter, bound) of the relative biases, ±.
pub const TABLE4: [(&str, f64); 4] = [
    ("density", 0.30),
    ("lift", 0.30),
    ("drag", 0.30),
    ("isp", 0.05),
];

#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// Unreadable, not TOML, or a key with a bad value (file, line and key).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The base launch file is refused (its own file, line and key).
    #[error("{file}: key `campaign.base`: {error}")]
    Base { file: PathBuf, error: LaunchError },
}

/// A dispersion of one parameter.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "dist", rename_all = "lowercase", deny_unknown_fields)]
pub enum Dist {
    /// Uniform on [min, max] (biases: Table 4's bounds when absent).
    Uniform { min: Option<f64>, max: Option<f64> },
    /// Normal, redrawn until inside [min, max] when they are given (biases: Table 4's).
    Normal {
        #[serde(default)]
        mean: f64,
        sigma: f64,
        min: Option<f64>,
        max: Option<f64>,
    },
    /// Always `value`.
    Fixed { value: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CampaignMode {
    Inprocess,
    Bus,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignSection {
    pub name: String,
    pub base: PathBuf,
    pub cases: usize,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_mode")]
    pub mode: CampaignMode,
    #[serde(default = "default_time_limit")]
    pub time_limit_s: f64,
}

fn default_mode() -> CampaignMode {
    CampaignMode::Inprocess
}
fn default_time_limit() -> f64 {
    900.0
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasSection {
    pub density: Option<Dist>,
    pub lift: Option<Dist>,
    pub drag: Option<Dist>,
    pub isp: Option<Dist>,
}

/// The in-flight change of the biases ([`ascent_plant::BiasChange`]): its time and the
/// biases after it.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasChangeSection {
    pub at_s: Option<Dist>,
    pub density: Option<Dist>,
    pub lift: Option<Dist>,
    pub drag: Option<Dist>,
    pub isp: Option<Dist>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSection {
    pub altitude_m: Option<Dist>,
    pub velocity_mps: Option<Dist>,
    pub path_angle_deg: Option<Dist>,
    pub mass_kg: Option<Dist>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsSection {
    pub kappa_v1: Option<Dist>,
    pub kappa_v2: Option<Dist>,
    pub kappa_theta1: Option<Dist>,
    pub kappa_theta2: Option<Dist>,
    pub beta: Option<Dist>,
}

/// Where a campaign stands in a robustness envelope (`ascent envelope`): the family of
/// campaigns it belongs to, the family's axis (what is widened, with its unit) and its
/// level on that axis.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvelopeSection {
    pub family: String,
    pub axis: String,
    pub level: f64,
}

/// |Terminal error| bounds of a successful case.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessSection {
    #[serde(default = "ten")]
    pub altitude_m: f64,
    #[serde(default = "one")]
    pub velocity_mps: f64,
    #[serde(default = "tenth")]
    pub path_angle_deg: f64,
}

fn ten() -> f64 {
    10.0
}
fn one() -> f64 {
    1.0
}
fn tenth() -> f64 {
    0.1
}

impl Default for SuccessSection {
    fn default() -> Self {
        SuccessSection {
            altitude_m: ten(),
            velocity_mps: one(),
            path_angle_deg: tenth(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignSpec {
    pub campaign: CampaignSection,
    #[serde(default)]
    pub bias: BiasSection,
    #[serde(default)]
    pub bias_change: BiasChangeSection,
    pub noise: Option<SensorNoise>,
    #[serde(default)]
    pub initial: InitialSection,
    #[serde(default)]
    pub gains: GainsSection,
    #[serde(default)]
    pub success: SuccessSection,
    pub envelope: Option<EnvelopeSection>,
}

/// A validated campaign file with its base launch file.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub file: PathBuf,
    /// The campaign file's text (copied into the run folder).
    pub text: String,
    pub spec: CampaignSpec,
    pub base_file: PathBuf,
    pub base_text: String,
    pub base: Launch,
}

/// A dispersion resolved to what is drawn: the kind and its bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Resolved {
    Uniform {
        min: f64,
        max: f64,
    },
    Normal {
        mean: f64,
        sigma: f64,
        min: f64,
        max: f64,
    },
    Fixed(f64),
}

impl Campaign {
    pub fn load(file: &Path) -> Result<Self, CampaignError> {
        let text = config_file::read(file)?;
        Self::parse(file, &text)
    }

    pub fn parse(file: &Path, text: &str) -> Result<Self, CampaignError> {
        let spec: CampaignSpec = config_file::parse(file, text)?;
        // The checks return the file's error (file, line and key) as a `ConfigError`, small
        // beside `CampaignError` (clippy's `result_large_err`).
        let invalid = |section: &str, key: &str, message: String| -> ConfigError {
            config_file::invalid(file, text, section, key, message)
        };
        // In this order: a file with several errors reports the first of them.
        validate_campaign(&spec.campaign, &invalid)?;
        validate_success_and_noise(&spec, &invalid)?;
        // Every dispersion resolves (bounds ordered, sigma > 0, biases above -1, factors > 0).
        for (section, key, d) in spec.dispersions() {
            validate_dispersion(section, key, &d, &invalid)?;
        }
        validate_bias_change(&spec.bias_change, &invalid)?;
        if let Some(e) = &spec.envelope {
            validate_envelope(e, &invalid)?;
        }
        // The base launch file (relative to the campaign file), read and validated.
        let base_file = file
            .parent()
            .unwrap_or(Path::new("."))
            .join(&spec.campaign.base);
        let base_text = std::fs::read_to_string(&base_file).map_err(|error| {
            invalid(
                "campaign",
                "base",
                format!("cannot read {}: {error}", base_file.display()),
            )
        })?;
        let base = Launch::parse(&base_file, &base_text).map_err(|error| CampaignError::Base {
            file: file.to_path_buf(),
            error,
        })?;
        validate_initial(&spec, &base, &invalid)?;
        if base.spec.script.is_some() {
            return Err(invalid(
                "campaign",
                "base",
                format!(
                    "{} is an open-loop [script] session; a campaign flies the guidance loop",
                    base_file.display()
                ),
            )
            .into());
        }
        Ok(Campaign {
            file: file.to_path_buf(),
            text: text.to_string(),
            spec,
            base_file,
            base_text,
            base,
        })
    }
}

/// `[campaign]`: a name usable in keys and paths, a number of cases, a time limit.
fn validate_campaign(
    c: &CampaignSection,
    invalid: &dyn Fn(&str, &str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    if c.name.is_empty()
        || c.name.len() > MAX_NAME_LEN
        || !c
            .name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
    {
        return Err(invalid(
            "campaign",
            "name",
            format!(
                "`{}`: use 1 to {MAX_NAME_LEN} letters, digits, `-` and `_`",
                c.name
            ),
        ));
    }
    if c.cases == 0 || c.cases > 1_000_000 {
        return Err(invalid(
            "campaign",
            "cases",
            format!("must be within 1..=1000000, found {}", c.cases),
        ));
    }
    if !(c.time_limit_s.is_finite() && c.time_limit_s > 0.0) {
        return Err(invalid(
            "campaign",
            "time_limit_s",
            format!(
                "must be a positive number of seconds, found {}",
                c.time_limit_s
            ),
        ));
    }
    Ok(())
}

/// `[success]` bounds and `[noise]` standard deviations.
fn validate_success_and_noise(
    spec: &CampaignSpec,
    invalid: &dyn Fn(&str, &str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    let s = &spec.success;
    for (key, v) in [
        ("altitude_m", s.altitude_m),
        ("velocity_mps", s.velocity_mps),
        ("path_angle_deg", s.path_angle_deg),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                "success",
                key,
                format!("must be a positive bound, found {v}"),
            ));
        }
    }
    if let Some(n) = &spec.noise {
        for (key, v) in [
            ("altitude_m", n.altitude_m),
            ("velocity_mps", n.velocity_mps),
            ("mass_kg", n.mass_kg),
            ("range_m", n.range_m),
            ("overload_g", n.overload_g),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(
                    "noise",
                    key,
                    format!("must be a standard deviation >= 0, found {v}"),
                ));
            }
        }
    }
    Ok(())
}

/// One dispersion: it resolves, and its range keeps the quantity meaningful.
fn validate_dispersion(
    section: &str,
    key: &str,
    d: &Dist,
    invalid: &dyn Fn(&str, &str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    let r = resolve(section, key, d).map_err(|e| invalid(section, key, e.to_string()))?;
    let (lo, hi) = r.bounds();
    if matches!(section, "bias" | "bias_change") && key != "at_s" && lo <= -1.0 {
        return Err(invalid(
            section,
            key,
            format!("a relative bias must stay above -1, the range reaches {lo}"),
        ));
    }
    if section == "gains" && lo <= 0.0 {
        return Err(invalid(
            section,
            key,
            format!("a gain factor must stay positive, the range reaches {lo}"),
        ));
    }
    if section == "gains" && !hi.is_finite() {
        return Err(invalid(
            section,
            key,
            "a normal gain factor needs `max` (and `min` > 0)".into(),
        ));
    }
    if section == "gains" && matches!(r, Resolved::Normal { min, .. } if !min.is_finite()) {
        return Err(invalid(
            section,
            key,
            "a normal gain factor needs `min` > 0".into(),
        ));
    }
    Ok(())
}

/// `[envelope]`: a family usable in a file name, and a finite level.
fn validate_envelope(
    e: &EnvelopeSection,
    invalid: &dyn Fn(&str, &str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    let name_ok = !e.family.is_empty()
        && e.family.len() <= MAX_NAME_LEN
        && e.family
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_');
    if !name_ok {
        return Err(invalid(
            "envelope",
            "family",
            format!(
                "`{}`: use 1 to {MAX_NAME_LEN} letters, digits, `-` and `_`",
                e.family
            ),
        ));
    }
    if !e.level.is_finite() {
        return Err(invalid(
            "envelope",
            "level",
            format!("must be finite, found {}", e.level),
        ));
    }
    Ok(())
}

/// `[bias_change]`: a change needs its time, within the flight.
fn validate_bias_change(
    c: &BiasChangeSection,
    invalid: &dyn Fn(&str, &str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    let any = [c.density, c.lift, c.drag, c.isp]
        .iter()
        .any(Option::is_some);
    match c.at_s {
        None if any => Err(invalid(
            "bias_change",
            "at_s",
            "a change of the biases needs its time `at_s`".into(),
        )),
        Some(d) => {
            let (lo, hi) = resolve("bias_change", "at_s", &d)
                .map_err(|e| invalid("bias_change", "at_s", e.to_string()))?
                .bounds();
            if lo < 0.0 || !hi.is_finite() {
                return Err(invalid(
                    "bias_change",
                    "at_s",
                    format!("must be a flight time within [0, ∞) s, the range is [{lo}, {hi}]"),
                ));
            }
            Ok(())
        }
        None => Ok(()),
    }
}

/// `[initial]` offsets: the true initial state must stay physical.
fn validate_initial(
    spec: &CampaignSpec,
    base: &Launch,
    invalid: &dyn Fn(&str, &str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    // On or above the ground, moving, massive.
    let m = &base.vehicle.mission;
    for (key, d, floor, what) in [
        (
            "altitude_m",
            spec.initial.altitude_m,
            -m.h0_m,
            "altitude h0",
        ),
        (
            "velocity_mps",
            spec.initial.velocity_mps,
            -m.v0_mps,
            "velocity v0",
        ),
        ("mass_kg", spec.initial.mass_kg, -base.vehicle.m0, "mass m0"),
    ] {
        let Some(d) = d else { continue };
        let (lo, _) = resolve("initial", key, &d)
            .map_err(|e| invalid("initial", key, e.to_string()))?
            .bounds();
        let strict = key != "altitude_m";
        if lo < floor || (strict && lo == floor) {
            return Err(invalid(
            "initial",
            key,
            format!(
                "the offset reaches {lo}, which takes the initial {what} = {} below {} (give `min`)",
                -floor,
                if strict { "or to 0" } else { "0 (the ground)" }
            ),
        ));
        }
    }
    Ok(())
}

impl CampaignSpec {
    /// Every dispersion given: (section, key, dispersion), in the order cases draw them.
    pub fn dispersions(&self) -> Vec<(&'static str, &'static str, Dist)> {
        let b = &self.bias;
        let c = &self.bias_change;
        let i = &self.initial;
        let g = &self.gains;
        [
            ("bias", "density", b.density),
            ("bias", "lift", b.lift),
            ("bias", "drag", b.drag),
            ("bias", "isp", b.isp),
            ("initial", "altitude_m", i.altitude_m),
            ("initial", "velocity_mps", i.velocity_mps),
            ("initial", "path_angle_deg", i.path_angle_deg),
            ("initial", "mass_kg", i.mass_kg),
            ("gains", "kappa_v1", g.kappa_v1),
            ("gains", "kappa_v2", g.kappa_v2),
            ("gains", "kappa_theta1", g.kappa_theta1),
            ("gains", "kappa_theta2", g.kappa_theta2),
            ("gains", "beta", g.beta),
            ("bias_change", "at_s", c.at_s),
            ("bias_change", "density", c.density),
            ("bias_change", "lift", c.lift),
            ("bias_change", "drag", c.drag),
            ("bias_change", "isp", c.isp),
        ]
        .into_iter()
        .filter_map(|(s, k, d)| d.map(|d| (s, k, d)))
        .collect()
    }
}

impl Resolved {
    /// The range a draw can fall in.
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            Resolved::Uniform { min, max } | Resolved::Normal { min, max, .. } => (min, max),
            Resolved::Fixed(v) => (v, v),
        }
    }
}

/// The bounds a dispersion draws within: its own, or for biases Table 4's. The error's key
/// is the dispersion's own field (`min`, `sigma`, ...; `dist` for a missing pair).
pub fn resolve(section: &str, key: &str, d: &Dist) -> Result<Resolved, SettingError> {
    let table4 = matches!(section, "bias" | "bias_change")
        .then(|| TABLE4.iter().find(|(k, _)| *k == key).map(|(_, b)| *b))
        .flatten();
    let bound = |v: Option<f64>, sign: f64, what: &'static str| -> Result<f64, SettingError> {
        match (v, table4) {
            (Some(v), _) if v.is_finite() => Ok(v),
            (Some(v), _) => Err(SettingError::new(
                what,
                format!("must be finite, found {v}"),
            )),
            (None, Some(b)) => Ok(sign * b),
            (None, None) => Ok(sign * f64::INFINITY),
        }
    };
    let r = match *d {
        Dist::Uniform { min, max } => {
            let (min, max) = (bound(min, -1.0, "min")?, bound(max, 1.0, "max")?);
            if !(min.is_finite() && max.is_finite()) {
                return Err(SettingError::new(
                    "dist",
                    "= \"uniform\" needs `min` and `max`",
                ));
            }
            Resolved::Uniform { min, max }
        }
        Dist::Normal {
            mean,
            sigma,
            min,
            max,
        } => {
            if !mean.is_finite() {
                return Err(SettingError::new(
                    "mean",
                    format!("must be finite, found {mean}"),
                ));
            }
            if !(sigma.is_finite() && sigma > 0.0) {
                return Err(SettingError::new(
                    "sigma",
                    format!("must be a positive number, found {sigma}"),
                ));
            }
            let (min, max) = (bound(min, -1.0, "min")?, bound(max, 1.0, "max")?);
            if !(mean >= min && mean <= max) {
                return Err(SettingError::new(
                    "mean",
                    format!("{mean} lies outside [{min}, {max}]"),
                ));
            }
            Resolved::Normal {
                mean,
                sigma,
                min,
                max,
            }
        }
        Dist::Fixed { value } => {
            if !value.is_finite() {
                return Err(SettingError::new(
                    "value",
                    format!("must be finite, found {value}"),
                ));
            }
            Resolved::Fixed(value)
        }
    };
    let (lo, hi) = r.bounds();
    if lo > hi {
        return Err(SettingError::new(
            "min",
            format!("{lo} is above `max` {hi}"),
        ));
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("launch/paper/x.toml")
    }

    fn parse(text: &str) -> Result<Campaign, CampaignError> {
        Campaign::parse(&base_dir(), text)
    }

    const HEAD: &str = "[campaign]\nname = \"c\"\nbase = \"nominal.toml\"\ncases = 4\n";

    #[test]
    fn a_good_file_resolves_table4_bounds_by_default() {
        let c = parse(&format!(
            "{HEAD}[bias]\ndensity = {{ dist = \"uniform\" }}\nisp = {{ dist = \"normal\", sigma = 0.02 }}\n"
        ))
        .unwrap();
        let d = c.spec.dispersions();
        assert_eq!(d.len(), 2);
        assert_eq!(
            resolve("bias", "density", &d[0].2).unwrap(),
            Resolved::Uniform {
                min: -0.3,
                max: 0.3
            }
        );
        assert_eq!(
            resolve("bias", "isp", &d[1].2).unwrap(),
            Resolved::Normal {
                mean: 0.0,
                sigma: 0.02,
                min: -0.05,
                max: 0.05
            }
        );
        assert_eq!(c.spec.campaign.mode, CampaignMode::Inprocess);
    }

    #[test]
    fn a_resolve_error_carries_the_dispersions_field() {
        let normal = |mean: f64, sigma: f64| Dist::Normal {
            mean,
            sigma,
            min: None,
            max: None,
        };
        let key = |d: Dist| resolve("initial", "altitude_m", &d).unwrap_err().key;
        assert_eq!(key(normal(0.0, -1.0)), "sigma");
        assert_eq!(key(normal(f64::NAN, 1.0)), "mean");
        assert_eq!(
            key(Dist::Uniform {
                min: Some(1.0),
                max: None
            }),
            "dist"
        );
        assert_eq!(
            key(Dist::Uniform {
                min: Some(1.0),
                max: Some(0.0)
            }),
            "min"
        );
        assert_eq!(
            key(Dist::Fixed {
                value: f64::INFINITY
            }),
            "value"
        );
        let e = resolve("initial", "altitude_m", &normal(0.0, 0.0)).unwrap_err();
        assert_eq!(e.to_string(), "`sigma` must be a positive number, found 0");
    }

    fn error(text: &str) -> String {
        parse(text).map(|_| ()).unwrap_err().to_string()
    }

    #[test]
    fn bad_values_name_the_file_line_and_key() {
        let e = error(&format!(
            "{HEAD}[bias]\ndensity = {{ dist = \"uniform\", min = 0.2, max = -0.2 }}\n"
        ));
        assert!(e.contains("x.toml:6: key `bias.density`"), "{e}");
        assert!(e.contains("above `max`"), "{e}");
        let e = error(&format!(
            "{HEAD}[initial]\naltitude_m = {{ dist = \"normal\", sigma = -1.0 }}\n"
        ));
        assert!(e.contains(":6: key `initial.altitude_m`: `sigma`"), "{e}");
        let e = error(&format!(
            "{HEAD}[initial]\naltitude_m = {{ dist = \"uniform\" }}\n"
        ));
        assert!(e.contains("needs `min` and `max`"), "{e}");
        // Table 1 starts on the ground (h0 = 0): a negative altitude offset is refused.
        let e = error(&format!(
            "{HEAD}[initial]\naltitude_m = {{ dist = \"normal\", sigma = 1.0 }}\n"
        ));
        assert!(
            e.contains(":6: key `initial.altitude_m`: the offset reaches -inf"),
            "{e}"
        );
        let e = error(&format!(
            "{HEAD}[initial]\naltitude_m = {{ dist = \"uniform\", min = -1.0, max = 1.0 }}\n"
        ));
        assert!(e.contains("below 0 (the ground)"), "{e}");
        assert!(parse(&format!(
            "{HEAD}[initial]\naltitude_m = {{ dist = \"uniform\", min = 0.0, max = 1.0 }}\n"
        ))
        .is_ok());
        let e = error(&format!(
            "{HEAD}[gains]\nbeta = {{ dist = \"uniform\", min = -1.0, max = 2.0 }}\n"
        ));
        assert!(
            e.contains("key `gains.beta`: a gain factor must stay positive"),
            "{e}"
        );
        let e = error(&format!(
            "{HEAD}[bias]\n\n[bias.drag]\ndist = \"uniform\"\nmin = -1.5\nmax = 0.0\n"
        ));
        assert!(e.contains(":7: key `bias.drag`: a relative bias"), "{e}");
        let e = error(&HEAD.replace("cases = 4", "cases = 0"));
        assert!(e.contains(":4: key `campaign.cases`"), "{e}");
        let e = error(&HEAD.replace("\"c\"", "\"a/b\""));
        assert!(e.contains(":2: key `campaign.name`"), "{e}");
        let e = error(&format!("{HEAD}time_limit_s = -3.0\n"));
        assert!(e.contains(":5: key `campaign.time_limit_s`"), "{e}");
        let e = error(&format!("{HEAD}[success]\naltitude_m = 0.0\n"));
        assert!(e.contains(":6: key `success.altitude_m`"), "{e}");
    }

    #[test]
    fn unknown_keys_and_distributions_are_refused_by_the_parser() {
        let e = error(&format!(
            "{HEAD}[bias]\ndensity = {{ dist = \"cauchy\", min = 0.0 }}\n"
        ));
        assert!(e.contains("line 6") && e.contains("cauchy"), "{e}");
        let e = error(&format!(
            "{HEAD}[bias]\ndensity = {{ dist = \"normal\", sigmaa = 0.1 }}\n"
        ));
        assert!(e.contains("line 6") && e.contains("sigmaa"), "{e}");
        let e = error(&format!(
            "{HEAD}[bias]\nmach = {{ dist = \"fixed\", value = 0.1 }}\n"
        ));
        assert!(e.contains("line 6") && e.contains("mach"), "{e}");
        let e = error(&format!("{HEAD}colour = 3\n"));
        assert!(e.contains("colour"), "{e}");
    }

    #[test]
    fn a_missing_or_bad_base_is_named() {
        let e = error(&HEAD.replace("nominal.toml", "nope.toml"));
        assert!(
            e.contains(":3: key `campaign.base`: cannot read") && e.contains("nope.toml"),
            "{e}"
        );
        let e = error(&HEAD.replace("nominal.toml", "../../Cargo.toml"));
        assert!(e.contains("key `campaign.base`"), "{e}");
    }
}
