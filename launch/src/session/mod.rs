//! Flying a session: over the bus ([`bus`], the scripted open-loop [`scripted`]) with the
//! setup they share ([`setup`]), or with the libraries in one process ([`in_process`]).
//! The rest is what a bus session is made of: node processes ([`supervisor`]), the
//! standalone router, TLS certificates, the realtime pacing report and fault injection.

pub mod bus;
pub mod faults;
pub mod in_process;
pub mod pacing;
pub mod router;
pub mod scripted;
pub mod setup;
pub mod supervisor;
pub mod tls;
