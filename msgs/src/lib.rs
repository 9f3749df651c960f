//! The bus contract of the ascent guidance system: message types, key
//! expressions, the wire codec, and typed publish/subscribe helpers over a
//! Zenoh session. An outside Rust node depends on this crate alone; a node in
//! another language implements `WIRE.md`.
//!
//! Units are SI, in the field names (`altitude_m`, `velocity_mps`); angles in
//! radians (`_rad`). Equation numbers refer to Tang et al. (2021).
//!
//! ```no_run
//! use std::time::Duration;
//! use ascent_msgs::bus::Mode;
//! use ascent_msgs::*;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let config = BusConfig::new(SessionName::new("s1")?)
//!     .mode(Mode::Client)
//!     .connect("tcp/127.0.0.1:7447");
//! let bus = Bus::connect(config)?;
//! let _alive = bus.declare_alive(&NodeName::new("tracker")?)?;
//! let sensors = bus.subscriber::<Sensors>(Topic::PlantSensors)?;
//! let mut commands = bus.publisher::<Command>(Topic::TrackerCommand)?;
//! while let Some(s) = sensors.recv_timeout(Duration::from_secs(1))? {
//!     commands.put(Command {
//!         header: Header::new("tracker", s.header.sim_time_s),
//!         step: s.step,
//!         throttle: 0.8,
//!         alpha_rad: 0.03,
//!         status: TrackerStatus::NoReference,
//!     })?;
//! }
//! # Ok(())
//! # }
//! ```

/// Implements [`Message`] for a type with a `header` field: the header is
/// checked first, then `$body` with `$m` bound to the message and `$c` to a
/// `Check` for the type.
macro_rules! message {
    ($ty:ident, $name:literal, |$m:ident, $c:ident| $body:block) => {
        impl $crate::header::Message for $ty {
            const TYPE_NAME: &'static str = $name;

            fn header(&self) -> &$crate::header::Header {
                &self.header
            }

            fn header_mut(&mut self) -> &mut $crate::header::Header {
                &mut self.header
            }

            fn validate(&self) -> Result<(), $crate::error::MsgError> {
                let $m = self;
                let $c = $crate::header::Check::new($name);
                $c.header(&$m.header)?;
                $body
            }
        }
    };
}
pub(crate) use message;

pub mod acl;
pub mod bus;
mod campaign;
pub mod codec;
mod command;
mod error;
mod estimation;
mod header;
pub mod keys;
pub mod node;
mod reference;
mod sensing;
mod session;

pub use bus::{Bus, BusConfig, BusError, TypedPublisher, TypedSubscriber};
pub use campaign::{
    CampaignCase, CaseAck, CaseMode, CaseOutcome, CaseResult, ErrorBudget, TerminalErrors,
    COORDINATOR,
};
pub use command::{Command, TrackerStatus};
pub use error::MsgError;
pub use estimation::{Estimate, EstimatorStatus, ModelFactors};
pub use header::{Header, Message, SCHEMA_VERSION};
pub use keys::{NodeName, SessionName, Topic};
pub use reference::{PlanOutcome, PlannerStatus, Reference, SolveAttempt, SolveStage};
pub use sensing::{Sensors, Truth};
pub use session::{NodeState, NodeStatus, PlantDone, SessionAction, SessionControl};
