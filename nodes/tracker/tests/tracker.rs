//! The tracker object's bad-input and reference-handling rules: no reference yet (hold),
//! a reference past its validity (stale, still flown), a newer one queued until its
//! valid_from, and a non-finite estimate (fault, the last valid command).
use ascent_estimator::EsoEstimate;
use ascent_model::{ScaleFactors, Vehicle};
use ascent_tracker::{ReferenceTrajectory, Tracker, TrackerSettings, TrackerState};

/// A straight, level 60 s reference at 1 km and 300 m/s on one interval.
fn reference(id: u64, valid_from: f64) -> ReferenceTrajectory {
    let n = 4;
    let mesh = ascent_model::mesh::Mesh::new(vec![1.0], vec![n]).unwrap();
    let t: Vec<f64> = mesh.node_positions().iter().map(|s| s * 60.0).collect();
    let c = |v: f64| vec![v; n + 1];
    ReferenceTrajectory::new(
        id,
        vec![1.0],
        vec![n],
        t,
        [c(1000.0), c(300.0), c(0.0), c(120_000.0), c(1.0), c(0.05)],
        valid_from,
        60.0,
    )
    .unwrap()
}

fn estimate() -> EsoEstimate {
    EsoEstimate {
        h_m: 1000.0,
        v_mps: 300.0,
        theta_rad: 0.0,
        dist_v_mps2: 0.0,
        dist_theta_mps2: 0.0,
    }
}

#[test]
fn holds_without_reference_flies_stale_queues_newer_and_faults_safely() {
    let veh = Vehicle::default_vehicle();
    let k = ScaleFactors::NOMINAL;
    let mut tr = Tracker::new(TrackerSettings::default()).unwrap();
    let out = tr.step(&veh, 0.0, &estimate(), 120_000.0, &k);
    assert_eq!(out.state, TrackerState::NoReference);
    assert_eq!(out.command, TrackerSettings::default().initial_command);

    assert!(tr.offer(reference(3, 0.0)));
    assert!(
        !tr.offer(reference(2, 0.0)),
        "an older reference is refused"
    );
    let out = tr.step(&veh, 1.0, &estimate(), 120_000.0, &k);
    assert!(
        matches!(
            out.state,
            TrackerState::Tracking | TrackerState::Saturated { .. }
        ),
        "{:?}",
        out.state
    );
    assert_eq!(out.reference.unwrap().0, 3);

    // A newer reference valid from t = 5 s waits until then.
    assert!(tr.offer(reference(4, 5.0)));
    assert_eq!(
        tr.step(&veh, 2.0, &estimate(), 120_000.0, &k)
            .reference
            .unwrap()
            .0,
        3
    );
    assert_eq!(
        tr.step(&veh, 5.0, &estimate(), 120_000.0, &k)
            .reference
            .unwrap()
            .0,
        4
    );

    // Past its validity it is still flown, and said to be stale.
    let out = tr.step(&veh, 61.0, &estimate(), 120_000.0, &k);
    assert_eq!(out.state, TrackerState::StaleReference);
    let good = out.command;

    // A NaN estimate: fault, and the last valid command (within Table 2).
    let bad = EsoEstimate {
        v_mps: f64::NAN,
        ..estimate()
    };
    let out = tr.step(&veh, 61.01, &bad, 120_000.0, &k);
    assert_eq!(out.state, TrackerState::Fault);
    assert_eq!(out.command, good);
    let l = &veh.limits;
    assert!(good.throttle >= l.throttle_min && good.throttle <= l.throttle_max);
    assert!(good.alpha >= l.alpha_min_rad && good.alpha <= l.alpha_max_rad);
    // A reference with non-increasing times is refused with a typed error.
    let mesh_t = vec![0.0, 1.0, 1.0, 2.0, 3.0];
    let c = vec![0.0; 5];
    assert!(ReferenceTrajectory::new(
        9,
        vec![1.0],
        vec![4],
        mesh_t,
        [c.clone(), c.clone(), c.clone(), c.clone(), c.clone(), c],
        0.0,
        3.0
    )
    .is_err());
}
