//! The estimator node in another language: `python/estimator_node.py` (eclipse-zenoh
//! 1.10.2, written from `msgs/WIRE.md`) replaces the Rust estimator in a full guidance
//! session over the bus, through the launch file's `[nodes.estimator] command`.
//!
//! The test sets everything up by itself: a venv under the target dir (`python3 -m venv`,
//! `pip install -r python/requirements.txt` from PyPI; created once, reused while complete
//! and built from the same requirements). A failed install fails the test, naming the step.
//! `ASCENT_PYTHON` overrides the interpreter that creates the venv (default `python3`).
//!
//! Checks: the Python wire module round-trips the golden vectors; the Python model (scipy
//! splines) matches `ascent_model::dynamics::forces`; the nominal session with the Python
//! estimator completes within Table 5's worst case with no failed regeneration; its
//! estimates agree with those of the Rust estimator's run of the same launch file.
mod common;

use ascent_model::dynamics::{forces, Control};
use ascent_model::{ModelParams, Vehicle};
use common::{ascent_exe, python_venv, scratch_dir};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run_session(file: &Path, out: &Path) -> (serde_json::Value, f64) {
    let started = Instant::now();
    let o = Command::new(ascent_exe())
        .arg("run")
        .arg(file)
        .args(["--out", out.to_str().unwrap()])
        .output()
        .expect("run ascent");
    let wall = started.elapsed().as_secs_f64();
    let log = |n: &str| std::fs::read_to_string(out.join(n)).unwrap_or_default();
    assert!(
        o.status.success(),
        "ascent run {} failed:\n{}\n{}\n--- estimator.log\n{}",
        file.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
        log("estimator.log")
    );
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    (serde_json::from_str(&text).unwrap(), wall)
}

/// run.csv as (header, rows of strings).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).expect("run.csv");
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

/// Every message the Python node published, as the session record holds it: the Zenoh
/// encoding the Rust subscribers require, decodable by the Rust codec, header sequences
/// 1, 2, 3, ... per key. Returns the message count per key (all keys of the record).
fn check_record(dir: &Path) -> std::collections::BTreeMap<String, usize> {
    use ascent_msgs::codec::{decode, encoding_string};
    use ascent_msgs::{Estimate, Message, ModelFactors, NodeStatus};
    let bytes = std::fs::read(dir.join("record.mcap")).expect("record.mcap");
    let mut count = std::collections::BTreeMap::new();
    let mut sequences: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        *count.entry(topic.clone()).or_insert(0) += 1;
        fn seq<M: Message>(topic: &str, enc: &str, data: &[u8]) -> u64 {
            assert_eq!(enc, encoding_string::<M>(), "encoding on {topic}");
            let msg = decode::<M>(data).unwrap_or_else(|e| panic!("{topic}: {e}"));
            assert_eq!(msg.header().sender, "estimator", "{topic}");
            msg.header().sequence
        }
        let enc = m.channel.message_encoding.as_str();
        let s = if topic.ends_with("/estimator/estimate") {
            seq::<Estimate>(&topic, enc, &m.data)
        } else if topic.ends_with("/estimator/factors") {
            seq::<ModelFactors>(&topic, enc, &m.data)
        } else if topic.ends_with("/status/estimator") {
            seq::<NodeStatus>(&topic, enc, &m.data)
        } else {
            continue;
        };
        sequences.entry(topic).or_default().push(s);
    }
    for name in ["estimator/estimate", "estimator/factors"] {
        let (topic, seqs) = sequences
            .iter()
            .find(|(k, _)| k.ends_with(name))
            .unwrap_or_else(|| panic!("no {name} in the record"));
        let mut sorted = seqs.clone();
        sorted.sort_unstable();
        assert!(
            sorted.iter().enumerate().all(|(i, s)| *s == i as u64 + 1),
            "{topic}: sequences are not 1, 2, 3, ..."
        );
    }
    count
}

#[test]
fn python_wire_module_round_trips_the_golden_vectors() {
    let python = python_venv();
    let o = Command::new(&python)
        .arg(Path::new(ROOT).join("python/ascent_wire.py"))
        .arg(Path::new(ROOT).join("msgs/golden"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 6);
}

#[test]
fn python_model_matches_the_rust_model() {
    let python = python_venv();
    // A grid over the flight envelope, including points outside the tables (clamped).
    let mut points: Vec<[f64; 4]> = Vec::new();
    for h in [
        -500.0, 0.0, 350.0, 7_777.0, 11_000.0, 20_000.0, 33_333.0, 45_000.0, 86_000.0, 95_000.0,
    ] {
        for v in [50.0, 80.0, 333.0, 700.0, 1_500.0, 2_400.0, 3_700.0] {
            for a in [-5.0, -3.0, 0.0, 4.4, 12.0, 21.0] {
                for p in [0.0, 0.3, 1.0, 1.85, 2.0] {
                    points.push([h, v, a, p]);
                }
            }
        }
    }
    let script = r#"
import json, math, sys
sys.path.insert(0, sys.argv[1])
from ascent_model import Vehicle, Factors
veh = Vehicle()
pts = json.load(sys.stdin)
print(json.dumps([veh.forces(Factors(), h, v, p, a * (math.pi / 180)) for h, v, a, p in pts]))
"#;
    let mut child = Command::new(&python)
        .args(["-c", script])
        .arg(Path::new(ROOT).join("python"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(serde_json::to_string(&points).unwrap().as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    let py: Vec<serde_json::Map<String, serde_json::Value>> =
        serde_json::from_slice(&o.stdout).unwrap();
    let veh = Vehicle::default_vehicle();
    // (quantity, python, rust) for every point; differences relative to the quantity's
    // largest magnitude over the grid (Isp is 0 at zero throttle, scipy gives ~1e-14 there).
    let mut pairs: Vec<(&str, String, f64, f64)> = Vec::new();
    for (pt, q) in points.iter().zip(&py) {
        let [h, v, a, p] = *pt;
        let f = forces(
            &veh,
            &ModelParams::NOMINAL,
            h,
            v,
            &Control {
                throttle: p,
                alpha: a.to_radians(),
            },
        );
        for (name, rust) in [
            ("rho", f.rho),
            ("speed_of_sound", f.speed_of_sound),
            ("mach", f.mach),
            ("q", f.q),
            ("cl", f.cl),
            ("cd", f.cd),
            ("ca", f.ca),
            ("isp", f.isp),
            ("lift", f.lift),
            ("drag", f.drag),
            ("thrust", f.thrust),
            ("fuel_flow", f.fuel_flow),
            ("gravity", f.gravity),
        ] {
            pairs.push((name, format!("{pt:?}"), q[name].as_f64().unwrap(), rust));
        }
    }
    let mut scale: std::collections::BTreeMap<&str, f64> = Default::default();
    for (name, _, _, rust) in &pairs {
        let s = scale.entry(name).or_insert(0.0);
        *s = s.max(rust.abs());
    }
    let mut worst = (0.0f64, String::new());
    for (name, at, x, rust) in &pairs {
        let rel = (x - rust).abs() / scale[name];
        if rel > worst.0 {
            worst = (rel, format!("{name} at {at}: python {x}, rust {rust}"));
        }
    }
    println!(
        "python vs rust model, worst relative difference: {:.2e} ({})",
        worst.0, worst.1
    );
    assert!(worst.0 < 1e-11, "{}", worst.1);
}

#[test]
fn python_estimator_flies_the_nominal_session_like_the_rust_one() {
    let started = Instant::now();
    let python = python_venv();
    let setup_s = started.elapsed().as_secs_f64();
    let dir = scratch_dir("python_estimator");
    let nominal = Path::new(ROOT).join("launch/paper/nominal.toml");
    let text = std::fs::read_to_string(&nominal).unwrap();
    assert!(
        text.contains("name = \"nominal\""),
        "nominal.toml names its session"
    );
    let command = toml::Value::Array(vec![
        toml::Value::String(python.display().to_string()),
        toml::Value::String(
            Path::new(ROOT)
                .join("python/estimator_node.py")
                .display()
                .to_string(),
        ),
    ]);
    let swapped = format!(
        "{}\n[nodes.estimator]\ncommand = {command}\n",
        text.replace("name = \"nominal\"", "name = \"nominal-python\"")
    );
    let file = dir.join("nominal_python.toml");
    std::fs::write(&file, swapped).unwrap();

    let (py, py_wall) = run_session(&file, &dir.join("python"));
    let (rs, rs_wall) = run_session(&nominal, &dir.join("rust"));
    let log = std::fs::read_to_string(dir.join("python/estimator.log")).unwrap_or_default();
    assert!(log.contains("estimator(py)"), "the Python node ran:\n{log}");

    let e = &py["terminal_error"];
    let (dh, dv, dt) = (
        e["altitude_m"].as_f64().unwrap(),
        e["velocity_mps"].as_f64().unwrap(),
        e["path_angle_deg"].as_f64().unwrap(),
    );
    let er = &rs["terminal_error"];
    println!("venv ready in {setup_s:.1} s");
    println!(
        "python estimator: wall {py_wall:.1} s (flight {} s), terminal error {e}",
        py["wall_time_s"]
    );
    println!(
        "rust estimator:   wall {rs_wall:.1} s (flight {} s), terminal error {er}",
        rs["wall_time_s"]
    );
    println!("python estimator.log:\n{log}");
    assert_eq!(py["completed"], true, "{py:#}");
    // Table 5's worst case: 0.153 m, 0.72 m/s, 0.066°.
    assert!(
        dh.abs() <= 0.153 && dv.abs() <= 0.72 && dt.abs() <= 0.066,
        "{e}"
    );
    assert_eq!(py["failed_regenerations"], 0, "{py:#}");
    assert!(py["regenerations"].as_array().unwrap().len() > 20);
    // What crossed the bus: the Python node's messages as the Rust side reads them, and as
    // many messages on every key as in the Rust run (keys compared without the session), up
    // to the end of the flight: the launcher's Stop races the last step's replies (a node
    // checks for Stop before taking the next frame, in either language), so the last
    // frame's estimate and command may be missing and the plant then reports PlantDone.
    let strip = |c: std::collections::BTreeMap<String, usize>| -> std::collections::BTreeMap<String, usize> {
        c.into_iter()
            .map(|(k, n)| (k.splitn(3, '/').nth(2).unwrap_or("").to_string(), n))
            .filter(|(k, _)| k != "plant/done" && k != "status/plant")
            .collect()
    };
    let (cp, cr) = (
        strip(check_record(&dir.join("python"))),
        strip(check_record(&dir.join("rust"))),
    );
    println!("record (python run): {cp:?}");
    println!("record (rust run):   {cr:?}");
    assert_eq!(
        cp.keys().collect::<Vec<_>>(),
        cr.keys().collect::<Vec<_>>(),
        "the two records have different keys"
    );
    for (k, n) in &cp {
        assert!(
            n.abs_diff(cr[k]) <= 1,
            "{k}: {n} messages in the python run, {} in the rust run",
            cr[k]
        );
    }

    // The estimates, step by step (rows matched by time).
    let (hp, rp) = read_csv(&dir.join("python/run.csv"));
    let (hr, rr) = read_csv(&dir.join("rust/run.csv"));
    assert_eq!(hp, hr);
    let col = |n: &str| hp.iter().position(|h| h == n).unwrap();
    let t = col("t_s");
    let rust_rows: std::collections::BTreeMap<String, &Vec<String>> =
        rr.iter().map(|r| (r[t].clone(), r)).collect();
    let matched = rp.iter().filter(|r| rust_rows.contains_key(&r[t])).count();
    // (column, largest |python - rust|, at t).
    let mut worst: Vec<(String, f64, String)> = Vec::new();
    for name in hp.iter().filter(|h| h.starts_with("est_")) {
        let c = col(name);
        let mut w = (0.0f64, String::from("-"));
        for r in &rp {
            if let Some(q) = rust_rows.get(&r[t]) {
                let d = (r[c].parse::<f64>().unwrap() - q[c].parse::<f64>().unwrap()).abs();
                if d > w.0 {
                    w = (d, r[t].clone());
                }
            }
        }
        worst.push((name.clone(), w.0, w.1));
    }
    println!(
        "rows: python {}, rust {}, matched by time {matched}",
        rp.len(),
        rr.len()
    );
    for (name, d, at) in &worst {
        println!("largest |python - rust| of {name}: {d:.3e} (at t = {at} s)");
    }
    assert!(
        matched as f64 > 0.99 * rr.len().min(rp.len()) as f64,
        "the two runs have different steps"
    );
    // Measured: ~1e-7 m and m/s, ~4e-10 deg (the splines differ in the last bits, and the
    // closed loop carries that through the planner's solves); bounds with a wide margin.
    let tol = |n: &str| match n {
        "est_h_m" | "est_v_mps" => 1e-3,
        _ => 1e-4,
    };
    for (name, d, at) in &worst {
        assert!(
            *d <= tol(name),
            "{name}: python and rust estimates differ by {d} at t = {at} s"
        );
    }
}

/// Lockstep retransmission (msgs/PROTOCOL.md): an estimator that gets the frame it has just
/// answered once more sends its last `Estimate` again, byte for byte (the same sequence
/// number); it needs no `Command`, the frame carries the command held. The test plays plant
/// and tracker over a real router, against the Rust node and against the Python node.
#[test]
fn estimators_send_their_last_answer_again_in_lockstep() {
    let python = python_venv();
    let script = Path::new(ROOT).join("python/estimator_node.py");
    let rust_exe = ascent_exe();
    check_resend("rust", &rust_exe, &["node", "estimator"]);
    check_resend("python", &python, &[script.to_str().unwrap()]);
}

fn check_resend(name: &str, program: &Path, args: &[&str]) {
    use ascent_msgs::keys::Topic;
    use ascent_msgs::{Estimate, Header, Sensors, SessionAction, SessionControl};
    use std::time::Duration;
    let dir = scratch_dir(&format!("estimator_resend_{name}"));
    let (_router, endpoint) = common::start_router();
    let session = format!("resend-{name}");
    let bus = common::client(&session, &endpoint);
    let estimates = bus
        .subscriber::<Estimate>(Topic::EstimatorEstimate)
        .unwrap();
    let mut sensors = bus.publisher::<Sensors>(Topic::PlantSensors).unwrap();
    let mut control = bus
        .publisher::<SessionControl>(Topic::SessionControl)
        .unwrap();
    let watch = bus.watch_alive().unwrap();
    let log_path = dir.join("estimator.log");
    let _node = common::Proc(
        Command::new(program)
            .args(args)
            .args(["--session", &session, "--connect", &endpoint])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(&log_path).unwrap())
            .spawn()
            .unwrap_or_else(|e| panic!("{name}: spawn {program:?}: {e}")),
    );
    common::wait_alive(&watch, "estimator");
    control
        .put(SessionControl {
            header: Header::new("launcher", 0.0),
            action: SessionAction::Start,
        })
        .unwrap();
    let log = || std::fs::read_to_string(&log_path).unwrap_or_default();
    let recv = |what: &str| -> Estimate {
        estimates
            .recv_timeout(Duration::from_secs(20))
            .unwrap()
            .unwrap_or_else(|| panic!("{name}: no {what} within 20 s\n{}", log()))
    };
    let mut plant = ascent_plant::Plant::new(
        std::sync::Arc::new(Vehicle::default_vehicle()),
        ascent_plant::PlantConfig {
            duration_s: 1.0,
            initial_throttle: 2.0,
            initial_alpha_deg: 5.0,
            ..Default::default()
        },
    )
    .unwrap();
    sensors
        .put(ascent_plant::wire::sensors_msg(&plant.sensors()))
        .unwrap();
    let e0 = recv("Estimate(0)");
    assert_eq!(e0.step, 0, "{name}: {e0:?}");
    let same = |e: &Estimate| {
        e.step == e0.step
            && e.header.sequence == e0.header.sequence
            && e.altitude_m.to_bits() == e0.altitude_m.to_bits()
            && e.velocity_mps.to_bits() == e0.velocity_mps.to_bits()
    };

    // The plant's retransmission of frame 0 (its answer may have been lost): Estimate(0)
    // again, the same sample.
    sensors.put_again().unwrap();
    let again = recv("Estimate(0) again after Sensors(0) again");
    assert!(same(&again), "{name}: {again:?} is not {e0:?}");

    // Frame 1: the command held over [t_0, t_1] is in the frame, so nothing is awaited
    // (no Command is ever published here): Estimate(1), the next sequence number.
    plant.apply(2.0, 5f64.to_radians());
    plant.advance().unwrap();
    sensors
        .put(ascent_plant::wire::sensors_msg(&plant.sensors()))
        .unwrap();
    let e1 = loop {
        let e = recv("Estimate(1)");
        if !same(&e) {
            break e;
        }
    };
    assert_eq!(
        (e1.step, e1.header.sequence),
        (1, e0.header.sequence + 1),
        "{name}: {e1:?}"
    );
    // Sensors(1) again (the tracker's command may have been lost): Estimate(1) again.
    sensors.put_again().unwrap();
    let again = recv("Estimate(1) again after Sensors(1) again");
    assert_eq!(
        (again.step, again.header.sequence),
        (e1.step, e1.header.sequence),
        "{name}: {again:?}"
    );
    control
        .put(SessionControl {
            header: Header::new("launcher", 0.02),
            action: SessionAction::Stop {
                reason: "done".into(),
            },
        })
        .unwrap();
}
