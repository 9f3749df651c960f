//! Dispersion campaigns over the real bus: a small campaign around the nominal case flown by
//! two `ascent worker` processes attached to a separately started router, one of which is
//! killed mid-campaign — every case must still appear exactly once, the lost case re-run
//! elsewhere; the same seed on another bus (embedded router, local workers) must give the
//! same case files and the same results; an interrupted campaign resumed with `--resume`
//! flies only its missing cases; a case file re-runs alone as an ordinary launch file with
//! the same result; bad campaign files are refused naming file, line and key; and the Slurm
//! recipe's array task (`deploy/slurm/workers.sbatch`) runs workers that fly a campaign and
//! end by themselves.
mod common;

use common::{ascent_exe, free_port, scratch_dir, start_router, Proc};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CASES: usize = 5;

fn campaign_file(dir: &Path) -> std::path::PathBuf {
    let base = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/paper/nominal.toml");
    // Seed 12: five cases that fly in ~3-6 s each. Even these small dispersions make some
    // cases' last regenerations (~15 s before t_f) slow and infeasible (60-160 s of SQP,
    // e.g. seeds 11, 13, 14): the planner's terminal-phase problem (README), which the test
    // of the bus machinery avoids.
    let text = format!(
        r#"[campaign]
name = "kill-test"
base = "{base}"
cases = {CASES}
seed = 12
time_limit_s = 300.0

[bias]
density = {{ dist = "uniform", min = -0.01, max = 0.01 }}
drag = {{ dist = "normal", sigma = 0.005, min = -0.01, max = 0.01 }}

[initial]
velocity_mps = {{ dist = "normal", sigma = 0.1, min = -0.3, max = 0.3 }}

[gains]
kappa_v1 = {{ dist = "uniform", min = 0.98, max = 1.02 }}
"#
    );
    let f = dir.join("kill.toml");
    std::fs::write(&f, text).unwrap();
    f
}

fn results(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("results.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn worker(endpoint: &str, name: &str, dir: &Path) -> Proc {
    let log = std::fs::File::create(dir.join(format!("{name}.log"))).unwrap();
    Proc(
        Command::new(ascent_exe())
            .args([
                "worker",
                "--connect",
                endpoint,
                "--name",
                name,
                "--work-dir",
            ])
            .arg(dir.join(name))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap(),
    )
}

/// The numbers of each case's result, by case id.
fn numbers(rs: &[serde_json::Value]) -> BTreeMap<u64, Vec<String>> {
    rs.iter()
        .map(|r| {
            let id = r["case_id"].as_u64().unwrap();
            let v = [
                "outcome",
                "altitude_error_m",
                "velocity_error_mps",
                "path_angle_error_deg",
                "final_time_s",
                "final_mass_kg",
                "regenerations",
                "seed",
                "drawn",
            ]
            .iter()
            .map(|k| r[*k].to_string())
            .collect();
            (id, v)
        })
        .collect()
}

#[test]
fn a_campaign_survives_a_killed_worker_and_the_same_seed_gives_the_same_results() {
    let dir = scratch_dir("campaign_kill");
    let file = campaign_file(&dir);
    let (_router, endpoint) = start_router();
    let mut a = worker(&endpoint, "tw-a", &dir);
    let _b = worker(&endpoint, "tw-b", &dir);
    let run1 = dir.join("run1");
    let log = std::fs::File::create(dir.join("coordinator.log")).unwrap();
    let mut coord = Proc(
        Command::new(ascent_exe())
            .arg("campaign")
            .arg(&file)
            .args(["--connect", &endpoint, "--no-local-workers", "--out"])
            .arg(&run1)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap(),
    );
    // Once the first result is in, both workers are flying a case: kill worker a mid-case.
    let deadline = Instant::now() + Duration::from_secs(240);
    while results(&run1).is_empty() {
        assert!(Instant::now() < deadline, "no result within 240 s");
        assert!(
            coord.0.try_wait().unwrap().is_none(),
            "the coordinator ended early: {}",
            std::fs::read_to_string(dir.join("coordinator.log")).unwrap()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(300));
    a.0.kill().unwrap();
    let _ = a.0.wait();
    let deadline = Instant::now() + Duration::from_secs(300);
    let status = loop {
        if let Some(s) = coord.0.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "the campaign did not end");
        std::thread::sleep(Duration::from_millis(100));
    };
    let coord_log = std::fs::read_to_string(dir.join("coordinator.log")).unwrap();
    assert!(status.success(), "campaign failed:\n{coord_log}");

    // Every case exactly once, all completed.
    let r1 = results(&run1);
    let mut ids: Vec<u64> = r1.iter().map(|r| r["case_id"].as_u64().unwrap()).collect();
    ids.sort();
    assert_eq!(ids, (0..CASES as u64).collect::<Vec<_>>(), "{coord_log}");
    for r in &r1 {
        assert_eq!(r["outcome"], "completed", "{r:#}");
    }
    // The killed worker's case went to the other worker, as attempt 2.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run1.join("report.json")).unwrap()).unwrap();
    assert!(
        report["bus"]["requeued"].as_u64().unwrap() >= 1,
        "no case was re-queued: {coord_log}"
    );
    let retried: Vec<&serde_json::Value> = r1
        .iter()
        .filter(|r| r["attempt"].as_u64().unwrap() >= 2)
        .collect();
    assert!(!retried.is_empty(), "{coord_log}");
    for r in &retried {
        assert_eq!(r["worker"], "tw-b", "{r:#}");
    }
    assert_eq!(report["cases"], CASES as u64);
    assert_eq!(report["succeeded"], CASES as u64, "{report:#}");

    // The same seed on another bus (embedded router, two local workers): the same case
    // files and the same results.
    let run2 = dir.join("run2");
    let o = Command::new(ascent_exe())
        .arg("campaign")
        .arg(&file)
        .args(["--workers", "2", "--quiet", "--out"])
        .arg(&run2)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("Success: 5/5"), "{stdout}");
    for i in 0..CASES {
        let f = format!("cases/case-{i:04}.toml");
        assert_eq!(
            std::fs::read_to_string(run1.join(&f)).unwrap(),
            std::fs::read_to_string(run2.join(&f)).unwrap(),
            "{f}"
        );
    }
    let r2 = results(&run2);
    assert_eq!(numbers(&r1), numbers(&r2));

    // Interrupted after two results and half of a third line, then resumed: the kept
    // results are not flown again, the others are, and every case appears once.
    let text = std::fs::read_to_string(run2.join("results.jsonl")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(
        run2.join("results.jsonl"),
        format!(
            "{}\n{}\n{}",
            lines[0],
            lines[1],
            &lines[2][..lines[2].len() / 2]
        ),
    )
    .unwrap();
    let resume = |file: &Path| {
        Command::new(ascent_exe())
            .arg("campaign")
            .arg(file)
            .args(["--workers", "1", "--resume", "--out"])
            .arg(&run2)
            .output()
            .unwrap()
    };
    let o = resume(&file);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("resuming with 2 of 5 cases done"),
        "{stderr}"
    );
    assert_eq!(stderr.matches("] case ").count(), 3, "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("2 results kept"), "{stdout}");
    let r3 = results(&run2);
    assert_eq!(r3.len(), CASES);
    assert_eq!(numbers(&r1), numbers(&r3));
    // A corrupt line, or another campaign in the run folder, stops the resume by name.
    std::fs::write(
        run2.join("results.jsonl"),
        format!("{}\nnot json\n", lines[0]),
    )
    .unwrap();
    let o = resume(&file);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("results.jsonl:2"),
        "{stderr}"
    );
    let other = dir.join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&file)
            .unwrap()
            .replace("seed = 12", "seed = 13"),
    )
    .unwrap();
    let o = resume(&other);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("holds another campaign"),
        "{stderr}"
    );

    // A case re-runs alone as an ordinary launch file, with the same result.
    let single = dir.join("single");
    let o = Command::new(ascent_exe())
        .arg("run")
        .arg(run1.join("cases/case-0003.toml"))
        .arg("--out")
        .arg(&single)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(single.join("summary.json")).unwrap())
            .unwrap();
    let r = r1.iter().find(|r| r["case_id"] == 3).unwrap();
    assert_eq!(s["terminal_error"]["altitude_m"], r["altitude_error_m"]);
    assert_eq!(s["terminal_error"]["velocity_mps"], r["velocity_error_mps"]);
    assert_eq!(
        s["terminal_error"]["path_angle_deg"],
        r["path_angle_error_deg"]
    );
    assert!(run1.join("histograms.svg").exists() && run1.join("report.md").exists());
}

/// Waits for `child` to exit, at most `limit`; `None` if it is still running then.
fn wait_for(child: &mut std::process::Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Some(s) = child.try_wait().unwrap() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    None
}

/// `deploy/slurm/workers.sbatch` run by bash as two array tasks would run it (without
/// Slurm, whose variables the test sets): the workers join a coordinator started with
/// `--listen`, fly its cases, and end with code 0 once no case is left for them.
#[test]
fn the_slurm_array_tasks_fly_the_campaign_and_end_by_themselves() {
    let dir = scratch_dir("campaign_slurm");
    let file = campaign_file(&dir);
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let run = dir.join("run");
    let log = std::fs::File::create(dir.join("coordinator.log")).unwrap();
    let mut coord = Proc(
        Command::new(ascent_exe())
            .arg("campaign")
            .arg(&file)
            .args(["--cases", "3", "--no-local-workers", "--listen", &endpoint])
            .arg("--out")
            .arg(&run)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap(),
    );
    let addr = endpoint.trim_start_matches("tcp/").to_string();
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::net::TcpStream::connect(&addr).is_err() {
        assert!(Instant::now() < deadline, "no router on {endpoint}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/slurm/workers.sbatch");
    let mut tasks: Vec<Proc> = (0..2)
        .map(|i| {
            let log = std::fs::File::create(dir.join(format!("task-{i}.log"))).unwrap();
            Proc(
                Command::new("bash")
                    .arg(script)
                    .env("SLURM_ARRAY_JOB_ID", "77")
                    .env("SLURM_ARRAY_TASK_ID", i.to_string())
                    .env("ASCENT_ROUTER", &endpoint)
                    .env("ASCENT_BIN", ascent_exe())
                    .env("ASCENT_IDLE_EXIT_S", "5")
                    .env("TMPDIR", &dir)
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(Stdio::from(log))
                    .spawn()
                    .unwrap(),
            )
        })
        .collect();
    let coord_log = || std::fs::read_to_string(dir.join("coordinator.log")).unwrap();
    let task_log = |i: usize| std::fs::read_to_string(dir.join(format!("task-{i}.log"))).unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    let status = loop {
        if let Some(s) = coord.0.try_wait().unwrap() {
            break s;
        }
        // A task that fails before the campaign ends (a broken script) fails the test now.
        for (i, t) in tasks.iter_mut().enumerate() {
            if let Some(s) = t.0.try_wait().unwrap() {
                assert!(s.success(), "task {i} failed ({s}):\n{}", task_log(i));
            }
        }
        assert!(
            Instant::now() < deadline,
            "the campaign did not end:\n{}",
            coord_log()
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(status.success(), "{}", coord_log());
    for (i, t) in tasks.iter_mut().enumerate() {
        let status = wait_for(&mut t.0, Duration::from_secs(60));
        let log = task_log(i);
        assert!(
            status.is_some_and(|s| s.success()),
            "task {i} did not end by itself with code 0: {status:?}\n{log}"
        );
        assert!(log.contains("no case for"), "{log}");
    }
    let rs = results(&run);
    assert_eq!(rs.len(), 3, "{}", coord_log());
    for r in &rs {
        assert_eq!(r["outcome"], "completed", "{r:#}");
        let worker = r["worker"].as_str().unwrap();
        assert!(worker.starts_with("slurm-77-"), "{r:#}");
    }
}

#[test]
fn bad_campaign_files_are_refused_naming_file_line_and_key() {
    let dir = scratch_dir("campaign_bad");
    let base = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/paper/nominal.toml");
    let head = format!("[campaign]\nname = \"bad\"\nbase = \"{base}\"\ncases = 3\n");
    let cases = [
        (
            "reversed",
            format!("{head}[bias]\ndensity = {{ dist = \"uniform\", min = 0.1, max = -0.1 }}\n"),
            ":6: key `bias.density`",
        ),
        (
            "sigma",
            format!("{head}[initial]\nmass_kg = {{ dist = \"normal\", sigma = 0.0 }}\n"),
            ":6: key `initial.mass_kg`",
        ),
        (
            "unknown_dist",
            format!("{head}[gains]\nbeta = {{ dist = \"lognormal\", min = 0.5 }}\n"),
            "line 6",
        ),
        (
            "unknown_key",
            format!("{head}[bias]\nthrust = {{ dist = \"fixed\", value = 0.1 }}\n"),
            "thrust",
        ),
        (
            "no_base",
            head.replace(base, "missing.toml"),
            ":3: key `campaign.base`: cannot read",
        ),
        (
            "zero_cases",
            head.replace("cases = 3", "cases = 0"),
            ":4: key `campaign.cases`",
        ),
        (
            "change_without_time",
            format!("{head}[bias_change]\ndrag = {{ dist = \"fixed\", value = 0.1 }}\n"),
            "key `bias_change.at_s`: a change of the biases needs its time",
        ),
        (
            "envelope_family",
            format!("{head}[envelope]\nfamily = \"a b\"\naxis = \"x\"\nlevel = 1\n"),
            ":6: key `envelope.family`",
        ),
    ];
    for (name, text, want) in cases {
        let f = dir.join(format!("{name}.toml"));
        std::fs::write(&f, text).unwrap();
        let o = Command::new(ascent_exe())
            .arg("campaign")
            .arg(&f)
            .arg("--no-local-workers")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{name}: accepted");
        assert!(
            err.contains(&format!("{name}.toml")) && err.contains(want),
            "{name}: {err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
}

#[test]
fn a_case_past_its_wall_time_limit_is_reported_as_timed_out() {
    let dir = scratch_dir("campaign_timeout");
    let file = campaign_file(&dir);
    let run = dir.join("run");
    let t = Instant::now();
    let o = Command::new(ascent_exe())
        .arg("campaign")
        .arg(&file)
        .args([
            "--cases",
            "2",
            "--workers",
            "1",
            "--time-limit-s",
            "0.5",
            "--out",
        ])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Killed at the limit, not flown to the end (about 3 s a case).
    assert!(t.elapsed() < Duration::from_secs(60));
    let rs = results(&run);
    assert_eq!(rs.len(), 2);
    for r in &rs {
        assert_eq!(r["outcome"], "timed out", "{r:#}");
        assert!(r["message"].as_str().unwrap().contains("0.5 s"), "{r:#}");
        assert!(r["wall_time_s"].as_f64().unwrap() < 5.0, "{r:#}");
    }
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("Success: 0/2") && stdout.contains("timed out 2"),
        "{stdout}"
    );
}

#[test]
fn multi_process_cases_on_one_bus_give_the_in_process_results() {
    let dir = scratch_dir("campaign_bus");
    let file = campaign_file(&dir);
    let fly = |mode: &str| {
        let run = dir.join(mode);
        let o = Command::new(ascent_exe())
            .arg("campaign")
            .arg(&file)
            .args([
                "--cases",
                "2",
                "--workers",
                "2",
                "--quiet",
                "--mode",
                mode,
                "--out",
            ])
            .arg(&run)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{mode}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        results(&run)
    };
    // Two lockstep sessions at once (one per worker), each in its own key namespace on the
    // campaign's router, each of four node processes.
    let bus = fly("bus");
    let inprocess = fly("inprocess");
    assert_eq!(bus.len(), 2);
    for r in &bus {
        assert_eq!(r["outcome"], "completed", "{r:#}");
    }
    assert_eq!(numbers(&bus), numbers(&inprocess));
}

/// `ascent envelope` over two tiny levels around the nominal case: the second changes the
/// biases in flight (drawn by `[bias_change]`) and asks for a bound no flight meets, so its
/// cases fail. The table orders the levels, gives their success rates and names each failure
/// by the error that missed; the figure is written; `--resume` re-tabulates without flying.
#[test]
fn an_envelope_tabulates_its_levels_and_names_how_the_cases_failed() {
    let dir = scratch_dir("campaign_envelope");
    let base = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/paper/nominal.toml");
    let level = |name: &str, level: f64, extra: &str| {
        let text = format!(
            r#"[campaign]
name = "{name}"
base = "{base}"
cases = 2
seed = 12
time_limit_s = 300.0

[bias]
density = {{ dist = "uniform", min = -0.01, max = 0.01 }}

[envelope]
family = "test"
axis = "level [-]"
level = {level}
{extra}"#
        );
        let f = dir.join(format!("{name}.toml"));
        std::fs::write(&f, text).unwrap();
        f
    };
    let change = r#"
[bias_change]
at_s = { dist = "fixed", value = 60.0 }
drag = { dist = "uniform", min = 0.01, max = 0.02 }

[success]
altitude_m = 1e-9
"#;
    // Given in the reverse order: the table sorts by level.
    let files = [level("env-b", 2.0, change), level("env-a", 1.0, "")];
    let out = dir.join("run");
    let envelope = |resume: bool| {
        let mut c = Command::new(ascent_exe());
        c.arg("envelope")
            .args(&files)
            .arg("--out")
            .arg(&out)
            .arg("--quiet");
        if resume {
            c.arg("--resume");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let printed = envelope(false);
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("envelope.json")).unwrap()).unwrap();
    let levels = table.as_array().unwrap();
    assert_eq!(levels.len(), 2, "{table}");
    assert_eq!(levels[0]["campaign"], "env-a");
    assert_eq!(levels[0]["success_rate"], 1.0, "{table}");
    assert_eq!(levels[1]["success_rate"], 0.0, "{table}");
    let failures = levels[1]["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 2);
    for f in failures {
        assert!(f["mode"].as_str().unwrap().starts_with("missed: Δh"), "{f}");
        assert!(
            f["drawn"]["bias_change.drag"].as_f64().unwrap() >= 0.01,
            "{f}"
        );
    }
    let case = std::fs::read_to_string(out.join("env-b/cases/case-0000.toml")).unwrap();
    assert!(case.contains("bias_change"), "{case}");
    assert!(
        printed.contains("The first failures, at level 2"),
        "{printed}"
    );
    assert!(out.join("envelope-test.svg").is_file());
    // Every case has its result: resuming flies none and tabulates the same.
    let again = envelope(true);
    assert_eq!(again, printed);
}

/// A vehicle that cannot take off (Isp 90 % short: it falls back onto the runway at once)
/// is a reported failure with its reason; it does not hang its worker, and the report says
/// that no case completed instead of ranking errors it does not have.
#[test]
fn a_case_the_plant_cannot_fly_is_a_reported_failure_with_its_reason() {
    let dir = scratch_dir("campaign_no_flight");
    let base = concat!(env!("CARGO_MANIFEST_DIR"), "/launch/paper/nominal.toml");
    let file = dir.join("no_flight.toml");
    std::fs::write(
        &file,
        format!(
            "[campaign]\nname = \"no-flight\"\nbase = \"{base}\"\ncases = 2\nseed = 3\n\
             time_limit_s = 120.0\n\n[bias]\nisp = {{ dist = \"fixed\", value = -0.9 }}\n"
        ),
    )
    .unwrap();
    let run = dir.join("run");
    let t = Instant::now();
    let o = Command::new(ascent_exe())
        .arg("campaign")
        .arg(&file)
        .args(["--workers", "1", "--quiet", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        t.elapsed() < Duration::from_secs(110),
        "a case ran to its limit"
    );
    let rs = results(&run);
    assert_eq!(rs.len(), 2);
    for r in &rs {
        assert_eq!(r["outcome"], "incomplete", "{r:#}");
        assert!(
            r["message"].as_str().unwrap().contains("ground impact"),
            "{r:#}"
        );
    }
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("Success: 0/2"), "{stdout}");
    assert!(stdout.contains("No case completed"), "{stdout}");
    assert!(!stdout.contains("NaN"), "{stdout}");
}
