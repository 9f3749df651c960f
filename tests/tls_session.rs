//! TLS on the session bus (`[bus] tls = true`): the launcher makes a CA and the router's
//! certificate into `<run>/tls/`, the embedded router listens on `tls/127.0.0.1:PORT`, and
//! every node connects with TLS. The nominal flight completes over it as over TCP, and a
//! client that trusts the session's CA receives its frames; a plain-TCP client and a TLS
//! client that does not trust the CA cannot open a session with the router.
//!
//! The refusals are tried on a second session, in realtime: with Zenoh 1.10.2 a router
//! refusing a client can make a node's token flap and then lose that node's samples to one
//! of its peers for the rest of the session (docs/design.md, "Lockstep retransmission"), so
//! a lockstep flight beside them can wait out its gate timeouts.
mod common;

use ascent_msgs::bus::{Bus, BusConfig, Mode};
use ascent_msgs::keys::{SessionName, Topic};
use ascent_msgs::Truth;
use common::{ascent_exe, launch_variant, scratch_dir, summary, terminal_errors, wait_for_file};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `ascent run` of `file` started, its run folder, the router's endpoint and the CA.
fn start(file: &Path, out: PathBuf) -> (Child, PathBuf, String, PathBuf) {
    let child = Command::new(ascent_exe())
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let bus: serde_json::Value =
        serde_json::from_str(&wait_for_file(&out.join("bus.json"))).unwrap();
    let endpoint = bus["endpoint"].as_str().unwrap().to_string();
    assert!(endpoint.starts_with("tls/127.0.0.1:"), "{endpoint}");
    assert_eq!(bus["tls"], true);
    let ca = out.join("tls/ca.pem");
    assert!(ca.exists());
    (child, out, endpoint, ca)
}

fn client(session: &str) -> BusConfig {
    BusConfig::new(SessionName::new(session).unwrap()).mode(Mode::Client)
}

#[test]
fn session_over_tls_completes_and_plain_tcp_cannot_join() {
    let dir = scratch_dir("tls_session");
    let file = launch_variant(&dir, "paper/nominal.toml", "tls", "", "[bus]\ntls = true\n");
    let (mut child, out, endpoint, ca) = start(&file, dir.join("run"));

    // Trusting the session's CA: the frames of the flight.
    let trusted = Bus::connect(client("tls").connect(endpoint.clone()).tls_root_ca(&ca))
        .expect("a TLS client with the session's CA connects");
    let truth = trusted.subscriber::<Truth>(Topic::PlantTruth).unwrap();
    let frame = truth.recv_timeout(Duration::from_secs(30)).unwrap();
    assert!(frame.is_some(), "no Truth frame over TLS");
    drop(truth);
    let _ = trusted.close();

    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "the TLS session failed ({status}): {err}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{s:#}");
    let (dh, dv, dt) = terminal_errors(&s);
    println!("over TLS: {dh:+.3} m {dv:+.3} m/s {dt:+.4} deg");
    assert!(dh.abs() < 0.153 && dv.abs() < 0.72 && dt.abs() < 0.066);

    // The refusals, on a realtime session of 15 s.
    let file = launch_variant(
        &dir,
        "paper/nominal.toml",
        "tls-refusals",
        "mode = \"realtime\"\nspeed = 1.0",
        "[bus]\ntls = true\n",
    );
    let text = std::fs::read_to_string(&file).unwrap();
    std::fs::write(
        &file,
        text.replacen("duration_s = 400.0", "duration_s = 15.0", 1),
    )
    .unwrap();
    let (mut child, _, endpoint, _) = start(&file, dir.join("refusals"));
    let plain_endpoint = endpoint.replacen("tls/", "tcp/", 1);
    let started = Instant::now();
    let plain = Bus::connect(client("tls-refusals").connect(plain_endpoint.clone()));
    println!(
        "plain TCP client on {plain_endpoint}: {:?} after {:.1?}",
        plain.as_ref().err().map(|e| e.to_string()),
        started.elapsed()
    );
    assert!(
        plain.is_err(),
        "a plain-TCP client opened a session with the TLS router"
    );
    // TLS without the session's CA: the router's certificate is not trusted.
    let untrusted = Bus::connect(client("tls-refusals").connect(endpoint));
    assert!(untrusted.is_err(), "a TLS client without the CA connected");
    // Its outcome is not this test's: only that it ends.
    let deadline = Instant::now() + Duration::from_secs(120);
    while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(200));
    }
    let _ = child.kill();
    let _ = child.wait();
}
