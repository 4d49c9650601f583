//! Why the shared-memory transport refused: the errors of [`crate::services`] and
//! [`crate::rendezvous`].

/// Why the transport could not be set up.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TransportError {
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node: {0}")]
    Node(String),
    /// A prefix or service name is not acceptable to iceoryx2.
    #[error("invalid iceoryx2 name {name:?}: {reason}")]
    Name {
        /// The offending name.
        name: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// The peer uses another version of the wire type (its type name, size or alignment differ).
    #[error(
        "service {service} carries another payload type than {expected}: the peer was built from another version"
    )]
    IncompatibleType {
        /// The service name.
        service: String,
        /// Our type name.
        expected: &'static str,
    },
    /// A service could not be opened or created.
    #[error("cannot open service {service}: {reason}")]
    Service {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// Waiting on an event, or looking for samples, failed.
    #[error("cannot wait on an iceoryx2 event: {0}")]
    Wait(String),
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("cannot create a {port} on {service}: {reason}")]
    Port {
        /// Which kind of port.
        port: &'static str,
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
}
