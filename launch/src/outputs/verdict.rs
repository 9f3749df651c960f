//! The verdict on a flight: did the mission succeed? A flight succeeds when it reached the
//! reference's final time, its terminal errors are within the launch file's `[success]`
//! bounds (the campaigns' 10 m, 1 m/s and 0.1° by default), its dynamic pressure stayed
//! within the vehicle's q_max, and it did not loop (the path angle stayed below
//! `max_path_angle_deg`, 120° by default: past the vertical for a moment is a climb that
//! recovers, past 120° the vehicle is going over the top).
//!
//! `ascent run` exits with [`MISSION_MISSED_EXIT`] when the flight ran but missed, so that a
//! script tells a failed ascent from a failed program (exit code 1).

use serde::{Deserialize, Serialize};
use std::fmt;

/// The exit code of `ascent run` for a flight that ran to its end but missed its mission.
pub const MISSION_MISSED_EXIT: u8 = 3;

/// `[success]` of a launch file.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SuccessBounds {
    /// |h − h_f| [m].
    pub altitude_m: f64,
    /// |v − Ma_f·a(h)| [m/s].
    pub velocity_mps: f64,
    /// |θ − θ_f| [°].
    pub path_angle_deg: f64,
    /// The largest path angle of a flight that did not loop [°].
    pub max_path_angle_deg: f64,
}

impl Default for SuccessBounds {
    fn default() -> Self {
        SuccessBounds {
            altitude_m: 10.0,
            velocity_mps: 1.0,
            path_angle_deg: 0.1,
            max_path_angle_deg: 120.0,
        }
    }
}

impl SuccessBounds {
    /// The key of the first bound that is not a positive number, with its value.
    pub fn invalid_key(&self) -> Option<(&'static str, f64)> {
        [
            ("altitude_m", self.altitude_m),
            ("velocity_mps", self.velocity_mps),
            ("path_angle_deg", self.path_angle_deg),
            ("max_path_angle_deg", self.max_path_angle_deg),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v > 0.0))
    }
}

/// One way a flight missed its mission.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "check", rename_all = "snake_case")]
pub enum Miss {
    NotCompleted {
        end_reason: String,
    },
    Altitude {
        error_m: f64,
        bound_m: f64,
    },
    Velocity {
        error_mps: f64,
        bound_mps: f64,
    },
    PathAngle {
        error_deg: f64,
        bound_deg: f64,
    },
    DynamicPressure {
        max_pa: f64,
        bound_pa: f64,
    },
    Looped {
        max_path_angle_deg: f64,
        bound_deg: f64,
    },
}

impl fmt::Display for Miss {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Miss::NotCompleted { end_reason } => write!(f, "not completed: {end_reason}"),
            Miss::Altitude { error_m, bound_m } => {
                write!(f, "|Δh| = {:.3} m > {bound_m} m", error_m.abs())
            }
            Miss::Velocity {
                error_mps,
                bound_mps,
            } => write!(f, "|Δv| = {:.3} m/s > {bound_mps} m/s", error_mps.abs()),
            Miss::PathAngle {
                error_deg,
                bound_deg,
            } => write!(f, "|Δθ| = {:.4}° > {bound_deg}°", error_deg.abs()),
            Miss::DynamicPressure { max_pa, bound_pa } => write!(
                f,
                "max dynamic pressure {:.1} kPa > q_max {:.1} kPa",
                max_pa / 1e3,
                bound_pa / 1e3
            ),
            Miss::Looped {
                max_path_angle_deg,
                bound_deg,
            } => write!(
                f,
                "looped: the path angle reached {max_path_angle_deg:.1}° (> {bound_deg}°)"
            ),
        }
    }
}

/// What a flight did, for its verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight<'a> {
    pub completed: bool,
    pub end_reason: &'a str,
    pub altitude_error_m: f64,
    pub velocity_error_mps: f64,
    pub path_angle_error_deg: f64,
    pub max_dynamic_pressure_pa: f64,
    pub max_path_angle_deg: f64,
}

/// The summary's `verdict`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    pub success: bool,
    /// Every bound the flight missed (empty on success).
    pub misses: Vec<Miss>,
    pub bounds: SuccessBounds,
    pub q_max_pa: f64,
}

impl Verdict {
    pub fn judge(flight: &Flight<'_>, bounds: &SuccessBounds, q_max_pa: f64) -> Verdict {
        let mut misses = Vec::new();
        if !flight.completed {
            misses.push(Miss::NotCompleted {
                end_reason: flight.end_reason.to_string(),
            });
        }
        // A NaN error is a miss: `!(x <= bound)`.
        if !(flight.altitude_error_m.abs() <= bounds.altitude_m) {
            misses.push(Miss::Altitude {
                error_m: flight.altitude_error_m,
                bound_m: bounds.altitude_m,
            });
        }
        if !(flight.velocity_error_mps.abs() <= bounds.velocity_mps) {
            misses.push(Miss::Velocity {
                error_mps: flight.velocity_error_mps,
                bound_mps: bounds.velocity_mps,
            });
        }
        if !(flight.path_angle_error_deg.abs() <= bounds.path_angle_deg) {
            misses.push(Miss::PathAngle {
                error_deg: flight.path_angle_error_deg,
                bound_deg: bounds.path_angle_deg,
            });
        }
        if !(flight.max_dynamic_pressure_pa <= q_max_pa) {
            misses.push(Miss::DynamicPressure {
                max_pa: flight.max_dynamic_pressure_pa,
                bound_pa: q_max_pa,
            });
        }
        if !(flight.max_path_angle_deg <= bounds.max_path_angle_deg) {
            misses.push(Miss::Looped {
                max_path_angle_deg: flight.max_path_angle_deg,
                bound_deg: bounds.max_path_angle_deg,
            });
        }
        Verdict {
            success: misses.is_empty(),
            misses,
            bounds: *bounds,
            q_max_pa,
        }
    }

    /// One line for the printed summary.
    pub fn describe(&self) -> String {
        if self.success {
            format!(
                "SUCCESS (within {} m, {} m/s, {}°; q ≤ {:.1} kPa; no loop)",
                self.bounds.altitude_m,
                self.bounds.velocity_mps,
                self.bounds.path_angle_deg,
                self.q_max_pa / 1e3
            )
        } else {
            let m: Vec<String> = self.misses.iter().map(|m| m.to_string()).collect();
            format!("MISSED: {}", m.join("; "))
        }
    }
}

/// The verdict on a flight of `launch`.
pub fn of_run(
    launch: &crate::launch_file::Launch,
    result: &crate::session::in_process::LoopResult,
) -> Verdict {
    let max_path_angle_deg = result
        .rows
        .iter()
        .map(|r| r.theta_deg)
        .fold(f64::NEG_INFINITY, f64::max);
    let e = &result.terminal_error;
    Verdict::judge(
        &Flight {
            completed: result.completed,
            end_reason: &result.ended,
            altitude_error_m: e.altitude_m,
            velocity_error_mps: e.velocity_mps,
            path_angle_error_deg: e.path_angle_deg,
            max_dynamic_pressure_pa: result.max_dynamic_pressure_pa,
            max_path_angle_deg,
        },
        &launch.spec.success,
        launch.vehicle.limits.q_max_pa,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flight() -> Flight<'static> {
        Flight {
            completed: true,
            end_reason: "reached the reference's final time",
            altitude_error_m: 0.04,
            velocity_error_mps: 0.02,
            path_angle_error_deg: -0.0001,
            max_dynamic_pressure_pa: 79_000.0,
            max_path_angle_deg: 85.9,
        }
    }

    #[test]
    fn a_flight_within_every_bound_succeeds() {
        let v = Verdict::judge(&flight(), &SuccessBounds::default(), 80_000.0);
        assert!(v.success, "{v:?}");
        assert!(v.describe().starts_with("SUCCESS"), "{}", v.describe());
    }

    #[test]
    fn each_missed_bound_is_named() {
        // The realtime (+,+,−) flight that looped: every bound missed.
        let f = Flight {
            completed: true,
            altitude_error_m: -38_765.0,
            velocity_error_mps: -2_218.0,
            path_angle_error_deg: 9_603.0,
            max_dynamic_pressure_pa: 95_000.0,
            max_path_angle_deg: 9_603.0,
            ..flight()
        };
        let v = Verdict::judge(&f, &SuccessBounds::default(), 80_000.0);
        assert!(!v.success);
        let text = v.describe();
        for part in [
            "|Δh| = 38765.000 m > 10 m",
            "|Δv|",
            "|Δθ|",
            "q_max 80.0 kPa",
            "looped",
        ] {
            assert!(text.contains(part), "{part}: {text}");
        }
        assert_eq!(v.misses.len(), 5);
        let nan = Flight {
            altitude_error_m: f64::NAN,
            ..flight()
        };
        assert!(!Verdict::judge(&nan, &SuccessBounds::default(), 80_000.0).success);
        let cut = Flight {
            completed: false,
            end_reason: "tracker lost",
            ..flight()
        };
        let v = Verdict::judge(&cut, &SuccessBounds::default(), 80_000.0);
        assert_eq!(
            v.misses,
            [Miss::NotCompleted {
                end_reason: "tracker lost".into()
            }]
        );
    }

    #[test]
    fn bounds_must_be_positive() {
        assert_eq!(SuccessBounds::default().invalid_key(), None);
        let b = SuccessBounds {
            velocity_mps: 0.0,
            ..Default::default()
        };
        assert_eq!(b.invalid_key(), Some(("velocity_mps", 0.0)));
    }
}
