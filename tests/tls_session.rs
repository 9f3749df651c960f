//! TLS on the session bus (`[bus] tls = true`): the launcher makes a CA and the router's
//! certificate into `<run>/tls/`, the embedded router listens on `tls/127.0.0.1:PORT`, and
//! every node connects with TLS. The nominal flight completes over it as over TCP; while it
//! flies, a client that trusts the session's CA receives its frames, while a plain-TCP client
//! and a TLS client that does not trust the CA cannot open a session with the router.
mod common;

use ascent_msgs::bus::{Bus, BusConfig, Mode};
use ascent_msgs::keys::{SessionName, Topic};
use ascent_msgs::Truth;
use common::{ascent_exe, launch_variant, scratch_dir, summary, terminal_errors, wait_for_file};
use std::time::{Duration, Instant};

#[test]
fn session_over_tls_completes_and_plain_tcp_cannot_join() {
    let dir = scratch_dir("tls_session");
    let file = launch_variant(&dir, "paper/nominal.toml", "tls", "", "[bus]\ntls = true\n");
    let out = dir.join("run");
    let mut child = std::process::Command::new(ascent_exe())
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let bus: serde_json::Value =
        serde_json::from_str(&wait_for_file(&out.join("bus.json"))).unwrap();
    let endpoint = bus["endpoint"].as_str().unwrap().to_string();
    assert!(endpoint.starts_with("tls/127.0.0.1:"), "{endpoint}");
    assert_eq!(bus["tls"], true);
    let ca = out.join("tls/ca.pem");
    assert!(ca.exists());
    let session = SessionName::new("tls").unwrap();
    let cfg = || BusConfig::new(session.clone()).mode(Mode::Client);

    // Trusting the session's CA: the frames of the flight.
    let trusted = Bus::connect(cfg().connect(endpoint.clone()).tls_root_ca(&ca))
        .expect("a TLS client with the session's CA connects");
    let truth = trusted.subscriber::<Truth>(Topic::PlantTruth).unwrap();
    let frame = truth.recv_timeout(Duration::from_secs(30)).unwrap();
    assert!(frame.is_some(), "no Truth frame over TLS");

    // Plain TCP to the TLS port: no session.
    let plain_endpoint = endpoint.replacen("tls/", "tcp/", 1);
    let started = Instant::now();
    let plain = Bus::connect(cfg().connect(plain_endpoint.clone()));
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
    let untrusted = Bus::connect(cfg().connect(endpoint.clone()));
    assert!(untrusted.is_err(), "a TLS client without the CA connected");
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
}
