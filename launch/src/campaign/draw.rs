//! Drawing the cases: every case's dispersed values, from the campaign's seed alone, and the
//! ordinary launch file each case becomes.
//!
//! Parameter p of case i draws from its own generator, ChaCha8 seeded with
//! `seed ⊕ (p+1)·φ64` on stream i: a case does not depend on how many cases the campaign
//! has, nor on which other parameters are dispersed.

use super::file::{resolve, Campaign, CampaignMode, Resolved};
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::collections::BTreeMap;
use toml::Value;

/// One case: its number, the values drawn, and its launch file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    pub id: u64,
    /// `<campaign>-case-NNNN`.
    pub session: String,
    /// The seed of the case's sensor noise (its launch file's `[session] seed`).
    pub seed: u64,
    /// `section.key` → drawn value (biases relative, initial offsets in their units, gain
    /// factors).
    pub drawn: BTreeMap<String, f64>,
    /// The case as an ordinary launch file.
    pub launch_toml: String,
}

impl Case {
    pub fn file_name(&self) -> String {
        format!("case-{:04}.toml", self.id)
    }
}

const PHI64: u64 = 0x9E37_79B9_7F4A_7C15;

fn generator(seed: u64, param: u64, case: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (param + 1).wrapping_mul(PHI64));
    rng.set_stream(case);
    rng
}

/// One draw of a resolved dispersion.
pub fn sample(r: &Resolved, rng: &mut ChaCha8Rng) -> f64 {
    match *r {
        Resolved::Fixed(v) => v,
        Resolved::Uniform { min, max } if min == max => min,
        Resolved::Uniform { min, max } => rng.random_range(min..=max),
        Resolved::Normal {
            mean,
            sigma,
            min,
            max,
        } => {
            let n = Normal::new(mean, sigma).expect("validated: sigma > 0");
            // Redraw until inside the bounds (the mean is inside them, so this ends
            // quickly); a pathological truncation falls back to clamping.
            for _ in 0..10_000 {
                let x = n.sample(rng);
                if x >= min && x <= max {
                    return x;
                }
            }
            mean.clamp(min, max)
        }
    }
}

/// Every case of the campaign, 0..cases.
pub fn draw_cases(c: &Campaign) -> anyhow::Result<Vec<Case>> {
    (0..c.spec.campaign.cases as u64)
        .map(|i| draw_case(c, i))
        .collect()
}

/// Case `id` of the campaign.
pub fn draw_case(c: &Campaign, id: u64) -> anyhow::Result<Case> {
    let spec = &c.spec;
    let seed = spec.campaign.seed;
    let mut drawn = BTreeMap::new();
    for (p, (section, key, d)) in spec.dispersions().into_iter().enumerate() {
        let r = resolve(section, key, &d)?;
        // The parameter's index in the full list, so adding one parameter changes no other.
        let index = PARAMS
            .iter()
            .position(|k| *k == format!("{section}.{key}"))
            .unwrap_or(PARAMS.len() + p) as u64;
        let mut rng = generator(seed, index, id);
        drawn.insert(format!("{section}.{key}"), sample(&r, &mut rng));
    }
    // Below 2^63: a TOML integer is an i64.
    let noise_seed = generator(seed, 1000, id).next_u64() >> 1;
    let session = format!("{}-case-{id:04}", spec.campaign.name);
    let launch_toml = case_launch_toml(c, id, &session, noise_seed, &drawn)?;
    Ok(Case {
        id,
        session,
        seed: noise_seed,
        drawn,
        launch_toml,
    })
}

/// Every parameter a campaign can disperse, in a fixed order (its generator index).
const PARAMS: [&str; 18] = [
    "bias.density",
    "bias.lift",
    "bias.drag",
    "bias.isp",
    "initial.altitude_m",
    "initial.velocity_mps",
    "initial.path_angle_deg",
    "initial.mass_kg",
    "gains.kappa_v1",
    "gains.kappa_v2",
    "gains.kappa_theta1",
    "gains.kappa_theta2",
    "gains.beta",
    "bias_change.at_s",
    "bias_change.density",
    "bias_change.lift",
    "bias_change.drag",
    "bias_change.isp",
];

fn table<'a>(root: &'a mut toml::Table, path: &[&str]) -> anyhow::Result<&'a mut toml::Table> {
    let mut t = root;
    for k in path {
        let entry = t
            .entry(k.to_string())
            .or_insert_with(|| Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| anyhow::anyhow!("the base launch file's `{k}` is not a table"))?;
    }
    Ok(t)
}

/// The base launch file with the case's values: session name, noise seed and mode, the
/// drawn biases, initial offset and gains (absolute), the campaign's sensor noise, and the
/// vehicle path made absolute so the file runs from anywhere.
fn case_launch_toml(
    c: &Campaign,
    id: u64,
    session: &str,
    noise_seed: u64,
    drawn: &BTreeMap<String, f64>,
) -> anyhow::Result<String> {
    let mut root: toml::Table = toml::from_str(&c.base_text)?;
    let s = table(&mut root, &["session"])?;
    s.insert("name".into(), Value::String(session.into()));
    s.insert("seed".into(), Value::Integer(noise_seed as i64));
    s.insert(
        "mode".into(),
        Value::String(
            match c.spec.campaign.mode {
                CampaignMode::Inprocess => "inprocess",
                CampaignMode::Bus => "lockstep",
            }
            .into(),
        ),
    );
    if let Some(p) = &c.base.vehicle_path {
        let abs = std::path::absolute(p).unwrap_or_else(|_| p.clone());
        table(&mut root, &["vehicle"])?
            .insert("path".into(), Value::String(abs.display().to_string()));
    }
    if let Some(n) = &c.spec.noise {
        table(&mut root, &["plant"])?.insert("noise".into(), Value::try_from(n)?);
    }
    if drawn.keys().any(|k| k.starts_with("bias.")) {
        // The whole table (its fields have no defaults), from the base's biases.
        let b = c.base.spec.plant.bias;
        let t = table(&mut root, &["plant", "bias"])?;
        for (k, v) in [
            ("density", b.density),
            ("lift", b.lift),
            ("drag", b.drag),
            ("isp", b.isp),
        ] {
            t.insert(k.into(), Value::Float(v));
        }
    }
    let tracker = c.base.spec.tracker;
    let beta = c.base.spec.estimator.beta;
    for (k, v) in drawn {
        let (section, key) = k.split_once('.').expect("section.key");
        match section {
            "bias" => {
                table(&mut root, &["plant", "bias"])?.insert(key.into(), Value::Float(*v));
            }
            "initial" => {
                table(&mut root, &["plant", "initial_offset"])?
                    .insert(key.into(), Value::Float(*v));
            }
            "bias_change" => {
                table(&mut root, &["plant", "bias_change"])?.insert(key.into(), Value::Float(*v));
            }
            _ if key == "beta" => {
                let b: Vec<Value> = beta.iter().map(|b| Value::Float(b * v)).collect();
                table(&mut root, &["estimator"])?.insert("beta".into(), Value::Array(b));
            }
            _ => {
                let base = match key {
                    "kappa_v1" => tracker.kappa_v1,
                    "kappa_v2" => tracker.kappa_v2,
                    "kappa_theta1" => tracker.kappa_theta1,
                    _ => tracker.kappa_theta2,
                };
                table(&mut root, &["tracker"])?.insert(key.into(), Value::Float(base * v));
            }
        }
    }
    let drawn_list: Vec<String> = drawn.iter().map(|(k, v)| format!("{k} = {v}")).collect();
    let header = format!(
        "# Case {id} of campaign `{}` (campaign seed {}), from {}.\n# Drawn: {}\n# Re-run alone: ascent run <this file>\n",
        c.spec.campaign.name,
        c.spec.campaign.seed,
        c.base_file.display(),
        if drawn_list.is_empty() {
            "nothing (the base case)".to_string()
        } else {
            drawn_list.join(", ")
        }
    );
    Ok(header + &toml::to_string(&root)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::launch_file::Launch;
    use std::path::PathBuf;

    fn campaign(text: &str) -> Campaign {
        let f = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("launch/paper/c.toml");
        Campaign::parse(&f, text).unwrap()
    }

    const TEXT: &str = r#"
[campaign]
name = "c"
base = "table3.toml"
cases = 50
seed = 7
[bias]
density = { dist = "uniform" }
lift = { dist = "normal", sigma = 0.2 }
isp = { dist = "fixed", value = 0.01 }
[noise]
altitude_m = 1.0
[initial]
altitude_m = { dist = "uniform", min = 0.0, max = 5.0 }
[gains]
kappa_v1 = { dist = "uniform", min = 0.5, max = 0.6 }
beta = { dist = "uniform", min = 2.0, max = 2.0 }
"#;

    #[test]
    fn cases_are_reproducible_and_within_bounds() {
        let c = campaign(TEXT);
        let a = draw_cases(&c).unwrap();
        let b = draw_cases(&c).unwrap();
        assert_eq!(a, b);
        // A case does not depend on the number of cases.
        let mut fewer = c.clone();
        fewer.spec.campaign.cases = 3;
        assert_eq!(draw_cases(&fewer).unwrap()[..], a[..3]);
        for case in &a {
            let d = &case.drawn;
            assert!(d["bias.density"].abs() <= 0.3);
            assert!(d["bias.lift"].abs() <= 0.3);
            assert_eq!(d["bias.isp"], 0.01);
            assert!(!d.contains_key("bias.drag"));
            assert!((0.5..=0.6).contains(&d["gains.kappa_v1"]));
        }
        // Draws differ between cases and spread over the range.
        let dens: Vec<f64> = a.iter().map(|c| c.drawn["bias.density"]).collect();
        assert!(dens.iter().any(|v| *v < -0.15) && dens.iter().any(|v| *v > 0.15));
        assert_ne!(a[0].seed, a[1].seed);
        // Another seed, other cases.
        let mut other = c.clone();
        other.spec.campaign.seed = 8;
        assert_ne!(draw_cases(&other).unwrap()[0].drawn, a[0].drawn);
    }

    #[test]
    fn a_case_is_an_ordinary_launch_file_with_the_drawn_values() {
        let c = campaign(TEXT);
        let case = draw_case(&c, 3).unwrap();
        let dir = std::env::temp_dir();
        let l = Launch::parse(&dir.join(case.file_name()), &case.launch_toml).unwrap();
        assert_eq!(l.spec.session.name, "c-case-0003");
        assert_eq!(l.spec.session.seed, case.seed);
        assert_eq!(l.spec.session.mode, crate::launch_file::Mode::Inprocess);
        assert_eq!(l.spec.plant.bias.density, case.drawn["bias.density"]);
        assert_eq!(l.spec.plant.bias.lift, case.drawn["bias.lift"]);
        // Not dispersed: the base file's value (Table 3's +30 % drag).
        assert_eq!(l.spec.plant.bias.drag, 0.30);
        assert_eq!(l.spec.plant.noise.altitude_m, 1.0);
        assert_eq!(
            l.spec.plant.initial_offset.altitude_m,
            case.drawn["initial.altitude_m"]
        );
        let d = ascent_tracker::node::TrackerConfig::default();
        assert_eq!(
            l.spec.tracker.kappa_v1,
            d.kappa_v1 * case.drawn["gains.kappa_v1"]
        );
        assert_eq!(l.spec.tracker.kappa_v2, d.kappa_v2);
        let b = ascent_estimator::node::EstimatorConfig::default().beta;
        assert_eq!(l.spec.estimator.beta[5], 2.0 * b[5]);
        // A base with no bias, one bias dispersed: the others are the base's (0).
        let c = campaign(
            "[campaign]\nname = \"n\"\nbase = \"nominal.toml\"\ncases = 2\n[bias]\ndensity = { dist = \"uniform\" }\n",
        );
        let case = draw_case(&c, 1).unwrap();
        let n = Launch::parse(&dir.join(case.file_name()), &case.launch_toml).unwrap();
        assert_eq!(n.spec.plant.bias.density, case.drawn["bias.density"]);
        assert_eq!((n.spec.plant.bias.lift, n.spec.plant.bias.isp), (0.0, 0.0));
        // The base's other settings survive.
        assert_eq!(l.spec.guidance.first_s, Some(1.0));
        assert_eq!(l.spec.planner.margins.throttle_max, Some(1.9));
    }
}
