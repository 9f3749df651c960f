//! The solve's clock: its phase times and its budgets (wall time, QP work).

use super::{PhaseTimes, SolveStats, SolveStatus, SqpSettings, Stop};
use crate::transcription::{Evaluation, Transcription};
use std::time::{Duration, Instant};

/// The wall time of the solve by phase, its wall-time budget and the mark of the last
/// iteration's start.
pub(super) struct Clock {
    start: Instant,
    wall: Option<Duration>,
    /// IP iterations and instant at the start of the last iteration: the next one is not
    /// started unless as much again is left, so that the solve ends by its budget rather
    /// than one QP past it.
    mark: (usize, Instant),
    pub(super) times: PhaseTimes,
}

impl Clock {
    pub(super) fn start(settings: &SqpSettings) -> Self {
        let now = Instant::now();
        Clock {
            start: now,
            wall: settings.time_budget_s.map(Duration::from_secs_f64),
            mark: (0, now),
            times: PhaseTimes::default(),
        }
    }

    /// The iterations start now.
    pub(super) fn begin_iterations(&mut self) {
        self.mark = (0, Instant::now());
    }

    /// At the start of an iteration, with `ip_iterations` spent so far: why the budget is
    /// spent, if it is ([`budget_spent`] with the last iteration as the step).
    pub(super) fn budget_spent(
        &mut self,
        settings: &SqpSettings,
        ip_iterations: usize,
    ) -> Option<String> {
        let step = (ip_iterations - self.mark.0, self.mark.1.elapsed());
        self.mark = (ip_iterations, Instant::now());
        budget_spent(settings, self.wall, self.start, ip_iterations, step)
    }

    /// The problem's functions at w, timed.
    pub(super) fn evaluate(&mut self, tr: &Transcription, w: &[f64]) -> Evaluation {
        let t = Instant::now();
        let ev = tr.evaluate(w);
        self.times.evaluate_s += t.elapsed().as_secs_f64();
        ev
    }

    /// The phase times with the total.
    pub(super) fn finish(&self) -> PhaseTimes {
        PhaseTimes {
            total_s: self.start.elapsed().as_secs_f64(),
            ..self.times
        }
    }
}

/// Why the solve's budget is spent, if it is: wall time or QP interior-point iterations,
/// where another iteration like the last (`step`: its QP iterations and time) would
/// overrun it.
fn budget_spent(
    settings: &SqpSettings,
    wall: Option<Duration>,
    start: Instant,
    ip_iterations: usize,
    step: (usize, Duration),
) -> Option<String> {
    if let Some(b) = wall.filter(|b| start.elapsed() + step.1 > *b) {
        return Some(format!("time budget of {:.3} s exhausted", b.as_secs_f64()));
    }
    settings
        .max_ip_iterations
        .filter(|&m| ip_iterations + step.0.max(1) > m)
        .map(|m| format!("work budget of {m} QP interior-point iterations exhausted"))
}

/// The end of a solve stopped by its budget (`spent` says which) at an iterate with `stats`'
/// violation and stationarity (`scale` as in the convergence test): `Acceptable` if it is
/// feasible and within the acceptable stationarity, else `TimeBudget`.
pub(super) fn stop_at_budget(
    settings: &SqpSettings,
    stats: &SolveStats,
    scale: f64,
    spent: String,
) -> Stop {
    let acceptable = settings.acceptable_stationarity_tol > 0.0
        && stats.max_violation <= settings.feasibility_tol
        && stats.stationarity <= settings.acceptable_stationarity_tol * scale;
    if acceptable {
        Stop {
            status: SolveStatus::Acceptable,
            message: format!(
                "{spent} at an acceptable iterate (violation {:.1e}, stationarity {:.1e})",
                stats.max_violation, stats.stationarity
            ),
        }
    } else {
        Stop {
            status: SolveStatus::TimeBudget,
            message: spent,
        }
    }
}
