//! Message faults in a realtime session over the real bus, set in the launch file (no code
//! edit): `[faults] drop_sensors = 0.1` (the estimator drops a tenth of the Sensors frames on
//! receipt, seeded) and `delay_references_s = 0.5` (the tracker applies every reference half
//! a second of simulated time after it arrived). The flight completes (within tens of metres);
//! the record and the logs show that the faults really happened: exactly the seeded frames
//! have no estimate, and every reference was applied 0.5 s late.
mod common;

use ascent_estimator::node::dropped_by_fault;
use ascent_msgs::{Estimate, Sensors};
use common::{launch_variant, recorded, run_ok, scratch_dir, terminal_errors};

#[test]
fn realtime_session_with_dropped_sensors_and_late_references_completes() {
    let dir = scratch_dir("message_faults");
    let file = launch_variant(
        &dir,
        "examples/realtime.toml",
        "msg_faults",
        "seed = 11\n",
        "[faults]\ndrop_sensors = 0.1\ndelay_references_s = 0.5\n",
    );
    let out = dir.join("run");
    let s = run_ok(&file, &out);
    let (dh, dv, dt) = terminal_errors(&s);
    println!(
        "terminal errors under 10 % drops and 0.5 s delay: {dh:+.3} m {dv:+.3} m/s {dt:+.4} deg"
    );
    assert_eq!(s["completed"], true, "{s:#}");
    // Realtime results vary with the solves' latency: from run to run here, Δh between
    // -0.13 and +35 m (the last reference, flown late, over the final 20 s).
    common::assert_realtime(
        &s,
        dh.abs() < 100.0 && dv.abs() < 10.0 && dt.abs() < 0.5,
        &format!("terminal errors within 100 m, 10 m/s, 0.5° ({dh} m, {dv} m/s, {dt}°)"),
    );

    // Dropped frames: exactly those the seeded hash names have no estimate.
    let sensors: Vec<Sensors> = recorded(&out, "plant/sensors");
    let estimates: Vec<Estimate> = recorded(&out, "estimator/estimate");
    let with_estimate: std::collections::BTreeSet<u64> = estimates.iter().map(|e| e.step).collect();
    let last = estimates.last().unwrap().step;
    let (mut dropped, mut kept) = (0usize, 0usize);
    for f in sensors.iter().filter(|f| f.step <= last) {
        if dropped_by_fault(11, f.step, 0.1) {
            dropped += 1;
            assert!(
                !with_estimate.contains(&f.step),
                "dropped frame {} estimated",
                f.step
            );
        } else {
            kept += 1;
            assert!(
                with_estimate.contains(&f.step),
                "frame {} has no estimate",
                f.step
            );
        }
    }
    let share = dropped as f64 / (dropped + kept) as f64;
    println!(
        "{dropped} of {} frames dropped ({:.1} %)",
        dropped + kept,
        100.0 * share
    );
    assert!((0.08..0.12).contains(&share), "{share}");

    // Late references: the tracker's log has each one applied 0.5 s after it arrived.
    let log = common::without_ansi(&std::fs::read_to_string(out.join("tracker.log")).unwrap());
    let field = |line: &str, key: &str| -> f64 {
        let rest = &line[line.find(&format!("{key}=")).unwrap() + key.len() + 1..];
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    let lags: Vec<f64> = log
        .lines()
        .filter(|l| l.contains("delayed reference applied"))
        .map(|l| field(l, "applied_s") - field(l, "received_s"))
        .collect();
    println!("reference lags: {lags:.3?}");
    // Every regenerated reference is delayed: converged or acceptable at the budget (those
    // that spent it without a plan have none).
    let references = s["regenerations"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| {
            r["request"].as_u64() > Some(0)
                && (r["status"] == "converged" || r["status"] == "acceptable")
        })
        .count();
    assert!(
        lags.len() == references && lags.len() > 10,
        "{} delayed of {references} references",
        lags.len()
    );
    assert!(
        lags.iter().all(|l| (0.5 - 1e-6..0.6).contains(l)),
        "{lags:?}"
    );
}

/// Lockstep with lost samples: the estimator loses the first copy of 1 % of the Sensors
/// frames (seeded). The plant, waiting for the step's command, sends the frame again
/// (`ascent_msgs::bus::RESEND_AFTER`), so nothing is lost: the flight is the clean flight,
/// `run.csv` byte for byte, and every frame has its estimate.
#[test]
fn lockstep_session_recovers_every_lost_frame_and_flies_the_clean_flight() {
    let _serial = common::session_lock();
    let dir = scratch_dir("lockstep_lost_frames");
    let clean = launch_variant(&dir, "paper/nominal.toml", "clean", "seed = 5\n", "");
    let lossy = launch_variant(
        &dir,
        "paper/nominal.toml",
        "lossy",
        "seed = 5\n",
        "[faults]\ndrop_sensors = 0.01\nseed = 11\n",
    );
    let (a, b) = (dir.join("clean"), dir.join("lossy"));
    let sa = run_ok(&clean, &a);
    let sb = run_ok(&lossy, &b);
    assert_eq!(sb["completed"], true, "{sb:#}");
    assert_eq!(terminal_errors(&sa), terminal_errors(&sb));
    let csv = |d: &std::path::Path| std::fs::read(d.join("run.csv")).unwrap();
    assert!(
        csv(&a) == csv(&b),
        "run.csv differs from the clean flight's"
    );
    let sensors: Vec<Sensors> = recorded(&b, "plant/sensors");
    let estimates: Vec<Estimate> = recorded(&b, "estimator/estimate");
    let lost = sensors
        .iter()
        .filter(|f| dropped_by_fault(11, f.step, 0.01))
        .count();
    println!(
        "{lost} of {} frames lost once and sent again; {} estimates",
        sensors.len(),
        estimates.len()
    );
    assert!(lost > 50, "{lost}");
    // One copy of each frame in the record, and an estimate of each.
    let steps: std::collections::BTreeSet<u64> = sensors.iter().map(|f| f.step).collect();
    assert_eq!(steps.len(), sensors.len(), "a frame recorded twice");
    let estimated: std::collections::BTreeSet<u64> = estimates.iter().map(|e| e.step).collect();
    assert_eq!(estimated, steps);
    let log = common::without_ansi(&std::fs::read_to_string(b.join("plant.log")).unwrap());
    assert!(log.contains("sent again"), "{log}");
}
