//! Shared fixtures of the over-the-bus tests: a real router process on loopback, node
//! processes, and client sessions.
#![allow(dead_code)]

use ascent_msgs::bus::{AliveEvent, AliveWatch, Bus, BusConfig, Mode};
use ascent_msgs::keys::SessionName;
use std::path::{Path, PathBuf};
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

/// Held by each session test of a binary whose sessions are paced by the wall clock (the
/// realtime sessions, the planner restart), and by the other session tests of that binary:
/// a realtime loop starved of CPU by a lockstep session beside it misses its bounds, as a
/// real-time guidance loop would (seen: Δv −4.7 m/s against 5 m/s once the lockstep loop
/// went over peer links and needed the CPU in shorter bursts).
pub fn session_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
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

/// `launch/<base>` as session `name`, plus `extra` TOML (sections appended; keys for the
/// `[session]` table go in `session_extra`), written into `dir`.
pub fn launch_variant(
    dir: &std::path::Path,
    base: &str,
    name: &str,
    session_extra: &str,
    extra: &str,
) -> PathBuf {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("launch")
        .join(base);
    let text = std::fs::read_to_string(&src).unwrap();
    let old_name = text
        .lines()
        .find(|l| l.trim_start().starts_with("name = "))
        .expect("a session name")
        .to_string();
    let text =
        text.replacen(&old_name, &format!("name = \"{name}\"\n{session_extra}"), 1) + "\n" + extra;
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    file
}

/// `ascent run file --out out`; panics with its output unless it succeeds; the summary.
pub fn run_ok(file: &std::path::Path, out: &std::path::Path) -> serde_json::Value {
    let o = Command::new(ascent_exe())
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .expect("run ascent");
    // Exit code 0: the mission succeeded; 3: the flight ran but missed it (the summary's
    // verdict says which bound), for the tests that fly faults; anything else: a failure.
    assert!(
        o.status.success() || o.status.code() == Some(MISSION_MISSED_EXIT),
        "ascent run {} failed ({}):\n{}\n{}",
        file.display(),
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    println!("{}", String::from_utf8_lossy(&o.stdout));
    let s = summary(out);
    assert_eq!(
        s["verdict"]["success"].as_bool(),
        Some(o.status.success()),
        "the exit code ({}) and the verdict disagree: {}",
        o.status,
        s["verdict"]
    );
    s
}

/// `ascent run`'s exit code for a flight that ran but missed its mission
/// (`ascent_launch::outputs::verdict::MISSION_MISSED_EXIT`).
pub const MISSION_MISSED_EXIT: i32 = 3;

/// A run folder's summary.json.
pub fn summary(out: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).unwrap()
}

/// The messages of a run's record.mcap on the topic ending with `suffix`, decoded.
pub fn recorded<M: ascent_msgs::Message>(out: &std::path::Path, suffix: &str) -> Vec<M> {
    let bytes = std::fs::read(out.join("record.mcap")).expect("record.mcap");
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.ends_with(suffix))
        .map(|m| ascent_msgs::codec::decode::<M>(&m.data).unwrap())
        .collect()
}

/// The terminal errors of a summary: (Δh m, Δv m/s, Δθ deg).
pub fn terminal_errors(s: &serde_json::Value) -> (f64, f64, f64) {
    let e = &s["terminal_error"];
    (
        e["altitude_m"].as_f64().unwrap(),
        e["velocity_mps"].as_f64().unwrap(),
        e["path_angle_deg"].as_f64().unwrap(),
    )
}

/// The summary's fault events `(node, event, at_s)`.
pub fn fault_events(s: &serde_json::Value) -> Vec<(String, String, f64)> {
    s["faults"]
        .as_array()
        .map(|v| {
            v.iter()
                .map(|f| {
                    (
                        f["node"].as_str().unwrap().to_string(),
                        f["event"].as_str().unwrap().to_string(),
                        f["at_s"].as_f64().unwrap(),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// `text` without ANSI colour sequences (the node logs are coloured).
pub fn without_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The contents of `path` once it exists and is not empty (a file a running session writes,
/// e.g. `bus.json`); fails the test after 60 s.
pub fn wait_for_file(path: &std::path::Path) -> String {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        if let Ok(t) = std::fs::read_to_string(path) {
            if !t.is_empty() {
                return t;
            }
        }
        assert!(
            std::time::Instant::now() < deadline,
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// A realtime session's bound: on failure, say whether the machine kept pace (the summary's
/// `pacing`), so that a loaded machine is told apart from a wrong behaviour.
pub fn assert_realtime(s: &serde_json::Value, ok: bool, what: &str) {
    let p = &s["pacing"];
    assert!(p.is_object(), "a realtime summary has its `pacing`: {s:#}");
    let kept = p["kept_pace"].as_bool().unwrap_or(false);
    let pacing = format!(
        "achieved {:.2}x of {}x, max lag {:.3} s, command latency p99 {:.3} s, max {:.3} s",
        p["achieved_speed"].as_f64().unwrap_or(f64::NAN),
        p["speed"],
        p["max_lag_s"].as_f64().unwrap_or(f64::NAN),
        p["command_latency_p99_s"].as_f64().unwrap_or(f64::NAN),
        p["command_latency_max_s"].as_f64().unwrap_or(f64::NAN),
    );
    if ok {
        println!("{what}: ok ({pacing})");
        return;
    }
    if kept {
        panic!("{what}: FAILED with the machine on pace ({pacing}): a guidance failure");
    }
    panic!("{what}: FAILED, but the machine could not keep pace ({pacing}): the run says nothing about the guidance; rerun it on an unloaded machine");
}

pub fn venv_python(venv: &Path) -> PathBuf {
    if cfg!(windows) {
        venv.join("Scripts").join("python.exe")
    } else {
        venv.join("bin").join("python")
    }
}

/// Run a setup step; panic with its output if it fails.
fn step(what: &str, cmd: &mut Command) {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("python venv setup: {what}: cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "python venv setup: {what} failed ({}):\n{cmd:?}\n--- stdout\n{}\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The Python venv of the tests (`python/requirements.txt` from PyPI, under the target dir):
/// its interpreter, creating the venv first if it is missing or incomplete (once per test
/// process: the tests of a binary share it). `ASCENT_PYTHON` overrides the interpreter that
/// creates it (default `python3`).
pub fn python_venv() -> PathBuf {
    static VENV: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    VENV.get_or_init(make_venv).clone()
}

/// A venv is complete when its marker file holds the requirements it was built from.
fn make_venv() -> PathBuf {
    let requirements = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/requirements.txt");
    let wanted = std::fs::read_to_string(&requirements).expect("python/requirements.txt");
    let venv = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("python-venv");
    let marker = venv.join("ascent-requirements.txt");
    let python = venv_python(&venv);
    if python.exists() && std::fs::read_to_string(&marker).ok().as_deref() == Some(wanted.as_str())
    {
        println!("python venv: reusing {}", venv.display());
        return python;
    }
    let started = Instant::now();
    let _ = std::fs::remove_dir_all(&venv);
    let base = std::env::var("ASCENT_PYTHON").unwrap_or_else(|_| "python3".into());
    step(
        "creating the venv (CPython >= 3.11 with the venv module is needed)",
        Command::new(&base).args(["-m", "venv"]).arg(&venv),
    );
    step(
        "pip install -r python/requirements.txt (needs PyPI)",
        Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--disable-pip-version-check",
                "--no-input",
                "-r",
            ])
            .arg(&requirements),
    );
    step(
        "importing the installed packages",
        Command::new(&python).args([
            "-c",
            "import importlib.metadata as m, zenoh, numpy, scipy, mcap; \
             assert m.version('eclipse-zenoh') == '1.10.2', m.version('eclipse-zenoh')",
        ]),
    );
    std::fs::write(&marker, &wanted).expect("write the venv marker");
    println!(
        "python venv: created {} in {:.1} s",
        venv.display(),
        started.elapsed().as_secs_f64()
    );
    python
}

/// (width, height) of a PNG file, from its header; panics unless it starts with the PNG
/// signature and an IHDR chunk and holds more than a blank image would (a white figure
/// compresses to 1-2 kB; one with axes, text and curves to tens of kB).
pub fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > 24 && bytes[..8] == *b"\x89PNG\r\n\x1a\n" && bytes[12..16] == *b"IHDR",
        "{} is not a PNG",
        path.display()
    );
    assert!(
        bytes.len() > 10_000,
        "{}: {} bytes, a blank image?",
        path.display(),
        bytes.len()
    );
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    (be(16), be(20))
}
