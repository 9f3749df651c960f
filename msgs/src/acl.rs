//! Access control of a session: which node may publish which keys, as Zenoh's
//! `access_control` configuration for the router, with `usrpwd` authentication naming the
//! nodes. The table [`publishes`] is part of the bus contract: every message type has one
//! producer.
//!
//! The router denies by default; each authenticated node may declare subscribers and its
//! liveliness token anywhere in its session, receive every publication of the session, and
//! publish only its own keys. A process without credentials cannot open a session with the
//! router at all.

use crate::keys::{SessionName, Topic, ROOT};

/// The topics a node publishes (its `status/<node>` included), by node name.
pub fn publishes(node: &str) -> Vec<String> {
    let topics: &[Topic] = match node {
        "plant" => &[Topic::PlantSensors, Topic::PlantTruth, Topic::PlantDone],
        "estimator" => &[Topic::EstimatorEstimate, Topic::EstimatorFactors],
        "tracker" => &[Topic::TrackerCommand],
        "planner" => &[Topic::PlannerReference, Topic::PlannerStatus],
        _ => &[],
    };
    let mut v: Vec<String> = topics.iter().map(|t| t.suffix()).collect();
    v.push(format!("status/{node}"));
    v
}

fn quoted(items: &[String]) -> String {
    let q: Vec<String> = items.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", q.join(", "))
}

/// The router's `access_control` section (json5) for `session` and its `nodes`.
pub fn access_control_json5(session: &SessionName, nodes: &[&str]) -> String {
    let all = format!("{ROOT}/{session}/**");
    let users: Vec<String> = nodes.iter().map(|n| n.to_string()).collect();
    let mut rules = vec![
        format!(
            r#"{{ id: "member", permission: "allow", flows: ["ingress", "egress"],
               messages: ["declare_subscriber", "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
               key_exprs: [{all:?}] }}"#
        ),
        format!(
            r#"{{ id: "deliver", permission: "allow", flows: ["egress"], messages: ["put"], key_exprs: [{all:?}] }}"#
        ),
    ];
    let mut subjects = vec![format!(
        r#"{{ id: "members", usernames: {} }}"#,
        quoted(&users)
    )];
    let mut policies =
        vec![r#"{ rules: ["member", "deliver"], subjects: ["members"] }"#.to_string()];
    for n in nodes {
        let keys: Vec<String> = publishes(n)
            .iter()
            .map(|t| format!("{ROOT}/{session}/{t}"))
            .collect();
        rules.push(format!(
            r#"{{ id: "publish-{n}", permission: "allow", flows: ["ingress"], messages: ["put"], key_exprs: {} }}"#,
            quoted(&keys)
        ));
        subjects.push(format!(r#"{{ id: "node-{n}", usernames: [{n:?}] }}"#));
        policies.push(format!(
            r#"{{ rules: ["publish-{n}"], subjects: ["node-{n}"] }}"#
        ));
    }
    format!(
        "{{ enabled: true, default_permission: \"deny\", rules: [{}], subjects: [{}], policies: [{}] }}",
        rules.join(", "),
        subjects.join(", "),
        policies.join(", ")
    )
}
