//! The state a regeneration plans from. The observer's ĥ, v̂, θ̂ carry its measurement noise
//! (θ̂: 0.012° rms, correlated over about 0.1 s, under the campaign's σ_h = 0.5 m), and a
//! plan from a θ̂ off by 0.02° starts its climb from the wrong angle: at 2.4 km/s that is a
//! metre of altitude within the second before it comes into force, most of the terminal
//! altitude error in the Table 4 campaign (`docs/results.md`). The vehicle's deviation from
//! the plan it flies changes slowly (the tracker holds it), so its mean over the last
//! `estimate_window_s` added to the plan at t_r is the state with the noise averaged out.

use super::{Plan, RecedingPlanner};
use crate::problem::InitialState;
use std::collections::VecDeque;

/// Fewer samples than this in the window: the raw estimate is planned from.
const MIN_SAMPLES: usize = 2;

/// The deviations x̂ − x_plan (h [m], v [m/s], θ [rad]) of the estimates since the plan in
/// force was made, the newest last.
#[derive(Debug, Clone, Default)]
pub(super) struct DeviationWindow {
    samples: VecDeque<(f64, [f64; 3])>,
}

impl DeviationWindow {
    pub(super) fn clear(&mut self) {
        self.samples.clear();
    }

    fn push(&mut self, t: f64, deviation: [f64; 3], window_s: f64) {
        self.samples.push_back((t, deviation));
        while self
            .samples
            .front()
            .is_some_and(|(t0, _)| *t0 < t - window_s - 1e-9)
        {
            self.samples.pop_front();
        }
    }

    /// The mean deviation over the window ending at `t`.
    fn mean(&self, t: f64, window_s: f64) -> Option<[f64; 3]> {
        let inside = || {
            self.samples
                .iter()
                .filter(move |(ti, _)| *ti >= t - window_s - 1e-9 && *ti <= t + 1e-9)
        };
        let n = inside().count();
        if n < MIN_SAMPLES {
            return None;
        }
        let mut m = [0.0; 3];
        for (_, d) in inside() {
            m.iter_mut()
                .zip(d)
                .for_each(|(mi, di)| *mi += di / n as f64);
        }
        Some(m)
    }
}

impl RecedingPlanner {
    /// Forget the deviations (a new plan in force).
    pub(crate) fn clear_deviations(&mut self) {
        self.deviations.clear();
    }

    /// Take in the estimate at `t` (every one, in order, before any regeneration due at
    /// `t`): its deviation from the plan in force.
    pub fn observe(&mut self, t: f64, h_m: f64, v_mps: f64, theta_rad: f64) {
        let window_s = self.settings.estimate_window_s;
        let Some(plan) = self.current.as_ref().filter(|_| window_s > 0.0) else {
            return;
        };
        let [ph, pv, pt] = plan_at(plan, t);
        let deviation = [h_m - ph, v_mps - pv, theta_rad - pt];
        if deviation.iter().all(|d| d.is_finite()) {
            self.deviations.push(t, deviation, window_s);
        }
    }

    /// The state to regenerate from at t_r = `state.t0_s`: the plan in force there plus the
    /// mean deviation over the window (range, mass and command as given); `state` itself
    /// with the window off or too few estimates in it.
    pub fn request_state(&self, state: InitialState) -> InitialState {
        let window_s = self.settings.estimate_window_s;
        let (Some(plan), Some([dh, dv, dt])) = (
            self.current.as_ref(),
            self.deviations.mean(state.t0_s, window_s),
        ) else {
            return state;
        };
        let [ph, pv, pt] = plan_at(plan, state.t0_s);
        InitialState {
            h_m: ph + dh,
            v_mps: pv + dv,
            theta_rad: pt + dt,
            ..state
        }
    }
}

/// The plan's h, v, θ at `t`.
fn plan_at(plan: &Plan, t: f64) -> [f64; 3] {
    let x = &plan.trajectory;
    [x.h_m.as_slice(), &x.v_mps, &x.theta_rad].map(|v| plan.value_at(v, t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_keeps_the_last_seconds_and_needs_two_samples() {
        let mut w = DeviationWindow::default();
        assert_eq!(w.mean(0.0, 1.0), None);
        w.push(0.0, [1.0, 2.0, 3.0], 1.0);
        assert_eq!(w.mean(0.0, 1.0), None, "one sample");
        for k in 1..=200 {
            let t = k as f64 * 0.01;
            w.push(t, [t, -t, 0.5], 1.0);
        }
        // Samples of [1.0, 2.0]: the mean of t over them is 1.5.
        let m = w.mean(2.0, 1.0).unwrap();
        assert!(
            (m[0] - 1.5).abs() < 1e-9 && (m[1] + 1.5).abs() < 1e-9,
            "{m:?}"
        );
        assert!((m[2] - 0.5).abs() < 1e-12, "{m:?}");
        assert!(w.samples.len() <= 102, "{}", w.samples.len());
        w.clear();
        assert_eq!(w.mean(2.0, 1.0), None);
    }
}
