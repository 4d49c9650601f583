//! The wire services between ports in one process: what iceoryx2 refuses and keeps. The
//! cross-process paths (round trips, a killed peer) are tested through the C ABI in
//! `client-sitl-shim`. Each test uses its own iceoryx2 prefix.

use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use wire::services::ServiceNames;
use wire::{Residual, Transport, TransportError};

const INSTANCE: u32 = 0;

/// A prefix of this test process; the guard removes what iceoryx2 leaves under it.
struct Prefix(String);

impl Prefix {
    fn new(test: &str) -> Prefix {
        set_log_level(LogLevel::Error);
        Prefix(format!("wire{}{test}_", std::process::id()))
    }
}

impl Drop for Prefix {
    fn drop(&mut self) {
        wire::services::remove_setup_files(&self.0);
    }
}

#[test]
fn peer_of_another_type_version_is_refused() {
    /// The same layout under an older type name, as a peer built from an older release has it.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("sitl_observer::Frame@0")]
    struct OldFrame {
        bytes: [u64; 33],
    }
    let prefix = Prefix::new("ver");
    let p = prefix.0.clone();
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(p.as_bytes()).unwrap();
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceNames::for_instance(INSTANCE).frames;
    let _old = node
        .service_builder(&ServiceName::new(&name).unwrap())
        .publish_subscribe::<OldFrame>()
        .open_or_create()
        .unwrap();
    let t = Transport::new(Some(&p)).unwrap();
    match t.publisher(wire::Frames, INSTANCE) {
        Err(e @ TransportError::IncompatibleType { .. }) => {
            let message = e.to_string();
            assert!(
                message.contains("sitl_observer::Frame@2") && message.contains("another version"),
                "{message}"
            );
        }
        other => panic!("expected IncompatibleType, got {other:?}"),
    }
}

#[test]
fn late_subscriber_gets_the_latest_residual_at_once() {
    let prefix = Prefix::new("hist");
    let p = prefix.0.clone();
    let t = Transport::new(Some(&p)).unwrap();
    let publisher = t.publisher(wire::Residuals, INSTANCE).unwrap();
    for k in 1..=5 {
        publisher
            .send_copy(Residual::pending(INSTANCE, k, 0))
            .unwrap();
    }
    let late = Transport::new(Some(&p)).unwrap();
    let subscriber = late.subscriber(wire::Residuals, INSTANCE).unwrap();
    let mut got = Vec::new();
    let start = Instant::now();
    while got.is_empty() && start.elapsed() < Duration::from_secs(1) {
        publisher.update_connections().unwrap();
        while let Some(r) = subscriber.receive().unwrap() {
            got.push(r.frame_count);
        }
    }
    assert_eq!(
        got,
        vec![5],
        "a late subscriber gets exactly the latest residual"
    );
}

#[test]
fn sixteen_subscribers_each_get_every_residual() {
    let prefix = Prefix::new("sub16");
    let p = prefix.0.clone();
    let t = Transport::new(Some(&p)).unwrap();
    let publisher = t.publisher(wire::Residuals, INSTANCE).unwrap();
    let peers: Vec<Transport> = (0..16).map(|_| Transport::new(Some(&p)).unwrap()).collect();
    let subscribers: Vec<_> = peers
        .iter()
        .map(|t| t.subscriber(wire::Residuals, INSTANCE).unwrap())
        .collect();
    for k in 1..=20 {
        publisher
            .send_copy(Residual::pending(INSTANCE, k, 0))
            .unwrap();
    }
    for (i, s) in subscribers.iter().enumerate() {
        let mut got = Vec::new();
        while let Some(r) = s.receive().unwrap() {
            got.push(r.frame_count);
        }
        assert_eq!(got, (1..=20).collect::<Vec<u32>>(), "subscriber {i}");
    }
}
