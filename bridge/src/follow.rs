//! The iceoryx2 side: every followed instance's residuals and alarm events, drained on the
//! bridge's thread from one node; the newest residual of each instance is kept (the ground
//! station is sent a sample of them), every event in order, and the residuals the bridge's queue
//! dropped are counted from the gaps in `frame_count`.

use std::time::Instant;

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use wire::{AlarmEvent, Alarms, Residual, Residuals, Transport};

use crate::BridgeError;

/// One followed instance.
pub struct Followed {
    /// The SITL instance.
    pub instance: u32,
    residuals: Subscriber<ipc::Service, Residual, ()>,
    alarms: Subscriber<ipc::Service, AlarmEvent, ()>,
    /// The newest residual, if any came.
    pub latest: Option<Residual>,
    /// Whether `latest` came after it was last taken ([`Followed::take_fresh`]).
    fresh: bool,
    /// When the newest residual came.
    pub heard: Option<Instant>,
    /// Residuals received.
    pub received: u64,
    /// Residuals this bridge never saw (gaps in `frame_count`).
    pub lost: u64,
}

impl Followed {
    /// The newest residual, if one came since the last call.
    pub fn take_fresh(&mut self) -> Option<Residual> {
        std::mem::take(&mut self.fresh)
            .then_some(self.latest)
            .flatten()
    }
}

/// Every followed instance, on one node.
pub struct Follow {
    /// The instances, in the order given.
    pub vehicles: Vec<Followed>,
    _transport: Transport,
}

impl Follow {
    /// Subscribes to the residuals and alarm events of each of `instances` on the setup `prefix`.
    pub fn open(prefix: Option<&str>, instances: &[u32]) -> Result<Follow, BridgeError> {
        let transport = Transport::new(prefix)?;
        transport.clean_up_dead_peers();
        let vehicles = instances
            .iter()
            .map(|&instance| {
                Ok(Followed {
                    instance,
                    residuals: transport.subscriber(Residuals, instance)?,
                    alarms: transport.subscriber(Alarms, instance)?,
                    latest: None,
                    fresh: false,
                    heard: None,
                    received: 0,
                    lost: 0,
                })
            })
            .collect::<Result<_, BridgeError>>()?;
        Ok(Follow {
            vehicles,
            _transport: transport,
        })
    }

    /// Takes whatever arrived: each instance's newest residual, and its alarm events (with the
    /// index of their vehicle) into `events`, in order.
    pub fn drain(&mut self, events: &mut Vec<(usize, AlarmEvent)>) -> Result<(), BridgeError> {
        let receive = |e| BridgeError::Receive(format!("{e:?}"));
        for (k, v) in self.vehicles.iter_mut().enumerate() {
            while let Some(sample) = v.residuals.receive().map_err(receive)? {
                if let Some(last) = v.latest
                    && sample.frame_count > last.frame_count.saturating_add(1)
                    && sample.link == last.link
                {
                    v.lost += u64::from(sample.frame_count - last.frame_count - 1);
                }
                v.latest = Some(*sample);
                v.fresh = true;
                v.received += 1;
                v.heard = Some(Instant::now());
            }
            while let Some(event) = v.alarms.receive().map_err(receive)? {
                events.push((k, *event));
            }
        }
        Ok(())
    }
}
