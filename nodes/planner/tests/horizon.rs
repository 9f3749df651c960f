//! The receding-horizon planner: warm regeneration from a state on the current reference,
//! the fallback on a bad request, the terminal-phase rule; and the hp refinement rule.

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::cases::TABLE3_MARGINS;
use ascent_planner::horizon::{PlanError, PlannerSettings, RecedingPlanner, Regeneration};
use ascent_planner::mesh::{FirstInterval, Mesh};
use ascent_planner::problem::InitialState;
use ascent_planner::refine::{next_mesh, RefineSettings};
use ascent_planner::solution::interval_errors;
use std::sync::Arc;

/// A regeneration recorded by `ascent bench plan` (`tests/data/<name>`).
fn recorded(name: &str) -> ascent_planner::replay::RegenerationCase {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// The planner of a recorded regeneration: its settings with a work budget (`None`:
/// unbounded) and `edit`, and its plan in force.
fn recorded_planner(
    case: &ascent_planner::replay::RegenerationCase,
    work: Option<f64>,
    edit: impl FnOnce(&mut PlannerSettings),
) -> RecedingPlanner {
    let mut settings = case.settings;
    settings.budget = ascent_planner::horizon::Budget {
        wall_s: None,
        work,
        ..Default::default()
    };
    edit(&mut settings);
    let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
    p.restore_case(case).unwrap();
    p
}

/// The Table 3 bias as RLS identifies it (the paper's launch files' planning margins are
/// `cases::TABLE3_MARGINS`).
const TABLE3: ScaleFactors = ScaleFactors {
    thrust: 0.665,
    drag: 0.91,
    lift: 0.91,
};
/// The state the estimator gave at t = 1 s in the Table 3 closed loop, when the factors had
/// just been identified (the first regeneration, from the nominal off-board plan).
const TABLE3_AT_1S: InitialState = InitialState {
    t0_s: 1.0,
    h_m: 5.072614898866179,
    s_m: 120.23351487102987,
    v_mps: 158.87055652667755,
    theta_rad: 0.08110876159800237,
    m_kg: 127729.56572699467,
    throttle: Some(1.9),
    alpha_rad: Some(0.14087499654480867),
};

fn state_on(planner: &RecedingPlanner, t: f64, dh: f64, dv: f64) -> InitialState {
    let on = planner.current().unwrap().state_at(t);
    InitialState {
        h_m: on.h_m + dh,
        v_mps: on.v_mps + dv,
        throttle: on.throttle.map(|u| u.clamp(0.0, 2.0)),
        alpha_rad: on
            .alpha_rad
            .map(|a| a.clamp(-3f64.to_radians(), 21f64.to_radians())),
        ..on
    }
}

/// The plan of a regeneration accepted at its work `budget` (a designed answer at the
/// deadline), its message naming the `answer`, with its work within the budget (and the
/// last iteration's overrun).
fn accepted_at_the_budget(r: Regeneration, answer: &str, budget: f64) {
    use ascent_planner::sqp::SolveStatus;
    let stats = match r {
        Regeneration::Updated(s) => s,
        other => panic!("no {answer}: {other:?}"),
    };
    assert_eq!(stats.status, SolveStatus::Acceptable, "{}", stats.message);
    assert!(stats.message.contains(answer), "{}", stats.message);
    assert!(stats.work <= budget + 50.0, "{}", stats.work);
}

/// An independent check of the coarse answer's rule: the intervals of `plan` that begin
/// within `span_s` of its start, re-integrated four times finer than the rule does, are
/// within `tol`.
fn assert_flown_part_resolved(plan: &ascent_planner::horizon::Plan, span_s: f64, tol: f64) {
    let substeps = 4 * RefineSettings::default().substeps;
    let errors = interval_errors(&plan.transcription, &plan.trajectory, substeps);
    for (k, e) in errors.iter().enumerate() {
        let start = plan.trajectory.t_s[plan.mesh().offset(k)];
        if start < plan.t0_s() + span_s {
            assert!(*e <= tol, "interval {k} from {start:.1} s: {e:.1e}");
        }
    }
}

#[test]
fn regenerations_along_the_reference_converge_and_shrink_the_mesh() {
    let mut p = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings::default(),
    );
    let m0 = p
        .cold_start(ScaleFactors::NOMINAL)
        .unwrap()
        .trajectory
        .final_mass_kg();
    let intervals0 = p.current().unwrap().mesh().interval_count();
    for (k, t) in [5.0, 10.0, 15.0, 20.0].into_iter().enumerate() {
        let st = state_on(&p, t, 2.0, -0.3);
        match p.regenerate(st, ScaleFactors::NOMINAL) {
            Regeneration::Updated(stats) => {
                println!(
                    "t = {t}: {} iterations, {} QPs, {:.0} ms",
                    stats.iterations,
                    stats.qp_solves,
                    stats.times.total_s * 1e3
                );
            }
            other => panic!("regeneration {k} at t = {t}: {other:?}"),
        }
        let plan = p.current().unwrap();
        assert!((plan.t0_s() - t).abs() < 1e-12);
        assert!(
            (plan.trajectory.h_m[0] - st.h_m).abs() < 1e-6,
            "the plan starts from the given state"
        );
    }
    let plan = p.current().unwrap();
    assert!(
        plan.mesh().interval_count() < intervals0,
        "(8): intervals flown are dropped"
    );
    // Nearly the same optimum as the off-board plan (the shift moves it slightly).
    assert!(
        (plan.trajectory.final_mass_kg() - m0).abs() < 0.001 * m0,
        "{} vs {m0}",
        plan.trajectory.final_mass_kg()
    );
}

/// A regeneration late in the off-board plan's first interval (the pull-up): keeping that
/// interval's degree ([`FirstInterval::KeepDegree`], the default) resolves the remainder as
/// well as before; the paper's count leaves it one point, and the re-integration error of
/// the new plan's first interval grows by orders of magnitude. Under Table 3 such first
/// intervals put the vehicle up to 100 m off its plan by the next cycle.
#[test]
fn a_regeneration_late_in_an_interval_keeps_the_first_interval_accurate() {
    let first_interval = |rule| {
        let settings = PlannerSettings {
            shift_first_interval: rule,
            ..PlannerSettings::default()
        };
        let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
        p.cold_start(ScaleFactors::NOMINAL).unwrap();
        // The off-board mesh is uniform: its first interval is [0, t_f/16] ≈ [0, 7.9 s].
        let t = 0.8 * p.current().unwrap().tf_s() / 16.0;
        let out = p.regenerate(state_on(&p, t, 0.0, 0.0), ScaleFactors::NOMINAL);
        assert!(matches!(out, Regeneration::Updated(_)), "{rule:?}: {out:?}");
        let plan = p.current().unwrap();
        let e = interval_errors(&plan.transcription, &plan.trajectory, 40);
        (plan.mesh().degrees()[0], e[0])
    };
    let (n_keep, e_keep) = first_interval(FirstInterval::KeepDegree);
    let (n_paper, e_paper) = first_interval(FirstInterval::PaperCount);
    println!("first interval: kept degree N = {n_keep}, error {e_keep:.2e}; paper's count N = {n_paper}, error {e_paper:.2e}");
    assert_eq!(n_keep, 6);
    assert!(n_paper < n_keep);
    assert!(e_keep < 0.1 * e_paper, "{e_keep:e} vs {e_paper:e}");
}

#[test]
fn a_bad_request_keeps_the_previous_plan_and_the_terminal_phase_is_skipped() {
    let mut p = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings::default(),
    );
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let tf = p.current().unwrap().tf_s();
    let mut bad = state_on(&p, 10.0, 0.0, 0.0);
    bad.v_mps = f64::NAN;
    assert!(matches!(
        p.regenerate(bad, ScaleFactors::NOMINAL),
        Regeneration::Kept(PlanError::Problem(_))
    ));
    assert_eq!(p.current().unwrap().t0_s(), 0.0, "the previous plan stands");
    // Factors no vehicle has (the realtime RLS fault's K_D = −7.4, a K_T of 0.1): refused
    // before any solve, naming the factor.
    for (k, name) in [
        (
            ScaleFactors {
                drag: -7.4,
                ..ScaleFactors::NOMINAL
            },
            "K_D",
        ),
        (
            ScaleFactors {
                thrust: 0.1,
                ..ScaleFactors::NOMINAL
            },
            "K_T",
        ),
    ] {
        match p.regenerate(state_on(&p, 10.0, 0.0, 0.0), k) {
            Regeneration::Kept(PlanError::Problem(e)) => {
                assert!(e.to_string().contains(name), "{e}")
            }
            other => panic!("{k:?}: {other:?}"),
        }
    }
    assert_eq!(p.current().unwrap().t0_s(), 0.0, "the previous plan stands");
    let late = state_on(&p, tf - 5.0, 0.0, 0.0);
    let r = p.regenerate(late, ScaleFactors::NOMINAL);
    let Regeneration::Skipped(why) = r else {
        panic!("{r:?}")
    };
    assert!(matches!(
        why,
        ascent_planner::horizon::Skip::TerminalPhase { remaining_s, min_remaining_s }
            if (remaining_s - 5.0).abs() < 1e-6 && min_remaining_s == 10.0
    ));
    assert_eq!(why.to_string(), "terminal phase: t_f - t = 5.0 s < 10.0 s");
}

#[test]
fn refinement_raises_degrees_or_splits_only_where_the_error_is_too_large() {
    let mesh = Mesh::new(vec![0.25, 0.25, 0.5], vec![6, 6, 10]).unwrap();
    let s = RefineSettings {
        tolerance: 1e-6,
        max_degree: 12,
        min_degree: 4,
        ..Default::default()
    };
    // Interval 0 is fine, 1 needs a few more points, 2 cannot get them under the cap: split.
    let next = next_mesh(&mesh, &[1e-7, 1e-5, 1e-2], &s)
        .unwrap()
        .expect("refined");
    assert_eq!(next.degrees()[0], 6);
    assert!(next.degrees()[1] > 6 && next.degrees()[1] <= 12);
    assert!(next.interval_count() > 3, "{:?}", next.degrees());
    assert!((next.fractions().iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert!(
        next_mesh(&mesh, &[1e-7, 1e-8, 1e-9], &s).unwrap().is_none(),
        "nothing to refine"
    );
}

#[test]
fn hp_refinement_brings_every_interval_error_below_the_tolerance() {
    use ascent_planner::guess::ColdGuess;
    use ascent_planner::problem::{Ocp, PlanningMargins};
    use ascent_planner::refine::solve_refined;
    use ascent_planner::sqp::{SolveStatus, SqpSettings};
    use ascent_planner::transcription::Transcription;
    let ocp = Ocp::from_mission(
        Arc::new(Vehicle::default_vehicle()),
        ScaleFactors::NOMINAL,
        &PlanningMargins::default(),
    )
    .unwrap();
    let mesh = Mesh::uniform(16, 6).unwrap();
    let w0 = ColdGuess::default().vector(&Transcription::new(ocp.clone(), mesh.clone()));
    let settings = RefineSettings {
        tolerance: 1e-4,
        ..Default::default()
    };
    let (_, _, stats, passes) =
        solve_refined(ocp, mesh, &w0, &SqpSettings::default(), &settings).unwrap();
    for p in &passes {
        println!(
            "{} intervals, {} nodes: max interval error {:.2e}, m_f {:.1} kg",
            p.intervals, p.nodes, p.max_error, p.final_mass_kg
        );
    }
    let last = passes.last().unwrap();
    assert_eq!(stats.status, SolveStatus::Converged);
    assert!(last.max_error <= 1e-4, "{:.2e}", last.max_error);
    assert!(
        passes[0].max_error > 1e-3,
        "the coarse mesh needed refining"
    );
    assert!(
        (last.final_mass_kg - passes[0].final_mass_kg).abs() < 10.0,
        "the optimum moves little"
    );
}

#[test]
fn a_least_miss_plan_is_refused_when_it_would_miss_by_more_than_the_vehicle_deviates() {
    // 25 s before t_f the engine turns out 50 % weaker and the drag 50 % higher: Mach 8 can
    // no longer be reached. The hard problem fails (its continuation is capped here to keep
    // the test short) and the L1 form gives the plan that misses least, 74-90 m/s short.
    // On the plan in force, keeping it (the paper's rule) starts from no deviation at all,
    // so that plan must be refused; 3 km below the plan (3 units of the L1 miss against its
    // ~0.3) it must be taken.
    let mut settings = PlannerSettings::default();
    settings.continuation.max_total_iterations = 10;
    let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let tf = p.current().unwrap().tf_s();
    let t = tf - 25.0;
    let weak = ScaleFactors {
        thrust: 0.5,
        drag: 1.5,
        lift: 1.0,
    };
    match p.regenerate(state_on(&p, t, 0.0, 0.0), weak) {
        Regeneration::Kept(PlanError::NotConverged { stats, .. }) => {
            println!("on the plan: {}", stats.message);
            assert!(
                stats.message.contains("least-miss plan refused"),
                "{}",
                stats.message
            );
        }
        other => panic!("on the plan: {other:?}"),
    }
    let kept = p.current().unwrap();
    assert_eq!(kept.tf_s(), tf, "the plan in force was replaced");
    assert!(kept.transcription.ocp.terminal_penalty.is_none());
    match p.regenerate(state_on(&p, t, -3000.0, 0.0), weak) {
        Regeneration::Updated(stats) => {
            println!("3 km low: {}", stats.message);
            assert!(
                stats.message.contains("terminal phase"),
                "{}",
                stats.message
            );
        }
        other => panic!("3 km low: {other:?}"),
    }
    let taken = p.current().unwrap();
    assert!(taken.transcription.ocp.terminal_penalty.is_some());
    assert!(taken.tf_s() != tf);
}

/// The branch guard (`PlannerSettings::branch_mass_drop`): a warm plan whose final mass is
/// far below that of the plan in force, under the same model, has left its branch (a
/// poorer local optimum); the same plan after a change of the model has not (the optimum
/// may move far), and a re-solve from a state on the plan stays on the branch.
#[test]
fn a_plan_far_below_the_branch_of_the_plan_in_force_is_flagged_only_under_the_same_model() {
    let vehicle = Arc::new(Vehicle::default_vehicle());
    let mut p = RecedingPlanner::new(vehicle.clone(), PlannerSettings::default());
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let state = state_on(&p, 20.0, 0.0, 0.0);
    let same = p.warm_solve(state, ScaleFactors::NOMINAL).unwrap();
    let m_in_force = p.current().unwrap().trajectory.final_mass_kg();
    assert!(
        !p.left_the_branch(&same, state, ScaleFactors::NOMINAL),
        "re-solve: {} kg against {m_in_force} kg",
        same.trajectory.final_mass_kg()
    );
    // A poorer plan from the same state: the one for 8 % less thrust.
    let weaker = ScaleFactors {
        thrust: 0.92,
        ..ScaleFactors::NOMINAL
    };
    let mut w = RecedingPlanner::new(vehicle, PlannerSettings::default());
    w.cold_start(weaker).unwrap();
    let poor = w.warm_solve(state, weaker).unwrap();
    let drop = m_in_force - poor.trajectory.final_mass_kg();
    assert!(
        drop > 0.01 * state.m_kg,
        "the poorer plan is {drop} kg lower"
    );
    assert!(
        p.left_the_branch(&poor, state, ScaleFactors::NOMINAL),
        "{drop} kg lower under the same model"
    );
    assert!(
        !p.left_the_branch(&poor, state, weaker),
        "after an 8 % change of K_T the optimum may move"
    );
}

/// The path-angle bound is of order two in the controls (α̇ → α → θ̇): a vehicle climbing
/// towards the plan's 85° faster than the plan cannot always be stopped there within the
/// rate limits. Under the Table 3 model, 0.5° steeper than the off-board plan at t = 8 s,
/// the hard bound leaves the warm solve without a feasible point (the trust region
/// collapses at a violation of 1e-3); the soft bound (the default) converges to the plan
/// that overshoots least and keeps the bound again once it has come back. From states on
/// the plan both forms give the same optimum: the penalty is exact there.
#[test]
fn a_climb_that_cannot_stop_at_the_path_angle_bound_gets_the_plan_that_overshoots_least() {
    let table3 = TABLE3;
    let planner = |penalty: f64| {
        let mut settings = PlannerSettings {
            margins: TABLE3_MARGINS,
            path_angle_penalty: penalty,
            ..PlannerSettings::default()
        };
        // Iterations, not wall time, bound these solves.
        settings.warm.time_budget_s = None;
        // The margined rates from the first node: at the full ones over the first 2 s
        // (`full_rate_s`) this climb can be stopped at the bound, and the hard problem
        // converges (4 iterations).
        settings.margins.full_rate_s = 0.0;
        let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
        p.cold_start(table3).unwrap();
        p
    };
    let (soft, hard) = (planner(1.0), planner(0.0));
    let plan = soft.current().unwrap();
    let bound = plan.transcription.ocp.limits.path_angle_max_rad;
    let peak = plan
        .trajectory
        .theta_rad
        .iter()
        .cloned()
        .fold(f64::MIN, f64::max);
    assert!(
        (peak - bound).abs() < 1e-6,
        "the off-board plan rides the bound: θ up to {}°",
        peak.to_degrees()
    );
    for t in [8.0, 12.0] {
        let on = state_on(&soft, t, 0.0, 0.0);
        let (s, h) = (
            soft.warm_solve(on, table3).unwrap(),
            hard.warm_solve(on, table3).unwrap(),
        );
        let (ms, mh) = (s.trajectory.final_mass_kg(), h.trajectory.final_mass_kg());
        println!("t = {t} s on the plan: soft {ms:.2} kg, hard {mh:.2} kg");
        assert!((ms - mh).abs() < 0.1, "t = {t}: {ms} vs {mh} kg");
        assert!(s.transcription.path_angle_excess(&s.w) < 1e-6);
    }
    let mut steep = state_on(&soft, 8.0, 0.0, 0.0);
    steep.theta_rad += 0.5f64.to_radians();
    match hard.warm_solve(steep, table3) {
        Err(PlanError::NotConverged {
            status, message, ..
        }) => {
            println!("hard bound, 0.5° steeper: {status:?}: {message}")
        }
        other => panic!("the hard problem was expected to fail: {other:?}"),
    }
    let p = soft.warm_solve(steep, table3).unwrap();
    let excess = p.transcription.path_angle_excess(&p.w);
    let x = &p.trajectory;
    let back = (0..x.t_s.len())
        .rev()
        .find(|&j| x.theta_rad[j] > bound + 1e-6)
        .map(|j| x.t_s[j])
        .unwrap_or(steep.t0_s);
    println!(
        "soft bound, 0.5° steeper: {} iterations, overshoot {:.3}°, back under the bound from {back:.1} s, m_f {:.1} kg",
        p.stats.iterations,
        excess.to_degrees(),
        x.final_mass_kg()
    );
    assert!(
        excess > 0.0 && excess < 0.5f64.to_radians(),
        "{}°",
        excess.to_degrees()
    );
    assert!(back < steep.t0_s + 15.0, "over the bound until {back} s");
}

/// The objective-gap test (`SqpSettings::objective_gap_tol`) ends the crawl along the flat
/// valley of the first Table 3 regeneration (t = 1 s, the factor jump from the nominal
/// off-board plan to the identified bias) near the optimum the stationarity test reaches:
/// within 0.05 % of its final mass (measured: 4.1 kg short, 0.004 %, in 47 iterations
/// against 284). The gap is the decrease the QP's convexified model predicts inside the
/// trust region, which in the valley is less than what is left. The iteration counts
/// show that it acted.
#[test]
fn the_objective_gap_test_ends_the_factor_jump_recovery_at_the_same_optimum() {
    let table3 = TABLE3;
    let at1 = TABLE3_AT_1S;
    let regenerate = |gap: f64| {
        let mut settings = PlannerSettings {
            margins: TABLE3_MARGINS,
            ..PlannerSettings::default()
        };
        settings.warm.time_budget_s = None;
        settings.warm.objective_gap_tol = gap;
        settings.continuation.sqp.objective_gap_tol = gap;
        // The jump's stages at the full tolerances: loosened, they end before the gap test
        // binds (the next test shows that they reach the same optimum).
        settings.continuation.jump_coarse_loosening = 1.0;
        settings.continuation.jump_fine_loosening = 1.0;
        // The crawl is that of the margined rates from the first node: with the full rates
        // over the first 2 s (`full_rate_s`) this jump converges in 53 iterations with or
        // without the gap test.
        settings.margins.full_rate_s = 0.0;
        let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
        p.cold_start(ScaleFactors::NOMINAL).unwrap();
        let stats = match p.regenerate(at1, table3) {
            Regeneration::Updated(s) => s,
            other => panic!("gap {gap}: {other:?}"),
        };
        (
            p.current().unwrap().trajectory.final_mass_kg(),
            stats.iterations,
        )
    };
    let (m_gap, it_gap) = regenerate(1e-6);
    let (m_stat, it_stat) = regenerate(0.0);
    println!(
        "with the gap test: {m_gap:.3} kg, {it_gap} iterations; without: {m_stat:.3} kg, {it_stat}"
    );
    assert_ne!(it_gap, it_stat, "the gap test did not act");
    assert!(
        (m_gap - m_stat).abs() < 5e-4 * m_stat,
        "{m_gap} vs {m_stat} kg"
    );
}

/// The jump solve's stages at loosened tolerances, polished to the full ones afterwards,
/// reach the optimum of the stages solved to the full tolerances (within 0.05 % of its
/// final mass; measured: 100 646.6 kg both) with less work (measured: 558 reference QP
/// iterations against 802).
#[test]
fn the_loosened_jump_stages_reach_the_full_tolerance_optimum_with_less_work() {
    let jump = |coarse: f64, fine: f64| {
        let mut settings = PlannerSettings {
            margins: TABLE3_MARGINS,
            ..PlannerSettings::default()
        };
        settings.continuation.jump_coarse_loosening = coarse;
        settings.continuation.jump_fine_loosening = fine;
        // The margined rates from the first node, the crawl the loosening was made for:
        // with the full rates over the first 2 s (`full_rate_s`) this jump costs 686
        // reference iterations loosened against 619 at the full tolerances.
        settings.margins.full_rate_s = 0.0;
        let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
        p.cold_start(ScaleFactors::NOMINAL).unwrap();
        let stats = match p.regenerate(TABLE3_AT_1S, TABLE3) {
            Regeneration::Updated(s) => s,
            other => panic!("loosening {coarse}, {fine}: {other:?}"),
        };
        (p.current().unwrap().trajectory.final_mass_kg(), stats.work)
    };
    let (m_loose, work_loose) = jump(100.0, 30.0);
    let (m_full, work_full) = jump(1.0, 1.0);
    println!("loosened: {m_loose:.1} kg, work {work_loose:.0}; full: {m_full:.1} kg, work {work_full:.0}");
    assert!(
        (m_loose - m_full).abs() < 5e-4 * m_full,
        "{m_loose} vs {m_full} kg"
    );
    assert!(work_loose < work_full, "{work_loose} vs {work_full}");
}

/// The jump's loose plan at the budget: with budget for the jump's two loosened stages but
/// not for the re-solve to the full tolerances, the loose plan is the plan (`Acceptable`),
/// not carried: the plan in force was made for factors the jump has left behind.
#[test]
fn a_jump_plan_at_its_loosened_tolerances_stands_when_the_polish_runs_out_of_budget() {
    use ascent_planner::horizon::{AttemptStage, Budget};
    use ascent_planner::sqp::SolveStatus;
    let mut free = table3_planner(Budget::default());
    assert!(matches!(
        free.regenerate(TABLE3_AT_1S, TABLE3),
        Regeneration::Updated(_)
    ));
    let work = |stage: AttemptStage| -> f64 {
        free.attempts()
            .iter()
            .filter(|a| a.stage == stage)
            .map(|a| a.work.unwrap_or(0.0))
            .sum()
    };
    let (jump, polish) = (work(AttemptStage::Jump), work(AttemptStage::Refinement));
    let optimum = free.current().unwrap().trajectory.final_mass_kg();
    println!("unbounded: the jump's stages {jump:.0}, the polish {polish:.0} reference iterations");
    assert!(jump > 0.0 && polish > 0.0, "the jump and its polish ran");

    let mut p = table3_planner(Budget {
        wall_s: None,
        work: Some(jump + 0.2 * polish),
        ..Budget::default()
    });
    let stats = match p.regenerate(TABLE3_AT_1S, TABLE3) {
        Regeneration::Updated(s) => s,
        other => panic!("{other:?}"),
    };
    let m = p.current().unwrap().trajectory.final_mass_kg();
    println!(
        "at {:.0}: {:?}, {m:.1} kg (unbounded {optimum:.1} kg): {}",
        jump + 0.2 * polish,
        stats.status,
        stats.message
    );
    assert_eq!(stats.status, SolveStatus::Acceptable, "{}", stats.message);
    assert!(
        stats.message.contains("loosened tolerances"),
        "{}",
        stats.message
    );
    assert!(
        p.current().unwrap().t0_s() > 0.0,
        "the new plan is in force"
    );
    assert!((m - optimum).abs() < 5e-4 * optimum, "{m} vs {optimum} kg");
}

/// A planner with the paper's margins and `budget`, the nominal off-board plan in force.
fn table3_planner(budget: ascent_planner::horizon::Budget) -> RecedingPlanner {
    let settings = PlannerSettings {
        margins: TABLE3_MARGINS,
        budget,
        ..PlannerSettings::default()
    };
    let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    p
}

/// The designed answer at the budget: the Table 3 factor jump at t = 1 s needs more than
/// 200 reference QP iterations of work (about 750 QP interior-point iterations before the
/// jump's QPs were solved inexactly); with 200 per regeneration (d = 1 s buys 450 on the reference machine) each one
/// ends `TimeBudget` with the plan in force kept and the
/// jump solve's progress carried, and a later one converges from it to the optimum the
/// unbounded regeneration reaches.
#[test]
fn a_regeneration_out_of_budget_keeps_the_plan_and_the_next_one_finishes_its_work() {
    use ascent_planner::horizon::Budget;
    const BUDGET: f64 = 200.0;
    use ascent_planner::sqp::SolveStatus;
    let at1 = TABLE3_AT_1S;
    // The margined rates from the first node: with the full rates over the first 2 s
    // (`full_rate_s`) the jump solve is the only stage this budget cuts, and the sum of
    // the stats over several solves is not tested.
    let planner = |budget| {
        let mut p = table3_planner(budget);
        p.settings.margins.full_rate_s = 0.0;
        // The carry itself: without the coarse answer at the deadline (tested below), and on
        // a uniform coarse mesh, where the jump's first regeneration runs two stages (on the
        // graded one its coarse stage takes the whole budget).
        p.settings.continuation.jump_coarse_answer_s = 0.0;
        p.settings.continuation.jump_coarse_lead_intervals = 0;
        p
    };
    let mut free = planner(Budget::default());
    assert!(matches!(
        free.regenerate(at1, TABLE3),
        Regeneration::Updated(_)
    ));
    let optimum = free.current().unwrap().trajectory.final_mass_kg();

    // The carry of one ladder: raced by the jump solve, the t = 1 s regeneration (1.6 m/s
    // off the nominal plan) is in force within its budget.
    let planner = |budget| {
        let mut p = planner(budget);
        p.settings.continuation.jump_beside_warm = false;
        p
    };
    let mut p = planner(Budget {
        wall_s: None,
        work: Some(BUDGET),
        ..Budget::default()
    });
    let mut late = 0;
    let stats = loop {
        match p.regenerate(at1, TABLE3) {
            Regeneration::Updated(s) => break s,
            Regeneration::Kept(PlanError::NotConverged { status, stats, .. }) => {
                assert_eq!(status, SolveStatus::TimeBudget, "{}", stats.message);
                assert!(stats.work <= BUDGET + 100.0, "{}", stats.work);
                // The stats count every solve the regeneration ran, not its last one's.
                let attempts = p.attempts();
                assert!(attempts.len() >= 2, "{attempts:?}");
                let ip: usize = attempts.iter().map(|a| a.ip_iterations).sum();
                let time_s: f64 = attempts.iter().map(|a| a.time_s).sum();
                assert_eq!(stats.ip_iterations, ip);
                assert!((stats.times.total_s - time_s).abs() < 1e-9);
                assert_eq!(p.current().unwrap().t0_s(), 0.0, "the plan in force stays");
                assert!(
                    p.carried().is_some(),
                    "its progress is carried: {}",
                    stats.message
                );
                late += 1;
                for a in p.attempts() {
                    println!(
                        "  {late}: {:?} {:?} it {} work {:.0} violation {:.1e}",
                        a.stage,
                        a.status,
                        a.iterations,
                        a.work.unwrap_or(0.0),
                        a.max_violation
                    );
                }
                assert!(late < 8, "no regeneration finished the work");
            }
            other => panic!("{other:?}"),
        }
    };
    let m = p.current().unwrap().trajectory.final_mass_kg();
    println!(
        "{late} late regenerations, then converged: {m:.1} kg (unbounded {optimum:.1} kg), {}",
        stats.message
    );
    assert!(
        late >= 1,
        "{BUDGET} reference iterations were enough: the test no longer tests the budget"
    );
    assert!(p.carried().is_none());
    assert!((m - optimum).abs() < 5e-4 * optimum, "{m} vs {optimum} kg");
}

/// The idle time after a regeneration cut short (`RecedingPlanner::advance_carried`): the
/// factor jump of Table 5 (+,+,−) at t = 1 s (`tests/data`, recorded from the flight by
/// `ascent bench plan`) needs about 1 900 reference iterations, four budgets of d = 1 s.
/// Cut at its budget of 450, it goes on within the idle budget (T_r − d less the margin,
/// 3.5 s, buys 1 575) while the plan in force stays. The next regeneration, from the state
/// on the plan in force at t = 5 s, then converges within its own budget to the optimum an
/// unbounded regeneration from that state reaches; without the idle time it is cut short
/// again (in the flight it was, at 5, 10 and 20 s).
#[test]
fn work_cut_short_goes_on_in_the_idle_time_and_the_next_regeneration_is_on_time() {
    use ascent_planner::horizon::{Advance, Budget};
    const BUDGET: f64 = 450.0;
    const IDLE: f64 = 3.5 * 450.0;
    let case = recorded("table5_ppm_request_at_1s.json");
    let at5 = state_on(&recorded_planner(&case, None, |_| {}), 5.0, 0.0, 0.0);
    let mut free = recorded_planner(&case, None, |_| {});
    assert!(matches!(
        free.regenerate(at5, case.factors),
        Regeneration::Updated(_)
    ));
    let optimum = free.current().unwrap().trajectory.final_mass_kg();

    let flown = |idle: Option<Budget>| {
        // The plan in force stays: without the coarse answer at the deadline (tested below).
        let mut p = recorded_planner(&case, Some(BUDGET), |s| {
            s.idle_budget = idle;
            s.continuation.jump_coarse_answer_s = 0.0;
        });
        let cut = p.regenerate(case.state, case.factors);
        assert!(matches!(cut, Regeneration::Kept(_)), "{cut:?}");
        let advance = p.advance_carried(5.0);
        assert_eq!(p.current().unwrap().t0_s(), 0.0, "the plan in force stays");
        assert!(p.carried().is_some(), "the work is still carried");
        let next = p.regenerate(at5, case.factors);
        (
            advance,
            next,
            p.current().unwrap().trajectory.final_mass_kg(),
        )
    };

    let (advance, next, m) = flown(Some(Budget::work_for(3.5, 450.0)));
    match &advance {
        Some(Advance::Converged(s) | Advance::Carried(s)) => {
            assert!(s.work > BUDGET && s.work <= IDLE + 100.0, "{}", s.work)
        }
        other => panic!("the idle time did not advance the jump: {other:?}"),
    }
    match next {
        Regeneration::Updated(s) => assert!(s.work <= BUDGET + 50.0, "{}", s.work),
        other => panic!("the regeneration after the idle time: {other:?}"),
    }
    assert!((m - optimum).abs() < 5e-4 * optimum, "{m} vs {optimum} kg");

    let (advance, next, _) = flown(None);
    assert!(advance.is_none(), "no idle budget, no advance");
    assert!(
        matches!(next, Regeneration::Kept(_)),
        "without the idle time the next regeneration is cut short too: the test no longer tests the idle time ({next:?})"
    );
}

/// Campaign case 353 (`launch/examples/table4_seed2022_case353.toml`): the factors RLS
/// identifies by t = 1 s move by 9 %, under the jump solve's 10 %, so the warm solve runs
/// and fails and the continuation needs more than one budget of 450 QP interior-point
/// iterations. Regenerated from the flight's estimates at t = 1, 5, 10, … s (flown on the
/// nominal plan, which stays in force until a regeneration succeeds), every one out of
/// budget carries the work nearest the request (the continuation's last step, or the warm
/// solve still nearly feasible when the budget stopped it), and a later one converges, to
/// the unbounded regeneration's optimum from the same state. Before, a regeneration whose
/// last solve stopped one iteration short of the budget dropped its work, each one started
/// again from the nominal plan, and in flight the vehicle looped.
#[test]
fn work_carried_over_successive_budgets_advances_until_the_plan_converges() {
    use ascent_planner::horizon::Budget;
    use ascent_planner::sqp::SolveStatus;
    const BUDGET: f64 = 450.0;
    let identified = ScaleFactors {
        thrust: 0.9101075047411981,
        drag: 1.088757536035346,
        lift: 1.0816976537130545,
    };
    // (t, ĥ, s, v̂, θ̂ [deg], m, φ and α [deg] in force) from the flight's run.csv.
    let state =
        |t0_s, h_m, s_m, v_mps, theta_deg: f64, m_kg, throttle, alpha_deg: f64| InitialState {
            t0_s,
            h_m,
            s_m,
            v_mps,
            theta_rad: theta_deg.to_radians(),
            m_kg,
            throttle: Some(throttle),
            alpha_rad: Some(alpha_deg.to_radians()),
        };
    let flight = [
        state(
            1.0,
            9.127416654710162,
            133.59131509081905,
            182.36840992254236,
            6.901015165687644,
            127678.05234550576,
            1.9753552337052698,
            7.377284330492614,
        ),
        state(
            5.0,
            431.7284335407223,
            1223.3054758570784,
            364.8692414526858,
            34.34334574745962,
            126867.28737109079,
            2.0,
            4.372850510854456,
        ),
        state(
            10.0,
            1825.6574478992816,
            2651.8564238038316,
            428.8768762790987,
            49.09085340121,
            126012.03833633519,
            2.0,
            2.160600587546028,
        ),
        state(
            15.0,
            3471.6660984056416,
            4138.903766255725,
            449.8955087053772,
            40.027613480876184,
            125265.75019944321,
            1.9505936154322938,
            -0.812696372298148,
        ),
        state(
            20.0,
            4621.305674841426,
            6085.484968407613,
            460.3804252960286,
            23.15803240115368,
            124632.19522111038,
            1.8923618733653906,
            0.5237665171402179,
        ),
    ];
    let planner = table3_planner;
    // The carry of one ladder: raced by the jump solve, the t = 1 s regeneration (1.6 m/s
    // off the nominal plan) is in force within its budget.
    let planner = |budget| {
        let mut p = planner(budget);
        p.settings.continuation.jump_beside_warm = false;
        p
    };
    let mut p = planner(Budget {
        wall_s: None,
        work: Some(BUDGET),
        ..Budget::default()
    });
    let mut late = 0;
    let (at, stats) = 'flight: {
        for x in flight {
            match p.regenerate(x, identified) {
                Regeneration::Updated(s) => break 'flight (x, s),
                Regeneration::Kept(PlanError::NotConverged { status, stats, .. }) => {
                    assert_eq!(status, SolveStatus::TimeBudget, "{}", stats.message);
                    assert!(
                        p.carried().is_some(),
                        "t = {} s: nothing carried: {}",
                        x.t0_s,
                        stats.message
                    );
                    late += 1;
                }
                other => panic!("t = {} s: {other:?}", x.t0_s),
            }
        }
        panic!("no regeneration finished the work");
    };
    let m = p.current().unwrap().trajectory.final_mass_kg();
    let mut free = planner(Budget::default());
    assert!(matches!(
        free.regenerate(at, identified),
        Regeneration::Updated(_)
    ));
    let optimum = free.current().unwrap().trajectory.final_mass_kg();
    println!(
        "{late} regenerations out of budget, then at t = {} s {:?}: {m:.1} kg (unbounded {optimum:.1} kg), {}",
        at.t0_s, stats.status, stats.message
    );
    assert!(
        late >= 1,
        "{BUDGET} reference iterations were enough: the test no longer tests the carry"
    );
    assert!(p.carried().is_none());
    assert!((m - optimum).abs() < 5e-4 * optimum, "{m} vs {optimum} kg");
}

/// The answer at the deadline when the solve is nearly done: a regeneration recorded from
/// the Table 3 closed loop at t = 15 s (`tests/data`, from `ascent bench plan`'s cases),
/// with the path-angle funnel off, converges unbounded in about 560 QP interior-point
/// iterations. Its warm solve is nearly
/// feasible when its share of a 450-iteration budget is spent, so it goes on; at the budget
/// its iterate is feasible and within the acceptable stationarity, and it is the plan
/// (`Acceptable`), at the unbounded optimum's final mass. With the acceptable test off the
/// same budget keeps the plan in force.
#[test]
fn a_feasible_nearly_stationary_iterate_at_the_budget_is_the_plan() {
    use ascent_planner::sqp::SolveStatus;
    const BUDGET: f64 = 450.0;
    let case = recorded("table3_request_at_15s.json");
    let regenerate = |budget: Option<f64>, acceptable: f64| {
        let mut p = recorded_planner(&case, budget, |s| {
            // The request starts at θ = 85.3°, over the 85° bound: without the funnel the
            // plan must buy back that overshoot, which makes it the hard request this test
            // needs (with the funnel it converges in 127 reference iterations, below).
            s.path_angle_funnel = 0.0;
            // The margined rates from the first node: with the full rates over the first
            // 2 s (`full_rate_s`) it converges unbounded in 316 reference iterations.
            s.margins.full_rate_s = 0.0;
            // The rule at the budget of one ladder (the race would take the jump solve).
            s.continuation.jump_beside_warm = false;
            s.warm.acceptable_stationarity_tol = acceptable;
            s.continuation.sqp.acceptable_stationarity_tol = acceptable;
        });
        let r = p.regenerate(case.state, case.factors);
        (r, p.current().unwrap().trajectory.final_mass_kg())
    };
    let (free, optimum) = regenerate(None, 1e-4);
    let Regeneration::Updated(free) = free else {
        panic!("{free:?}")
    };
    assert_eq!(free.status, SolveStatus::Converged);
    assert!(
        free.work > BUDGET,
        "{} reference iterations: the budget no longer cuts this solve",
        free.work
    );
    let (r, m) = regenerate(Some(BUDGET), 1e-4);
    let Regeneration::Updated(s) = r else {
        panic!("{r:?}")
    };
    println!("{}: {m:.2} kg (unbounded {optimum:.2} kg)", s.message);
    assert_eq!(s.status, SolveStatus::Acceptable, "{}", s.message);
    assert!(s.max_violation <= case.settings.warm.feasibility_tol);
    assert!(s.work <= BUDGET + 50.0, "{}", s.work);
    assert!((m - optimum).abs() < 0.5, "{m} vs {optimum} kg");
    let (r, _) = regenerate(Some(BUDGET), 0.0);
    assert!(
        matches!(
            r,
            Regeneration::Kept(PlanError::NotConverged {
                status: SolveStatus::TimeBudget,
                ..
            })
        ),
        "{r:?}"
    );
}

/// The same request with the funnel (the default): the plan is let down from the 85.3° it
/// starts at to the 85° bound over the first 5 % of the horizon instead of buying back
/// the overshoot, and it converges well within a 450-iteration budget, to a final mass no
/// lower than the plan that prices the overshoot.
#[test]
fn a_request_that_starts_over_the_path_angle_bound_converges_within_its_budget() {
    use ascent_planner::sqp::SolveStatus;
    let case = recorded("table3_request_at_15s.json");
    let solve = |funnel: f64| {
        let mut p = recorded_planner(&case, None, |s| s.path_angle_funnel = funnel);
        let Regeneration::Updated(s) = p.regenerate(case.state, case.factors) else {
            panic!("funnel {funnel}: no plan")
        };
        let plan = p.current().unwrap();
        (s, plan.trajectory.final_mass_kg(), plan.tf_s())
    };
    let (funnel, m, tf) = solve(0.05);
    let (priced, m_priced, tf_priced) = solve(0.0);
    println!(
        "funnel: {:.0} reference iterations, m_f {m:.1} kg, t_f {tf:.1} s; priced: {:.0}, {m_priced:.1} kg, {tf_priced:.1} s",
        funnel.work, priced.work
    );
    assert_eq!(funnel.status, SolveStatus::Converged, "{}", funnel.message);
    assert!(funnel.work < 450.0, "{}", funnel.work);
    assert!(
        priced.work > 2.0 * funnel.work,
        "{} vs {}",
        priced.work,
        funnel.work
    );
    assert!(m >= m_priced - 1.0, "{m} vs {m_priced} kg");
}

/// The regeneration's report lists every solve it ran, and together they are its work.
#[test]
fn the_report_of_a_regeneration_lists_every_solve_it_ran() {
    use ascent_planner::horizon::AttemptStage;
    use ascent_planner::sqp::SolveStatus;
    let case = recorded("table3_request_at_15s.json");
    for budget in [None, Some(450.0)] {
        let mut p = recorded_planner(&case, budget, |_| {});
        let r = p.regenerate(case.state, case.factors);
        let Regeneration::Updated(s) = r else {
            panic!("{r:?}")
        };
        let attempts = p.attempts();
        for a in &attempts {
            println!(
                "{:?} {:?} a {:.3}: {} it, {} QP it, violation {:.1e}, m_f {:.1} kg",
                a.stage,
                a.status,
                a.blend,
                a.iterations,
                a.ip_iterations,
                a.max_violation,
                a.final_mass_kg
            );
        }
        assert_eq!(attempts[0].stage, AttemptStage::Warm, "{attempts:?}");
        let last = attempts
            .iter()
            .rev()
            .find(|a| a.stage != AttemptStage::Refinement)
            .unwrap();
        assert!(last.status.is_plan(), "{last:?}");
        assert_eq!(
            last.status == SolveStatus::Acceptable,
            s.status == SolveStatus::Acceptable
        );
        let plan_mass = p.current().unwrap().trajectory.final_mass_kg();
        let final_attempt = attempts.last().unwrap();
        assert!(
            (final_attempt.final_mass_kg - plan_mass).abs() < 1e-6,
            "{final_attempt:?} vs {plan_mass}"
        );
        assert_eq!(
            attempts.iter().map(|a| a.ip_iterations).sum::<usize>(),
            s.ip_iterations,
            "{attempts:?}"
        );
        let work: f64 = attempts.iter().filter_map(|a| a.work).sum();
        assert!(
            (work - s.work).abs() < 1e-9 * s.work,
            "{work} vs {}",
            s.work
        );
        assert_eq!(
            attempts.iter().map(|a| a.iterations).sum::<usize>(),
            s.iterations,
            "{attempts:?}"
        );
    }
}

/// The state a regeneration plans from (`estimate_window_s`, `RecedingPlanner::request_state`):
/// estimates at a constant offset from the plan in force, with noise like the observer's on
/// θ̂ (0.012° rms, here white) and on ĥ (0.12 m), over the second before t_r. The planned-from
/// state keeps the offset and averages the noise out (100 samples: a tenth of it), where the
/// last estimate alone carries its own noise; with the window off it is that estimate; a
/// new plan in force starts the window again.
#[test]
fn a_regeneration_plans_from_the_mean_deviation_of_the_last_second() {
    let mut p = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings::default(),
    );
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let (dh, dv, dth) = (0.8, -0.05, 3e-4);
    let (sigma_h, sigma_th) = (0.12, 0.012f64.to_radians());
    // A reproducible normal sequence (Box–Muller on a 64-bit LCG).
    let mut seed: u64 = 2021;
    let mut uniform = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let mut normal = || (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
    let t_r = 20.0;
    let mut last = None;
    for k in 0..=100 {
        let t = t_r - 1.0 + 0.01 * k as f64;
        let on = state_on(&p, t, dh, dv);
        let x = InitialState {
            h_m: on.h_m + sigma_h * normal(),
            theta_rad: on.theta_rad + dth + sigma_th * normal(),
            ..on
        };
        p.observe(t, x.h_m, x.v_mps, x.theta_rad);
        last = Some(x);
    }
    let raw = last.unwrap();
    let truth = state_on(&p, t_r, dh, dv);
    let planned = p.request_state(raw);
    let (e_th, e_h) = (
        (planned.theta_rad - truth.theta_rad - dth).abs(),
        (planned.h_m - truth.h_m).abs(),
    );
    println!(
        "θ error {:.5}° (last estimate {:.5}°), h error {e_h:.3} m (last estimate {:.3} m)",
        e_th.to_degrees(),
        (raw.theta_rad - truth.theta_rad - dth).abs().to_degrees(),
        (raw.h_m - truth.h_m).abs()
    );
    assert!(e_th < 0.3 * sigma_th, "θ: {e_th:e} rad");
    assert!(e_h < 0.3 * sigma_h, "h: {e_h} m");
    assert!((planned.v_mps - truth.v_mps).abs() < 1e-9);
    assert_eq!(
        (
            planned.s_m,
            planned.m_kg,
            planned.throttle,
            planned.alpha_rad
        ),
        (raw.s_m, raw.m_kg, raw.throttle, raw.alpha_rad)
    );

    let mut off = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings {
            estimate_window_s: 0.0,
            ..PlannerSettings::default()
        },
    );
    off.cold_start(ScaleFactors::NOMINAL).unwrap();
    off.observe(t_r, raw.h_m, raw.v_mps, raw.theta_rad);
    assert_eq!(off.request_state(raw), raw);

    // A new plan in force: the deviations from the old one no longer count.
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    assert_eq!(p.request_state(raw), raw);
}

/// A warm solve that fails far from its plan is retried as the jump solve before the
/// continuation (`ContinuationSettings::jump_fallback`). Table 5 (+,+,−)'s t = 20 s
/// request (recorded by `ascent bench plan`, `tests/data`) starts 0.3° over the path-angle
/// bound and off its plan; with the budget of d (450 reference iterations) the warm solve
/// fails at its share, and the jump solve brings the plan in force within the budget, at
/// the unbounded optimum's final mass. Without it the continuation runs out of the budget
/// and the plan in force stays.
#[test]
fn a_failed_warm_solve_is_retried_as_the_jump_solve_within_the_budget() {
    use ascent_planner::horizon::AttemptStage;
    use ascent_planner::sqp::SolveStatus;
    const BUDGET: f64 = 450.0;
    let case = recorded("table5_ppm_request_at_20s.json");
    let regenerate = |budget: Option<f64>, jump_fallback: bool| {
        let mut p = recorded_planner(&case, budget, |s| {
            s.continuation.jump_fallback = jump_fallback;
            // The fallback within one ladder (raced, the jump solve runs from the start).
            s.continuation.jump_beside_warm = false;
            // As the request was flown, margined from the first node: with the full rates
            // over the first 2 s (`full_rate_s`) the warm and the jump solve from this
            // start spend the whole budget (448 reference iterations) and the plan stays.
            s.margins.full_rate_s = 0.0;
            // A uniform coarse mesh: on the graded one (`jump_coarse_lead_*`) the jump solve
            // from this start takes 329 reference iterations more than the warm solve left.
            s.continuation.jump_coarse_lead_intervals = 0;
        });
        let r = p.regenerate(case.state, case.factors);
        let m = p.current().unwrap().trajectory.final_mass_kg();
        (r, m, p.attempts())
    };
    let (r, m, attempts) = regenerate(Some(BUDGET), true);
    let Regeneration::Updated(s) = r else {
        panic!("{r:?}")
    };
    let stages: Vec<_> = attempts.iter().map(|a| (a.stage, a.status)).collect();
    println!(
        "{stages:?}: {:.0} reference iterations, {m:.1} kg, {}",
        s.work, s.message
    );
    assert_eq!(attempts[0].stage, AttemptStage::Warm);
    assert!(
        !attempts[0].status.is_plan(),
        "{stages:?}: the warm solve no longer fails"
    );
    assert!(
        attempts.iter().any(|a| a.stage == AttemptStage::Jump),
        "{stages:?}"
    );
    assert!(
        !attempts
            .iter()
            .any(|a| a.stage == AttemptStage::Continuation
                || a.stage == AttemptStage::FreshMeshContinuation),
        "{stages:?}"
    );
    assert!(s.work <= BUDGET + 50.0, "{}", s.work);
    let work: f64 = attempts.iter().filter_map(|a| a.work).sum();
    assert!(
        (work - s.work).abs() < 1e-9 * s.work,
        "{work} vs {}",
        s.work
    );
    assert!(matches!(
        s.status,
        SolveStatus::Converged | SolveStatus::Acceptable
    ));
    let (free, optimum, _) = regenerate(None, true);
    assert!(matches!(free, Regeneration::Updated(_)), "{free:?}");
    assert!((m - optimum).abs() < 5e-4 * optimum, "{m} vs {optimum} kg");
    let (r, _, attempts) = regenerate(Some(BUDGET), false);
    assert!(
        matches!(
            r,
            Regeneration::Kept(PlanError::NotConverged {
                status: SolveStatus::TimeBudget,
                ..
            })
        ),
        "{r:?} {:?}",
        attempts.iter().map(|a| a.stage).collect::<Vec<_>>()
    );
}

/// The delay prediction (`PlannerSettings::delay_prediction_s`) re-integrates the plan in
/// force: from a state on it at t_r with its own command and factors, RK4 under the plan's
/// command lands on the plan's collocated state at t_r + d (an independent integration of
/// the same model), and a command offset at t_r is held through the delay.
#[test]
fn the_delay_prediction_lands_on_the_plan_it_flies_and_holds_the_command_offset() {
    let settings = PlannerSettings {
        delay_prediction_s: 1.0,
        ..PlannerSettings::default()
    };
    let mut p = RecedingPlanner::new(Arc::new(Vehicle::default_vehicle()), settings);
    p.cold_start(ScaleFactors::NOMINAL).unwrap();
    let (t_r, d) = (20.0, 1.0);
    let on = state_on(&p, t_r, 0.0, 0.0);
    let truth = state_on(&p, t_r + d, 0.0, 0.0);
    let predicted = p.delayed_request(on, ScaleFactors::NOMINAL);
    println!("predicted {predicted:?}\nplan      {truth:?}");
    assert_eq!(predicted.t0_s, t_r + d);
    // Within the plan's collocation error and the command's zero-order hold (here 0.014 m,
    // 0.017 m/s, 5e-5 rad, 0.06 kg); a wrong factor or sign is off by metres per second.
    assert!((predicted.h_m - truth.h_m).abs() < 0.05, "h");
    assert!((predicted.v_mps - truth.v_mps).abs() < 0.05, "v");
    assert!((predicted.theta_rad - truth.theta_rad).abs() < 1e-4, "θ");
    assert!((predicted.m_kg - truth.m_kg).abs() < 0.2, "m");
    // The plan's command at t_r + d (state_on clamps it to the limits, hence 1e-6).
    assert!((predicted.throttle.unwrap() - truth.throttle.unwrap()).abs() < 1e-6);
    assert!((predicted.alpha_rad.unwrap() - truth.alpha_rad.unwrap()).abs() < 1e-6);

    // The tracker 0.05 of throttle below the plan at t_r: still 0.05 below at t_r + d, and
    // slower for it.
    let below = InitialState {
        throttle: on.throttle.map(|u| u - 0.05),
        ..on
    };
    let slower = p.delayed_request(below, ScaleFactors::NOMINAL);
    assert!((slower.throttle.unwrap() - (truth.throttle.unwrap() - 0.05)).abs() < 1e-6);
    assert!(slower.v_mps < predicted.v_mps - 0.1, "{} m/s", slower.v_mps);

    // The terminal phase is judged at t_r: 10.5 s before t_f (min_remaining_s 10) the
    // regeneration runs, although its plan starts 9.5 s before t_f.
    let t_late = p.current().unwrap().tf_s() - 10.5;
    let late = p.regenerate(state_on(&p, t_late, 0.0, 0.0), ScaleFactors::NOMINAL);
    assert!(matches!(late, Regeneration::Updated(_)), "{late:?}");
    assert!((p.current().unwrap().t0_s() - (t_late + d)).abs() < 1e-9);

    // Off (0 s), or the off-board request without a command: the state as given.
    let mut off = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings::default(),
    );
    off.cold_start(ScaleFactors::NOMINAL).unwrap();
    assert_eq!(off.delayed_request(on, ScaleFactors::NOMINAL), on);
    let free = InitialState {
        throttle: None,
        alpha_rad: None,
        ..on
    };
    assert_eq!(p.delayed_request(free, ScaleFactors::NOMINAL), free);
}

/// The warm solve raced by the jump solve (`ContinuationSettings::jump_beside_warm`,
/// `horizon::race`). Table 5 (−,+,+)'s t = 10 s request (recorded by `ascent bench plan`,
/// `tests/data`) starts 1.1° steeper than its plan: its warm solve crawls along t_f for 37
/// SQP iterations, over two budgets of d, to a plan that overshoots the path-angle bound,
/// while the jump solve converges in less than one. Raced, the regeneration is in force
/// within the budget of 450 reference iterations with the jump solve's plan, no lighter
/// than where the warm solve crawls to; raced again, the same plan; without the race the
/// budget cuts the jump fallback's fine stage, and its coarse optimum is the answer (without
/// that, the plan in force stays).
#[test]
fn the_jump_solve_raced_beside_a_crawling_warm_solve_is_in_force_within_the_budget() {
    use ascent_planner::horizon::AttemptStage;
    const BUDGET: f64 = 450.0;
    let case = recorded("table5_mpp_request_at_10s.json");
    let regenerate_with = |budget: Option<f64>, race: bool, coarse_answer_s: f64| {
        // Without the full-rate window, as flown when it was recorded: with it this warm
        // solve converges in 56 reference iterations and there is no crawl to race.
        let mut p = recorded_planner(&case, budget, |s| {
            s.continuation.jump_beside_warm = race;
            s.margins.full_rate_s = 0.0;
            s.continuation.jump_coarse_answer_s = coarse_answer_s;
        });
        let r = p.regenerate(case.state, case.factors);
        (r, p.current().unwrap().clone(), p.attempts())
    };
    let regenerate = |budget, race| regenerate_with(budget, race, 6.0);
    let (crawl, warm_plan, _) = regenerate(None, false);
    let Regeneration::Updated(crawl) = crawl else {
        panic!("{crawl:?}")
    };
    assert!(
        crawl.work > BUDGET,
        "the warm solve alone needs {} reference iterations: the test no longer tests the race",
        crawl.work
    );

    let (raced, plan, attempts) = regenerate(Some(BUDGET), true);
    let Regeneration::Updated(s) = raced else {
        panic!("{raced:?}")
    };
    let (m, m_warm) = (
        plan.trajectory.final_mass_kg(),
        warm_plan.trajectory.final_mass_kg(),
    );
    println!(
        "raced: {:.0} reference iterations, {m:.1} kg, t_f {:.1} s; the warm solve alone: {:.0}, {m_warm:.1} kg, t_f {:.1} s",
        s.work,
        plan.tf_s(),
        crawl.work,
        warm_plan.tf_s()
    );
    assert!(s.work <= BUDGET, "{}", s.work);
    assert_eq!(attempts[0].stage, AttemptStage::Jump, "{attempts:?}");
    assert!(m >= m_warm, "{m} vs {m_warm} kg");
    let (_, again, _) = regenerate(Some(BUDGET), true);
    assert_eq!(again.w, plan.w, "the race is deterministic");

    // Not raced, the warm solve's fallback (the jump solve) is cut in its fine stage: its
    // coarse optimum is the answer, and without that the plan in force stays.
    let (cut, coarse, _) = regenerate(Some(BUDGET), false);
    let Regeneration::Updated(c) = cut else {
        panic!("{cut:?}")
    };
    assert!(c.message.contains("coarse-mesh optimum"), "{}", c.message);
    assert!(coarse.t0_s() > 6.0);
    let (cut, kept, _) = regenerate_with(Some(BUDGET), false, 0.0);
    assert!(matches!(cut, Regeneration::Kept(_)), "{cut:?}");
    assert_eq!(kept.t0_s(), 6.0, "the plan in force stays");
}

/// Table 5 (+,−,+) at t = 5 s (recorded before the window existed): the delayed start has α
/// falling at 0.9°/s. Held to 0.8 × the rate limit from there, θ overshoots its hard cap and
/// the warm solve is infeasible; with the full rates over the first 2 s it converges, and
/// the regeneration is in force within the budget of d.
#[test]
fn the_full_rates_over_the_first_seconds_let_a_fast_pitch_up_be_planned_within_the_budget() {
    use ascent_planner::horizon::AttemptStage;
    use ascent_planner::sqp::SolveStatus;
    const BUDGET: f64 = 450.0;
    let case = recorded("table5_pmp_request_at_5s.json");
    let regenerate = |full_rate_s: f64| {
        let mut p = recorded_planner(&case, Some(BUDGET), |s| {
            s.margins.full_rate_s = full_rate_s;
        });
        let r = p.regenerate(case.state, case.factors);
        (r, p.attempts())
    };
    let (margined, attempts) = regenerate(0.0);
    assert!(
        !matches!(margined, Regeneration::Updated(_)),
        "without the window the request is in force: the test no longer tests it ({attempts:?})"
    );
    let (windowed, attempts) = regenerate(ascent_planner::problem::FULL_RATE_S);
    let Regeneration::Updated(s) = windowed else {
        panic!("{windowed:?}")
    };
    println!(
        "with the window: {:.0} reference iterations, {attempts:?}",
        s.work
    );
    assert_eq!(s.status, SolveStatus::Converged, "{}", s.message);
    assert!(s.work <= BUDGET, "{}", s.work);
    assert_eq!(attempts[0].stage, AttemptStage::Warm, "{attempts:?}");
    assert_eq!(attempts[0].status, SolveStatus::Converged, "{attempts:?}");
}

/// A request made while a cut regeneration's work is carried is recorded with that work
/// (`ascent bench plan`) and replays from it: through the cases file's JSON the next
/// regeneration resumes the carried jump as the flight's planner does, to the same plan.
/// Such requests follow the hardest ones; recordings used to leave them out.
#[test]
fn a_request_recorded_with_carried_work_replays_from_that_work() {
    use ascent_planner::replay::RegenerationCase;
    const BUDGET: f64 = 450.0;
    let case = recorded("table4_case19_request_at_1s.json");
    let cut = |s: &mut PlannerSettings| s.continuation.jump_coarse_answer_s = 0.0;
    let mut flight = recorded_planner(&case, Some(BUDGET), cut);
    let kept = flight.regenerate(case.state, case.factors);
    assert!(matches!(kept, Regeneration::Kept(_)), "{kept:?}");
    let carried = flight
        .carried_snapshot()
        .expect("the cut jump's work is carried");
    let at5 = state_on(&flight, 5.0, 0.0, 0.0);
    let next = RegenerationCase {
        request: case.request + 1,
        plan: flight.snapshot().unwrap(),
        carried: Some(carried),
        state: at5,
        ..case.clone()
    };
    let line = serde_json::to_string(&next).unwrap();
    let read: RegenerationCase = serde_json::from_str(&line).unwrap();
    assert_eq!(
        read.carried.as_ref().map(|c| c.stage),
        next.carried.map(|c| c.stage)
    );
    let mut replay = recorded_planner(&read, Some(BUDGET), cut);
    let (w_flight, w_replay) = (&flight.carried().unwrap().w, &replay.carried().unwrap().w);
    assert_eq!(w_flight.len(), w_replay.len());
    assert!(w_flight
        .iter()
        .zip(w_replay)
        .all(|(a, b)| (a - b).abs() <= 1e-12 * a.abs().max(1.0)));

    let mass = |p: &RecedingPlanner, r: Regeneration| match r {
        Regeneration::Updated(s) => (s.work, p.current().unwrap().trajectory.final_mass_kg()),
        other => panic!("the regeneration after the cut: {other:?}"),
    };
    let f = flight.regenerate(at5, case.factors);
    let (work_f, m_f) = mass(&flight, f);
    let r = replay.regenerate(at5, case.factors);
    let (work_r, m_r) = mass(&replay, r);
    let ladder = |p: &RecedingPlanner| -> Vec<_> {
        p.attempts()
            .iter()
            .map(|a| (a.stage, a.iterations))
            .collect()
    };
    assert_eq!(ladder(&replay), ladder(&flight));
    assert!(
        (m_f - m_r).abs() < 0.1,
        "flight {m_f:.2} kg, replay {m_r:.2} kg"
    );
    assert!(
        (work_f - work_r).abs() <= 0.01 * work_f,
        "work {work_f:.0} against {work_r:.0}"
    );
    // From the plan in force alone the same request takes another ladder.
    let without = RegenerationCase {
        carried: None,
        ..read
    };
    let mut fresh = recorded_planner(&without, Some(BUDGET), cut);
    let _ = fresh.regenerate(at5, case.factors);
    assert_ne!(
        ladder(&fresh),
        ladder(&flight),
        "the carried work made no difference"
    );
}

/// The designed answer at the deadline after a factor jump: campaign case 19's first
/// regeneration (`tests/data`, recorded by `ascent bench plan`; drag +35 %) needs about 490
/// reference iterations to the jump's fine optimum, more than its budget of 450. The coarse
/// stage's optimum, on a mesh whose first intervals share the first 8 s, is then in force
/// by the deadline: the part of it flown until the next regeneration's plan (its first 6 s)
/// re-integrates within the refinement tolerance, and the fine stage is carried. The idle
/// time finishes it, and the regeneration at t = 5 s, from the state on the coarse plan, is
/// in force within its own budget at the optimum an unbounded regeneration from that state
/// reaches. Without the coarse answer the same request leaves the stale nominal plan in
/// force.
#[test]
fn a_factor_jump_answers_with_its_coarse_optimum_and_finishes_the_fine_stage_in_the_idle_time() {
    use ascent_planner::horizon::{Advance, Budget};
    const BUDGET: f64 = 450.0;
    let case = recorded("table4_case19_request_at_1s.json");
    let planner = |answer_s: f64| {
        recorded_planner(&case, Some(BUDGET), |s| {
            s.idle_budget = Some(Budget::work_for(3.5, 450.0));
            s.continuation.jump_coarse_answer_s = answer_s;
        })
    };

    let mut without = planner(0.0);
    let kept = without.regenerate(case.state, case.factors);
    assert!(
        matches!(kept, Regeneration::Kept(_)),
        "the fine stage fits the budget: the test no longer tests the coarse answer ({kept:?})"
    );

    let mut p = planner(6.0);
    accepted_at_the_budget(
        p.regenerate(case.state, case.factors),
        "coarse-mesh optimum",
        BUDGET,
    );
    let coarse = p.current().unwrap().clone();
    let c = &case.settings.continuation;
    assert_eq!(coarse.mesh().interval_count(), c.jump_coarse_intervals);
    // Graded: the lead intervals are shorter than the uniform mesh's would be.
    let starts: Vec<f64> = (0..=c.jump_coarse_lead_intervals)
        .map(|k| coarse.trajectory.t_s[coarse.mesh().offset(k)])
        .collect();
    let uniform_s = (coarse.tf_s() - coarse.t0_s()) / c.jump_coarse_intervals as f64;
    assert!(
        starts.windows(2).all(|w| w[1] - w[0] < 0.5 * uniform_s),
        "{starts:?}"
    );
    // An independent check of the rule: the flown intervals re-integrated four times finer.
    assert_flown_part_resolved(&coarse, 6.0, p.settings.refine_tolerance);
    let t0 = coarse.t0_s();
    assert!(p.carried().is_some(), "the fine stage is carried");

    match p.advance_carried(5.0) {
        Some(Advance::Converged(s)) => assert!(s.work <= 3.5 * 450.0 + 100.0, "{}", s.work),
        other => panic!("the idle time did not finish the fine stage: {other:?}"),
    }
    assert_eq!(
        p.current().unwrap().t0_s(),
        t0,
        "the coarse plan stays in force"
    );

    let at5 = state_on(&p, 5.0, 0.0, 0.0);
    let mut free = recorded_planner(&case, None, |_| {});
    assert!(matches!(
        free.regenerate(at5, case.factors),
        Regeneration::Updated(_)
    ));
    let optimum = free.current().unwrap().trajectory.final_mass_kg();
    match p.regenerate(at5, case.factors) {
        Regeneration::Updated(s) => assert!(s.work <= BUDGET + 50.0, "{}", s.work),
        other => panic!("the regeneration after the idle time: {other:?}"),
    }
    let m = p.current().unwrap().trajectory.final_mass_kg();
    println!(
        "coarse answer {:.1} kg, then {m:.1} kg at 5 s (unbounded {optimum:.1} kg)",
        coarse.trajectory.final_mass_kg()
    );
    assert!((m - optimum).abs() < 5e-4 * optimum, "{m} vs {optimum} kg");
    let degrees = p.current().unwrap().mesh().degrees().to_vec();
    assert!(
        degrees.iter().all(|&n| n == case.settings.mesh_degree),
        "{degrees:?}"
    );
}

/// The coarse answer where the coarse optimum's flown part is not resolved: Table 5
/// (+,+,−)'s factor jump at t = 1 s (`tests/data`) converges on the coarse mesh within its
/// budget of 450, but that optimum's first interval re-integrates at about 2e-2, outside the
/// refinement tolerance of 5e-3, so it could not be flown. The intervals flown before the
/// next plan are refined once and the coarse stage re-solved there from its optimum and
/// multipliers (a few iterations); the budget then cuts the fine stage, and the re-solved
/// coarse optimum is in force by the deadline with the fine stage carried. Checked
/// independently: its flown intervals re-integrated four times finer meet the tolerance.
#[test]
fn a_coarse_optimum_unresolved_where_it_is_flown_is_re_solved_there_and_answers() {
    use ascent_planner::horizon::AttemptStage;
    use ascent_planner::sqp::SolveStatus;
    const BUDGET: f64 = 450.0;
    let case = recorded("table5_ppm_request_at_1s.json");
    let mut p = recorded_planner(&case, Some(BUDGET), |_| {});
    accepted_at_the_budget(
        p.regenerate(case.state, case.factors),
        "coarse-mesh optimum",
        BUDGET,
    );
    // The ladder: the coarse stage, its lead re-solved, the fine stage cut by the budget.
    let jumps: Vec<_> = p
        .attempts()
        .into_iter()
        .filter(|a| a.stage == AttemptStage::Jump)
        .map(|a| (a.status, a.iterations))
        .collect();
    assert!(
        matches!(
            jumps[..],
            [
                (SolveStatus::Converged, _),
                (SolveStatus::Converged, n),
                (SolveStatus::TimeBudget, _)
            ] if n <= 10
        ),
        "{jumps:?}"
    );
    let coarse = p.current().unwrap().clone();
    let c = &case.settings.continuation;
    assert!(
        coarse.mesh().interval_count() > c.jump_coarse_intervals,
        "the coarse mesh was not refined: {} intervals",
        coarse.mesh().interval_count()
    );
    assert_flown_part_resolved(&coarse, c.jump_coarse_answer_s, p.settings.refine_tolerance);
    assert!(p.carried().is_some(), "the fine stage is carried");
}

/// The regeneration after a coarse answer whose fine stage the idle time could not finish
/// either: Table 5 (+,+,−) at t = 5 s, after the coarse answer at 1 s (the test above) and
/// an idle time cut by its budget of 3.5 s. Resuming the fine stage would need more than
/// this regeneration's budget too (in flight it was late), so the coarse answer in force is
/// first re-solved warm for the new state on its own shifted mesh (a few iterations). The
/// budget then cuts the fine stage again, and the re-solved plan is in force by the
/// deadline, its flown part within the refinement tolerance, with the fine stage carried.
/// Without the re-solve the same regeneration is late.
#[test]
fn the_next_regeneration_under_a_coarse_answer_re_solves_it_while_the_fine_stage_goes_on() {
    use ascent_planner::horizon::{Advance, Budget};
    const BUDGET: f64 = 450.0;
    let case = recorded("table5_ppm_request_at_1s.json");
    let mut p = recorded_planner(&case, Some(BUDGET), |s| {
        s.idle_budget = Some(Budget::work_for(3.5, 450.0));
    });
    assert!(matches!(
        p.regenerate(case.state, case.factors),
        Regeneration::Updated(_)
    ));
    let at5 = state_on(&p, 5.0, 0.0, 0.0);
    match p.advance_carried(5.0) {
        Some(Advance::Carried(_)) => {}
        other => panic!("the idle time no longer leaves the fine stage carried: {other:?}"),
    }
    accepted_at_the_budget(
        p.regenerate(at5, case.factors),
        "coarse answer in force re-solved",
        BUDGET,
    );
    assert!(p.carried().is_some(), "the fine stage is carried");
    let plan = p.current().unwrap().clone();
    assert_eq!(plan.t0_s(), 6.0, "planned from t_r + d");
    let span_s = case.settings.continuation.jump_coarse_answer_s;
    assert_flown_part_resolved(&plan, span_s, p.settings.refine_tolerance);

    // The same planner without the re-solve (no coarse answer span) at 5 s: the resumed fine
    // stage alone, cut by the budget.
    let mut q = recorded_planner(&case, Some(BUDGET), |s| {
        s.idle_budget = Some(Budget::work_for(3.5, 450.0));
    });
    let _ = q.regenerate(case.state, case.factors);
    let _ = q.advance_carried(5.0);
    q.settings.continuation.jump_coarse_answer_s = 0.0;
    let late = q.regenerate(at5, case.factors);
    assert!(
        matches!(late, Regeneration::Kept(_)),
        "the fine stage fits the budget: the test no longer tests the re-solve ({late:?})"
    );
}
