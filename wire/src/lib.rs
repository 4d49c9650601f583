//! What crosses the process boundary between ArduPilot SITL (through the C shim) and the observer
//! service, and the iceoryx2 services that carry it.
//!
//! - [`frame`]: one physics frame, published by SITL: the true state, what the autopilot's
//!   sensors and estimator read, and its publish stamp;
//! - [`residual`]: the observer's answer to one frame, published by the service, and the raise
//!   and clear events of its alarms;
//! - [`services`]: the service names per SITL instance, their sizes, and how both sides open them;
//! - [`rendezvous`]: who sleeps on an event, so that a publisher notifies only a sleeper;
//! - [`claim`]: one observer service per instance;
//! - [`clock`]: the clock both sides stamp with.
//!
//! iceoryx2 checks a payload's type name, size and alignment when a port connects, not its field
//! layout, so every type carries an explicit versioned type name, and its size and field offsets
//! are pinned by tests here and by static assertions on the C side.

pub mod claim;
pub mod clock;
pub mod frame;
pub mod rendezvous;
pub mod residual;
pub mod services;

pub use frame::{Frame, FrameStamp};
pub use residual::{Alarm, AlarmEvent, RejectReason, Residual, Status};
pub use services::{Transport, TransportError};
