//! `ascent replay`: each built-in node of a lockstep session fed its inputs from the
//! session's record, over a real router, publishes every message of the record again (bit
//! for bit but for the planner's wall-clock solve times); a node changed on purpose (the
//! estimator with another observer bandwidth) is reported at the first message where it
//! diverges;
//! and a corrupt record is refused naming the file and the byte offset.
mod common;

use common::{ascent_exe, run_ok, scratch_dir};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The exit code of a replay that diverged (`ascent_launch::commands::replay::DIVERGED_EXIT`).
const DIVERGED_EXIT: i32 = 4;

fn replay(record: &Path, role: &str, out: &Path, command: &[&str]) -> Output {
    let mut c = Command::new(ascent_exe());
    c.arg("replay")
        .arg(record)
        .args(["--node", role, "--timeout-s", "60", "--out"])
        .arg(out);
    if !command.is_empty() {
        c.arg("--").args(command);
    }
    c.output().expect("run ascent replay")
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The number in "N messages of the node compared".
fn compared(stdout: &str) -> usize {
    stdout
        .split(" messages of the node compared")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

/// The record of the nominal session in lockstep, flown once for both tests.
fn nominal_record() -> &'static Path {
    static RECORD: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    RECORD.get_or_init(|| {
        let run = scratch_dir("replay_record");
        run_ok(&Path::new(ROOT).join("launch/paper/nominal.toml"), &run);
        run.join("record.mcap")
    })
}

#[test]
fn every_built_in_node_replays_its_lockstep_record_and_a_changed_one_shows_where_it_diverges() {
    let dir = scratch_dir("replay");
    let record = nominal_record();
    for role in ["plant", "estimator", "tracker", "planner"] {
        let o = replay(record, role, &dir.join(format!("replay-{role}")), &[]);
        let out = text(&o);
        assert!(o.status.success(), "{role}: {out}");
        assert!(out.contains("IDENTICAL"), "{role}: {out}");
        // Every step's outputs: the nominal flight is about 12 900 steps of 10 ms.
        let n = compared(&out);
        let least = if role == "planner" { 20 } else { 12_000 };
        assert!(n >= least, "{role}: {n} compared\n{out}");
    }

    // The same node given as a command, as an external one would be.
    let exe = ascent_exe();
    let as_command = [exe.to_str().unwrap(), "node", "estimator"];
    let o = replay(
        record,
        "estimator",
        &dir.join("replay-command"),
        &as_command,
    );
    assert!(
        o.status.success() && text(&o).contains("IDENTICAL"),
        "{}",
        text(&o)
    );

    // The estimator changed on purpose: its observer's velocity bandwidth 0.5 → 0.6 from
    // the same inputs. Its estimates then differ from the record's; the replay names the
    // first one and the field.
    let recorded = std::fs::read_to_string(record.with_file_name("estimator.toml")).unwrap();
    assert!(recorded.contains("omega_v = 0.5\n"), "{recorded}");
    let changed = dir.join("changed.toml");
    std::fs::write(
        &changed,
        recorded.replace("omega_v = 0.5\n", "omega_v = 0.6\n"),
    )
    .unwrap();
    let mut c = Command::new(ascent_exe());
    c.arg("replay")
        .arg(record)
        .args(["--node", "estimator", "--timeout-s", "60", "--config"])
        .arg(&changed)
        .arg("--out")
        .arg(dir.join("replay-changed"));
    let o = c.output().expect("run ascent replay");
    let out = text(&o);
    assert_eq!(o.status.code(), Some(DIVERGED_EXIT), "{out}");
    assert!(out.contains("DIVERGED at t = "), "{out}");
    assert!(out.contains("ascent/nominal/estimator/"), "{out}");
    assert!(
        out.contains("recorded:") && out.contains("published:"),
        "{out}"
    );
}

#[test]
fn a_corrupt_record_is_refused_naming_the_file_and_the_offset() {
    let dir = scratch_dir("replay_corrupt");
    let bytes = std::fs::read(nominal_record()).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o = replay(&cut, "estimator", &dir.join("r"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        err.contains("cut.mcap") && err.contains("byte offset"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    // A record without the launch metadata (here: none at all) names what is missing.
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"not an mcap file").unwrap();
    let o = replay(&empty, "estimator", &dir.join("r2"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        err.contains("empty.mcap") && err.contains("byte offset 0"),
        "{err}"
    );
}
