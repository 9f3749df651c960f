//! The closed loop in one process (no bus): plant, estimator (ESO + RLS) and tracker flying
//! the off-board optimal reference, without regeneration — the cases of the estimator and
//! tracker issue. Each prints its figures (`cargo test --test closed_loop -- --nocapture`).
use ascent_launch::session::in_process::{run, LoopConfig, LoopResult};
use ascent_model::{Bias, Vehicle};
use ascent_planner::horizon::PlannerSettings;
use ascent_planner::problem::PlanningMargins;
use ascent_plant::{PlantConfig, SensorNoise};
use std::sync::Arc;

fn config() -> LoopConfig {
    LoopConfig {
        plant: PlantConfig {
            duration_s: 400.0,
            ..Default::default()
        },
        estimator: Default::default(),
        tracker: Default::default(),
        planner: PlannerSettings::default(),
        regeneration: None,
    }
}

const MARGIN: PlanningMargins = ascent_planner::cases::TABLE3_MARGINS;

fn fly(name: &str, cfg: &LoopConfig) -> LoopResult {
    let r = run(Arc::new(Vehicle::default_vehicle()), cfg, |_| {}).expect("the loop runs");
    let e = r.terminal_error;
    println!(
        "{name}: {}; Δh {:+.3} m, Δv {:+.3} m/s, Δθ {:+.4}°, m_f {:.1} kg, α rate-limited {:.1} %, φ saturated {:.1} %",
        r.ended,
        e.altitude_m,
        e.velocity_mps,
        e.path_angle_deg,
        r.final_mass_kg,
        100.0 * r.alpha_rate_limited_share,
        100.0 * r.throttle_saturated_share
    );
    r
}

/// Worst |z1 − h| [m] and |z3 − θ| [deg] after t = 1 s.
fn eso_errors(r: &LoopResult) -> (f64, f64) {
    r.rows
        .iter()
        .filter(|x| x.t_s >= 1.0)
        .fold((0.0, 0.0), |(h, t), x| {
            (
                f64::max(h, (x.est_h_m - x.h_m).abs()),
                f64::max(t, (x.est_theta_deg - x.theta_deg).abs()),
            )
        })
}

#[test]
fn off_board_reference_without_bias_eso_and_terminal_errors() {
    let r = fly("no bias, off-board reference", &config());
    assert!(r.completed, "{}", r.ended);
    let (eh, et) = eso_errors(&r);
    println!("  ESO worst after 1 s: {eh:.4} m, {et:.4}°");
    assert!(eh < 0.05 && et < 0.1, "ESO errors {eh} m, {et}°");
    let e = r.terminal_error;
    assert!(
        e.altitude_m.abs() < 50.0 && e.path_angle_deg.abs() < 0.5,
        "{e:?}"
    );
    // The speed deficit the issue expects: full throttle leaves only α on an unstable mode.
    assert!(e.velocity_mps < -100.0, "speed deficit {}", e.velocity_mps);
    assert!(r.throttle_saturated_share > 0.9);
}

#[test]
fn a_throttle_margin_gives_the_tracker_the_authority_to_hold_the_speed() {
    let mut cfg = config();
    cfg.planner.margins = MARGIN;
    let r = fly("no bias, margin φ ≤ 1.9 and rates × 0.8", &cfg);
    assert!(r.completed, "{}", r.ended);
    let e = r.terminal_error;
    assert!(
        e.altitude_m.abs() < 1.0 && e.velocity_mps.abs() < 1.0 && e.path_angle_deg.abs() < 0.01,
        "{e:?}"
    );
}

#[test]
fn table3_bias_without_regeneration_fails_with_the_throttle_saturated() {
    let mut cfg = config();
    cfg.plant.bias = Bias::TABLE3;
    let r = fly("Table 3 bias, no regeneration", &cfg);
    // The paper's failure: the throttle saturates, the reference is lost by kilometres.
    assert!(
        r.throttle_saturated_share > 0.9,
        "{}",
        r.throttle_saturated_share
    );
    assert!(
        r.terminal_error.altitude_m.abs() > 10_000.0,
        "{:?}",
        r.terminal_error
    );
    // RLS still identifies the factors the bias implies.
    let last = r.rows.last().unwrap();
    let k = Bias::TABLE3.implied_factors();
    assert!(
        (last.k_thrust - k.thrust).abs() < 1e-3
            && (last.k_drag - k.drag).abs() < 1e-3
            && (last.k_lift - k.lift).abs() < 1e-3
    );
}

#[test]
fn with_sensor_noise_alpha_is_rarely_at_its_rate_limit() {
    let mut cfg = config();
    cfg.plant.noise = SensorNoise {
        altitude_m: 1.0,
        velocity_mps: 0.1,
        ..Default::default()
    };
    cfg.plant.seed = 7;
    cfg.planner.margins = MARGIN;
    // The low-pass on the desired accelerations, 1 s for noisy sensors (default 0.3 s).
    cfg.tracker.accel_filter_s = 1.0;
    let r = fly("noise σh 1 m σv 0.1 m/s, margin, accel filter 1 s", &cfg);
    assert!(r.completed, "{}", r.ended);
    assert!(
        r.alpha_rate_limited_share <= 0.20,
        "{}",
        r.alpha_rate_limited_share
    );
    let e = r.terminal_error;
    assert!(
        e.altitude_m.abs() < 50.0 && e.path_angle_deg.abs() < 0.5,
        "{e:?}"
    );
}
