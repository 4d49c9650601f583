//! `sitl-observer-bridge`: the host's residuals and alarm events beyond the host. It follows
//! every listed instance on iceoryx2 as any subscriber does ([`follow`]): a bridge that falls
//! behind loses residuals from its own queue, counted, and never slows the service or SITL. It
//! hands them to each destination asked for, one module each behind one trait
//! ([`follow::Destination`]): a ground station over MAVLink
//! ([`ground`]: Mission Planner, QGroundControl, MAVProxy, at addresses as MAVProxy writes them,
//! [`address`]), and viewers on other machines over zenoh ([`publish`], with the streams' keys in
//! [`session`] and their bytes in [`payload`]). On a viewer's machine, [`mirror`] takes those
//! streams back onto that machine's iceoryx2, where `watch` and `dashboard` read them as they
//! read a local service.

pub mod address;
pub mod follow;
pub mod ground;
pub mod mirror;
pub mod payload;
pub mod publish;
pub mod session;

use std::time::Duration;

/// How long without a residual before a vehicle's observer is said to stand by.
pub const SILENCE: Duration = Duration::from_secs(2);

/// Why the bridge cannot run, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The shared-memory transport refused.
    #[error(transparent)]
    Transport(#[from] wire::TransportError),
    /// Receiving from a service failed.
    #[error("cannot receive from the observer service: {0}")]
    Receive(String),
    /// Publishing on the viewer's iceoryx2 failed.
    #[error("cannot publish on this host's iceoryx2: {0}")]
    Publish(String),
    /// The MAVLink connection cannot be made.
    #[error("cannot open the MAVLink connection {address}: {reason}")]
    Connect {
        /// The address asked for.
        address: String,
        /// What the system said.
        reason: String,
    },
    /// zenoh refused (an endpoint taken, a session that cannot open, a key not declared).
    #[error("zenoh: {0}")]
    Zenoh(String),
}
