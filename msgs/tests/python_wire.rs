//! The wire spec is implementable in another language: a Python reader/writer written from
//! `WIRE.md` alone (standard library `struct` only) decodes and re-encodes every golden
//! vector byte for byte.

use std::path::Path;
use std::process::Command;

#[test]
fn python_reader_written_from_wire_md_round_trips_every_golden_vector() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new("python3")
        .arg(dir.join("conformance/wire_check.py"))
        .arg(dir.join("golden"))
        .output()
        .expect("python3 is needed for the wire conformance check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "wire_check.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let decoded = stdout.lines().filter(|l| !l.trim().is_empty()).count();
    assert!(
        decoded >= 10,
        "expected every message type to be decoded, got:\n{stdout}"
    );
}
