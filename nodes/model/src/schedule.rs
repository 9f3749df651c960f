//! When regenerations happen: the schedule the planner, the tracker's lockstep gate and
//! in-process sessions all follow, so they agree on every t_r.
//!
//! Regeneration n is planned from the first control step at or after its nominal time
//! (an optional early first one, then every T_r) and takes effect d later.

use crate::SettingError;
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
    /// (docs/numerics.md). `None`: periodic only.
    #[serde(default)]
    pub first_s: Option<f64>,
}

impl Schedule {
    /// The schedule of a node's `--period-s`, `--delay-s` and `--first-s` (planner and
    /// tracker alike): `None` for a period of 0 (the off-board reference only), else the
    /// checked schedule. The error carries the field's key.
    pub fn from_options(
        period_s: f64,
        delay_s: f64,
        first_s: Option<f64>,
    ) -> Result<Option<Self>, SettingError> {
        if period_s == 0.0 {
            return Ok(None);
        }
        let s = Schedule {
            period_s,
            delay_s,
            first_s,
        };
        s.validate().map(|()| Some(s))
    }

    /// The error carries the field's key (as in a launch file's `[guidance]`).
    pub fn validate(&self) -> Result<(), SettingError> {
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(SettingError::new(
                "period_s",
                format!("must be > 0 (0: no regeneration), found {}", self.period_s),
            ));
        }
        if !(self.delay_s.is_finite() && self.delay_s >= 0.0) {
            return Err(SettingError::new(
                "delay_s",
                format!("must be >= 0, found {}", self.delay_s),
            ));
        }
        if let Some(f) = self.first_s {
            if !(f.is_finite() && f > 0.0 && f < self.period_s) {
                return Err(SettingError::new(
                    "first_s",
                    format!("must be in (0, period_s), found {f}"),
                ));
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

    /// The request number of the regeneration due at `due` (a time of the schedule): 1 for the
    /// first, 2 for the next… Request 0 is the off-board reference. The planner, the tracker's
    /// gate and the records number regenerations so, also across a restarted node.
    pub fn request_of(&self, due: f64) -> u64 {
        let k = (due / self.period_s + 1e-9).floor().max(0.0) as u64;
        match self.first_s {
            Some(f) if (due - f).abs() < 1e-9 => 1,
            Some(_) => k + 1,
            None => k,
        }
    }

    /// The first regeneration a node that joins mid-flight can plan, when the first step it
    /// sees is at `t` (steps `step_s` apart): the first due time after the previous step, so
    /// that a regeneration due exactly within (t − step_s, t] is not lost.
    pub fn first_due_on_joining(&self, t: f64, step_s: f64) -> f64 {
        let before = t - step_s;
        match self.first_s {
            Some(f) if before + 1e-9 < f => f,
            _ if before < 0.0 => self.next_after(None),
            _ => self.next_after(Some(before)),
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
        // Request numbers: the early one is 1, then 5 s is 2, 10 s is 3.
        assert_eq!(s.request_of(1.0), 1);
        assert_eq!(s.request_of(5.0), 2);
        assert_eq!(s.request_of(10.0), 3);
        let p = Schedule { first_s: None, ..s };
        assert_eq!(p.request_of(5.0), 1);
        assert_eq!(p.request_of(20.0), 4);
        // Joining: a step at 20.004 (steps 0.01 apart) may still plan the one due at 20.
        assert_eq!(p.first_due_on_joining(20.004, 0.01), 20.0);
        assert_eq!(p.first_due_on_joining(20.0, 0.01), 20.0);
        assert_eq!(p.first_due_on_joining(20.011, 0.01), 25.0);
        assert_eq!(s.first_due_on_joining(0.5, 0.01), 1.0);
        assert!(!Schedule::is_due(4.99, 5.0));
        assert!(Schedule {
            first_s: Some(6.0),
            ..s
        }
        .validate()
        .is_err());
    }

    #[test]
    fn the_error_carries_the_key() {
        let s = Schedule {
            period_s: 5.0,
            delay_s: 1.0,
            first_s: None,
        };
        assert_eq!(s.validate(), Ok(()));
        let key = |s: Schedule| s.validate().unwrap_err().key;
        assert_eq!(key(Schedule { period_s: 0.0, ..s }), "period_s");
        assert_eq!(key(Schedule { delay_s: -1.0, ..s }), "delay_s");
        assert_eq!(
            key(Schedule {
                first_s: Some(6.0),
                ..s
            }),
            "first_s"
        );
    }

    #[test]
    fn a_nodes_options_give_no_schedule_at_period_zero_and_refuse_the_rest_by_key() {
        assert_eq!(Schedule::from_options(0.0, 1.0, None), Ok(None));
        let s = Schedule::from_options(5.0, 1.0, Some(1.0))
            .unwrap()
            .unwrap();
        assert_eq!((s.period_s, s.delay_s, s.first_s), (5.0, 1.0, Some(1.0)));
        let key = |p: f64, d: f64, f: Option<f64>| Schedule::from_options(p, d, f).unwrap_err().key;
        assert_eq!(key(-5.0, 1.0, None), "period_s");
        assert_eq!(key(f64::NAN, 1.0, None), "period_s");
        assert_eq!(key(5.0, f64::INFINITY, None), "delay_s");
        assert_eq!(key(5.0, 1.0, Some(5.0)), "first_s");
    }
}
