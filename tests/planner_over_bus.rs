//! The planner as its own process on a real router: on Start it publishes the off-board
//! reference; fed an estimate, factors and the command in force at t_r, it publishes a
//! regenerated reference valid from t_r + d, with its PlannerStatus.

mod common;

use ascent_msgs::keys::Topic;
use ascent_msgs::{
    Command, Estimate, EstimatorStatus, Header, ModelFactors, PlanOutcome, PlannerStatus,
    Reference, SessionAction, SessionControl, TrackerStatus,
};
use std::time::Duration;

/// Linear interpolation of a reference channel at t (enough for a test state).
fn at(r: &Reference, values: &[f64], t: f64) -> f64 {
    let k = r.t_s.partition_point(|&x| x <= t).clamp(1, r.t_s.len() - 1);
    let (t0, t1) = (r.t_s[k - 1], r.t_s[k]);
    values[k - 1] + (values[k] - values[k - 1]) * (t - t0) / (t1 - t0)
}

#[test]
fn planner_process_publishes_the_offboard_reference_then_a_regeneration() {
    let dir = common::scratch_dir("planner_over_bus");
    let (_router, endpoint) = common::start_router();
    let session = "planner-bus";
    let bus = common::client(session, &endpoint);
    let references = bus
        .subscriber::<Reference>(Topic::PlannerReference)
        .unwrap();
    let statuses = bus
        .subscriber::<PlannerStatus>(Topic::PlannerStatus)
        .unwrap();
    let mut control = bus
        .publisher::<SessionControl>(Topic::SessionControl)
        .unwrap();
    let mut estimates = bus.publisher::<Estimate>(Topic::EstimatorEstimate).unwrap();
    let mut factors = bus
        .publisher::<ModelFactors>(Topic::EstimatorFactors)
        .unwrap();
    let mut commands = bus.publisher::<Command>(Topic::TrackerCommand).unwrap();
    let watch = bus.watch_alive().unwrap();
    let _planner = common::spawn_node(
        &[
            "planner",
            "--session",
            session,
            "--connect",
            &endpoint,
            "--period-s",
            "5",
            "--delay-s",
            "1",
        ],
        &dir.join("planner.log"),
    );
    common::wait_alive(&watch, "planner");
    control
        .put(SessionControl {
            header: Header::new("launcher", 0.0),
            action: SessionAction::Start,
        })
        .unwrap();
    let r0 = references
        .recv_timeout(Duration::from_secs(60))
        .unwrap()
        .expect("the off-board reference");
    let s0 = statuses
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("its status");
    assert_eq!(
        (r0.id, s0.request_id, s0.outcome),
        (0, 0, PlanOutcome::Converged),
        "{s0:?}"
    );
    let mf = *r0.mass_kg.last().unwrap();
    assert!((mf - 112_000.0).abs() < 112.0, "off-board final mass {mf}");
    assert_eq!(r0.valid_from_s, 0.0);

    // The state at t = 5 s on the reference, a few metres off, as an estimator would report it.
    let nominal = (1.0, 1.0, 1.0);
    report_step(
        &mut factors,
        &mut commands,
        &mut estimates,
        &r0,
        500,
        nominal,
        (3.0, -0.5),
    );
    let s1 = statuses
        .recv_timeout(Duration::from_secs(60))
        .unwrap()
        .expect("a status for the regeneration");
    assert_eq!(s1.request_id, 1);
    assert_eq!(s1.outcome, PlanOutcome::Converged, "{s1:?}");
    let r1 = references
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("the regenerated reference");
    assert_eq!(r1.id, 1);
    assert_eq!((r1.planned_from_s, r1.valid_from_s), (5.0, 6.0));
    assert!(
        (r1.t_s[0] - 5.0).abs() < 1e-9,
        "the new horizon starts at t_r"
    );
    assert!(
        r1.mesh_fractions.len() <= r0.mesh_fractions.len(),
        "(8): the shifted mesh drops the intervals flown"
    );
    println!(
        "regeneration: {} iterations, {} QPs, {:.0} ms, final mass {:.1} kg",
        s1.iterations, s1.qp_solves, s1.solve_time_ms, s1.final_mass_kg
    );

    // At t = 10 s an estimator that calls K_D = −7.4 identified (the realtime pairing fault
    // this project once had): a typed refusal that names the factor, and no reference.
    let t = 10.0;
    report_step(
        &mut factors,
        &mut commands,
        &mut estimates,
        &r1,
        1000,
        (0.58, -7.4, 1.13),
        (0.0, 0.0),
    );
    let s2 = statuses
        .recv_timeout(Duration::from_secs(60))
        .unwrap()
        .expect("a status for the refused regeneration");
    assert_eq!(
        (s2.request_id, s2.outcome),
        (2, PlanOutcome::Refused),
        "{s2:?}"
    );
    assert!(
        s2.message.contains("K_D = -7.4") && s2.message.contains("plausible"),
        "{}",
        s2.message
    );
    assert!(
        references
            .recv_timeout(Duration::from_millis(500))
            .unwrap()
            .is_none(),
        "a refused regeneration publishes no reference"
    );
    control
        .put(SessionControl {
            header: Header::new("launcher", t),
            action: SessionAction::Stop {
                reason: "done".into(),
            },
        })
        .unwrap();
}

/// What estimator and tracker publish for step `k` (t = k / 100 s): the factors (marked
/// identified), the command in force over the last step, and the state on `r` offset by
/// (dh, dv), as the planner's inputs of a due regeneration.
fn report_step(
    factors: &mut ascent_msgs::bus::TypedPublisher<ModelFactors>,
    commands: &mut ascent_msgs::bus::TypedPublisher<Command>,
    estimates: &mut ascent_msgs::bus::TypedPublisher<Estimate>,
    r: &Reference,
    k: u64,
    (k_thrust, k_drag, k_lift): (f64, f64, f64),
    (dh, dv): (f64, f64),
) {
    let t = k as f64 / 100.0;
    factors
        .put(ModelFactors {
            header: Header::new("estimator", t),
            k_thrust,
            k_drag,
            k_lift,
            observations: k,
            converged: true,
        })
        .unwrap();
    commands
        .put(Command {
            header: Header::new("tracker", t - 0.01),
            step: k - 1,
            throttle: at(r, &r.throttle, t),
            alpha_rad: at(r, &r.alpha_rad, t),
            status: TrackerStatus::Tracking,
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    estimates
        .put(Estimate {
            header: Header::new("estimator", t),
            step: k,
            altitude_m: at(r, &r.altitude_m, t) + dh,
            velocity_mps: at(r, &r.velocity_mps, t) + dv,
            path_angle_rad: at(r, &r.path_angle_rad, t),
            range_m: at(r, &r.range_m, t),
            mass_kg: at(r, &r.mass_kg, t),
            disturbance_v_mps2: 0.0,
            disturbance_theta_mps2: 0.0,
            status: EstimatorStatus::Ok,
        })
        .unwrap();
}
