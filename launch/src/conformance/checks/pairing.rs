//! Lockstep pairing: each output answers the right step with that step's time
//! (`msgs/PROTOCOL.md`, "A step in lockstep").

use crate::conformance::observe::{first_copies, Arrived};
use crate::conformance::report::{At, Check, Rule};
use crate::conformance::session::Observation;
use crate::launch_file::role::NodeRole;
use ascent_msgs::{Command, Estimate, ModelFactors, PlannerStatus, Reference, Sensors, Truth};
use std::collections::BTreeMap;

/// A message of a step: (step, time bits, arrival index).
#[derive(Debug, Clone, Copy)]
struct Stamp {
    step: u64,
    t: f64,
    index: usize,
}

fn stamps<M>(v: &[Arrived<M>], step: impl Fn(&M) -> u64, t: impl Fn(&M) -> f64) -> Vec<Stamp> {
    v.iter()
        .map(|a| Stamp {
            step: step(&a.msg),
            t: t(&a.msg),
            index: a.index,
        })
        .collect()
}

pub fn checks(obs: &Observation) -> Vec<Check> {
    let seen = &obs.seen;
    let sensors = first_copies::<Sensors>(seen, "plant/sensors");
    let sensors = stamps(&sensors, |m| m.step, |m| m.header.sim_time_s);
    let estimates = first_copies::<Estimate>(seen, "estimator/estimate");
    let estimates = stamps(&estimates, |m| m.step, |m| m.header.sim_time_s);
    let commands = first_copies::<Command>(seen, "tracker/command");
    let commands = stamps(&commands, |m| m.step, |m| m.header.sim_time_s);
    match obs.role {
        NodeRole::Estimator => {
            let factors = first_copies::<ModelFactors>(seen, "estimator/factors");
            vec![
                answers(
                    "estimator/estimate",
                    ("Sensors", &sensors),
                    ("Estimate", &estimates),
                ),
                same_times("estimator/factors", "ModelFactors", &factors, &sensors),
            ]
        }
        NodeRole::Tracker => vec![answers(
            "tracker/command",
            ("Estimate", &estimates),
            ("Command", &commands),
        )],
        NodeRole::Plant => plant(obs, &sensors, &commands),
        NodeRole::Planner => planner(obs, &estimates),
    }
}

/// Every answer `a` is to a question `q` of its step, with its time, after it arrived, in
/// step order; every question has its answer.
fn answers(key: &str, (qn, q): (&str, &[Stamp]), (an, a): (&str, &[Stamp])) -> Check {
    let rule = Rule::LockstepPairing;
    if q.is_empty() {
        return nothing_flown(key);
    }
    let by_step: BTreeMap<u64, Stamp> = q.iter().map(|s| (s.step, *s)).collect();
    let mut prev: Option<u64> = None;
    for x in a {
        let k = x.step;
        let Some(y) = by_step.get(&k) else {
            return Check::fail(
                rule,
                At::Step(k),
                key,
                format!("{an}({k}) answers no {qn}: there is no {qn}({k})"),
            );
        };
        if x.t.to_bits() != y.t.to_bits() {
            return Check::fail(
                rule,
                At::Step(k),
                key,
                format!("{an}({k}) carries t = {} s, {qn}({k}) t = {} s", x.t, y.t),
            );
        }
        if x.index < y.index {
            return Check::fail(
                rule,
                At::Step(k),
                key,
                format!("{an}({k}) came before {qn}({k})"),
            );
        }
        if prev.is_some_and(|p| k <= p) {
            return Check::fail(
                rule,
                At::Step(k),
                key,
                format!(
                    "{an}({k}) after {an}({}): steps out of order",
                    prev.unwrap_or(0)
                ),
            );
        }
        prev = Some(k);
    }
    let answered: std::collections::BTreeSet<u64> = a.iter().map(|s| s.step).collect();
    if let Some(missing) = q.iter().find(|s| !answered.contains(&s.step)) {
        let k = missing.step;
        return Check::fail(
            rule,
            At::Step(k),
            key,
            format!("{qn}({k}) has no {an}({k})"),
        );
    }
    Check::pass(
        rule,
        At::Phase("every step"),
        key,
        format!(
            "{an}(k) has the time of {qn}(k), in order, for all {} steps",
            a.len()
        ),
    )
}

/// No step to pair: the flight never started (see `lockstep.progress`).
fn nothing_flown(key: &str) -> Check {
    Check::fail(
        Rule::LockstepPairing,
        At::Phase("flight"),
        key,
        "no step was flown: nothing to pair",
    )
}

/// Every message of `name` carries the time of one of the frames.
fn same_times<M: ascent_msgs::Message>(
    key: &str,
    name: &str,
    msgs: &[Arrived<M>],
    frames: &[Stamp],
) -> Check {
    let rule = Rule::LockstepPairing;
    if frames.is_empty() {
        return nothing_flown(key);
    }
    let times: BTreeMap<u64, u64> = frames.iter().map(|s| (s.t.to_bits(), s.step)).collect();
    for m in msgs {
        let t = m.msg.header().sim_time_s;
        if !times.contains_key(&t.to_bits()) {
            return Check::fail(
                rule,
                At::Time(t),
                key,
                format!("{name} at t = {t} s has the time of no Sensors frame"),
            );
        }
    }
    if msgs.len() < frames.len() {
        let have: std::collections::BTreeSet<u64> = msgs
            .iter()
            .map(|m| m.msg.header().sim_time_s.to_bits())
            .collect();
        if let Some(f) = frames.iter().find(|f| !have.contains(&f.t.to_bits())) {
            return Check::fail(
                rule,
                At::Step(f.step),
                key,
                format!("Sensors({}) has no {name}", f.step),
            );
        }
    }
    Check::pass(
        rule,
        At::Phase("every step"),
        key,
        format!(
            "{name} has the time of its frame, for all {} steps",
            msgs.len()
        ),
    )
}

/// The plant: steps 0, 1, 2, ...; Truth(k) with the time of Sensors(k); Sensors(k + 1)
/// only after Command(k).
fn plant(obs: &Observation, sensors: &[Stamp], commands: &[Stamp]) -> Vec<Check> {
    let rule = Rule::LockstepPairing;
    let truths = first_copies::<Truth>(&obs.seen, "plant/truth");
    let truths = stamps(&truths, |m| m.step, |m| m.header.sim_time_s);
    let mut out = vec![answers(
        "plant/truth",
        ("Sensors", sensors),
        ("Truth", &truths),
    )];
    let command_at: BTreeMap<u64, usize> = commands.iter().map(|c| (c.step, c.index)).collect();
    let mut check = Check::pass(
        rule,
        At::Phase("every step"),
        "plant/sensors",
        format!(
            "Sensors(0), (1), ... each after the Command of the step before, {} steps",
            sensors.len()
        ),
    );
    for (i, s) in sensors.iter().enumerate() {
        if s.step != i as u64 {
            check = Check::fail(
                rule,
                At::Step(s.step),
                "plant/sensors",
                format!("Sensors({}) where Sensors({i}) was due", s.step),
            );
            break;
        }
        let waited = s.step == 0 || command_at.get(&(s.step - 1)).is_some_and(|c| *c < s.index);
        if !waited {
            check = Check::fail(
                rule,
                At::Step(s.step),
                "plant/sensors",
                format!(
                    "Sensors({}) before Command({}): the plant did not wait",
                    s.step,
                    s.step - 1
                ),
            );
            break;
        }
    }
    out.push(check);
    out
}

/// The planner: each status is planned from the time of an estimate, and each reference
/// has its status.
fn planner(obs: &Observation, estimates: &[Stamp]) -> Vec<Check> {
    let rule = Rule::LockstepPairing;
    let statuses = first_copies::<PlannerStatus>(&obs.seen, "planner/status");
    let refs = first_copies::<Reference>(&obs.seen, "planner/reference");
    let times: std::collections::BTreeSet<u64> = estimates.iter().map(|e| e.t.to_bits()).collect();
    for s in statuses.iter().filter(|s| s.msg.request_id > 0) {
        let t = s.msg.planned_from_s;
        if !times.contains(&t.to_bits()) {
            return vec![Check::fail(
                rule,
                At::Time(t),
                "planner/status",
                format!(
                    "PlannerStatus({}) planned from t = {t} s, the time of no Estimate",
                    s.msg.request_id
                ),
            )];
        }
    }
    for r in &refs {
        if !statuses.iter().any(|s| s.msg.request_id == r.msg.id) {
            return vec![Check::fail(
                rule,
                At::Time(r.msg.header.sim_time_s),
                "planner/reference",
                format!("Reference({}) has no PlannerStatus", r.msg.id),
            )];
        }
    }
    vec![Check::pass(
        rule,
        At::Phase("every request"),
        "planner/status",
        format!(
            "{} statuses, each from an estimate's time; every reference has its status",
            statuses.len()
        ),
    )]
}
