//! What crosses the process boundary between ArduPilot SITL (through the C shim) and the observer
//! service, and the iceoryx2 services that carry it.
//!
//! - [`frame`]: one physics frame, published by SITL: the true state, what the autopilot's
//!   sensors and estimator read, and its publish stamp;
//! - [`residual`]: the observer's answer to one frame, published by the service, the fault
//!   classes its alarms name, and the raise and clear events of those alarms;
//! - [`services`]: the service names per SITL instance, their topics and sizes, and how both
//!   sides open them;
//! - [`rendezvous`]: who sleeps on an event, so that a publisher notifies only a sleeper;
//! - [`gap`]: a hole in what a subscriber kept;
//! - [`claim`]: one observer service per instance;
//! - [`departure`]: the last process of a setup removes what the setup kept;
//! - [`error`]: why the transport refused;
//! - [`sys`]: the clock both sides stamp with, and the other few C library calls, made safe.
//!
//! iceoryx2 checks a payload's type name, size and alignment when a port connects, not its field
//! layout, so every type carries an explicit versioned type name, and its size and field offsets
//! are pinned by tests here and by static assertions on the C side.

pub mod claim;
pub mod departure;
pub mod error;
pub mod frame;
pub mod gap;
pub mod rendezvous;
pub mod residual;
pub mod services;
pub mod sys;

pub use error::TransportError;
pub use frame::{Frame, FrameStamp};
pub use gap::Gap;
pub use residual::{
    Alarm, AlarmEvent, AlarmTest, EvidenceText, GROUND_TEXT_CHARS, GroundText, NO_SIGNAL,
    RejectReason, Residual, SIGNAL_NAMES, Status,
};
pub use services::{Alarms, Frames, Residuals, Topic, Transport};
