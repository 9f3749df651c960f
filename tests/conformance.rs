//! The conformance kit (`ascent conformance <role> -- <command…>`, msgs/PROTOCOL.md,
//! "Checking a node"): it passes on the Python estimator (python/estimator_node.py, through
//! the venv of tests/python_estimator.rs) and on the built-in Rust estimator run as an
//! external command, and fails — exit code 4, naming the broken rule — on each broken
//! fixture under tests/fixtures/conformance/ (no final status, ignores Stop, answers with the
//! wrong step, never answers again), and with exit code 1 on a command that cannot start.
//!
//! Short flights (the nominal case cut to 2 s), lockstep mostly: the broken fixtures fly
//! the lockstep session only. The tests hold `session_lock` (one session at a time on the
//! CI machine's two cores); the kit's own bounds are generous and nothing here is timed.
mod common;

use common::{ascent_exe, python_venv, scratch_dir, session_lock};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// `ascent conformance estimator --out <scratch> [extra…] -- <node…>`.
fn conformance(name: &str, extra: &[&str], node: &[String]) -> (Output, String) {
    let out = scratch_dir(&format!("conformance_{name}"));
    let o = Command::new(ascent_exe())
        .args(["conformance", "estimator", "--out"])
        .arg(&out)
        .args(extra)
        .arg("--")
        .args(node)
        .output()
        .expect("run ascent conformance");
    let report = String::from_utf8_lossy(&o.stdout).into_owned();
    println!("--- {name}: {}\n{report}", o.status);
    (o, report)
}

fn python_node(script: &Path) -> Vec<String> {
    vec![
        python_venv().display().to_string(),
        script.display().to_string(),
    ]
}

fn fixture(name: &str) -> PathBuf {
    Path::new(ROOT)
        .join("tests/fixtures/conformance")
        .join(name)
}

fn assert_passed(name: &str, o: &Output, report: &str) {
    assert!(
        o.status.success(),
        "{name}: the kit failed ({}):\n{report}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!report.contains("FAILED"), "{name}:\n{report}");
    assert!(report.contains("checks passed"), "{name}:\n{report}");
}

/// The broken node fails, with the kit's exit code for a failed check, and the report's
/// failed lines include `rule`.
fn assert_fails_rule(name: &str, o: &Output, report: &str, rule: &str) {
    assert_eq!(
        o.status.code(),
        Some(4),
        "{name}: expected the kit's failed-check exit code 4:\n{report}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let failed: Vec<&str> = report.lines().filter(|l| l.starts_with("FAILED")).collect();
    assert!(
        failed.iter().any(|l| l.contains(rule)),
        "{name}: no failed `{rule}` check:\n{report}"
    );
}

#[test]
fn the_python_estimator_conforms() {
    let _lock = session_lock();
    let node = python_node(&Path::new(ROOT).join("python/estimator_node.py"));
    let (o, report) = conformance("python", &[], &node);
    assert_passed("python", &o, &report);
    for rule in [
        "start.liveliness",
        "start.silent-before-start",
        "lockstep.pairing",
        "sequence.per-key",
        "retransmission",
        "corrupt-sample",
        "stop.final-status",
        "stop.exit",
        "outputs.match-builtin",
        "realtime.completes",
    ] {
        assert!(report.contains(rule), "no {rule} check:\n{report}");
    }
}

#[test]
fn the_rust_estimator_conforms() {
    let _lock = session_lock();
    let node = vec![
        ascent_exe().display().to_string(),
        "node".into(),
        "estimator".into(),
    ];
    let (o, report) = conformance("rust", &["--no-realtime"], &node);
    assert_passed("rust", &o, &report);
    // The built-in node against itself: the same bytes.
    assert!(
        report.contains("largest difference 0.00e0"),
        "the Rust node differs from itself:\n{report}"
    );
}

#[test]
fn broken_nodes_fail_naming_the_rule() {
    let _lock = session_lock();
    // Lockstep only; the kit's bounds on a stalled loop and on the exit after Stop at 5 s
    // (a healthy step takes milliseconds, a healthy exit a fraction of a second).
    let lockstep_only = [
        "--no-compare",
        "--no-realtime",
        "--stall-timeout-s",
        "5",
        "--stop-timeout-s",
        "5",
    ];
    for (script, rule) in [
        ("estimator_no_status.py", "stop.final-status"),
        ("estimator_ignores_stop.py", "stop.exit"),
        ("estimator_wrong_step.py", "lockstep.pairing"),
        ("estimator_no_resend.py", "retransmission"),
    ] {
        let (o, report) = conformance(script, &lockstep_only, &python_node(&fixture(script)));
        assert_fails_rule(script, &o, &report, rule);
    }
}

#[test]
fn a_command_that_cannot_start_is_a_program_error() {
    let _lock = session_lock();
    let (o, report) = conformance(
        "missing",
        &["--no-compare", "--no-realtime"],
        &["/nonexistent/node".to_string()],
    );
    assert_eq!(o.status.code(), Some(1), "{report}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("cannot start the node under test"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
