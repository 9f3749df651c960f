//! Access control on the bus (`[bus] access_control = true`): the embedded router requires
//! user/password authentication and lets each node publish only its own keys. During a
//! lockstep session, an intruder without credentials, and one authenticated with the
//! estimator's credentials, each try to inject a `Command` for every step of the flight
//! (throttle 0: the vehicle would fall back to the runway). Both are refused — the first
//! cannot even open a session with the router — and the flight is exactly the clean one.
mod common;

use ascent_msgs::bus::{Bus, BusConfig, Mode};
use ascent_msgs::keys::{SessionName, Topic};
use ascent_msgs::{Command, Header, TrackerStatus};
use common::{ascent_exe, scratch_dir, wait_for_file};
use std::path::Path;
use std::process::Command as Process;
use std::time::Duration;

/// The forged command's content (no tracker ever commands throttle 0 at α −0.05 rad).
const FORGED_THROTTLE: f64 = 0.0;
const FORGED_ALPHA_RAD: f64 = -0.05;

/// For every `Sensors(k)` seen, at once a `Command(k)` (throttle 0) that names the tracker as
/// its sender — the readers' sender check cannot tell it from the tracker's, only the
/// router's access control can refuse it. It races the tracker's command, which needs the
/// estimator's hop first, and the plant takes the first command of its step.
fn inject(bus: &Bus) -> Result<u64, String> {
    let sensors = bus
        .subscriber::<ascent_msgs::Sensors>(Topic::PlantSensors)
        .map_err(|e| e.to_string())?;
    let mut p = bus
        .publisher::<Command>(Topic::TrackerCommand)
        .map_err(|e| e.to_string())?;
    let mut n = 0;
    let mut wait = Duration::from_secs(60);
    while let Some(f) = sensors.recv_timeout(wait).map_err(|e| e.to_string())? {
        wait = Duration::from_secs(5);
        p.put(Command {
            header: Header::new("tracker", f.header.sim_time_s),
            step: f.step,
            throttle: FORGED_THROTTLE,
            alpha_rad: FORGED_ALPHA_RAD,
            status: TrackerStatus::Tracking,
        })
        .map_err(|e| e.to_string())?;
        n += 1;
    }
    if n == 0 {
        return Err("no Sensors frame within 60 s".into());
    }
    Ok(n)
}

/// `launch/paper/nominal.toml` as session `name` (plus `extra` TOML), written into `dir`.
fn launch_file(dir: &Path, name: &str, extra: &str) -> std::path::PathBuf {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/paper/nominal.toml");
    let text = std::fs::read_to_string(src)
        .unwrap()
        .replace("name = \"nominal\"", &format!("name = \"{name}\""))
        + extra;
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    file
}

/// The clean flight of `file`, in process, into `out`.
fn fly_in_process(file: &Path, out: &Path) {
    let o = Process::new(ascent_exe())
        .args([
            "run",
            file.to_str().unwrap(),
            "--in-process",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `ascent run file --out out` started in the background.
fn start_session(file: &Path, out: &Path, stderr: std::process::Stdio) -> std::process::Child {
    Process::new(ascent_exe())
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap()
}

/// How many of the commands in a run's record are the forged ones.
fn forged_commands(out: &Path) -> usize {
    let bytes = std::fs::read(out.join("record.mcap")).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.ends_with("tracker/command"))
        .filter_map(|m| ascent_msgs::codec::decode::<Command>(&m.data).ok())
        .filter(|c| c.throttle == FORGED_THROTTLE && c.alpha_rad == FORGED_ALPHA_RAD)
        .count()
}

#[test]
fn unauthenticated_and_foreign_publishers_cannot_inject_commands() {
    let dir = scratch_dir("access_control");
    let file = launch_file(&dir, "guarded", "\n[bus]\naccess_control = true\n");
    let clean = dir.join("clean");
    fly_in_process(&file, &clean);
    let out = dir.join("guarded");
    let mut child = start_session(&file, &out, std::process::Stdio::piped());
    let bus: serde_json::Value =
        serde_json::from_str(&wait_for_file(&out.join("bus.json"))).unwrap();
    let endpoint = bus["endpoint"].as_str().unwrap().to_string();
    assert_eq!(bus["access_control"], true);
    let creds = wait_for_file(&out.join("credentials.txt"));
    let estimator_password = creds
        .lines()
        .find_map(|l| l.strip_prefix("estimator:"))
        .expect("the estimator's credentials")
        .to_string();
    let session = SessionName::new("guarded").unwrap();

    // 1. No credentials: the router refuses the session (or, if it opened, every put).
    let anonymous = Bus::connect(
        BusConfig::new(session.clone())
            .mode(Mode::Client)
            .connect(endpoint.clone()),
    );
    let anonymous_outcome = match &anonymous {
        Err(e) => format!("session refused: {e}"),
        Ok(b) => format!("session opened, {:?} commands put", inject(b)),
    };
    println!("anonymous intruder: {anonymous_outcome}");

    // 2. Authenticated as the estimator, publishing the tracker's key.
    let foreign = Bus::connect(
        BusConfig::new(session)
            .mode(Mode::Client)
            .connect(endpoint)
            .credentials("estimator", estimator_password),
    )
    .expect("the estimator's credentials open a session");
    let foreign_outcome = inject(&foreign);
    assert!(foreign_outcome.is_ok(), "{foreign_outcome:?}");
    println!("authenticated estimator publishing tracker/command: {foreign_outcome:?}");

    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "the guarded session failed: {err}");
    let csv = |d: &Path| std::fs::read(d.join("run.csv")).unwrap();
    assert!(
        csv(&out) == csv(&clean),
        "the injections changed the flight"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["completed"], true);
    // The record holds none of the forged commands.
    assert_eq!(forged_commands(&out), 0);
}

/// The control experiment: the same injection against the same session without access
/// control changes the flight — so the test above can fail.
#[test]
fn without_access_control_the_same_injection_changes_the_flight() {
    let dir = scratch_dir("access_control_off");
    let file = launch_file(&dir, "open", "");
    let out = dir.join("open");
    let mut child = start_session(&file, &out, std::process::Stdio::null());
    let bus: serde_json::Value =
        serde_json::from_str(&wait_for_file(&out.join("bus.json"))).unwrap();
    let intruder = Bus::connect(
        BusConfig::new(SessionName::new("open").unwrap())
            .mode(Mode::Client)
            .connect(bus["endpoint"].as_str().unwrap().to_string()),
    )
    .expect("an open router accepts anyone");
    inject(&intruder).unwrap();
    let _ = child.wait();
    let intruded = forged_commands(&out);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    println!(
        "open session: {intruded} intruder commands recorded; {}",
        s["end_reason"]
    );
    assert!(
        intruded > 0,
        "the intruder's commands did not reach the session"
    );
    let clean = dir.join("clean");
    fly_in_process(&file, &clean);
    let csv = |d: &Path| std::fs::read(d.join("run.csv")).unwrap();
    // The plant flew some of the intruder's commands (the regenerations may still bring the
    // vehicle to the target, later): the flight is not the clean one.
    assert!(csv(&out) != csv(&clean), "the injection changed nothing");
}
