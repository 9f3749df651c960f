//! When regenerations happen: the schedule the planner, the tracker's lockstep gate and
//! in-process sessions all follow, so they agree on every t_r.
//!
//! Regeneration n is planned from the first control step at or after its nominal time
//! (an optional early first one, then every T_r) and takes effect d later.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// T_r [s].
    pub period_s: f64,
    /// Planning delay d [s]: the reference planned from t_r applies from t_r + d.
    pub delay_s: f64,
    /// An early first regeneration at this time [s], before the periodic ones. The
    /// off-board plan is made with the nominal model; under a large bias, waiting T_r for the
    /// first correction can leave a state from which the ascent is no longer feasible
    /// (NUMERICS-NOTES). `None`: periodic only.
    #[serde(default)]
    pub first_s: Option<f64>,
}

impl Schedule {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(format!("period_s must be > 0, found {}", self.period_s));
        }
        if !(self.delay_s.is_finite() && self.delay_s >= 0.0) {
            return Err(format!("delay_s must be >= 0, found {}", self.delay_s));
        }
        if let Some(f) = self.first_s {
            if !(f.is_finite() && f > 0.0 && f < self.period_s) {
                return Err(format!("first_s must be in (0, period_s), found {f}"));
            }
        }
        Ok(())
    }

    /// The nominal time of the regeneration after one planned at `t` (the first one when
    /// `t` is `None`).
    pub fn next_after(&self, t: Option<f64>) -> f64 {
        match (t, self.first_s) {
            (None, Some(f)) => f,
            (None, None) => self.period_s,
            (Some(t), _) => ((t / self.period_s + 1e-9).floor() + 1.0) * self.period_s,
        }
    }

    /// Is a step at `t` the one at which a regeneration due at `due` is planned?
    pub fn is_due(t: f64, due: f64) -> bool {
        t + 1e-9 >= due
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn schedule_early_then_periodic() {
        let s = Schedule {
            period_s: 5.0,
            delay_s: 1.0,
            first_s: Some(1.0),
        };
        assert_eq!(s.next_after(None), 1.0);
        assert_eq!(s.next_after(Some(1.0)), 5.0);
        assert_eq!(s.next_after(Some(5.0)), 10.0);
        // A step a little late (t_r = 5.004) still leads to 10, not 15.
        assert_eq!(s.next_after(Some(5.004)), 10.0);
        assert!(Schedule::is_due(4.999_999_999_9, 5.0));
        assert!(!Schedule::is_due(4.99, 5.0));
        assert!(Schedule {
            first_s: Some(6.0),
            ..s
        }
        .validate()
        .is_err());
    }
}
