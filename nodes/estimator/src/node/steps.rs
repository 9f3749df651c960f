//! The estimator's steps: a frame answered (the frames missed coasted through, the
//! observer's update, its messages), and the rejoin window's frames.

use super::rejoin::WindowFrame;
use super::{applied_command, measurement, messages, EstimatorNode, StepError};
use ascent_msgs::Sensors;
use ascent_runtime::Outbox;

impl EstimatorNode {
    /// Answer frame k: rejoining, within the initialisation window; otherwise the observer's
    /// update and its `ModelFactors` and `Estimate`.
    pub(super) fn answer(&mut self, frame: &Sensors, out: &mut Outbox) -> Result<(), StepError> {
        if self.rejoin.is_some() && !self.initialise(frame, out)? {
            return Ok(());
        }
        let k = frame.step;
        // The command held over [t_{k−1}, t_k] is the one the frame's overloads were
        // measured under, as the frame reports it (actuator feedback). Frames that never
        // arrived are coasted through with the last one known.
        let u = (k > 0).then(|| applied_command(frame));
        for _ in self.next_k..k {
            self.est
                .update(&self.vehicle, None, self.last_u.as_ref().or(u.as_ref()));
            self.coasted += 1;
        }
        self.last_u = u;
        let y = measurement(frame);
        if let Some(o) = self.est.update(&self.vehicle, Some(&y), u.as_ref()) {
            let (f, e) = messages(k, frame.header.sim_time_s, &o);
            out.put(&self.factors, f)?;
            out.put(&self.estimates, e)?;
        } else {
            tracing::warn!(k, "no valid frame yet; nothing published");
        }
        self.next_k = k + 1;
        Ok(())
    }

    /// Rejoining: answer the window's frames, then start the observer at its last one.
    /// Whether the observer has started (and so `frame` is to be estimated).
    fn initialise(&mut self, frame: &Sensors, out: &mut Outbox) -> Result<bool, StepError> {
        let Some(rejoin) = self.rejoin.as_mut() else {
            return Ok(true);
        };
        match rejoin.frame(frame) {
            WindowFrame::Initialising(estimate) => {
                out.put(&self.estimates, estimate)?;
                self.next_k = frame.step + 1;
                Ok(false)
            }
            WindowFrame::Complete { theta_rad, since_s } => {
                tracing::warn!(
                    t = frame.header.sim_time_s,
                    theta_deg = theta_rad.to_degrees(),
                    "rejoined: observer initialised from the frames since t = {since_s:.2} s"
                );
                let mut settings = self.cfg.settings();
                settings.initial_path_angle_rad = theta_rad;
                self.est = crate::Estimator::new(settings)?;
                self.rejoin = None;
                self.next_k = frame.step;
                Ok(true)
            }
        }
    }
}
