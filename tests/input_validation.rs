//! The input-validation table: malformed launch files and vehicle data sets, each refused by
//! `ascent validate` before anything flies, with an error that names the file, the line and
//! the key (or the file, line and column of a table cell).
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

const BASE: &str = "[session]\nname = \"v\"\nduration_s = 10.0\n";

/// A copy of the default vehicle with `file` edited.
fn vehicle_with(dir: &Path, case: &str, file: &str, edit: impl Fn(&str) -> String) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("nodes/model/data");
    let dst = dir.join(format!("veh_{case}"));
    std::fs::create_dir_all(&dst).unwrap();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dst.join(p.file_name().unwrap())).unwrap();
    }
    let f = dst.join(file);
    let text = std::fs::read_to_string(&f).unwrap();
    let edited = edit(&text);
    assert_ne!(edited, text, "{case}: the edit changed nothing");
    std::fs::write(&f, edited).unwrap();
    dst
}

/// Replace cell `col` (0-based) of line `line` (1-based) of a CSV.
fn set_cell(text: &str, line: usize, col: usize, value: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == line {
                let mut c: Vec<&str> = l.split(',').collect();
                c[col] = value;
                c.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn malformed_inputs_fail_early_naming_file_line_and_key() {
    let dir = common::scratch_dir("input_validation");
    // (case, launch text, [what the error must name], the line it must name)
    let mut cases: Vec<(&str, String, Vec<String>, usize)> = vec![
        (
            "unknown_key",
            format!("{BASE}durration = 3\n"),
            vec!["durration".into()],
            4,
        ),
        (
            "wrong_type",
            "[session]\nname = \"v\"\nduration_s = \"ten\"\n".into(),
            vec!["duration_s".into()],
            3,
        ),
        (
            "missing_session",
            "[plant]\nsubsteps = 1\n".into(),
            vec!["session".into()],
            1,
        ),
        (
            "bad_name",
            "[session]\nname = \"a b\"\nduration_s = 10.0\n".into(),
            vec!["session.name".into()],
            2,
        ),
        (
            "negative_step",
            format!("{BASE}step_s = -0.01\n"),
            vec!["session.step_s".into()],
            4,
        ),
        (
            "unknown_mode",
            format!("{BASE}mode = \"warp\"\n"),
            vec!["mode".into()],
            4,
        ),
        (
            "zero_speed",
            format!("{BASE}speed = 0.0\n"),
            vec!["session.speed".into()],
            4,
        ),
        (
            "bias_below_minus_one",
            format!(
                "{BASE}[plant]\nbias = {{ density = -1.5, lift = 0.0, drag = 0.0, isp = 0.0 }}\n"
            ),
            vec!["bias.density".into()],
            5,
        ),
        (
            "negative_noise",
            format!("{BASE}[plant]\nnoise = {{ altitude_m = -1.0 }}\n"),
            vec!["noise.altitude_m".into()],
            5,
        ),
        (
            "delay_not_below_period",
            format!("{BASE}[guidance]\nperiod_s = 5.0\ndelay_s = 6.0\n"),
            vec!["guidance.delay_s".into()],
            6,
        ),
        (
            // A realtime deadline d / speed the bus alone would use up.
            "deadline_below_bus_latency",
            format!("{BASE}mode = \"realtime\"\nspeed = 25.0\n[guidance]\ndelay_s = 1.0\n"),
            vec!["guidance.delay_s".into(), "bus alone".into()],
            7,
        ),
        (
            // The nodes of one process share one session: no credentials of their own.
            "one_process_with_access_control",
            format!("{BASE}one_process = true\n[bus]\naccess_control = true\n"),
            vec!["session.one_process".into(), "access_control".into()],
            4,
        ),
        (
            // ... and no process of their own to kill.
            "one_process_with_a_kill",
            format!("{BASE}one_process = true\n[[faults.kill]]\nnode = \"planner\"\nat_s = 3.0\n"),
            vec!["session.one_process".into(), "kill `planner`".into()],
            4,
        ),
        (
            // A solve budget past the next regeneration's due time.
            "budget_beyond_period",
            format!("{BASE}[guidance]\nperiod_s = 5.0\nbudget_s = 6.0\n"),
            vec!["guidance.budget_s".into(), "period_s".into()],
            6,
        ),
        (
            "budget_below_bus_latency",
            format!("{BASE}mode = \"realtime\"\nspeed = 2.0\n[guidance]\nbudget_s = 0.08\n"),
            vec!["guidance.budget_s".into(), "bus alone".into()],
            7,
        ),
        (
            // The flight computer a lockstep budget stands for must do some work.
            "work_rate_not_positive",
            format!("{BASE}[guidance]\nwork_per_s = 0.0\n"),
            vec!["guidance.work_per_s".into(), "must be positive".into()],
            5,
        ),
        (
            "early_regeneration_after_period",
            format!("{BASE}[guidance]\nperiod_s = 5.0\nfirst_s = 7.0\n"),
            vec!["guidance.first_s".into()],
            6,
        ),
        (
            "zero_period",
            format!("{BASE}[guidance]\nperiod_s = 0.0\n"),
            vec!["guidance.period_s".into()],
            5,
        ),
        (
            "mesh_degree_zero",
            format!("{BASE}[planner]\nmesh_degree = 0\n"),
            vec!["planner.mesh_degree".into()],
            5,
        ),
        (
            "unknown_shift_rule",
            format!("{BASE}[planner]\nshift_first_interval = \"paper_cnt\"\n"),
            vec!["shift_first_interval".into(), "paper_count".into()],
            5,
        ),
        (
            "negative_path_angle_penalty",
            format!("{BASE}[planner]\npath_angle_penalty = -1.0\n"),
            vec!["planner.path_angle_penalty".into(), "≥ 0".into()],
            5,
        ),
        (
            "path_angle_funnel_beyond_the_horizon",
            format!("{BASE}[planner]\npath_angle_funnel = 1.5\n"),
            vec!["planner.path_angle_funnel".into(), "[0, 1]".into()],
            5,
        ),
        (
            "negative_full_rate_window",
            format!("{BASE}[planner.margins]\nfull_rate_s = -1.0\n"),
            vec!["planner.margins.full_rate_s".into(), "≥ 0".into()],
            5,
        ),
        (
            "negative_cold_penalty",
            format!("{BASE}[planner.cold]\npenalty = -1.0\n"),
            vec!["planner.cold.penalty".into(), "must be positive".into()],
            5,
        ),
        (
            // Nested two deep and written as an inline table: the line of `sqp = {...}`.
            "negative_continuation_sqp_penalty",
            format!("{BASE}[planner.continuation]\nsqp = {{ penalty = -1.0 }}\n"),
            vec!["planner.continuation.sqp.penalty".into(), "must be positive".into()],
            5,
        ),
        (
            "unknown_nested_sqp_key",
            format!("{BASE}[planner.continuation.sqp]\npenaltyy = 4.0\n"),
            vec!["penaltyy".into(), "nonmonotone_memory".into()],
            5,
        ),
        (
            // The cold solve's SQP is `cold` (`[planner] sqp` of older launch files).
            "planner_sqp_is_cold",
            format!("{BASE}[planner.sqp]\npenalty = 4.0\n"),
            vec!["sqp".into(), "`cold`".into()],
            4,
        ),
        (
            "planner_budget_is_guidance",
            format!("{BASE}[planner.budget]\nwall_s = 1.0\n"),
            vec!["planner.budget".into(), "[guidance]".into()],
            4,
        ),
        (
            "planner_delay_prediction_is_guidance",
            format!("{BASE}[planner]\ndelay_prediction_s = 0.5\n"),
            vec!["planner.delay_prediction_s".into(), "predict_delay".into()],
            5,
        ),
        (
            "planner_idle_budget_is_guidance",
            format!("{BASE}[planner.idle_budget]\nwork = 100.0\n"),
            vec!["planner.idle_budget".into(), "idle_advance".into()],
            4,
        ),
        (
            "planner_coarse_answer_is_guidance",
            format!("{BASE}[planner.continuation]\njump_coarse_answer_s = 3.0\n"),
            vec![
                "planner.continuation.jump_coarse_answer_s".into(),
                "period_s".into(),
            ],
            5,
        ),
        (
            "continuation_step_above_one",
            format!("{BASE}[planner.continuation]\nfirst_step = 1.5\n"),
            vec!["planner.continuation.first_step".into(), "(0, 1]".into()],
            5,
        ),
        (
            "negative_gain",
            format!("{BASE}[tracker]\nkappa_v1 = -0.1\n"),
            vec!["tracker.kappa_v1".into()],
            5,
        ),
        (
            "fal_omega_out_of_range",
            format!("{BASE}[estimator]\nomega_v = 1.5\n"),
            vec!["estimator.omega_v".into()],
            5,
        ),
        (
            "unknown_node",
            format!("{BASE}[nodes.navigator]\ncommand = [\"x\"]\n"),
            vec!["nodes.navigator".into()],
            5,
        ),
        (
            "node_without_command",
            format!("{BASE}[nodes.tracker]\nexternal = false\n"),
            vec!["nodes.tracker".into()],
            4,
        ),
        (
            "restart_tracker",
            format!("{BASE}[nodes.tracker]\nrestart = \"on-failure\"\n"),
            vec!["nodes.tracker.restart".into(), "cannot be restarted".into()],
            5,
        ),
        (
            "restart_unknown_policy",
            format!("{BASE}[nodes.planner]\nrestart = \"always\"\n"),
            vec!["restart".into(), "on-failure".into()],
            5,
        ),
        (
            "max_restarts_zero",
            format!("{BASE}[nodes.planner]\nrestart = \"on-failure\"\nmax_restarts = 0\n"),
            vec!["nodes.planner.max_restarts".into()],
            6,
        ),
        (
            "kill_unknown_node",
            format!("{BASE}[faults]\nkill = [{{ node = \"navigator\", at_s = 2.0 }}]\n"),
            vec!["faults.kill".into(), "navigator".into()],
            5,
        ),
        (
            "kill_after_the_flight",
            format!("{BASE}[faults]\nkill = [{{ node = \"planner\", at_s = 20.0 }}]\n"),
            vec!["faults.kill".into(), "at_s".into()],
            5,
        ),
        (
            "success_bound_not_positive",
            format!("{BASE}[success]\nvelocity_mps = 0.0\n"),
            vec!["success.velocity_mps".into(), "positive".into()],
            5,
        ),
        (
            "kill_down_without_a_restart",
            format!("{BASE}[faults]\nkill = [{{ node = \"planner\", at_s = 2.0, down_s = 1.0 }}]\n"),
            vec!["faults.kill".into(), "down_s".into(), "on-failure".into()],
            5,
        ),
        (
            "kill_down_negative",
            format!("{BASE}[nodes.planner]\nrestart = \"on-failure\"\n[faults]\nkill = [{{ node = \"planner\", at_s = 2.0, down_s = -1.0 }}]\n"),
            vec!["faults.kill".into(), "down_s".into()],
            7,
        ),
        (
            "delay_references_in_lockstep",
            format!("{BASE}[faults]\ndelay_references_s = 0.5\n"),
            vec!["faults.delay_references_s".into(), "realtime".into()],
            5,
        ),
        (
            "drop_sensors_out_of_range",
            format!("{BASE}mode = \"realtime\"\n[faults]\ndrop_sensors = 1.5\n"),
            vec!["faults.drop_sensors".into()],
            6,
        ),
        (
            "negative_reference_delay",
            format!("{BASE}mode = \"realtime\"\n[faults]\ndelay_references_s = -1.0\n"),
            vec!["faults.delay_references_s".into()],
            6,
        ),
        (
            "script_not_increasing",
            format!("{BASE}[script]\npoints = [[0.0, 1.0, 2.0], [0.0, 1.0, 3.0]]\n"),
            vec!["script.points".into()],
            5,
        ),
        (
            "missing_vehicle",
            format!("{BASE}[vehicle]\npath = \"no_such_vehicle/\"\n"),
            vec!["no_such_vehicle".into()],
            0,
        ),
    ];
    // Vehicle data sets.
    let veh = |case: &str, file: &str, edit: &dyn Fn(&str) -> String| {
        vehicle_with(&dir, case, file, edit)
    };
    let v1 = veh("alpha_range", "vehicle.toml", &|t| {
        t.replacen("alpha_max_deg = 21.0", "alpha_max_deg = -5.0", 1)
    });
    let v2 = veh("mach_f", "vehicle.toml", &|t| {
        t.replacen("mach_f = 8.0", "mach_f = 14.0", 1)
    });
    let v3 = veh("nan_cell", "cl.csv", &|t| set_cell(t, 4, 3, "NaN"));
    let v4 = veh("non_monotone", "cd.csv", &|t| set_cell(t, 3, 0, "0"));
    let v5 = veh("missing_table", "vehicle.toml", &|t| {
        t.replacen("\"isp.csv\"", "\"isp_missing.csv\"", 1)
    });
    let v6 = veh("unknown_vehicle_key", "vehicle.toml", &|t| {
        t.replacen("k_s = 0.029", "k_s = 0.029\nk_z = 1.0", 1)
    });
    for (case, v, names) in [
        (
            "vehicle_alpha_range",
            &v1,
            vec!["limits.alpha_max_deg", "vehicle.toml"],
        ),
        (
            "vehicle_terminal_mach",
            &v2,
            vec!["mission.mach_f", "vehicle.toml"],
        ),
        ("vehicle_nan_cell", &v3, vec!["cl.csv", ":4:"]),
        ("vehicle_non_monotone_mach", &v4, vec!["cd.csv", ":3:"]),
        ("vehicle_missing_table", &v5, vec!["isp_missing.csv"]),
        ("vehicle_unknown_key", &v6, vec!["k_z", "vehicle.toml"]),
    ] {
        cases.push((
            case,
            format!("{BASE}[vehicle]\npath = \"{}\"\n", v.display()),
            names.into_iter().map(String::from).collect(),
            0,
        ));
    }
    assert!(cases.len() >= 15);
    let mut table = Vec::new();
    for (case, text, names, line) in &cases {
        let f = dir.join(format!("{case}.toml"));
        std::fs::write(&f, text).unwrap();
        let out = Command::new(common::ascent_exe())
            .args(["validate", f.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
        assert!(!out.status.success(), "{case} was accepted");
        assert!(!err.contains("panicked"), "{case}: {err}");
        assert!(
            err.contains(&format!("{case}.toml")),
            "{case}: the error does not name the file: {err}"
        );
        for n in names {
            assert!(
                err.contains(n.as_str()),
                "{case}: the error does not name `{n}`: {err}"
            );
        }
        if *line > 0 {
            let named = err.contains(&format!(":{line}:")) || err.contains(&format!("line {line}"));
            assert!(named, "{case}: the error does not name line {line}: {err}");
        }
        table.push(format!("{case:<34} {err}"));
    }
    println!("{}", table.join("\n"));
}

/// `[planner]` is the planner's own settings: a nested setting of the launch file reaches the
/// planner node's configuration (the TOML the launcher writes for `ascent node planner`),
/// and the keys the file leaves out, also inside a nested table, keep the planner's defaults.
#[test]
fn nested_planner_settings_reach_the_planner() {
    use ascent_launch::launch_file::Launch;
    use ascent_planner::horizon::PlannerSettings;
    let text = format!(
        "{BASE}[planner]\nrefine_tolerance = 1e-3\n[planner.warm]\nmax_iterations = 7\n\
         [planner.continuation]\nfirst_step = 0.125\nsqp = {{ max_iterations = 99 }}\n"
    );
    let launch = Launch::parse(Path::new("nested.toml"), &text).expect("valid launch file");
    // What `ascent run` writes as planner.toml and the planner node reads back.
    let written = toml::to_string(&launch.planner_settings()).unwrap();
    let node: PlannerSettings = toml::from_str(&written).unwrap();
    let d = PlannerSettings::default();
    assert_eq!(node.refine_tolerance, 1e-3);
    assert_eq!(node.warm.max_iterations, 7);
    assert_eq!(node.continuation.first_step, 0.125);
    assert_eq!(node.continuation.sqp.max_iterations, 99);
    // The rest of each nested table is the planner's default, not its type's.
    assert_eq!(
        ascent_planner::sqp::SqpSettings {
            max_iterations: 7,
            ..d.warm
        },
        node.warm
    );
    assert_eq!(node.continuation.sqp.penalty, d.continuation.sqp.penalty);
    assert_eq!(node.cold, d.cold);
    // The budget is `[guidance]`'s: d = 1 s of work in lockstep, at the reference rate.
    use ascent_planner::horizon::{Budget, REFERENCE_WORK_PER_S};
    assert_eq!(node.budget, Budget::work_for(1.0, REFERENCE_WORK_PER_S));
    // ... or at the flight computer's, `work_per_s`, which the planner node gets too.
    let slower = Launch::parse(
        Path::new("slower.toml"),
        &format!("{BASE}[guidance]\nbudget_s = 2.0\nwork_per_s = 300.0\n"),
    )
    .expect("valid launch file");
    let written = toml::to_string(&slower.planner_settings()).unwrap();
    let node: PlannerSettings = toml::from_str(&written).unwrap();
    assert_eq!(node.budget.work, Some(600.0));
    assert_eq!(node.budget.work_per_s, 300.0);
    // The idle time after a regeneration cut short: T_r − budget_s less the margin, in
    // work at the same rate; none with `idle_advance = false`.
    assert_eq!(node.idle_budget, Some(Budget::work_for(2.5, 300.0)));
    let busy = Launch::parse(
        Path::new("busy.toml"),
        &format!("{BASE}[guidance]\nidle_advance = false\n"),
    )
    .expect("valid launch file");
    assert_eq!(busy.planner_settings().idle_budget, None);
    // The delay prediction is `[guidance]`'s too: the delay d, or none.
    assert_eq!(slower.planner_settings().delay_prediction_s, 1.0);
    let unpredicted = Launch::parse(
        Path::new("unpredicted.toml"),
        &format!("{BASE}[guidance]\ndelay_s = 0.5\npredict_delay = false\n"),
    )
    .expect("valid launch file");
    assert_eq!(unpredicted.planner_settings().delay_prediction_s, 0.0);
    // A factor jump's coarse answer is flown for T_r + d, which sets its span; 0 keeps it off.
    let answer = |extra: &str| {
        Launch::parse(Path::new("answer.toml"), &format!("{BASE}{extra}"))
            .expect("valid launch file")
            .planner_settings()
            .continuation
            .jump_coarse_answer_s
    };
    assert_eq!(answer("[guidance]\nperiod_s = 10.0\ndelay_s = 0.5\n"), 10.5);
    assert_eq!(
        answer("[planner.continuation]\njump_coarse_answer_s = 0.0\n"),
        0.0
    );
    assert_eq!(
        PlannerSettings {
            budget: d.budget,
            idle_budget: d.idle_budget,
            delay_prediction_s: d.delay_prediction_s,
            ..Launch::parse(Path::new("plain.toml"), BASE)
                .unwrap()
                .planner_settings()
        },
        d
    );
}

/// A node started on its own (`ascent node <role>`, as an external launcher would) checks
/// its options, its `--config` settings and its vehicle before it connects: it exits at
/// once, non-zero, naming the option, or the file, line and key (the router at
/// `tcp/127.0.0.1:1` does not exist, so a node that got past its checks would fail on the
/// connection instead, with another message).
#[test]
fn a_node_refuses_bad_options_settings_and_vehicles_naming_them() {
    let dir = common::scratch_dir("node_setup");
    let file = |name: &str, text: &str| {
        let f = dir.join(name);
        std::fs::write(&f, text).unwrap();
        f.to_string_lossy().into_owned()
    };
    let planner = file(
        "planner.toml",
        "mesh_degree = 6\n\n[continuation.sqp]\nmax_iterations = 0\n",
    );
    let plant = file(
        "plant.toml",
        "[bias]\ndensity = -2.0\nlift = 0.0\ndrag = 0.0\nisp = 0.0\n",
    );
    let tracker = file("tracker.toml", "step_s = 0.01\nkappa_theta2 = -1.0\n");
    let missing = dir.join("no-vehicle").to_string_lossy().into_owned();
    let cases: Vec<(Vec<&str>, Vec<String>)> = vec![
        (
            vec!["planner", "--config", &planner],
            vec![format!(
                "{planner}:4: key `continuation.sqp.max_iterations`"
            )],
        ),
        (
            vec!["planner", "--period-s=-1"],
            vec!["--period-s must be > 0".into()],
        ),
        (
            vec!["plant", "--config", &plant],
            vec![format!("{plant}:2: key `bias.density`")],
        ),
        (
            vec!["plant", "--realtime-speed=0"],
            vec!["--realtime-speed must be > 0".into()],
        ),
        (
            vec!["tracker", "--config", &tracker],
            vec![format!("{tracker}:2: key `kappa_theta2`")],
        ),
        (
            vec!["tracker", "--reference-delay-s=-1"],
            vec!["--reference-delay-s must be >= 0".into()],
        ),
        (
            vec!["estimator", "--drop-sensors", "2"],
            vec!["--drop-sensors must be within [0, 1)".into()],
        ),
        (
            vec!["estimator", "--vehicle", &missing],
            vec![format!("{missing}")],
        ),
    ];
    for (args, names) in cases {
        let out = Command::new(common::ascent_exe())
            .args(["node"])
            .args(&args[..1])
            .args(["--session", "setup", "--connect", "tcp/127.0.0.1:1"])
            .args(&args[1..])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        for n in names {
            assert!(
                err.contains(&n),
                "{args:?}: the error does not name `{n}`: {err}"
            );
        }
    }
}
