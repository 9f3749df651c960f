//! Shared fixtures of the over-the-bus tests: a real router process on loopback, node
//! processes, and client sessions.
#![allow(dead_code)]

use ascent_msgs::bus::{AliveEvent, AliveWatch, Bus, BusConfig, Mode};
use ascent_msgs::keys::SessionName;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The `ascent` executable under test: `$ASCENT_EXE` if set (e.g. a copy of this build's
/// binary when another checkout shares the target dir and rewrites `target/*/ascent`), else
/// the one cargo built for these tests.
pub fn ascent_exe() -> PathBuf {
    std::env::var_os("ASCENT_EXE")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_ascent")))
}

/// A free TCP port on loopback.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed when dropped.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `ascent router` as its own process on a free loopback port; returns it and its endpoint.
pub fn start_router() -> (Proc, String) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let child = Command::new(ascent_exe())
        .args(["router", "--listen", &endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the router");
    // Wait until it accepts connections.
    let addr = endpoint.trim_start_matches("tcp/").to_string();
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(&addr).is_err() {
        assert!(
            Instant::now() < deadline,
            "router on {endpoint} did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    (Proc(child), endpoint)
}

/// A client session of `session` attached to `endpoint`.
pub fn client(session: &str, endpoint: &str) -> Bus {
    Bus::connect(
        BusConfig::new(SessionName::new(session).unwrap())
            .mode(Mode::Client)
            .connect(endpoint.to_string()),
    )
    .expect("connect to the router")
}

/// Spawn `ascent node <args>`, its stderr captured to a file in `dir`.
pub fn spawn_node(args: &[&str], log: &std::path::Path) -> Proc {
    let f = std::fs::File::create(log).unwrap();
    Proc(
        Command::new(ascent_exe())
            .arg("node")
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(f))
            .spawn()
            .expect("spawn the node"),
    )
}

/// A fresh scratch folder under the target dir.
pub fn scratch_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Wait (bounded) until `node`'s liveliness token appears.
pub fn wait_alive(watch: &AliveWatch, node: &str) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        assert!(
            Instant::now() < deadline,
            "the liveliness token of `{node}` never appeared"
        );
        if let Some(AliveEvent::Alive(n)) = watch.recv_timeout(Duration::from_millis(100)).unwrap()
        {
            if n.as_str() == node {
                return;
            }
        }
    }
}
