//! The terminal error split by where it comes from, from a flight's step rows (the same in
//! every session mode). With x the true state, x_r the reference in force, x* the terminal
//! conditions (5) and t_L the time the last reference came into force:
//!
//! ```text
//!   x(t_f) − x*  =  [x_r(t_f) − x*]                planned miss of the last plan
//!                 + [x − x_r](t_L)                  tracking error when regeneration stopped
//!                 + [x − x_r](t_f) − [x − x_r](t_L) what the tracker added after
//!                 + rest                            (the target speed Mach_f·a(h) depends on h)
//! ```
//!
//! Beside the sum: the estimate's error at the end, and the error the flight would have had
//! had it ended at the first crossing of Mach_f instead of at the reference's t_f (the
//! termination rule).

use crate::session::in_process::{terminal_error, StepRow, TerminalError};
use ascent_model::Vehicle;
use serde::Serialize;

/// The terminal error of one flight by source (`summary.json`'s `error_budget`).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ErrorBudget {
    /// The last reference's own terminal state against (5).
    pub planned_miss: TerminalError,
    /// When the last reference came into force [s].
    pub last_plan_from_s: f64,
    /// x − x_r when it came into force.
    pub tracking_at_last_plan: TerminalError,
    /// The change of x − x_r from then to t_f.
    pub tracker_after: TerminalError,
    /// The terminal error less the three above.
    pub rest: TerminalError,
    /// x̂ − x at the end.
    pub estimator_at_end: TerminalError,
    /// The error against (5) at the first crossing of Mach_f, and its time [s].
    pub at_mach_f: Option<(f64, TerminalError)>,
}

/// The budget of a flight that ended at `final_time_s` with `terminal`, from its rows (at
/// least two, the last within a step of the end). `None` without a reference at the end.
pub fn error_budget(
    veh: &Vehicle,
    rows: &[StepRow],
    final_time_s: f64,
    terminal: TerminalError,
) -> Option<ErrorBudget> {
    let [.., before, last] = rows else {
        return None;
    };
    if last.ref_id < 0 || !last.ref_h_m.is_finite() {
        return None;
    }
    // The reference and the truth at t_f, linear from the last two rows (10 ms apart).
    let at_end = |f: fn(&StepRow) -> f64| {
        let (a, b) = (f(before), f(last));
        let dt = last.t_s - before.t_s;
        if dt > 0.0 {
            b + (b - a) * (final_time_s - last.t_s) / dt
        } else {
            b
        }
    };
    let reference = (
        at_end(|r| r.ref_h_m),
        at_end(|r| r.ref_v_mps),
        at_end(|r| r.ref_theta_deg),
    );
    let truth = (
        at_end(|r| r.h_m),
        at_end(|r| r.v_mps),
        at_end(|r| r.theta_deg),
    );
    let planned_miss = terminal_error(veh, reference.0, reference.1, reference.2.to_radians());
    let first = rows.iter().find(|r| r.ref_id == last.ref_id)?;
    let tracking_at_last_plan = deviation(first);
    let end = TerminalError {
        altitude_m: truth.0 - reference.0,
        velocity_mps: truth.1 - reference.1,
        path_angle_deg: truth.2 - reference.2,
    };
    let tracker_after = minus(end, tracking_at_last_plan);
    let rest = minus(
        minus(minus(terminal, planned_miss), tracking_at_last_plan),
        tracker_after,
    );
    Some(ErrorBudget {
        planned_miss,
        last_plan_from_s: first.t_s,
        tracking_at_last_plan,
        tracker_after,
        rest,
        estimator_at_end: TerminalError {
            altitude_m: last.est_h_m - last.h_m,
            velocity_mps: last.est_v_mps - last.v_mps,
            path_angle_deg: last.est_theta_deg - last.theta_deg,
        },
        at_mach_f: at_mach_f(veh, rows),
    })
}

/// x − x_r at one step.
fn deviation(r: &StepRow) -> TerminalError {
    TerminalError {
        altitude_m: r.h_m - r.ref_h_m,
        velocity_mps: r.v_mps - r.ref_v_mps,
        path_angle_deg: r.theta_deg - r.ref_theta_deg,
    }
}

fn minus(a: TerminalError, b: TerminalError) -> TerminalError {
    TerminalError {
        altitude_m: a.altitude_m - b.altitude_m,
        velocity_mps: a.velocity_mps - b.velocity_mps,
        path_angle_deg: a.path_angle_deg - b.path_angle_deg,
    }
}

/// The state's error against (5) where the Mach number first reaches Mach_f (linear between
/// the two steps around the crossing).
fn at_mach_f(veh: &Vehicle, rows: &[StepRow]) -> Option<(f64, TerminalError)> {
    let target = veh.mission.mach_f;
    let k = rows
        .windows(2)
        .position(|w| w[0].mach < target && w[1].mach >= target)?;
    let (a, b) = (&rows[k], &rows[k + 1]);
    let f = (target - a.mach) / (b.mach - a.mach);
    let lerp = |x: f64, y: f64| x + f * (y - x);
    Some((
        lerp(a.t_s, b.t_s),
        terminal_error(
            veh,
            lerp(a.h_m, b.h_m),
            lerp(a.v_mps, b.v_mps),
            lerp(a.theta_deg, b.theta_deg).to_radians(),
        ),
    ))
}

impl ErrorBudget {
    /// The summary's lines: one per source, Δh / Δv / Δθ.
    pub fn lines(&self) -> Vec<String> {
        let f = |e: &TerminalError| {
            format!(
                "Δh {:+.3} m   Δv {:+.3} m/s   Δθ {:+.4} deg",
                e.altitude_m, e.velocity_mps, e.path_angle_deg
            )
        };
        let mut out = vec![
            format!(
                "planned miss of the last plan      {}",
                f(&self.planned_miss)
            ),
            format!(
                "tracking error at t = {:>6.1} s     {}",
                self.last_plan_from_s,
                f(&self.tracking_at_last_plan)
            ),
            format!(
                "added by the tracker after        {}",
                f(&self.tracker_after)
            ),
            format!("rest                              {}", f(&self.rest)),
            format!(
                "(estimator error at the end       {})",
                f(&self.estimator_at_end)
            ),
        ];
        if let Some((t, e)) = &self.at_mach_f {
            out.push(format!("(ended at Mach_f, t = {t:>6.1} s    {})", f(e)));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: f64, h: f64, ref_h: f64, mach: f64, id: i64) -> StepRow {
        StepRow {
            t_s: t,
            h_m: h,
            s_m: 0.0,
            v_mps: 2400.0,
            theta_deg: 0.0,
            m_kg: 1e5,
            mach,
            q_pa: 0.0,
            throttle: 1.0,
            alpha_deg: 2.0,
            est_h_m: h + 0.01,
            est_v_mps: 2400.0,
            est_theta_deg: 0.0,
            est_dist_v_mps2: 0.0,
            est_dist_theta_mps2: 0.0,
            k_thrust: 1.0,
            k_drag: 1.0,
            k_lift: 1.0,
            ref_id: id,
            ref_h_m: ref_h,
            ref_v_mps: 2400.0,
            ref_theta_deg: 0.0,
            tracker: "Tracking".into(),
            alpha_rate_limited: false,
        }
    }

    /// The parts add up to the terminal error, each read where it belongs: the last plan
    /// ends 0.2 m high, the vehicle was 0.1 m above it when it came into force and 0.05 m
    /// below it at the end; it crossed Mach_f half-way between two steps.
    #[test]
    fn the_parts_add_up_to_the_terminal_error() {
        let veh = Vehicle::default_vehicle();
        let hf = veh.mission.hf_m;
        let mf = veh.mission.mach_f;
        let rows = vec![
            row(99.0, hf - 50.0, hf - 50.0, mf - 0.2, 3),
            row(100.0, hf - 9.9, hf - 10.0, mf - 0.1, 4),
            row(110.0, hf + 0.15, hf + 0.2, mf + 0.1, 4),
            row(110.01, hf + 0.15, hf + 0.2, mf + 0.1, 4),
        ];
        let x_end = 110.01;
        let e = terminal_error(&veh, hf + 0.15, 2400.0, 0.0);
        let b = error_budget(&veh, &rows, x_end, e).unwrap();
        assert!((b.planned_miss.altitude_m - 0.2).abs() < 1e-9);
        assert_eq!(b.last_plan_from_s, 100.0);
        assert!((b.tracking_at_last_plan.altitude_m - 0.1).abs() < 1e-9);
        assert!((b.tracker_after.altitude_m + 0.15).abs() < 1e-9);
        assert!(b.rest.altitude_m.abs() < 1e-9);
        // Only the target speed Mach_f·a(h) at 0.05 m apart: about 2e-5 m/s.
        assert!(b.rest.velocity_mps.abs() < 1e-3, "{:?}", b.rest);
        assert!((b.estimator_at_end.altitude_m - 0.01).abs() < 1e-9);
        let (t, at) = b.at_mach_f.unwrap();
        assert!((t - 105.0).abs() < 1e-9, "{t}");
        assert!((at.altitude_m - ((hf - 9.9 + hf + 0.15) / 2.0 - hf)).abs() < 1e-9);
    }

    #[test]
    fn no_budget_without_a_reference_at_the_end() {
        let veh = Vehicle::default_vehicle();
        let rows = vec![
            row(0.0, 0.0, f64::NAN, 0.2, -1),
            row(0.01, 0.0, f64::NAN, 0.2, -1),
        ];
        let e = terminal_error(&veh, 0.0, 0.0, 0.0);
        assert!(error_budget(&veh, &rows, 0.01, e).is_none());
    }
}
