//! Fault injection (`--drop-sensors F`): the share F of the Sensors frames is lost on
//! receipt, frame k when a hash of (`--fault-seed`, k) falls below F, so the same frames in
//! every run. In lockstep only a frame's first copy is lost (the plant sends it again), in
//! realtime every copy.

use ascent_msgs::Sensors;

/// Is frame `step` one of the `share` dropped by the fault injection with `seed`?
/// (splitmix64 of seed and step, as a fraction of 2^64.)
pub fn dropped_by_fault(seed: u64, step: u64, share: f64) -> bool {
    if share <= 0.0 {
        return false;
    }
    let mut z = seed ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z as f64) < share * (u64::MAX as f64)
}

/// The frames lost on receipt, and how many were.
#[derive(Debug, Clone)]
pub(super) struct SensorFaults {
    share: f64,
    seed: u64,
    realtime: bool,
    /// The step of the last frame lost, whose copies are not lost in lockstep.
    lost_once: Option<u64>,
    pub(super) dropped: u64,
}

impl SensorFaults {
    pub(super) fn new(share: f64, seed: u64, realtime: bool) -> Self {
        SensorFaults {
            share,
            seed,
            realtime,
            lost_once: None,
            dropped: 0,
        }
    }

    /// Is this copy of the frame lost?
    pub(super) fn lost(&mut self, s: &Sensors) -> bool {
        if dropped_by_fault(self.seed, s.step, self.share)
            && (self.realtime || self.lost_once != Some(s.step))
        {
            self.lost_once = Some(s.step);
            self.dropped += 1;
            return true;
        }
        false
    }
}
