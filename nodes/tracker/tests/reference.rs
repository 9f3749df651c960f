//! The reference evaluated between nodes is the planner's own collocation polynomial: at
//! the nodes it returns the node values, and at the collocation (LGR) points its rate
//! satisfies the dynamics the planner collocated (ḣ = v sin θ to the solver's tolerance).

use ascent_model::{ScaleFactors, Vehicle};
use ascent_planner::horizon::{PlannerSettings, RecedingPlanner};
use ascent_tracker::reference::{ReferenceError, ReferenceTrajectory, Validity};
use std::sync::Arc;

#[test]
fn reference_evaluation_matches_the_collocation_polynomials() {
    let mut p = RecedingPlanner::new(
        Arc::new(Vehicle::default_vehicle()),
        PlannerSettings::default(),
    );
    let plan = p.cold_start(ScaleFactors::NOMINAL).unwrap();
    println!(
        "cold solve: {:?}, violation {:.1e}, stationarity {:.1e}",
        plan.stats.status, plan.stats.max_violation, plan.stats.stationarity
    );
    let x = &plan.trajectory;
    let mesh = plan.mesh();
    let r = ReferenceTrajectory::new(
        0,
        mesh.fractions().to_vec(),
        mesh.degrees().to_vec(),
        x.t_s.clone(),
        [
            x.h_m.clone(),
            x.v_mps.clone(),
            x.theta_rad.clone(),
            x.m_kg.clone(),
            x.throttle.clone(),
            x.alpha_rad.clone(),
        ],
        0.0,
        plan.tf_s(),
    )
    .unwrap();
    let mut worst: f64 = 0.0;
    for (j, &t) in x.t_s.iter().enumerate() {
        let s = r.at(t);
        assert!(
            (s.h_m - x.h_m[j]).abs() <= 1e-9 * (1.0 + x.h_m[j].abs()),
            "node {j}"
        );
        assert!(
            (s.v_mps - x.v_mps[j]).abs() <= 1e-9 * (1.0 + x.v_mps[j]),
            "node {j}"
        );
        if j + 1 < x.t_s.len() {
            // A collocation point: the polynomial's rate is the collocated ḣ = v sin θ.
            let hdot = x.v_mps[j] * x.theta_rad[j].sin();
            let err = (s.h_dot_mps - hdot).abs() / (1.0 + hdot.abs());
            if err > 1e-5 {
                println!(
                    "node {j} t {t}: hdot poly {} collocated {hdot}",
                    s.h_dot_mps
                );
            }
            worst = worst.max(err);
        }
    }
    println!(
        "worst |dh/dt - v sin(theta)| / (1 + |v sin theta|) at the collocation points: {worst:.2e}"
    );
    assert!(worst < 1e-5, "{worst:e}");
    // Between nodes: the mesh's own interpolation, and validity flags.
    let tm = 0.5 * (x.t_s[3] + x.t_s[4]);
    let s = r.at(tm);
    assert!((s.h_m - mesh.interpolate(&x.h_m, tm / plan.tf_s())).abs() < 1e-9);
    assert_eq!(s.validity, Validity::Valid);
    assert_eq!(r.at(plan.tf_s() + 1.0).validity, Validity::Stale);
}

#[test]
fn malformed_references_are_refused() {
    let ok = || {
        [
            vec![0.0, 1.0, 2.0],
            vec![1.0; 3],
            vec![0.0; 3],
            vec![1.0; 3],
            vec![1.0; 3],
            vec![0.0; 3],
        ]
    };
    let r = ReferenceTrajectory::new(0, vec![1.0], vec![2], vec![0.0, 2.0, 1.0], ok(), 0.0, 1.0);
    assert!(
        matches!(r, Err(ReferenceError::Times { index: 2, .. })),
        "{r:?}"
    );
    let mut bad = ok();
    bad[1][1] = f64::NAN;
    let r = ReferenceTrajectory::new(0, vec![1.0], vec![2], vec![0.0, 1.0, 2.0], bad, 0.0, 1.0);
    assert!(
        matches!(
            r,
            Err(ReferenceError::NonFinite {
                channel: "velocity_mps",
                index: 1
            })
        ),
        "{r:?}"
    );
    let r = ReferenceTrajectory::new(
        0,
        vec![0.5, 0.4],
        vec![1, 1],
        vec![0.0, 1.0, 2.0],
        ok(),
        0.0,
        1.0,
    );
    assert!(matches!(r, Err(ReferenceError::Mesh(_))), "{r:?}");
    let r = ReferenceTrajectory::new(0, vec![1.0], vec![3], vec![0.0, 1.0, 2.0], ok(), 0.0, 1.0);
    assert!(matches!(r, Err(ReferenceError::Length { .. })), "{r:?}");
}
