//! `Message::validate`: non-finite floats are refused naming the field, and
//! inconsistent content is refused naming what is wrong.

mod common;

use ascent_msgs::*;

fn field_of(result: Result<(), MsgError>) -> String {
    match result {
        Err(MsgError::NonFinite { field, .. }) | Err(MsgError::Invalid { field, .. }) => field,
        other => panic!("expected a field error, got {other:?}"),
    }
}

fn non_finite_field(result: Result<(), MsgError>) -> String {
    match result {
        Err(MsgError::NonFinite { field, .. }) => field,
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

/// Sets each named f64 field of the sample to NaN, then ±∞, and checks the
/// error names that field.
macro_rules! non_finite_named {
    ($sample:expr; $($field:ident),+ $(,)?) => {$(
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut m = $sample;
            m.$field = bad;
            assert_eq!(non_finite_field(m.validate()), stringify!($field));
        }
    )+};
}

#[test]
fn every_float_field_rejects_nan_and_infinity_by_name() {
    non_finite_named!(common::sensors(); altitude_m, velocity_mps, mass_kg, range_m, overload_x, overload_y);
    non_finite_named!(common::truth(); altitude_m, range_m, velocity_mps, path_angle_rad, mass_kg,
        throttle, alpha_rad, mach, dynamic_pressure_pa);
    non_finite_named!(common::estimate(); altitude_m, velocity_mps, path_angle_rad, range_m, mass_kg,
        disturbance_v_mps2, disturbance_theta_mps2);
    non_finite_named!(common::model_factors(); k_thrust, k_drag, k_lift);
    non_finite_named!(common::command(); throttle, alpha_rad);
    non_finite_named!(common::reference(); planned_from_s, valid_from_s, valid_until_s, k_thrust, k_drag, k_lift);
    non_finite_named!(common::planner_status(); planned_from_s, solve_time_ms, final_mass_kg, final_time_s);
    non_finite_named!(common::plant_done(); final_time_s);
    non_finite_named!(common::campaign_case(); time_limit_s);
    non_finite_named!(common::case_result(); altitude_error_m, velocity_error_mps,
        path_angle_error_deg, final_time_s, final_mass_kg, max_dynamic_pressure_pa, wall_time_s);
}

#[test]
fn campaign_messages_refuse_bad_names_attempts_and_counts() {
    let mut m = common::campaign_case();
    m.campaign = "a/b".into();
    assert_eq!(field_of(m.validate()), "campaign");
    let mut m = common::campaign_case();
    m.attempt = 0;
    assert_eq!(field_of(m.validate()), "attempt");
    let mut m = common::campaign_case();
    m.time_limit_s = 0.0;
    assert_eq!(field_of(m.validate()), "time_limit_s");
    let mut m = common::campaign_case();
    m.launch_toml = " \n".into();
    assert_eq!(field_of(m.validate()), "launch_toml");
    let mut m = common::case_ack();
    m.header.sender = "a b".into();
    assert_eq!(field_of(m.validate()), "header.sender");
    let mut m = common::case_result();
    m.failed_regenerations = 4;
    assert_eq!(field_of(m.validate()), "failed_regenerations");
    let mut m = common::case_result();
    m.regeneration_solve_ms[1] = f64::NAN;
    assert_eq!(non_finite_field(m.validate()), "regeneration_solve_ms[1]");
    let mut m = common::case_result();
    m.regeneration_solve_ms[2] = -1.0;
    assert_eq!(field_of(m.validate()), "regeneration_solve_ms[2]");
    let mut m = common::case_result();
    m.wall_time_s = -1.0;
    assert_eq!(field_of(m.validate()), "wall_time_s");
}

#[test]
fn header_time_must_be_finite_and_not_negative() {
    let mut m = common::command();
    m.header.sim_time_s = f64::NAN;
    assert_eq!(non_finite_field(m.validate()), "header.sim_time_s");
    m.header.sim_time_s = -0.01;
    assert_eq!(field_of(m.validate()), "header.sim_time_s");
}

const CHANNELS: [&str; 10] = [
    "t_s",
    "altitude_m",
    "range_m",
    "velocity_mps",
    "path_angle_rad",
    "mass_kg",
    "throttle",
    "alpha_rad",
    "throttle_rate_per_s",
    "alpha_rate_rad_s",
];

fn channel_mut<'a>(m: &'a mut Reference, name: &str) -> &'a mut Vec<f64> {
    match name {
        "t_s" => &mut m.t_s,
        "altitude_m" => &mut m.altitude_m,
        "range_m" => &mut m.range_m,
        "velocity_mps" => &mut m.velocity_mps,
        "path_angle_rad" => &mut m.path_angle_rad,
        "mass_kg" => &mut m.mass_kg,
        "throttle" => &mut m.throttle,
        "alpha_rad" => &mut m.alpha_rad,
        "throttle_rate_per_s" => &mut m.throttle_rate_per_s,
        "alpha_rate_rad_s" => &mut m.alpha_rate_rad_s,
        _ => unreachable!("{name}"),
    }
}

#[test]
fn reference_arrays_name_the_bad_element() {
    let r = common::reference();
    assert_eq!(r.channels().map(|(name, _)| name), CHANNELS);
    for name in CHANNELS {
        let mut m = r.clone();
        channel_mut(&mut m, name)[2] = f64::NAN;
        assert_eq!(non_finite_field(m.validate()), format!("{name}[2]"));
    }
    let mut m = r;
    m.mesh_fractions[1] = f64::INFINITY;
    assert_eq!(non_finite_field(m.validate()), "mesh_fractions[1]");
}

#[test]
fn reference_arrays_of_different_lengths_are_refused() {
    let r = common::reference();
    for name in CHANNELS {
        let mut m = r.clone();
        channel_mut(&mut m, name).pop();
        assert_eq!(field_of(m.validate()), name);
        let mut m = r.clone();
        channel_mut(&mut m, name).push(200.0);
        assert_eq!(field_of(m.validate()), name);
    }
}

#[test]
fn reference_times_must_strictly_increase() {
    let mut m = common::reference();
    m.t_s[2] = m.t_s[1];
    assert_eq!(field_of(m.validate()), "t_s[2]");
    let mut m = common::reference();
    m.t_s.swap(1, 2);
    assert_eq!(field_of(m.validate()), "t_s[2]");
}

#[test]
fn reference_validity_window_must_be_ordered_and_inside_the_horizon() {
    let mut m = common::reference();
    m.valid_until_s = m.valid_from_s - 1.0;
    assert_eq!(field_of(m.validate()), "valid_until_s");
    let mut m = common::reference();
    m.valid_until_s = m.valid_from_s;
    assert_eq!(field_of(m.validate()), "valid_until_s");
    let mut m = common::reference();
    m.planned_from_s = m.valid_from_s + 0.5;
    assert_eq!(field_of(m.validate()), "valid_from_s");
    let mut m = common::reference();
    m.valid_until_s = 111.0; // final node at 110
    assert_eq!(field_of(m.validate()), "valid_until_s");
    let mut m = common::reference();
    m.valid_from_s = 9.5; // first node at 10
    assert_eq!(field_of(m.validate()), "valid_from_s");
}

#[test]
fn reference_mesh_must_match_its_nodes() {
    // Fractions that do not sum to 1.
    let mut m = common::reference();
    m.mesh_fractions = vec![0.25, 0.7];
    assert_eq!(field_of(m.validate()), "mesh_fractions");
    // A zero or negative fraction.
    let mut m = common::reference();
    m.mesh_fractions = vec![1.25, -0.25];
    assert_eq!(field_of(m.validate()), "mesh_fractions[1]");
    // Fractions and degrees of different lengths.
    let mut m = common::reference();
    m.mesh_degrees = vec![3];
    assert_eq!(field_of(m.validate()), "mesh_degrees");
    // No interval.
    let mut m = common::reference();
    m.mesh_fractions.clear();
    m.mesh_degrees.clear();
    assert_eq!(field_of(m.validate()), "mesh_fractions");
    // An interval with no point.
    let mut m = common::reference();
    m.mesh_degrees = vec![3, 0];
    assert_eq!(field_of(m.validate()), "mesh_degrees[1]");
    // Degrees [1, 2] instead of [2, 1]: same node count, but the second
    // interval would start at node 1 (26.67 s), not at 35 s.
    let mut m = common::reference();
    m.mesh_degrees = vec![1, 2];
    assert_eq!(field_of(m.validate()), "t_s[1]");
    // Interval boundary moved: I = [0.3, 0.7] puts the start of interval 1 at 40 s.
    let mut m = common::reference();
    m.mesh_fractions = vec![0.3, 0.7];
    assert_eq!(field_of(m.validate()), "t_s[2]");
    // Degrees that imply more nodes than there are.
    let mut m = common::reference();
    m.mesh_degrees = vec![2, 2];
    assert_eq!(field_of(m.validate()), "t_s");
}

#[test]
fn masses_must_be_positive() {
    let mut m = common::sensors();
    m.mass_kg = 0.0;
    assert_eq!(field_of(m.validate()), "mass_kg");
    let mut m = common::reference();
    m.mass_kg[3] = -1.0;
    assert_eq!(field_of(m.validate()), "mass_kg[3]");
}

#[test]
fn planner_status_allows_only_positive_infinite_defect() {
    let mut m = common::planner_status();
    m.max_defect = f64::INFINITY;
    assert_eq!(m.validate(), Ok(()));
    m.max_defect = f64::NAN;
    assert_eq!(non_finite_field(m.validate()), "max_defect");
    m.max_defect = -1.0;
    assert_eq!(field_of(m.validate()), "max_defect");
    let mut m = common::planner_status();
    m.solve_time_ms = -1.0;
    assert_eq!(field_of(m.validate()), "solve_time_ms");
}

#[test]
fn node_status_node_must_be_a_valid_node_name() {
    let mut m = common::node_status();
    m.node = "a/b".into();
    assert_eq!(field_of(m.validate()), "node");
    m.node = String::new();
    assert_eq!(field_of(m.validate()), "node");
}

#[test]
fn errors_name_the_message_type() {
    let mut m = common::estimate();
    m.disturbance_v_mps2 = f64::NAN;
    let text = m.validate().unwrap_err().to_string();
    assert!(
        text.contains("ascent.Estimate") && text.contains("disturbance_v_mps2"),
        "{text}"
    );
}
