//! The scripted open loop over the bus: the plant as its own process, flown by the launch
//! file's command profile (`[script]`, `launch/examples/open_loop.toml`).

mod common;

/// A 5 s scripted flight: every step is flown (the plant receives each scripted command),
/// the 3 s boost at full throttle speeds the vehicle up, and the summary says it ended at
/// the session's duration.
#[test]
fn the_scripted_open_loop_flies_its_command_profile_over_the_bus() {
    let _lock = common::session_lock();
    let dir = common::scratch_dir("scripted-session");
    let file = common::launch_variant(&dir, "examples/open_loop.toml", "scripted-test", "", "");
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("duration_s = 600.0", "duration_s = 5.0");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("run");
    let o = std::process::Command::new(common::ascent_exe())
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .expect("run ascent");
    assert!(
        o.status.success(),
        "ascent run failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let csv = std::fs::read_to_string(out.join("truth.csv")).expect("truth.csv");
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    // 5 s at 10 ms: 500 steps (and the initial frame).
    assert!(rows.len() >= 500, "{} rows", rows.len());
    let (first, last) = (&rows[0], rows.last().unwrap());
    assert!(last[0] >= 4.99, "ended at t = {}", last[0]);
    // Columns: t, h, s, v, θ, m, Mach, q, throttle, α. The scripted throttle is flown.
    let boost = rows.iter().find(|r| r[0] > 1.0 && r[0] < 2.0).unwrap();
    assert!(
        (boost[8] - 2.0).abs() < 1e-9,
        "throttle {} in the boost",
        boost[8]
    );
    assert!(
        last[3] > first[3] + 20.0,
        "v {} → {} m/s",
        first[3],
        last[3]
    );
    assert!(
        last[5] < first[5],
        "no fuel burnt: m {} → {}",
        first[5],
        last[5]
    );
}
