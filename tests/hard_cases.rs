//! Flights that once failed, flown end to end in deadline-faithful lockstep (in process, as a
//! campaign worker flies them): each must end in a SUCCESS verdict (`ascent run` exits 0).
mod common;

use common::{ascent_exe, scratch_dir};
use std::process::Command;

/// Case 353 of the seed-2022 Table 4 campaign: factors that move by 9 % at the first
/// identification, under the jump solve's 10 %, so the warm solve fails and the continuation
/// needs more than one budget. It looped (Δh −18.8 km) when carried work was dropped, and
/// again (path angle to 374°) when the budget weighed each QP by its size and the
/// continuation's steps solved the elastic QP, 1.4 times the plain one's cost.
#[test]
fn case_353_of_seed_2022_flies_to_the_target() {
    let dir = scratch_dir("hard_case_353");
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/launch/examples/table4_seed2022_case353.toml"
    );
    let o = Command::new(ascent_exe())
        .args(["run", file, "--in-process", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&o.stdout);
    println!("{printed}");
    assert!(
        o.status.success(),
        "exit {:?}: {}\n{}",
        o.status.code(),
        printed,
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        printed.contains("verdict              SUCCESS"),
        "{printed}"
    );
}
