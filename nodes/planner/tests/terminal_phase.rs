//! The terminal-phase form of problem (6): the terminal conditions (5) as exact L1
//! penalties through elastic slacks (`Ocp::terminal_penalty`). Its derivatives are exact;
//! where (5) can be met it has the same optimum as the hard form; from a late state of a
//! biased flight where (5) cannot be met, the hard form is infeasible and the L1 form gives
//! the plan that misses least. The last case was checked with Ipopt on the same
//! transcription (`cargo run --release -p ascent-planner --features ipopt --example
//! ipopt_compare -- state …`): Ipopt also reports the hard form infeasible, and finds the
//! same L1 optimum (m_f 112 687.4 kg, t_f 131.46 s).

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::guess::ColdGuess;
use ascent_planner::mesh::Mesh;
use ascent_planner::problem::{Ocp, PlanningMargins};
use ascent_planner::sqp::{solve, SolveStatus, SqpSettings};
use ascent_planner::transcription::{Transcription, TERMINAL_ANGLE_UNIT};
use std::sync::Arc;

fn vehicle() -> Arc<Vehicle> {
    Arc::new(Vehicle::default_vehicle())
}

fn final_mass_kg(tr: &Transcription, w: &[f64]) -> f64 {
    w[tr.x(tr.n_nodes - 1, 4)] * tr.state_units()[4]
}

#[test]
fn l1_terminal_form_has_exact_first_derivatives() {
    let mut ocp = Ocp::from_mission(
        vehicle(),
        ScaleFactors::NOMINAL,
        &PlanningMargins::default(),
    )
    .unwrap();
    ocp.initial.h_m = 2_000.0;
    ocp.initial.v_mps = 400.0;
    ocp.initial.theta_rad = 0.2;
    ocp.terminal_penalty = Some(1.0);
    let mut tr = Transcription::new(ocp, Mesh::uniform(4, 4).unwrap());
    let mut w = ColdGuess {
        throttle: 1.5,
        ..Default::default()
    }
    .vector(&tr);
    for r in 0..3 {
        let (p, n) = tr.terminal_slacks(r).expect("the L1 form has slacks");
        w[p] = 0.01 * (r + 1) as f64;
        w[n] = 0.02;
    }
    assert_eq!(
        tr.n_var,
        7 * tr.n_nodes + 2 * tr.n_coll + 7,
        "six slacks after T̃"
    );
    tr.jacobians(&w);
    let g = tr.objective_gradient();
    for c in 0..tr.n_var {
        let step = 1e-6 * (1.0 + w[c].abs());
        let (mut wp, mut wm) = (w.clone(), w.clone());
        wp[c] += step;
        wm[c] -= step;
        let (ep, em) = (tr.evaluate(&wp), tr.evaluate(&wm));
        let fd_obj = (ep.objective - em.objective) / (2.0 * step);
        assert!(
            (g[c] - fd_obj).abs() < 1e-6,
            "df/dw[{c}]: {} vs {fd_obj}",
            g[c]
        );
        for r in 0..tr.n_eq {
            let fd = (ep.c_eq[r] - em.c_eq[r]) / (2.0 * step);
            let exact = (tr.jac_eq.csc.colptr[c]..tr.jac_eq.csc.colptr[c + 1])
                .find(|&k| tr.jac_eq.csc.rowval[k] == r)
                .map_or(0.0, |k| tr.jac_eq.csc.nzval[k]);
            assert!(
                (exact - fd).abs() / (1.0 + fd.abs()) < 1e-6,
                "dc_eq[{r}]/dw[{c}]: {exact} vs {fd}"
            );
        }
    }
    let (lb, ub) = tr.bounds();
    for r in 0..3 {
        let (p, n) = tr.terminal_slacks(r).unwrap();
        assert_eq!(
            (lb[p], lb[n], ub[p], ub[n]),
            (0.0, 0.0, f64::INFINITY, f64::INFINITY)
        );
    }
}

#[test]
fn where_the_target_can_be_met_the_l1_form_has_the_same_optimum() {
    let ocp = Ocp::from_mission(
        vehicle(),
        ScaleFactors::NOMINAL,
        &PlanningMargins::default(),
    )
    .unwrap();
    let solve_form = |penalty: Option<f64>| {
        let mut ocp = ocp.clone();
        ocp.terminal_penalty = penalty;
        let mut tr = Transcription::new(ocp, Mesh::uniform(16, 6).unwrap());
        let w0 = ColdGuess::default().vector(&tr);
        let r = solve(&mut tr, &w0, None, &SqpSettings::default());
        assert_eq!(
            r.stats.status,
            SolveStatus::Converged,
            "{penalty:?}: {}",
            r.stats.message
        );
        let slack: f64 = (0..3)
            .filter_map(|k| tr.terminal_slacks(k))
            .map(|(p, n)| r.w[p] + r.w[n])
            .sum();
        (final_mass_kg(&tr, &r.w), tr.terminal_miss(&r.w), slack)
    };
    let (m_hard, _, _) = solve_form(None);
    let (m_l1, miss, slack) = solve_form(Some(1.0));
    println!("m_f hard {m_hard:.3} kg, L1 {m_l1:.3} kg; slacks {slack:.1e}; miss {miss:?}");
    assert!((m_hard - m_l1).abs() / m_hard < 1e-6, "{m_hard} vs {m_l1}");
    assert!(slack < 1e-7, "slacks {slack}");
    assert!(miss.iter().all(|c| c.abs() < 1e-7), "{miss:?}");
}

#[test]
fn a_late_state_of_a_biased_flight_is_infeasible_but_the_l1_form_misses_least() {
    // The Table 5 (−,−,−) corner in process (launch/paper/table5/mmm.toml): the true state at
    // t = 110 s (run.csv), 21.6 s before t_f, the factors RLS identified, the planner's
    // margins (φ ≤ 1.9, rates × 0.8).
    let factors = ScaleFactors {
        thrust: 0.665,
        drag: 0.49,
        lift: 0.49,
    };
    let margins = ascent_planner::cases::TABLE3_MARGINS;
    let mut ocp = Ocp::from_mission(vehicle(), factors, &margins).unwrap();
    ocp.initial.t0_s = 110.0;
    ocp.initial.h_m = 43_235.515;
    ocp.initial.s_m = 174_637.377;
    ocp.initial.v_mps = 2_561.7755;
    ocp.initial.theta_rad = 3.72047f64.to_radians();
    ocp.initial.m_kg = 113_116.207;
    ocp.initial.throttle = Some(1.84125);
    ocp.initial.alpha_rad = Some(8.65647f64.to_radians());
    let guess = ColdGuess {
        horizon_s: 20.0,
        throttle: 1.84,
        alpha_deg: 8.66,
        path_angle_peak_deg: 0.0,
        final_mass_fraction: 0.97,
    };
    let run = |penalty: Option<f64>| {
        let mut ocp = ocp.clone();
        ocp.terminal_penalty = penalty;
        let mut tr = Transcription::new(ocp, Mesh::uniform(4, 6).unwrap());
        let w0 = guess.vector(&tr);
        let r = solve(&mut tr, &w0, None, &SqpSettings::default());
        (r, tr)
    };
    let (hard, _) = run(None);
    assert_eq!(
        hard.stats.status,
        SolveStatus::Infeasible,
        "{}",
        hard.stats.message
    );
    let (l1, tr) = run(Some(1.0));
    assert_eq!(
        l1.stats.status,
        SolveStatus::Converged,
        "{}",
        l1.stats.message
    );
    let [dh, dv, dth] = tr.terminal_miss(&l1.w);
    let a_f = tr
        .ocp
        .vehicle
        .atmosphere
        .speed_of_sound(tr.ocp.terminal.h_m);
    let (dh_m, dv_mps, dth_deg) = (dh * 1e3, dv * a_f, (dth * TERMINAL_ANGLE_UNIT).to_degrees());
    println!(
        "planned miss: Δh {dh_m:+.2e} m, Δv {dv_mps:+.3} m/s, Δθ {dth_deg:+.2e} deg; m_f {:.1} kg",
        final_mass_kg(&tr, &l1.w)
    );
    // The vehicle lacks energy, not altitude or attitude: the plan meets h_f and θ_f and
    // falls short of Mach 8 by about 1.4 m/s (Ipopt: the same optimum).
    assert!(
        dh_m.abs() < 1e-3 && dth_deg.abs() < 1e-4,
        "{dh_m} m, {dth_deg} deg"
    );
    assert!((-3.0..-0.5).contains(&dv_mps), "Δv {dv_mps} m/s");
}
