//! What the kit publishes on its router: a corrupt sample, a copy of the node's last
//! input, its own `Stop` (a flight it aborts).

use super::error::KitError;
use ascent_msgs::bus::BusError;
use ascent_msgs::codec::{encode, encoding_string};
use ascent_msgs::{Header, SessionAction, SessionControl};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use zenoh::Wait;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectionKind {
    Corrupt,
    Resend,
}

/// A sample the kit published.
#[derive(Debug, Clone)]
pub struct Injection {
    pub kind: InjectionKind,
    /// How many samples had arrived when it went out.
    pub index: usize,
    pub at: Instant,
    pub topic: String,
    pub payload: Vec<u8>,
}

/// Publishes on the kit's router, from any thread.
#[derive(Clone)]
pub struct Injector {
    pub zenoh: zenoh::Session,
    /// `ascent/<session>/`.
    pub prefix: String,
    /// What it published.
    pub done: Arc<Mutex<Vec<Injection>>>,
}

impl Injector {
    pub fn put(
        &self,
        kind: InjectionKind,
        index: usize,
        topic: &str,
        encoding: &str,
        payload: &[u8],
    ) -> Result<(), KitError> {
        let key = format!("{}{topic}", self.prefix);
        self.zenoh
            .put(key.clone(), payload.to_vec())
            .encoding(zenoh::bytes::Encoding::from(encoding.to_string()))
            .wait()
            .map_err(|source| {
                KitError::Bus(BusError::Zenoh {
                    action: format!("publish on {key}"),
                    source,
                })
            })?;
        self.done
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(Injection {
                kind,
                index,
                at: Instant::now(),
                topic: topic.to_string(),
                payload: payload.to_vec(),
            });
        Ok(())
    }

    /// The kit's own `Stop` (a flight it aborts), as the launcher would send it.
    pub fn stop(&self, reason: &str) -> Result<(), KitError> {
        let mut header = Header::new("launcher", 0.0);
        header.sequence = u64::from(u32::MAX);
        let msg = SessionControl {
            header,
            action: SessionAction::Stop {
                reason: reason.to_string(),
            },
        };
        let key = format!("{}session/control", self.prefix);
        self.zenoh
            .put(key.clone(), encode(&msg))
            .encoding(zenoh::bytes::Encoding::from(encoding_string::<
                SessionControl,
            >()))
            .wait()
            .map_err(|source| {
                KitError::Bus(BusError::Zenoh {
                    action: format!("publish on {key}"),
                    source,
                })
            })
    }
}
