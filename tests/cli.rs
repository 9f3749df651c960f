//! The `ascent` command as a user runs it: `ascent vehicle` prints the model's quantities
//! as JSON (checked against the library), and `ascent validate` refuses a malformed launch
//! file naming the file, line and key.

mod common;

use ascent_model::dynamics::{forces, Control};
use ascent_model::{ModelParams, Vehicle};
use std::process::Command;

#[test]
fn vehicle_command_prints_the_model_quantities_as_json() {
    let out = Command::new(common::ascent_exe())
        .args([
            "vehicle",
            "--altitude-m",
            "20000",
            "--velocity-mps",
            "1500",
            "--alpha-deg",
            "5",
            "--throttle",
            "1.5",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    let veh = Vehicle::default_vehicle();
    let f = forces(
        &veh,
        &ModelParams::NOMINAL,
        20_000.0,
        1500.0,
        &Control {
            throttle: 1.5,
            alpha: 5f64.to_radians(),
        },
    );
    for (key, want) in [
        ("mach", f.mach),
        ("thrust_n", f.thrust),
        ("lift_n", f.lift),
        ("drag_n", f.drag),
        ("dynamic_pressure_pa", f.q),
    ] {
        let got = j[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} missing in {j}"));
        assert!(
            (got - want).abs() <= 1e-12 * want.abs(),
            "{key}: {got} vs {want}"
        );
    }
    let rho = j["atmosphere"]["density_kg_m3"].as_f64().unwrap();
    assert!(
        (rho - 0.088910).abs() / 0.088910 < 2e-3,
        "US76 density at 20 km: {rho}"
    );
    // A bad argument is an error with a message, not a panic.
    let bad = Command::new(common::ascent_exe())
        .args(["vehicle", "--altitude-m", "200000"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--altitude-m"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

#[test]
fn validate_names_file_line_and_key_of_a_bad_launch_file() {
    let dir = common::scratch_dir("cli_validate");
    let good = dir.join("good.toml");
    std::fs::write(&good, "[session]\nname = \"ok\"\nduration_s = 10.0\n").unwrap();
    let out = Command::new(common::ascent_exe())
        .args(["validate", good.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // (file, text, key named, line of the fault)
    let cases = [
        ("unknown_key.toml", "[session]\nname = \"x\"\nduration_s = 10.0\nsped = 3\n", "sped", 4),
        ("bad_step.toml", "[session]\nname = \"x\"\nduration_s = 10.0\nstep_s = -1.0\n", "session.step_s", 4),
        ("bad_noise.toml", "[session]\nname = \"x\"\nduration_s = 10.0\n[plant]\nnoise = { velocity_mps = -0.1 }\n", "noise.velocity_mps", 5),
    ];
    for (name, text, key, line) in cases {
        let f = dir.join(name);
        std::fs::write(&f, text).unwrap();
        let out = Command::new(common::ascent_exe())
            .args(["validate", f.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name} was accepted");
        let names_line =
            err.contains(&format!("line {line}")) || err.contains(&format!(":{line}:"));
        assert!(
            err.contains(name) && err.contains(key) && names_line,
            "{name}: {err}"
        );
    }
}

/// A flight that runs to its end but misses its mission (Table 3 on the off-board reference
/// alone: the vehicle loops) makes `ascent run` exit with its own code, 3, and the summary's
/// verdict names every bound it missed; a clean flight exits 0 with a successful verdict.
#[test]
fn a_missed_mission_exits_with_its_own_code_and_names_the_bounds() {
    let dir = common::scratch_dir("cli_verdict");
    let run = |file: &str, out: &str| {
        let path = format!("{}/launch/paper/{file}", env!("CARGO_MANIFEST_DIR"));
        let out_dir = dir.join(out).display().to_string();
        let o = Command::new(common::ascent_exe())
            .args(["run", &path, "--in-process", "--out", &out_dir])
            .output()
            .unwrap();
        (o, common::summary(&dir.join(out)))
    };
    let (o, s) = run("table3_no_regen.toml", "missed");
    println!("{}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(
        o.status.code(),
        Some(common::MISSION_MISSED_EXIT),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v = &s["verdict"];
    assert_eq!(v["success"], false, "{v}");
    let checks: Vec<&str> = v["misses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["check"].as_str().unwrap())
        .collect();
    for c in ["altitude", "velocity", "looped"] {
        assert!(checks.contains(&c), "{c} not in {checks:?}");
    }
    assert!(String::from_utf8_lossy(&o.stdout).contains("verdict              MISSED"));
    let (o, s) = run("nominal.toml", "nominal");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(s["verdict"]["success"], true, "{}", s["verdict"]);
}
