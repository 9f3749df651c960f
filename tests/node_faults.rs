//! Node faults over the real bus (every node its own process, lockstep on the nominal case),
//! injected by the launch file's `[faults] kill` (the launcher sends SIGKILL once the plant's
//! time passes `at_s`; the plant's fault barriers make that a defined step, and `down_s` the
//! restart's step, so each record below has the same shape in every run):
//!
//! - the planner killed at 20 s and restarted at 22 s (`restart = "on-failure"`): the
//!   regeneration due at 20 s is not answered, the tracker flies the last reference, the
//!   planner re-joins and regenerates; the session completes;
//! - the estimator killed at 32 s (between two regenerations) and restarted at 32.3 s: the
//!   tracker holds its last command while no estimate comes (`StaleEstimate`) and over the
//!   new estimator's rejoin window, exactly those steps; tracking resumes after it and the
//!   session completes;
//! - the tracker killed at 30 s (not restartable): the plant holds the last command for
//!   `[plant] tracker_loss_hold_s`, then ends the session, not completed, naming the tracker.
//!
//! Each test also checks that the fault really happened (the summary's fault log, a second
//! log file of the restarted node, the gap it left in the record).
mod common;

use ascent_msgs::{
    Command, Estimate, EstimatorStatus, PlannerStatus, Sensors, TrackerStatus, Truth,
};
use common::{fault_events, launch_variant, recorded, run_ok, scratch_dir, terminal_errors};
use std::collections::BTreeSet;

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
        "[nodes.planner]\nrestart = \"on-failure\"\nmax_restarts = 2\n\n[faults]\nkill = [{ node = \"planner\", at_s = 20.0, down_s = 2.0 }]\n",
    );
    let out = dir.join("run");
    let s = run_ok(&file, &out);
    let (dh, dv, dt) = terminal_errors(&s);
    let ev = fault_events(&s);
    println!("terminal errors: {dh:+.3} m {dv:+.3} m/s {dt:+.4} deg; faults {ev:?}");
    assert_eq!(s["completed"], true, "{s:#}");
    // The kill at the step of 20 s, the restart and the new token at the step of 22 s (the
    // plant's fault barriers hold those steps).
    let at = |what: &str| {
        ev.iter()
            .find(|(n, e, _)| n == "planner" && e == what)
            .unwrap_or_else(|| panic!("no `{what}` of the planner in {ev:?}"))
            .2
    };
    let killed = at("killed");
    assert!((killed - 20.0).abs() < 1e-6, "killed at {killed}");
    assert!(
        (at("restarted") - 22.0).abs() < 1e-6,
        "restarted at {}",
        at("restarted")
    );
    assert!(
        (22.0 - 1e-6..22.5).contains(&at("alive")),
        "its token at {}",
        at("alive")
    );
    let log = std::fs::read_to_string(out.join("planner.restart1.log")).expect("restart log");
    assert!(log.contains("rejoining"), "{log}");
    // The record: no regeneration answered between the kill and the re-join (the gap), and
    // converged regenerations of the new planner after it.
    let statuses: Vec<PlannerStatus> = recorded(&out, "planner/status");
    let ids: Vec<u64> = statuses.iter().map(|s| s.request_id).collect();
    let last = *ids.iter().max().unwrap();
    let missing: Vec<u64> = (1..=last).filter(|n| !ids.contains(n)).collect();
    println!("requests answered {ids:?}; missing {missing:?}");
    // Only the regeneration due at 20 s, the step the planner died before, has no answer.
    assert_eq!(missing, [4], "answered {ids:?}");
    let rejoined = at("alive");
    let after: Vec<&PlannerStatus> = statuses
        .iter()
        .filter(|s| s.planned_from_s > rejoined && s.outcome.published_reference())
        .collect();
    assert!(
        after.len() >= 3,
        "the restarted planner regenerated {} times",
        after.len()
    );
    // The tracker released the gate rather than waiting out its timeout: the log says so.
    let tracker_log = std::fs::read_to_string(out.join("tracker.log")).unwrap();
    assert!(tracker_log.contains("the planner is gone"), "{tracker_log}");
    // Within Table 5's worst case (0.153 m, 0.72 m/s, 0.066°), as without the fault.
    assert!(
        dh.abs() < 0.153 && dv.abs() < 0.72 && dt.abs() < 0.066,
        "{dh} {dv} {dt}"
    );
}

#[test]
fn estimator_killed_mid_flight_the_tracker_holds_and_a_new_estimator_takes_over() {
    let _serial = common::session_lock();
    let dir = scratch_dir("fault_estimator");
    let file = nominal_with(
        &dir,
        "kill_estimator",
        "[nodes.estimator]\nrestart = \"on-failure\"\n\n[faults]\nkill = [{ node = \"estimator\", at_s = 32.0, down_s = 0.3 }]\n",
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
        .any(|(n, e, t)| n == "estimator" && e == "restarted" && *t + 1e-9 >= 32.3));
    let log = std::fs::read_to_string(out.join("estimator.restart1.log")).expect("restart log");
    assert!(log.contains("observer initialised"), "{log}");

    // The shape the fault barriers define, the same in every run (docs/faults.md): the
    // estimator dies after answering the step before 32.0 s and before it sees that step;
    // its restart sees the step at 32.3 s first, answers its 0.3 s rejoin window
    // `Initialising`, and estimates from the step after the window on.
    let sensors: Vec<Sensors> = recorded(&out, "plant/sensors");
    let first_at = |t0: f64| {
        sensors
            .iter()
            .find(|f| f.header.sim_time_s + 1e-9 >= t0)
            .unwrap()
            .step
    };
    let (killed, back) = (first_at(32.0), first_at(32.3));
    let resumed = back + 30; // 0.3 s of 0.01 s steps
    let commands: Vec<Command> = recorded(&out, "tracker/command");
    let held: BTreeSet<u64> = commands
        .iter()
        .filter(|c| c.status == TrackerStatus::StaleEstimate)
        .map(|c| c.step)
        .collect();
    let estimates: Vec<Estimate> = recorded(&out, "estimator/estimate");
    let steps_with = |ok: bool| -> BTreeSet<u64> {
        estimates
            .iter()
            .filter(|e| (e.status != EstimatorStatus::Initialising) == ok)
            .map(|e| e.step)
            .collect()
    };
    let (flown, initialising) = (steps_with(true), steps_with(false));
    println!(
        "held steps {:?}..={:?} ({}), initialising {:?}..={:?}; killed at step {killed}, back at {back}",
        held.first(),
        held.last(),
        held.len(),
        initialising.first(),
        initialising.last()
    );
    assert_eq!(held, (killed..resumed).collect::<BTreeSet<u64>>());
    assert_eq!(initialising, (back..resumed).collect::<BTreeSet<u64>>());
    let last_step = commands.iter().map(|c| c.step).max().unwrap();
    let expected_flown: BTreeSet<u64> = (0..killed).chain(resumed..=last_step).collect();
    assert!(
        expected_flown.is_subset(&flown) && flown.is_disjoint(&held),
        "estimates at held steps: {:?}; steps without one: {:?}",
        flown.intersection(&held).collect::<Vec<_>>(),
        expected_flown
            .difference(&flown)
            .take(10)
            .collect::<Vec<_>>()
    );
    // Each held command is the command of the step before: the hold.
    for c in commands.iter().filter(|c| held.contains(&c.step)) {
        let prev = commands.iter().find(|p| p.step + 1 == c.step).unwrap();
        assert_eq!((prev.throttle, prev.alpha_rad), (c.throttle, c.alpha_rad));
    }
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
    // The verdict: missed, first of all because the flight did not complete.
    assert_eq!(s["verdict"]["success"], false, "{}", s["verdict"]);
    assert_eq!(s["verdict"]["misses"][0]["check"], "not_completed");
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
    // The barrier: the tracker died after answering the step before 30 s, in every run.
    assert!((t_cmd - 29.99).abs() < 1e-6, "last command at {t_cmd}");
    let final_time = s["final_time_s"].as_f64().unwrap();
    assert!(
        (final_time - t_end).abs() < 0.011,
        "{final_time} vs {t_end}"
    );
    assert!(
        (t_end - 31.5).abs() < 1e-6,
        "the hold of 1.5 s from 30 s ended at {t_end}"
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
