//! What crossed the kit's router: every sample on `ascent/<session>/**`, in the order it
//! arrived, with its bytes and encoding (the launcher's record dedups and sorts; the
//! checks need the arrival order and every copy).

use super::error::KitError;
use super::roles::RoleKeys;
use ascent_msgs::bus::{Bus, BusError};
use ascent_msgs::codec::decode;
use ascent_msgs::Message;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;
use zenoh::Wait;

/// One sample as it arrived.
#[derive(Debug, Clone)]
pub struct Seen {
    pub at: Instant,
    /// The key without `ascent/<session>/`, e.g. `plant/sensors`.
    pub topic: String,
    pub encoding: String,
    pub payload: Vec<u8>,
}

/// The samples seen so far, shared with the subscriber's callback.
#[derive(Debug, Clone, Default)]
pub struct Observed(Arc<Mutex<Vec<Seen>>>);

impl Observed {
    pub fn lock(&self) -> MutexGuard<'_, Vec<Seen>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn len(&self) -> usize {
        self.lock().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// How many samples arrived on `topic`.
    pub fn count(&self, topic: &str) -> usize {
        self.lock().iter().filter(|s| s.topic == topic).count()
    }

    /// The last sample on `topic`, with its index.
    pub fn last_on(&self, topic: &str) -> Option<(usize, Seen)> {
        self.lock()
            .iter()
            .enumerate()
            .rev()
            .find(|(_, s)| s.topic == topic)
            .map(|(i, s)| (i, s.clone()))
    }
}

/// The kit's subscriber to every key of the session.
pub struct Observer {
    pub seen: Observed,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Observer {
    pub fn start(bus: &Bus) -> Result<Self, KitError> {
        let seen = Observed::default();
        let prefix = format!("ascent/{}/", bus.session_name());
        let key = format!("{prefix}**");
        let shared = seen.clone();
        let subscriber = bus
            .zenoh()
            .declare_subscriber(key.clone())
            .callback(move |s: zenoh::sample::Sample| {
                let full = s.key_expr().as_str();
                let topic = full.strip_prefix(&prefix).unwrap_or(full).to_string();
                shared.lock().push(Seen {
                    at: Instant::now(),
                    topic,
                    encoding: s.encoding().to_string(),
                    payload: s.payload().to_bytes().into_owned(),
                });
            })
            .wait()
            .map_err(|source| {
                KitError::Bus(BusError::Zenoh {
                    action: format!("subscribe to {key}"),
                    source,
                })
            })?;
        Ok(Observer {
            seen,
            _subscriber: subscriber,
        })
    }
}

/// A decoded message with where it arrived (its index in the samples).
#[derive(Debug, Clone)]
pub struct Arrived<M> {
    pub index: usize,
    pub at: Instant,
    pub msg: M,
    pub payload: Vec<u8>,
}

/// The messages on `topic` that decode as `M`, first copies only (a retransmission is the
/// same bytes), in arrival order.
pub fn first_copies<M: Message>(seen: &[Seen], topic: &str) -> Vec<Arrived<M>> {
    let mut out: Vec<Arrived<M>> = Vec::new();
    for (index, s) in seen.iter().enumerate().filter(|(_, s)| s.topic == topic) {
        if out.iter().any(|a| a.payload == s.payload) {
            continue;
        }
        if let Ok(msg) = decode::<M>(&s.payload) {
            out.push(Arrived {
                index,
                at: s.at,
                msg,
                payload: s.payload.clone(),
            });
        }
    }
    out
}

/// A sample on one of the role's outputs after `index` that is no copy of an earlier one.
pub fn new_output_after(seen: &[Seen], keys: &RoleKeys, index: usize) -> bool {
    seen.iter().enumerate().skip(index + 1).any(|(i, s)| {
        keys.is_output(&s.topic)
            && !seen[..i]
                .iter()
                .any(|e| e.topic == s.topic && e.payload == s.payload)
    })
}

/// The first sample on one of the role's outputs at or after `index` whose bytes are those
/// of a sample of the same key before `index`: the node's answer, sent again.
pub fn copy_after<'a>(seen: &'a [Seen], keys: &RoleKeys, index: usize) -> Option<&'a Seen> {
    let (before, after) = seen.split_at(index.min(seen.len()));
    after.iter().find(|s| {
        keys.is_output(&s.topic)
            && before
                .iter()
                .any(|e| e.topic == s.topic && e.payload == s.payload)
    })
}
