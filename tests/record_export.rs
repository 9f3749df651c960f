//! `ascent record export` checked by an independent reader: a short real session (Table 3's
//! case, 20 s of flight, lockstep over the bus), its record exported with the CLI, then read by
//! `python/read_record.py` with the `mcap` package from PyPI and `json` (the venv of
//! tests/common). The Python side must see every channel with the message count the Rust
//! mcap reader counts in `record.mcap`, every message decodable as JSON with the fields of its
//! schema, and an altitude series that starts at the launch altitude and climbs. The run
//! folder's figures must also be there as valid PNGs.
mod common;

use common::{ascent_exe, python_venv, scratch_dir};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Messages per topic of an MCAP file, by the Rust mcap reader.
fn counts(path: &Path) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(path).expect("an MCAP file");
    let mut out = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        *out.entry(m.unwrap().channel.topic.clone()).or_insert(0) += 1;
    }
    out
}

#[test]
fn exported_record_is_read_by_the_python_mcap_package_with_the_same_counts() {
    let python = python_venv();
    let _serial = common::session_lock();
    let dir = scratch_dir("record_export");
    let file = common::launch_variant(&dir, "paper/table3.toml", "export", "", "");
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("duration_s = 600.0", "duration_s = 20.0");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("run");
    // 20 s of a 284 s mission: the plant ends the flight (the verdict says incomplete).
    let _ = common::run_ok(&file, &out);

    let record = out.join("record.mcap");
    let o = Command::new(ascent_exe())
        .args(["record", "export"])
        .arg(&record)
        .output()
        .expect("run ascent record export");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "ascent record export failed ({}):\n{stdout}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    println!("{stdout}");
    let exported = out.join("record.foxglove.mcap");
    assert!(exported.exists(), "the default output is beside the record");
    let rust = counts(&record);
    assert_eq!(counts(&exported), rust, "the export keeps every message");
    assert!(stdout.contains(", 0 skipped"), "{stdout}");
    assert!(
        stdout.contains(&format!(
            "{} messages on {} channels",
            rust.values().sum::<u64>(),
            rust.len()
        )),
        "{stdout}"
    );

    let o = Command::new(&python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("python/read_record.py"))
        .arg(&exported)
        .arg("--json")
        .output()
        .expect("run python/read_record.py");
    assert!(
        o.status.success(),
        "read_record.py failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let py: serde_json::Value = serde_json::from_slice(&o.stdout).expect("its JSON");
    println!("read_record.py: {py:#}");
    let py_counts: BTreeMap<String, u64> = py["channels"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v["messages"].as_u64().unwrap()))
        .collect();
    assert_eq!(py_counts, rust, "Python and Rust count different messages");
    for t in [
        "plant/truth",
        "plant/sensors",
        "plant/done",
        "tracker/command",
        "estimator/factors",
        "planner/reference",
        "status/plant",
    ] {
        let key = format!("ascent/export/{t}");
        assert!(rust.get(&key).is_some_and(|n| *n > 0), "no {key}: {rust:?}");
    }
    // 20 s at 0.01 s steps, from the runway (h0 = 0 m) up past 3 km (h ≈ 5 km at 20 s).
    let h = &py["truth_altitude_m"];
    assert_eq!(
        h["count"].as_u64(),
        rust.get("ascent/export/plant/truth").copied()
    );
    assert!(h["count"].as_u64().unwrap() > 1900, "{h}");
    assert_eq!(h["first"]["t_s"].as_f64(), Some(0.0), "{h}");
    assert!(h["first"]["h_m"].as_f64().unwrap().abs() < 1.0, "{h}");
    let last = h["last"]["h_m"].as_f64().unwrap();
    assert!(last > 3000.0 && last < 8000.0, "{h}");
    assert!(
        (h["last"]["t_s"].as_f64().unwrap() - 20.0).abs() < 0.02,
        "{h}"
    );

    // The figures also as PNG: a PNG signature, an IHDR, the size the figure is drawn at.
    for (fig, size) in [
        ("fig3_trajectory", (1040, 600)),
        ("fig4_controls", (1040, 300)),
        ("fig5_dynamic_pressure", (520, 300)),
        ("fig6_planner_time", (640, 360)),
        ("fig7_estimation", (1040, 600)),
    ] {
        assert!(out.join(format!("{fig}.svg")).exists(), "{fig}.svg");
        let png = out.join(format!("{fig}.png"));
        assert_eq!(common::png_size(&png), size, "{}", png.display());
    }
}

#[test]
fn a_truncated_record_is_refused_with_its_name_and_no_panic() {
    let dir = scratch_dir("record_export_truncated");
    let bad = dir.join("cut.mcap");
    // An MCAP header and the start of a record, then nothing: a file cut while written.
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.extend_from_slice(&[0x01, 0x20, 0, 0, 0, 0, 0, 0, 0, 0x04]);
    std::fs::write(&bad, &bytes).unwrap();
    let o = Command::new(ascent_exe())
        .args(["record", "export"])
        .arg(&bad)
        .args(["-o", dir.join("out.mcap").to_str().unwrap()])
        .output()
        .expect("run ascent record export");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("cut.mcap") && stderr.contains("not a readable MCAP record"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!dir.join("out.mcap").exists(), "no output for a bad input");
}
