//! A work limit that can fall while a solve runs: raced regenerations share the least work
//! one of them finished with (`horizon::race`), and the others stop once they have spent
//! as much, between SQP iterations or inside a QP (Clarabel's termination callback).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The least work, in reference QP iterations, that one of several raced solves finished
/// with; +∞ until one has.
#[derive(Debug)]
pub struct SharedLimit(AtomicU64);

impl SharedLimit {
    pub fn new() -> Arc<SharedLimit> {
        Arc::new(SharedLimit(AtomicU64::new(f64::INFINITY.to_bits())))
    }

    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Acquire))
    }

    /// Lower the limit to `work` (if it is lower): the bits of non-negative floats are
    /// ordered as the floats are.
    pub fn lower(&self, work: f64) {
        self.0.fetch_min(work.max(0.0).to_bits(), Ordering::AcqRel);
    }
}

/// A solve's view of a [`SharedLimit`]: the work spent before the solve started counts.
#[derive(Debug, Clone)]
pub struct Ceiling {
    limit: Arc<SharedLimit>,
    spent: f64,
}

impl Ceiling {
    pub fn new(limit: Arc<SharedLimit>, spent: f64) -> Ceiling {
        Ceiling { limit, spent }
    }

    /// Whether `work` more than was spent before reaches the limit.
    pub fn reached(&self, work: f64) -> bool {
        self.spent + work >= self.limit.get()
    }

    /// The same limit, with `work` more spent before.
    pub fn after(&self, work: f64) -> Ceiling {
        Ceiling {
            limit: self.limit.clone(),
            spent: self.spent + work,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limit_only_falls_and_a_ceiling_counts_the_work_before_it() {
        let limit = SharedLimit::new();
        let c = Ceiling::new(limit.clone(), 100.0);
        assert!(!c.reached(1e9), "no limit until a solve finished");
        limit.lower(150.0);
        limit.lower(200.0);
        assert_eq!(limit.get(), 150.0);
        assert!(!c.reached(49.0));
        assert!(c.reached(50.0));
        assert!(c.after(40.0).reached(10.0));
    }
}
