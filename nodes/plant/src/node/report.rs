//! What the plant counts over the flight, and says of it in the log at its end.

use std::time::Instant;

#[derive(Debug, Default)]
pub struct Counts {
    /// Commands of other steps ignored, and non-finite ones refused.
    pub stale: u64,
    pub refused: u64,
    /// Wall time from Sensors(k) to Command(k), per lockstep step [µs].
    round_trips_us: Vec<f64>,
}

impl Counts {
    /// Command(k) came; Sensors(k) went out at `since`.
    pub fn round_trip(&mut self, since: Instant) {
        self.round_trips_us
            .push(since.elapsed().as_secs_f64() * 1e6);
    }

    /// The flight's counts in the log (the launcher and docs/results.md read the round
    /// trips' line).
    pub fn log(&mut self, reason: &str, steps: u64) {
        let (stale, refused) = (self.stale, self.refused);
        if stale > 0 || refused > 0 {
            tracing::info!(stale, refused, "commands ignored");
        }
        let round_trips_us = &mut self.round_trips_us;
        if !round_trips_us.is_empty() {
            // Wall time from Sensors(k) to Command(k): the bus loop's latency (and, at the
            // planning gate, the regenerations).
            round_trips_us.sort_by(f64::total_cmp);
            let q =
                |p: f64| round_trips_us[((round_trips_us.len() - 1) as f64 * p).round() as usize];
            tracing::info!(
                steps = round_trips_us.len(),
                p50_us = q(0.5).round(),
                p90_us = q(0.9).round(),
                p99_us = q(0.99).round(),
                total_s = round_trips_us.iter().sum::<f64>() * 1e-6,
                "Sensors → Command round trips"
            );
        }
        tracing::info!(%reason, steps, "flight over");
    }
}
