//! How well a realtime session kept its pace, as the launcher saw it: whether the machine
//! held `speed` × wall time, as distinct from how well the guidance flew.
//!
//! - *Lag*: the plant's simulated time behind the pace it started at. With wall time w_i
//!   and simulated time t_i of each `Truth` received, the offset o_i = w_i · speed − t_i;
//!   the lag is o_i − min_{j ≤ i} o_j (a plant that never falls behind, and a bus that
//!   delivers at once, have lag 0).
//! - *Command latency*: for each `Command` received, the plant's newest simulated time minus
//!   the time of the step the command answers: how stale the commands the plant flies are,
//!   in simulated seconds.

use serde::Serialize;
use std::time::Instant;

/// The summary's `pacing` block.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PacingReport {
    pub speed: f64,
    /// Simulated over wall time of the whole flight.
    pub achieved_speed: f64,
    /// The largest lag [s of simulated time].
    pub max_lag_s: f64,
    pub command_latency_p50_s: f64,
    pub command_latency_p99_s: f64,
    pub command_latency_max_s: f64,
    /// Did the machine keep pace ([`PacingReport::KEPT_LAG_S`], [`PacingReport::KEPT_LATENCY_S`])?
    pub kept_pace: bool,
}

impl PacingReport {
    /// The largest lag that still counts as keeping pace [s of simulated time].
    pub const KEPT_LAG_S: f64 = 1.0;
    /// The p99 command latency that still counts as keeping pace [s of simulated time]: five
    /// control steps of 10 ms.
    pub const KEPT_LATENCY_S: f64 = 0.05;

    /// One line for a failure message or the printed summary.
    pub fn describe(&self) -> String {
        format!(
            "pacing at {}x: achieved {:.2}x, max lag {:.3} s, command latency p50 {:.3} s p99 {:.3} s max {:.3} s (simulated) — {}",
            self.speed,
            self.achieved_speed,
            self.max_lag_s,
            self.command_latency_p50_s,
            self.command_latency_p99_s,
            self.command_latency_max_s,
            if self.kept_pace {
                "the machine kept pace"
            } else {
                "the machine could NOT keep pace"
            }
        )
    }
}

/// Collects the pacing of one realtime session.
#[derive(Debug)]
pub struct Pacing {
    speed: f64,
    start: Instant,
    first_sim: Option<f64>,
    last_sim: f64,
    last_wall: f64,
    min_offset: f64,
    max_lag: f64,
    latencies: Vec<f64>,
}

impl Pacing {
    pub fn new(speed: f64) -> Self {
        Pacing {
            speed,
            start: Instant::now(),
            first_sim: None,
            last_sim: 0.0,
            last_wall: 0.0,
            min_offset: f64::INFINITY,
            max_lag: 0.0,
            latencies: Vec::new(),
        }
    }

    /// A `Truth` of simulated time `t` received now.
    pub fn truth(&mut self, t: f64) {
        self.truth_at(self.start.elapsed().as_secs_f64(), t);
    }

    fn truth_at(&mut self, wall_s: f64, t: f64) {
        self.first_sim.get_or_insert(t);
        let offset = wall_s * self.speed - t;
        self.min_offset = self.min_offset.min(offset);
        self.max_lag = self.max_lag.max(offset - self.min_offset);
        self.last_sim = t;
        self.last_wall = wall_s;
    }

    /// A `Command` answering the step of simulated time `t_step`, received now.
    pub fn command(&mut self, t_step: f64) {
        if self.first_sim.is_some() {
            self.latencies.push((self.last_sim - t_step).max(0.0));
        }
    }

    pub fn report(&self) -> PacingReport {
        let mut l = self.latencies.clone();
        l.sort_by(f64::total_cmp);
        let q = |p: f64| {
            if l.is_empty() {
                0.0
            } else {
                l[((l.len() - 1) as f64 * p).round() as usize]
            }
        };
        let flown = self.last_sim - self.first_sim.unwrap_or(0.0);
        // Wall time from the first Truth on (the first one fixes the offset).
        let wall = self.last_wall - (self.first_sim.unwrap_or(0.0) + self.min_offset) / self.speed;
        let achieved_speed = if wall > 0.0 { flown / wall } else { 0.0 };
        let (p99, max_lag) = (q(0.99), self.max_lag);
        PacingReport {
            speed: self.speed,
            achieved_speed,
            max_lag_s: max_lag,
            command_latency_p50_s: q(0.5),
            command_latency_p99_s: p99,
            command_latency_max_s: q(1.0),
            kept_pace: max_lag <= PacingReport::KEPT_LAG_S && p99 <= PacingReport::KEPT_LATENCY_S,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plant_on_pace_has_no_lag_and_a_stalled_one_has_the_stall() {
        let mut p = Pacing::new(5.0);
        // 5x: 0.01 s of flight every 2 ms of wall time, from a start 1 s after the launcher's.
        for k in 0..1000 {
            p.truth_at(1.0 + k as f64 * 0.002, k as f64 * 0.01);
            p.command(k as f64 * 0.01);
        }
        let r = p.report();
        assert!(r.max_lag_s < 1e-9, "{r:?}");
        assert!((r.achieved_speed - 5.0).abs() < 1e-6, "{r:?}");
        assert!(r.kept_pace && r.command_latency_max_s == 0.0, "{r:?}");
        // A stall of 0.5 s of wall time: 2.5 s of simulated time behind.
        p.truth_at(1.0 + 1000.0 * 0.002 + 0.5, 10.0);
        let r = p.report();
        assert!((r.max_lag_s - 2.5).abs() < 1e-9, "{r:?}");
        assert!(!r.kept_pace);
        assert!(
            r.describe().contains("could NOT keep pace"),
            "{}",
            r.describe()
        );
    }

    #[test]
    fn stale_commands_show_as_latency() {
        let mut p = Pacing::new(1.0);
        for k in 0..100 {
            p.truth_at(k as f64 * 0.01, k as f64 * 0.01);
            // Each command answers the step ten steps back.
            p.command((k as f64 - 10.0).max(0.0) * 0.01);
        }
        let r = p.report();
        assert!((r.command_latency_p99_s - 0.1).abs() < 1e-9, "{r:?}");
        assert!(!r.kept_pace);
    }
}
