//! The solve's clock: its phase times and its budgets (wall time, QP work).

use super::{PhaseTimes, SolveStats, SolveStatus, SqpSettings, Stop};
use crate::transcription::{Evaluation, Transcription};
use std::time::{Duration, Instant};

/// The wall time of the solve by phase, its wall-time budget and the mark of the last
/// iteration's start.
pub(super) struct Clock {
    start: Instant,
    wall: Option<Duration>,
    /// Work and instant at the start of the last iteration: the next one is not started
    /// unless as much again is left, so that the solve ends by its budget rather than one
    /// QP past it.
    mark: (f64, Instant),
    pub(super) times: PhaseTimes,
}

impl Clock {
    pub(super) fn start(settings: &SqpSettings) -> Self {
        let now = Instant::now();
        Clock {
            start: now,
            wall: settings.time_budget_s.map(Duration::from_secs_f64),
            mark: (0.0, now),
            times: PhaseTimes::default(),
        }
    }

    /// The iterations start now.
    pub(super) fn begin_iterations(&mut self) {
        self.mark = (0.0, Instant::now());
    }

    /// At the start of an iteration, with `work` spent so far: why the budget is spent, if
    /// it is ([`budget_spent`] with the last iteration as the step).
    pub(super) fn budget_spent(&mut self, settings: &SqpSettings, work: f64) -> Option<String> {
        let step = (work - self.mark.0, self.mark.1.elapsed());
        self.mark = (work, Instant::now());
        budget_spent(settings, self.wall, self.start, work, step)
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

/// Why the solve's budget is spent, if it is: wall time or QP work, where another
/// iteration like the last (`step`: its work and time) would overrun it.
fn budget_spent(
    settings: &SqpSettings,
    wall: Option<Duration>,
    start: Instant,
    work: f64,
    step: (f64, Duration),
) -> Option<String> {
    if let Some(b) = wall.filter(|b| start.elapsed() + step.1 > *b) {
        return Some(format!("time budget of {:.3} s exhausted", b.as_secs_f64()));
    }
    settings
        .max_work
        .filter(|&m| work + step.0.max(MIN_STEP_WORK) > m)
        .map(|m| format!("work budget of {m:.0} reference QP iterations exhausted"))
}

/// The least work an iteration is taken to need (one QP interior-point iteration of the
/// smallest meshes), so that a solve whose budget is spent does not start one.
const MIN_STEP_WORK: f64 = 0.05;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_next_iteration_starts_only_if_as_much_work_again_is_left() {
        let s = SqpSettings {
            max_work: Some(100.0),
            ..Default::default()
        };
        let (now, long) = (Instant::now(), Duration::from_secs(1));
        assert_eq!(budget_spent(&s, None, now, 60.0, (30.0, long)), None);
        let spent = budget_spent(&s, None, now, 80.0, (30.0, long)).expect("spent");
        assert!(spent.contains("100 reference QP iterations"), "{spent}");
        assert!(budget_spent(&s, None, now, 100.0, (0.0, long)).is_some());
    }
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
