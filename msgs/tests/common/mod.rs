//! One non-trivial instance of every message (negative numbers, non-empty
//! strings and vectors): the golden vectors are their encodings.

#![allow(dead_code)]

use ascent_msgs::*;

pub fn header(sequence: u64, sim_time_s: f64, sender: &str) -> Header {
    Header {
        schema_version: SCHEMA_VERSION,
        sequence,
        sim_time_s,
        sender: sender.to_string(),
    }
}

pub fn sensors() -> Sensors {
    Sensors {
        header: header(43, 0.42, "plant"),
        step: 42,
        altitude_m: 1234.5,
        velocity_mps: 301.25,
        mass_kg: 131_000.0,
        range_m: 5678.0,
        overload_x: 0.875,
        overload_y: -0.0625,
        throttle: 1.5,
        alpha_rad: 0.125,
    }
}

pub fn truth() -> Truth {
    Truth {
        header: header(43, 0.42, "plant"),
        step: 42,
        altitude_m: 1230.0,
        range_m: 5670.5,
        velocity_mps: 300.75,
        path_angle_rad: 1.2,
        mass_kg: 130_998.5,
        throttle: 0.8,
        alpha_rad: -0.015,
        mach: 0.9,
        dynamic_pressure_pa: 48_000.0,
    }
}

pub fn estimate() -> Estimate {
    Estimate {
        header: header(43, 0.42, "estimator"),
        step: 42,
        altitude_m: 1234.0,
        velocity_mps: 301.0,
        path_angle_rad: 1.1875,
        range_m: 5678.0,
        mass_kg: 131_000.0,
        disturbance_v_mps2: -0.75,
        disturbance_theta_mps2: 0.03125,
        status: EstimatorStatus::Coasting,
    }
}

pub fn model_factors() -> ModelFactors {
    ModelFactors {
        header: header(7, 12.5, "estimator"),
        k_thrust: 0.95,
        k_drag: 1.1,
        k_lift: 0.9,
        observations: 1250,
        converged: true,
    }
}

pub fn command() -> Command {
    Command {
        header: header(43, 0.42, "tracker"),
        step: 42,
        throttle: 0.75,
        alpha_rad: -0.25,
        status: TrackerStatus::Saturated,
    }
}

/// Two mesh intervals, I = [0.25, 0.75], N = [2, 1]: nodes at the LGR points
/// τ = −1, 1/3 of [10, 35], τ = −1 of [35, 110], and the final point 110.
pub fn reference() -> Reference {
    Reference {
        header: header(3, 9.0, "planner"),
        id: 3,
        planned_from_s: 9.0,
        valid_from_s: 10.0,
        valid_until_s: 15.0,
        k_thrust: 0.95,
        k_drag: 1.1,
        k_lift: 0.9,
        mesh_fractions: vec![0.25, 0.75],
        mesh_degrees: vec![2, 1],
        t_s: vec![10.0, 26.666666666666668, 35.0, 110.0],
        altitude_m: vec![1500.0, 3200.0, 4000.0, 25_000.0],
        range_m: vec![6000.0, 9000.0, 11_000.0, 150_000.0],
        velocity_mps: vec![320.0, 400.0, 450.0, 1800.0],
        path_angle_rad: vec![1.2, 1.0, 0.8, -0.01],
        mass_kg: vec![130_900.0, 130_000.0, 129_500.0, 110_000.0],
        throttle: vec![0.8, 0.9, 1.0, 0.6],
        alpha_rad: vec![0.02, 0.05, 0.04, -0.02],
        throttle_rate_per_s: vec![0.01, 0.005, -0.02, 0.0],
        alpha_rate_rad_s: vec![0.001, -0.0005, -0.002, 0.0],
    }
}

pub fn planner_status() -> PlannerStatus {
    PlannerStatus {
        header: header(3, 9.0, "planner"),
        request_id: 3,
        planned_from_s: 9.0,
        outcome: PlanOutcome::TimeBudget,
        iterations: 17,
        qp_solves: 21,
        solve_time_ms: 812.5,
        max_defect: 1.5e-7,
        final_mass_kg: 110_000.0,
        final_time_s: 110.0,
        attempts: vec![
            SolveAttempt {
                stage: SolveStage::Warm,
                outcome: PlanOutcome::IterationLimit,
                blend: 1.0,
                iterations: 9,
                qp_iterations: 140,
                max_defect: 0.25,
                final_mass_kg: 109_500.0,
                solve_time_ms: 300.0,
            },
            SolveAttempt {
                stage: SolveStage::Continuation,
                outcome: PlanOutcome::TimeBudget,
                blend: 0.5,
                iterations: 8,
                qp_iterations: 210,
                max_defect: 1.5e-7,
                final_mass_kg: 110_000.0,
                solve_time_ms: 512.5,
            },
        ],
        message: "budget 800 ms".to_string(),
    }
}

pub fn session_control() -> SessionControl {
    SessionControl {
        header: header(2, 130.0, "launcher"),
        action: SessionAction::Stop {
            reason: "duration reached".to_string(),
        },
    }
}

pub fn node_status() -> NodeStatus {
    NodeStatus {
        header: header(5, 2.5, "tracker"),
        node: "tracker".to_string(),
        state: NodeState::Running,
        dropped_messages: 2,
        last_error: "ascent.Reference: field t_s[3]: not increasing".to_string(),
    }
}

pub fn plant_done() -> PlantDone {
    PlantDone {
        header: header(1, 131.25, "plant"),
        steps: 13_125,
        final_time_s: 131.25,
        reason: "terminal altitude reached".to_string(),
    }
}

pub fn campaign_case() -> CampaignCase {
    CampaignCase {
        header: header(3, 0.0, "coordinator"),
        campaign: "table4".to_string(),
        case_id: 42,
        attempt: 2,
        mode: CaseMode::Bus,
        time_limit_s: 600.0,
        launch_toml: "[session]\nname = \"table4-case-0042\"\nduration_s = 400.0\n".to_string(),
    }
}

pub fn case_ack() -> CaseAck {
    CaseAck {
        header: header(7, 0.0, "host-4242"),
        campaign: "table4".to_string(),
        case_id: 42,
        attempt: 2,
    }
}

pub fn case_result() -> CaseResult {
    CaseResult {
        header: header(7, 131.25, "host-4242"),
        campaign: "table4".to_string(),
        case_id: 42,
        attempt: 2,
        outcome: CaseOutcome::Completed,
        altitude_error_m: -0.125,
        velocity_error_mps: 0.5,
        path_angle_error_deg: -0.0625,
        final_time_s: 131.25,
        final_mass_kg: 112_000.0,
        max_dynamic_pressure_pa: 70_500.0,
        regenerations: 3,
        failed_regenerations: 1,
        regeneration_solve_ms: vec![250.0, 1.5, 12_000.0],
        wall_time_s: 3.75,
        error_budget: Some(ErrorBudget {
            last_plan_from_s: 121.0,
            planned_miss: TerminalErrors {
                altitude_m: 0.0,
                velocity_mps: 0.0,
                path_angle_deg: 0.0,
            },
            tracking_at_last_plan: TerminalErrors {
                altitude_m: 0.03125,
                velocity_mps: 0.25,
                path_angle_deg: -0.015625,
            },
            tracker_after: TerminalErrors {
                altitude_m: -0.15625,
                velocity_mps: 0.25,
                path_angle_deg: -0.046875,
            },
            rest: TerminalErrors::default(),
            estimator_at_end: TerminalErrors {
                altitude_m: 0.5,
                velocity_mps: -0.125,
                path_angle_deg: 0.001953125,
            },
        }),
        message: "reached the reference's final time 131.25 s".to_string(),
    }
}

/// Tiny deterministic generator (xorshift64*), so the tests need no crate.
pub struct XorShift(pub u64);

impl XorShift {
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    pub fn byte(&mut self) -> u8 {
        (self.next_u64() >> 56) as u8
    }
}
