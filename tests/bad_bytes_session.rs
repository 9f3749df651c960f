//! Bad bytes on every key of a running guidance session: while a lockstep session flies
//! (its nodes attached to a separately started router), an intruder publishes random bytes,
//! truncated messages, wrong-version messages and NaN-bearing messages on every key of the
//! session, with the right and the wrong Zenoh encoding. The nodes count and drop them; the
//! flight (run.csv) is the same as a clean in-process run of the same launch file, and the
//! record's valid traffic is the same as a clean lockstep run's.
//!
//! A truncated message can happen to be a well-formed message of a shorter type (a cut
//! `Sensors` decodes as a `Command` with throttle 100 and α 200 rad): the readers refuse it
//! because its header does not name the key's one publisher (`Topic::publisher`); an
//! intruder that forges the sender too is for access control (`tests/access_control.rs`).
//! The record comparison leaves out messages whose header names the intruder as sender.
mod common;

use ascent_msgs::codec::{encode, encoding_string};
use ascent_msgs::{Header, PlannerStatus, Sensors};
use common::{ascent_exe, client, scratch_dir, start_router};
use rand::{Rng, SeedableRng};
use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use zenoh::Wait;

fn valid_sensors() -> Sensors {
    Sensors {
        header: Header::new("intruder", 3.0),
        step: 300,
        altitude_m: 100.0,
        velocity_mps: 200.0,
        mass_kg: 127_000.0,
        range_m: 500.0,
        overload_x: 1.0,
        overload_y: 0.5,
        throttle: 1.0,
        alpha_rad: 0.1,
    }
}

/// The bad payloads of round `i`: random, truncated, wrong version, NaN-bearing.
fn bad_payloads(rng: &mut rand_chacha::ChaCha8Rng) -> Vec<Vec<u8>> {
    let good = encode(&valid_sensors());
    let random: Vec<u8> = (0..rng.random_range(0..200))
        .map(|_| rng.random())
        .collect();
    let truncated = good[..rng.random_range(0..good.len())].to_vec();
    let mut wrong_version = good.clone();
    wrong_version[0] = wrong_version[0].wrapping_add(1);
    let mut nan = valid_sensors();
    nan.altitude_m = f64::NAN;
    // `encode` does not validate: a NaN reaches the wire, and every reader must refuse it.
    let nan_bytes = encode(&nan);
    vec![random, truncated, wrong_version, nan_bytes]
}

fn run(args: &[&str], out: &Path) {
    let o = Command::new(ascent_exe())
        .arg("run")
        .args(args)
        .args(["--out", out.to_str().unwrap()])
        .output()
        .expect("run ascent");
    let err = String::from_utf8_lossy(&o.stderr);
    let tail: Vec<&str> = err.lines().rev().take(15).collect();
    assert!(
        o.status.success(),
        "ascent run {args:?} failed:\n{}",
        tail.into_iter().rev().collect::<Vec<_>>().join("\n")
    );
}

/// The decodable messages of a record, by topic: (topic, log time, payload).
fn valid_traffic(dir: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(dir.join("record.mcap")).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.message_encoding.contains('/'))
        .filter_map(|m| {
            let t = &m.channel.topic;
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            if !decodes(&schema, &m.data) || sender(&m.data) == "intruder" {
                return None;
            }
            let mut data = m.data.into_owned();
            if t.ends_with("planner/status") {
                // The wall-clock solve times differ between runs.
                let mut s = ascent_msgs::codec::decode::<PlannerStatus>(&data).unwrap();
                s.solve_time_ms = 0.0;
                s.attempts.iter_mut().for_each(|a| a.solve_time_ms = 0.0);
                data = encode(&s);
            }
            if t.ends_with("plant/done") {
                // The steps the plant flew before Stop reached it (launch/src/outputs/record.rs).
                let mut d = ascent_msgs::codec::decode::<ascent_msgs::PlantDone>(&data).unwrap();
                d.steps = 0;
                d.final_time_s = 0.0;
                d.header.sim_time_s = 0.0;
                data = encode(&d);
            }
            if t.contains("/status/") {
                // Node statuses carry the dropped-sample counts, which differ by design.
                return None;
            }
            Some((t.clone(), m.log_time, data))
        })
        .collect()
}

/// The header's sender (WIRE.md: u16 version, u64 sequence, f64 time, then the string as a
/// u64 length and UTF-8 bytes).
fn sender(b: &[u8]) -> String {
    let n = u64::from_le_bytes(b[18..26].try_into().unwrap()) as usize;
    String::from_utf8_lossy(&b[26..26 + n]).into_owned()
}

/// A recorded message for a failure report: topic, log time and the decoded fields.
fn describe(m: &(String, u64, Vec<u8>)) -> String {
    use ascent_msgs::codec::decode;
    use ascent_msgs::*;
    let (t, ns, b) = m;
    let fields = match t.rsplit_once("ascent/attacked/").map(|x| x.1).unwrap_or(t) {
        "plant/sensors" => format!("{:?}", decode::<Sensors>(b)),
        "plant/truth" => format!("{:?}", decode::<Truth>(b)),
        "plant/done" => format!("{:?}", decode::<PlantDone>(b)),
        "estimator/estimate" => format!("{:?}", decode::<Estimate>(b)),
        "estimator/factors" => format!("{:?}", decode::<ModelFactors>(b)),
        "tracker/command" => format!("{:?}", decode::<Command>(b)),
        "planner/reference" => format!("{:?}", decode::<Reference>(b).map(|r| r.header)),
        "planner/status" => format!("{:?}", decode::<PlannerStatus>(b)),
        "session/control" => format!("{:?}", decode::<SessionControl>(b)),
        _ => format!("{} bytes", b.len()),
    };
    format!("{t} at {ns} ns: {fields}")
}

fn decodes(type_name: &str, b: &[u8]) -> bool {
    use ascent_msgs::codec::decode;
    use ascent_msgs::*;
    match type_name {
        "ascent.Sensors" => decode::<Sensors>(b).is_ok(),
        "ascent.Truth" => decode::<Truth>(b).is_ok(),
        "ascent.Estimate" => decode::<Estimate>(b).is_ok(),
        "ascent.ModelFactors" => decode::<ModelFactors>(b).is_ok(),
        "ascent.Command" => decode::<Command>(b).is_ok(),
        "ascent.Reference" => decode::<Reference>(b).is_ok(),
        "ascent.PlannerStatus" => decode::<PlannerStatus>(b).is_ok(),
        "ascent.SessionControl" => decode::<SessionControl>(b).is_ok(),
        "ascent.NodeStatus" => decode::<NodeStatus>(b).is_ok(),
        "ascent.PlantDone" => decode::<PlantDone>(b).is_ok(),
        _ => false,
    }
}

#[test]
fn garbage_on_every_key_is_counted_and_dropped_and_changes_nothing() {
    let dir = scratch_dir("bad_bytes_session");
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/paper/nominal.toml");
    let text = std::fs::read_to_string(src)
        .unwrap()
        .replace("name = \"nominal\"", "name = \"attacked\"");
    let file = dir.join("attacked.toml");
    std::fs::write(&file, text).unwrap();
    let f = file.to_str().unwrap();
    run(&[f, "--in-process"], &dir.join("clean-inprocess"));
    run(&[f], &dir.join("clean-lockstep"));

    let (_router, endpoint) = start_router();
    let intruder = client("attacked", &endpoint);
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    use ascent_msgs::*;
    // Every key with its own message type's encoding (so the decoders, not only the encoding
    // check, see the bad bytes).
    let keys: Vec<(String, String)> = [
        ("plant/sensors", encoding_string::<Sensors>()),
        ("plant/truth", encoding_string::<Truth>()),
        ("plant/done", encoding_string::<PlantDone>()),
        ("estimator/estimate", encoding_string::<Estimate>()),
        ("estimator/factors", encoding_string::<ModelFactors>()),
        ("tracker/command", encoding_string::<Command>()),
        ("planner/reference", encoding_string::<Reference>()),
        ("planner/status", encoding_string::<PlannerStatus>()),
        ("session/control", encoding_string::<SessionControl>()),
        ("status/plant", encoding_string::<NodeStatus>()),
        ("status/tracker", encoding_string::<NodeStatus>()),
    ]
    .into_iter()
    .map(|(k, e)| (format!("ascent/attacked/{k}"), e))
    .collect();
    let injector = {
        let (stop, sent) = (stop.clone(), sent.clone());
        std::thread::spawn(move || {
            let z = intruder.zenoh();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
            while !stop.load(Ordering::Relaxed) {
                for (k, right) in &keys {
                    for (i, p) in bad_payloads(&mut rng).into_iter().enumerate() {
                        let enc = if i < 3 {
                            right.clone()
                        } else {
                            "application/octet-stream".to_string()
                        };
                        z.put(k.as_str(), p).encoding(enc.as_str()).wait().unwrap();
                        sent.fetch_add(1, Ordering::Relaxed);
                    }
                }
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
        })
    };
    run(&[f, "--connect", &endpoint], &dir.join("attacked"));
    stop.store(true, Ordering::Relaxed);
    injector.join().unwrap();
    let n = sent.load(Ordering::Relaxed);
    println!("bad samples published: {n}");
    assert!(n > 1000, "only {n} bad samples");

    let csv = |d: &str| std::fs::read(dir.join(d).join("run.csv")).unwrap();
    assert!(
        csv("attacked") == csv("clean-inprocess"),
        "the attacked flight differs from the clean one"
    );
    assert!(csv("attacked") == csv("clean-lockstep"));
    let (a, c) = (
        valid_traffic(&dir.join("attacked")),
        valid_traffic(&dir.join("clean-lockstep")),
    );
    if a.len() != c.len() {
        let set: std::collections::BTreeSet<_> = c.iter().collect();
        for m in a.iter().filter(|m| !set.contains(m)).take(10) {
            println!("extra: {} at {} ns, {} bytes", m.0, m.1, m.2.len());
        }
        let set: std::collections::BTreeSet<_> = a.iter().collect();
        for m in c.iter().filter(|m| !set.contains(m)).take(10) {
            println!("missing: {} at {} ns, {} bytes", m.0, m.1, m.2.len());
        }
    }
    assert_eq!(
        a.len(),
        c.len(),
        "valid traffic: {} vs {} messages",
        a.len(),
        c.len()
    );
    if let Some(i) = (0..a.len()).find(|&i| a[i] != c[i]) {
        let n = a.iter().zip(&c).filter(|(x, y)| x != y).count();
        panic!(
            "the valid traffic differs in {n} of {} messages; the first is number {i}:\n\
             attacked: {}\nclean:    {}",
            a.len(),
            describe(&a[i]),
            describe(&c[i])
        );
    }

    // Every node counted what it dropped (its final NodeStatus, in the record).
    let bytes = std::fs::read(dir.join("attacked").join("record.mcap")).unwrap();
    let statuses: Vec<NodeStatus> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.contains("/status/"))
        .filter_map(|m| ascent_msgs::codec::decode::<NodeStatus>(&m.data).ok())
        .filter(|s| s.header.sender != "intruder")
        .collect();
    for node in ["estimator", "tracker", "planner"] {
        let s = statuses
            .iter()
            .rfind(|s| s.node == node)
            .unwrap_or_else(|| panic!("no status of {node}: {statuses:?}"));
        println!("{node}: dropped {}", s.dropped_messages);
        assert!(s.dropped_messages > 0, "{node} dropped nothing: {s:?}");
    }
    let _ = NodeStatus::TYPE_NAME;
}
