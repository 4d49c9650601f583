//! `sitl-observer-bridge`: the host's residuals and alarm events beyond the host. It follows
//! every listed instance on iceoryx2 as any subscriber does ([`follow`]): a bridge that falls
//! behind loses residuals from its own queue, counted, and never slows the service or SITL. It
//! sends them on to a ground station over MAVLink ([`ground`]: Mission Planner, QGroundControl,
//! MAVProxy), at addresses as MAVProxy writes them ([`address`]).

pub mod address;
pub mod follow;
pub mod ground;

/// Why the bridge cannot run, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The shared-memory transport refused.
    #[error(transparent)]
    Transport(#[from] wire::TransportError),
    /// Receiving from a service failed.
    #[error("cannot receive from the observer service: {0}")]
    Receive(String),
    /// The MAVLink connection cannot be made.
    #[error("cannot open the MAVLink connection {address}: {reason}")]
    Connect {
        /// The address asked for.
        address: String,
        /// What the system said.
        reason: String,
    },
}
