//! The closed-loop guidance session of `ascent run` over the real bus: plant, estimator,
//! tracker and planner each their own process, lockstep with the planning gate. Checks:
//! the flight completes within the terminal tolerances; two lockstep runs — one on the
//! embedded router, one whose nodes attach to a separately started router (as from other
//! hosts) — write byte-identical records, and so does a third with the four nodes as tasks of
//! one process (`--one-process`); and in-process stepping of the same libraries writes the
//! same `run.csv` too.
mod common;

use common::{ascent_exe, scratch_dir, start_router};
use std::path::Path;
use std::process::Command;

fn run(args: &[&str], out: &Path) -> serde_json::Value {
    let o = Command::new(ascent_exe())
        .arg("run")
        .args(args)
        .args(["--out", out.to_str().unwrap()])
        .output()
        .expect("run ascent");
    assert!(
        o.status.success(),
        "ascent run {args:?} failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).unwrap()
}

/// (topic, log time, payload) of every message of a run's record.mcap.
fn record(dir: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(dir.join("record.mcap")).expect("record.mcap");
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

#[test]
fn nominal_guidance_session_is_accurate_deterministic_and_matches_in_process() {
    let _serial = common::session_lock();
    let dir = scratch_dir("guidance_session");
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/paper/nominal.toml");
    let a = run(&[file], &dir.join("embedded"));
    let (_router, endpoint) = start_router();
    let b = run(&[file, "--connect", &endpoint], &dir.join("external"));
    let c = run(&[file, "--in-process"], &dir.join("inprocess"));
    let d = run(&[file, "--one-process"], &dir.join("oneprocess"));
    for s in [&a, &b, &c, &d] {
        assert_eq!(s["completed"], true, "{s:#}");
        let e = &s["terminal_error"];
        let (dh, dv, dt) = (
            e["altitude_m"].as_f64().unwrap(),
            e["velocity_mps"].as_f64().unwrap(),
            e["path_angle_deg"].as_f64().unwrap(),
        );
        // Table 5's worst case: 0.153 m, 0.72 m/s, 0.066°.
        assert!(
            dh.abs() < 0.153 && dv.abs() < 0.72 && dt.abs() < 0.066,
            "{e}"
        );
        assert_eq!(s["failed_regenerations"], 0, "{s:#}");
        let regens = s["regenerations"].as_array().unwrap();
        assert!(regens.len() > 20, "{} regenerations", regens.len());
    }
    // A normal end is silent: the estimator and the planner exit on the launcher's Stop,
    // which the tracker does not take for their loss. The node logs are plain text.
    for d in ["embedded", "external"] {
        let log = |node: &str| std::fs::read_to_string(dir.join(d).join(format!("{node}.log")));
        let tracker_log = log("tracker").expect("tracker.log");
        assert!(
            !tracker_log.contains("WARN"),
            "{d}/tracker.log:\n{tracker_log}"
        );
        for node in ["plant", "estimator", "tracker", "planner"] {
            let text = log(node).expect("node log");
            assert!(!text.contains('\u{1b}'), "{d}/{node}.log has colour codes");
        }
    }
    // One process: one log, each line naming its node.
    let nodes_log = std::fs::read_to_string(dir.join("oneprocess/nodes.log")).expect("nodes.log");
    assert!(
        !nodes_log
            .lines()
            .any(|l| l.contains("WARN") && l.contains("role=tracker")),
        "oneprocess/nodes.log:\n{nodes_log}"
    );
    assert!(nodes_log.contains("node{role=plant}"), "{nodes_log}");
    assert!(!nodes_log.contains('\u{1b}'), "nodes.log has colour codes");
    let csv = |d: &str| std::fs::read(dir.join(d).join("run.csv")).unwrap();
    assert!(csv("embedded").len() > 100_000);
    assert!(
        csv("embedded") == csv("external"),
        "two lockstep runs differ"
    );
    assert!(
        csv("embedded") == csv("inprocess"),
        "lockstep and in-process differ"
    );
    assert!(
        csv("embedded") == csv("oneprocess"),
        "four processes and one differ"
    );
    // The MCAP records: the same messages in the same order, byte for byte, except the
    // fields the record's module doc lists: the planner's wall-clock solve times (of the
    // regeneration and of each of its solves), and in the plant's closing messages the steps
    // it flew before Stop reached it.
    let ra = record(&dir.join("embedded"));
    let rb = record(&dir.join("external"));
    let rd = record(&dir.join("oneprocess"));
    assert!(ra.len() > 50_000, "{} messages", ra.len());
    // How many steps a plant flies before the launcher's Stop reaches it depends on the
    // machine's load (two four-process runs: 2 apart on a loaded machine; one process runs
    // the loop faster than the launcher takes the samples, and flies many more): not compared.
    same_messages(&ra, &rb);
    same_messages(&ra, &rd);
    // The record is complete: the plant's PlantDone (the Stop's reason) and each node's
    // final status, logged no later than the flight's end (the Stop's log time).
    use ascent_msgs::codec::decode;
    use ascent_msgs::{NodeState, NodeStatus, PlantDone};
    for (d, r) in [("embedded", &ra), ("external", &rb), ("oneprocess", &rd)] {
        let on = |suffix: &str| -> Vec<&(String, u64, Vec<u8>)> {
            r.iter().filter(|m| m.0.ends_with(suffix)).collect()
        };
        let stop = on("session/control").last().expect("the Stop").1;
        let done = on("plant/done");
        assert_eq!(done.len(), 1, "{d}: PlantDone");
        let pd = decode::<PlantDone>(&done[0].2).unwrap();
        assert!(
            pd.reason.starts_with("stopped by the launcher"),
            "{d}: {pd:?}"
        );
        assert_eq!(done[0].1, stop, "{d}: PlantDone is logged at the end");
        for node in ["plant", "estimator", "tracker", "planner"] {
            let last = on(&format!("status/{node}"))
                .last()
                .map(|m| (m.1, decode::<NodeStatus>(&m.2).unwrap()))
                .unwrap_or_else(|| panic!("{d}: no status/{node} in the record"));
            assert_eq!(last.1.state, NodeState::Finished, "{d}: {last:?}");
            assert!(last.0 <= stop, "{d}: {last:?} after the end");
        }
    }
    let topics: std::collections::BTreeSet<&str> = ra.iter().map(|m| m.0.as_str()).collect();
    for t in [
        "plant/sensors",
        "plant/truth",
        "estimator/estimate",
        "estimator/factors",
        "tracker/command",
        "planner/reference",
        "planner/status",
        "session/control",
        "plant/done",
    ] {
        assert!(
            topics.iter().any(|k| k.ends_with(t)),
            "no {t} in the record: {topics:?}"
        );
    }
    for fig in [
        "fig3_trajectory.svg",
        "fig4_controls.svg",
        "fig5_dynamic_pressure.svg",
        "fig6_planner_time.svg",
        "fig7_estimation.svg",
    ] {
        assert!(dir.join("embedded").join(fig).exists(), "{fig}");
        let png = dir.join("embedded").join(fig).with_extension("png");
        let (w, h) = common::png_size(&png);
        assert!(w >= 500 && h >= 300, "{}: {w} x {h}", png.display());
    }
}

/// Two records hold the same messages in the same order, byte for byte, except the fields
/// the record's module doc lists: the planner's wall-clock solve times (of the regeneration
/// and of each of its solves), and in the plant's closing messages the steps it flew before
/// Stop reached it.
fn same_messages(ra: &[(String, u64, Vec<u8>)], rb: &[(String, u64, Vec<u8>)]) {
    assert_eq!(ra.len(), rb.len());
    use ascent_msgs::codec::decode;
    use ascent_msgs::{NodeStatus, PlannerStatus, PlantDone};
    for (i, (a, b)) in ra.iter().zip(rb).enumerate() {
        assert_eq!(a.0, b.0, "message {i}: topic");
        assert_eq!(a.1, b.1, "message {i} on {}: log time", a.0);
        if a.0.ends_with("planner/status") {
            let mut x = decode::<PlannerStatus>(&a.2).unwrap();
            let mut y = decode::<PlannerStatus>(&b.2).unwrap();
            for s in [&mut x, &mut y] {
                s.solve_time_ms = 0.0;
                s.attempts.iter_mut().for_each(|a| a.solve_time_ms = 0.0);
            }
            assert_eq!(x, y, "message {i}");
        } else if a.0.ends_with("plant/done") {
            let mut x = decode::<PlantDone>(&a.2).unwrap();
            let mut y = decode::<PlantDone>(&b.2).unwrap();
            for m in [&mut x, &mut y] {
                m.steps = 0;
                m.final_time_s = 0.0;
                m.header.sim_time_s = 0.0;
            }
            assert_eq!(x, y, "message {i}");
        } else if a.0.ends_with("status/plant") {
            let mut x = decode::<NodeStatus>(&a.2).unwrap();
            let mut y = decode::<NodeStatus>(&b.2).unwrap();
            x.header.sim_time_s = 0.0;
            y.header.sim_time_s = 0.0;
            assert_eq!(x, y, "message {i}");
        } else {
            assert!(
                a.2 == b.2,
                "message {i} on {} at {} differs:\n{:02x?}\n{:02x?}",
                a.0,
                a.1,
                a.2,
                b.2
            );
        }
    }
}

#[test]
fn realtime_session_runs_the_planner_asynchronously_to_the_tracker() {
    let _serial = common::session_lock();
    let dir = scratch_dir("realtime_session");
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/examples/realtime.toml");
    let s = run(&[file], &dir);
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["completed"], true, "{s:#}");
    let e = &s["terminal_error"];
    common::assert_realtime(
        &s,
        e["altitude_m"].as_f64().unwrap().abs() < 5.0
            && e["velocity_mps"].as_f64().unwrap().abs() < 5.0
            && e["path_angle_deg"].as_f64().unwrap().abs() < 0.1,
        &format!("terminal errors within 5 m, 5 m/s, 0.1° ({e})"),
    );
    // The references arrive when their solves end, in simulated time t_r + latency × speed:
    // not held to t_r + d as in lockstep, and at times unrelated to the regeneration grid.
    let regens = s["regenerations"].as_array().unwrap();
    let lags: Vec<f64> = regens
        .iter()
        .filter(|r| r["request"].as_u64().unwrap() > 0 && r["status"] == "converged")
        .map(|r| r["received_at_s"].as_f64().unwrap() - r["t_s"].as_f64().unwrap())
        .collect();
    println!("reference latencies in simulated time: {lags:.2?}");
    assert!(lags.len() > 10);
    assert!(
        lags.iter().all(|l| *l > 0.0),
        "a reference cannot arrive before it is planned"
    );
    let spread = lags.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - lags.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(spread > 0.05, "latencies vary with the solves: {lags:?}");
}

/// The Table 3 bias in realtime at 1×: the estimator pairs each frame's overloads with the
/// command the plant reports as held while they were measured. Paired with the tracker's
/// newest command instead, RLS's first factors at 0.52 s had K_D ≈ −6 to −7 (the plant
/// holds a command one step longer in realtime, and its initial one before the first
/// command arrives), and the t = 1 s regeneration was refused. Checked on the factors the
/// record holds: every published factor is the true one once converged, none is negative.
#[test]
fn realtime_factors_are_the_true_ones_from_their_first_estimate() {
    let _serial = common::session_lock();
    let dir = scratch_dir("realtime_factors");
    let file = common::launch_variant(
        &dir,
        "paper/table3.toml",
        "rt-factors",
        "mode = \"realtime\"\nspeed = 1.0",
        "",
    );
    // Three seconds of flight: the first estimates and the first regeneration.
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("duration_s = 600.0", "duration_s = 3.0");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("run");
    let _ = common::run_ok(&file, &out);
    let factors: Vec<ascent_msgs::ModelFactors> = common::recorded(&out, "estimator/factors");
    let converged: Vec<_> = factors.iter().filter(|f| f.converged).collect();
    assert!(
        converged.len() > 100,
        "{} converged factors of {}",
        converged.len(),
        factors.len()
    );
    // Table 3: density −30 %, C_L and C_D +30 %, Isp −5 %.
    let truth = [0.7 * 0.95, 0.7 * 1.3, 0.7 * 1.3];
    for f in &factors {
        let k = [f.k_thrust, f.k_drag, f.k_lift];
        assert!(
            k.iter().all(|&x| x > 0.0),
            "a factor ≤ 0 at t = {}: {k:?}",
            f.header.sim_time_s
        );
        if f.converged {
            for (x, t) in k.iter().zip(truth) {
                assert!(
                    (x - t).abs() < 0.01 * t,
                    "t = {} s: factors {k:?}, true {truth:?}",
                    f.header.sim_time_s
                );
            }
        }
    }
    let first = converged[0];
    assert!(
        first.header.sim_time_s < 0.6,
        "first converged at {}",
        first.header.sim_time_s
    );
}
