//! The node's outputs against the built-in node's on the same case: message by message per
//! key (first copies, in order), every field; integers, strings and enums exactly, floats
//! within [`Tolerance`] (another language's arithmetic differs in the last bits, e.g. the
//! Python estimator's splines: `tests/python_estimator.rs`). The first difference is named.

use super::at_of;
use crate::conformance::observe::Seen;
use crate::conformance::report::{At, Check, Rule};
use crate::conformance::roles::RoleKeys;
use crate::conformance::session::Observation;
use ascent_msgs::codec::decode;
use ascent_msgs::{Command, Estimate, ModelFactors, Reference, Sensors, Truth};
use serde_json::Value;

/// |a − b| ≤ abs + rel · max(|a|, |b|) for every float field.
#[derive(Debug, Clone, Copy)]
pub struct Tolerance {
    pub abs: f64,
    pub rel: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance {
            abs: 1e-6,
            rel: 1e-6,
        }
    }
}

/// Fields that measure wall-clock time: not compared.
const WALL_CLOCK: &[&str] = &["solve_time_ms"];

pub fn compare_with_builtin(
    obs: &Observation,
    builtin: &Observation,
    tol: Tolerance,
) -> Vec<Check> {
    let keys = RoleKeys::of(obs.role);
    keys.compared
        .iter()
        .map(|k| compare_key(k, &messages(&obs.seen, k), &messages(&builtin.seen, k), tol))
        .collect()
}

/// The first copies on `key`, as JSON, with the sample.
fn messages<'a>(seen: &'a [Seen], key: &str) -> Vec<(&'a Seen, Value)> {
    let mut out: Vec<(&Seen, Value)> = Vec::new();
    for s in seen.iter().filter(|s| s.topic == key) {
        if out.iter().any(|(o, _)| o.payload == s.payload) {
            continue;
        }
        if let Some(v) = json_of(key, &s.payload) {
            out.push((s, v));
        }
    }
    out
}

fn json_of(key: &str, payload: &[u8]) -> Option<Value> {
    fn j<M: ascent_msgs::Message + serde::Serialize>(p: &[u8]) -> Option<Value> {
        decode::<M>(p)
            .ok()
            .and_then(|m| serde_json::to_value(m).ok())
    }
    match key {
        "plant/sensors" => j::<Sensors>(payload),
        "plant/truth" => j::<Truth>(payload),
        "estimator/estimate" => j::<Estimate>(payload),
        "estimator/factors" => j::<ModelFactors>(payload),
        "tracker/command" => j::<Command>(payload),
        "planner/reference" => j::<Reference>(payload),
        _ => None,
    }
}

fn compare_key(
    key: &str,
    node: &[(&Seen, Value)],
    builtin: &[(&Seen, Value)],
    tol: Tolerance,
) -> Check {
    let rule = Rule::MatchesBuiltin;
    let mut worst = (0.0f64, String::new());
    for (i, ((s, a), (_, b))) in node.iter().zip(builtin).enumerate() {
        if let Err(d) = same(a, b, "", tol, &mut worst) {
            return Check::fail(
                rule,
                at_of(s),
                key,
                format!("message {} differs: {d}", i + 1),
            );
        }
    }
    if node.len() != builtin.len() {
        let n = node.len().min(builtin.len());
        let at = node
            .get(n)
            .or(builtin.get(n))
            .map_or(At::Phase("end"), |(s, _)| at_of(s));
        return Check::fail(
            rule,
            at,
            key,
            format!(
                "{} messages from the node, {} from the built-in node",
                node.len(),
                builtin.len()
            ),
        );
    }
    Check::pass(
        rule,
        At::Phase("every step"),
        key,
        format!(
            "{} messages agree (floats within {:e} + {:e}·|x|); largest difference {:.2e}{}",
            node.len(),
            tol.abs,
            tol.rel,
            worst.0,
            if worst.1.is_empty() {
                String::new()
            } else {
                format!(" in {}", worst.1)
            }
        ),
    )
}

/// The first field in which two messages disagree, and how.
#[derive(Debug, Clone, PartialEq)]
struct Mismatch {
    path: String,
    detail: String,
}

impl Mismatch {
    fn at(path: &str, detail: String) -> Self {
        Mismatch {
            path: path.to_string(),
            detail,
        }
    }
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path, self.detail)
    }
}

/// `Ok` if `a` and `b` agree; the first difference (its field path, both values) if not.
/// `worst` keeps the largest float difference seen and its field.
fn same(
    a: &Value,
    b: &Value,
    path: &str,
    tol: Tolerance,
    worst: &mut (f64, String),
) -> Result<(), Mismatch> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, va) in x {
                if WALL_CLOCK.contains(&k.as_str()) {
                    continue;
                }
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                let vb = y
                    .get(k)
                    .ok_or_else(|| Mismatch::at(&p, "missing in the built-in node's".into()))?;
                same(va, vb, &p, tol, worst)?;
            }
            Ok(())
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return Err(Mismatch::at(
                    path,
                    format!("{} items, the built-in node {}", x.len(), y.len()),
                ));
            }
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                same(va, vb, &format!("{path}[{i}]"), tol, worst)?;
            }
            Ok(())
        }
        (Value::Number(x), Value::Number(y)) if x.is_f64() || y.is_f64() => {
            let (p, q) = (
                x.as_f64().unwrap_or(f64::NAN),
                y.as_f64().unwrap_or(f64::NAN),
            );
            let d = (p - q).abs();
            if d > worst.0 {
                *worst = (d, path.to_string());
            }
            if d <= tol.abs + tol.rel * p.abs().max(q.abs()) {
                Ok(())
            } else {
                Err(Mismatch::at(
                    path,
                    format!("{p} against the built-in node's {q} (|Δ| = {d:.3e})"),
                ))
            }
        }
        _ if a == b => Ok(()),
        _ => Err(Mismatch::at(
            path,
            format!("{a} against the built-in node's {b}"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn check(a: Value, b: Value) -> Result<(), Mismatch> {
        same(&a, &b, "", Tolerance::default(), &mut (0.0, String::new()))
    }

    #[test]
    fn floats_agree_within_the_tolerance_and_integers_exactly() {
        assert!(check(json!({"x": 1000.0}), json!({"x": 1000.0005})).is_ok());
        let e = check(json!({"x": 1000.0}), json!({"x": 1000.01}))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x:"), "{e}");
        let e = check(json!({"step": 3}), json!({"step": 4}))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("step:"), "{e}");
        let e = check(json!({"h": {"sender": "a"}}), json!({"h": {"sender": "b"}}))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("h.sender:"), "{e}");
    }

    #[test]
    fn wall_clock_fields_are_not_compared() {
        assert!(check(json!({"solve_time_ms": 1.0}), json!({"solve_time_ms": 9.0})).is_ok());
    }

    #[test]
    fn the_largest_difference_is_kept_with_its_field() {
        let mut worst = (0.0, String::new());
        same(
            &json!({"a": 1.0, "b": [2.0, 3.0]}),
            &json!({"a": 1.0, "b": [2.0, 3.0 + 1e-9]}),
            "",
            Tolerance::default(),
            &mut worst,
        )
        .unwrap();
        assert_eq!(worst.1, "b[1]");
        assert!(worst.0 > 0.0);
    }
}
