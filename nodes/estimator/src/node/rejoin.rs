//! Rejoining (`--rejoin`, a restart by the launcher mid-flight): the new estimator starts
//! from nothing: no observer state, factors back to nominal, RLS re-identifying them. It
//! ignores the frames queued before its liveliness token, collects `--rejoin-window-s` of
//! frames, and initialises the observer at the last one with the path angle the altitude
//! and velocity imply (sin θ = Δh / (v̄ Δt) over the window) instead of the launch value.
//! Each frame of the window is answered with an `Initialising` estimate (the measured
//! values): the tracker holds its last command at those steps, and knows from them that the
//! estimator is back, so it waits for the first real estimate.

use super::messages::{initialising_estimate, path_angle_between};
use ascent_msgs::{Estimate, Sensors};

/// The initialisation window of a rejoining estimator.
#[derive(Debug, Clone)]
pub(super) struct Rejoin {
    window_s: f64,
    first: Option<Sensors>,
}

/// What a frame of the window gives.
pub(super) enum WindowFrame {
    /// Still in the window: answer with this estimate.
    Initialising(Estimate),
    /// The window is complete: start the observer at this path angle [rad], and estimate
    /// the frame. The first frame's time [s] is for the log.
    Complete { theta_rad: f64, since_s: f64 },
}

impl Rejoin {
    pub(super) fn new(window_s: f64) -> Self {
        Rejoin {
            window_s,
            first: None,
        }
    }

    pub(super) fn frame(&mut self, frame: &Sensors) -> WindowFrame {
        let first = self.first.get_or_insert_with(|| frame.clone());
        if frame.header.sim_time_s - first.header.sim_time_s + 1e-9 < self.window_s {
            WindowFrame::Initialising(initialising_estimate(first, frame))
        } else {
            WindowFrame::Complete {
                theta_rad: path_angle_between(first, frame),
                since_s: first.header.sim_time_s,
            }
        }
    }
}
