//! Node faults over the real bus (every node its own process, lockstep on the nominal case),
//! injected by the launch file's `[faults] kill` (the launcher sends SIGKILL once the plant's
//! time passes `at_s`):
//!
//! - the planner killed at 20 s and restarted (`restart = "on-failure"`): the tracker's gate
//!   releases the regeneration it waited for, the tracker flies the last reference, the
//!   planner re-joins and regenerates; the session completes;
//! - the estimator killed at 32 s (between two regenerations) and restarted: the tracker holds its last command while no
//!   estimate comes (`StaleEstimate`), the new estimator initialises mid-flight and tracking
//!   resumes; the session completes;
//! - the tracker killed at 30 s (not restartable): the plant holds the last command for
//!   `[plant] tracker_loss_hold_s`, then ends the session, not completed, naming the tracker.
//!
//! Each test also checks that the fault really happened (the summary's fault log, a second
//! log file of the restarted node, the gap it left in the record).
mod common;

use ascent_msgs::{Command, Estimate, PlannerStatus, TrackerStatus, Truth};
use common::{fault_events, launch_variant, recorded, run_ok, scratch_dir, terminal_errors};

fn nominal_with(dir: &std::path::Path, name: &str, extra: &str) -> std::path::PathBuf {
    launch_variant(dir, "paper/nominal.toml", name, "", extra)
}

#[test]
fn planner_killed_mid_flight_restarts_rejoins_and_the_flight_completes() {
    let _serial = common::session_lock();
    let dir = scratch_dir("fault_planner");
    let file = nominal_with(
        &dir,
        "kill_planner",
        "[nodes.planner]\nrestart = \"on-failure\"\nmax_restarts = 2\n\n[faults]\nkill = [{ node = \"planner\", at_s = 20.0 }]\n",
    );
    let out = dir.join("run");
    let s = run_ok(&file, &out);
    let (dh, dv, dt) = terminal_errors(&s);
    let ev = fault_events(&s);
    println!("terminal errors: {dh:+.3} m {dv:+.3} m/s {dt:+.4} deg; faults {ev:?}");
    assert_eq!(s["completed"], true, "{s:#}");
    // The kill, the restart and the new token, in that order, just after 20 s.
    let at = |what: &str| {
        ev.iter()
            .find(|(n, e, _)| n == "planner" && e == what)
            .unwrap_or_else(|| panic!("no `{what}` of the planner in {ev:?}"))
            .2
    };
    let killed = at("killed");
    assert!((20.0..20.5).contains(&killed), "killed at {killed}");
    assert!(at("restarted") >= killed && at("alive") >= at("restarted"));
    let log = std::fs::read_to_string(out.join("planner.restart1.log")).expect("restart log");
    assert!(log.contains("rejoining"), "{log}");
    // The record: no regeneration answered between the kill and the re-join (the gap), and
    // converged regenerations of the new planner after it.
    let statuses: Vec<PlannerStatus> = recorded(&out, "planner/status");
    let ids: Vec<u64> = statuses.iter().map(|s| s.request_id).collect();
    let last = *ids.iter().max().unwrap();
    let missing: Vec<u64> = (1..=last).filter(|n| !ids.contains(n)).collect();
    println!("requests answered {ids:?}; missing {missing:?}");
    assert!(!missing.is_empty(), "no gap in the regenerations: {ids:?}");
    assert!(missing.iter().all(|&n| n >= 4), "{missing:?}");
    let rejoined = at("alive");
    let after: Vec<&PlannerStatus> = statuses
        .iter()
        .filter(|s| s.planned_from_s > rejoined && s.outcome == ascent_msgs::PlanOutcome::Converged)
        .collect();
    assert!(
        after.len() >= 3,
        "the restarted planner regenerated {} times",
        after.len()
    );
    // The tracker released the gate rather than waiting out its timeout: the log says so.
    let tracker_log = std::fs::read_to_string(out.join("tracker.log")).unwrap();
    assert!(tracker_log.contains("the planner is gone"), "{tracker_log}");
    // Within Table 5's worst case (0.153 m, 0.72 m/s, 0.066°), as without the fault: the
    // restart took about a second of flight (lockstep is paced at real time meanwhile).
    assert!(
        dh.abs() < 0.153 && dv.abs() < 0.72 && dt.abs() < 0.066,
        "{dh} {dv} {dt}"
    );
    assert!(
        rejoined - killed < 5.0,
        "the planner was away {} s",
        rejoined - killed
    );
}

#[test]
fn estimator_killed_mid_flight_the_tracker_holds_and_a_new_estimator_takes_over() {
    let _serial = common::session_lock();
    let dir = scratch_dir("fault_estimator");
    let file = nominal_with(
        &dir,
        "kill_estimator",
        "[nodes.estimator]\nrestart = \"on-failure\"\n\n[faults]\nkill = [{ node = \"estimator\", at_s = 32.0 }]\n",
    );
    let out = dir.join("run");
    let s = run_ok(&file, &out);
    let (dh, dv, dt) = terminal_errors(&s);
    let ev = fault_events(&s);
    println!("terminal errors: {dh:+.3} m {dv:+.3} m/s {dt:+.4} deg; faults {ev:?}");
    assert_eq!(s["completed"], true, "{s:#}");
    assert!(ev
        .iter()
        .any(|(n, e, t)| n == "estimator" && e == "killed" && *t >= 32.0));
    assert!(ev
        .iter()
        .any(|(n, e, _)| n == "estimator" && e == "restarted"));
    let log = std::fs::read_to_string(out.join("estimator.restart1.log")).expect("restart log");
    assert!(log.contains("observer initialised"), "{log}");
    // The gap: steps without an estimate, each answered with the held command.
    let commands: Vec<Command> = recorded(&out, "tracker/command");
    let held: Vec<&Command> = commands
        .iter()
        .filter(|c| c.status == TrackerStatus::StaleEstimate)
        .collect();
    let estimates: Vec<Estimate> = recorded(&out, "estimator/estimate");
    let est_steps: std::collections::BTreeSet<u64> = estimates.iter().map(|e| e.step).collect();
    let (first, last) = (
        held.first().expect("no held command").header.sim_time_s,
        held.last().unwrap().header.sim_time_s,
    );
    println!(
        "{} steps held from t = {first:.2} to {last:.2} s; {} estimates",
        held.len(),
        estimates.len()
    );
    assert!(first >= 32.0, "held from {first}");
    assert!(held.iter().all(|c| !est_steps.contains(&c.step)));
    // Each held command is the command of the step before: the hold.
    for c in &held {
        let prev = commands.iter().find(|p| p.step + 1 == c.step).unwrap();
        assert_eq!((prev.throttle, prev.alpha_rad), (c.throttle, c.alpha_rad));
    }
    // Estimates again after the hold, to the end.
    assert!(estimates.iter().any(|e| e.header.sim_time_s > last + 10.0));
    assert!(
        dh.abs() < 0.5 && dv.abs() < 0.1 && dt.abs() < 0.01,
        "{dh} {dv} {dt}"
    );
}

#[test]
fn tracker_killed_the_plant_holds_then_ends_the_session_naming_the_tracker() {
    let _serial = common::session_lock();
    let dir = scratch_dir("fault_tracker");
    let file = nominal_with(
        &dir,
        "kill_tracker",
        "[plant]\ntracker_loss_hold_s = 1.5\n\n[faults]\nkill = [{ node = \"tracker\", at_s = 30.0 }]\n",
    );
    let out = dir.join("run");
    let s = run_ok(&file, &out);
    println!("{}: {}", s["completed"], s["end_reason"]);
    assert_eq!(s["completed"], false, "{s:#}");
    let reason = s["end_reason"].as_str().unwrap();
    assert!(reason.contains("tracker lost"), "{reason}");
    assert!(reason.contains("1.50 s"), "{reason}");
    let ev = fault_events(&s);
    assert!(
        ev.iter().any(|(n, e, _)| n == "tracker" && e == "died"),
        "{ev:?}"
    );
    // The last command, then the plant flying on it for the hold.
    let commands: Vec<Command> = recorded(&out, "tracker/command");
    let truths: Vec<Truth> = recorded(&out, "plant/truth");
    let t_cmd = commands.last().unwrap().header.sim_time_s;
    let t_end = truths.last().unwrap().header.sim_time_s;
    println!("last command at {t_cmd:.2} s, last truth at {t_end:.2} s");
    assert!((29.95..30.5).contains(&t_cmd), "{t_cmd}");
    let final_time = s["final_time_s"].as_f64().unwrap();
    assert!(
        (final_time - t_end).abs() < 0.011,
        "{final_time} vs {t_end}"
    );
    assert!(
        (1.45..1.7).contains(&(t_end - t_cmd)),
        "held for {} s",
        t_end - t_cmd
    );
    // The controls stay as they were (zero-order hold) to the end.
    let hold: Vec<&Truth> = truths
        .iter()
        .filter(|t| t.header.sim_time_s > t_cmd + 0.02)
        .collect();
    assert!(hold.len() > 100);
    for t in &hold {
        assert_eq!(
            (t.throttle, t.alpha_rad),
            (hold[0].throttle, hold[0].alpha_rad)
        );
    }
}
