//! The iceoryx2 side: every followed instance's residuals and alarm events, drained on the
//! bridge's thread from one node and handed, each in order, to every [`Destination`]; the residuals
//! the bridge's queue dropped are counted from the gaps in `frame_count`, and whether the
//! instance's service still publishes is asked twice a second.

use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use wire::{AlarmEvent, Alarms, Residual, Residuals, Transport};

use crate::BridgeError;

/// How often the bridge asks whether each instance's service still publishes.
const PRESENCE: Duration = Duration::from_millis(500);

/// Where the bridge sends what it follows. Each call comes from the bridge's one thread, between
/// two drains of the host's queues.
pub trait Destination {
    /// Each residual of followed vehicle `k`, in order.
    fn residual(&mut self, k: usize, residual: &Residual);
    /// Each alarm event of followed vehicle `k`, in order.
    fn event(&mut self, k: usize, event: &AlarmEvent);
    /// After each drain: what is due by `now` (a heartbeat, a rate's sample, a summary).
    fn tick(&mut self, now: Instant, vehicles: &[Followed]);
    /// What it sent, for the line the bridge prints when it stops.
    fn report(&self) -> String;
}

/// The frames of one run of residuals, in order: what a subscriber never saw is a gap in
/// `frame_count` between two residuals of the same link.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sequence {
    /// The newest residual's frame and link, if any came.
    last: Option<(u32, u64)>,
}

impl Sequence {
    /// The frames missed between the newest residual and `r`, which becomes the newest.
    pub fn missed_before(&mut self, r: &Residual) -> u64 {
        let missed = match self.last {
            Some((frame, link)) if r.frame_count > frame.saturating_add(1) && r.link == link => {
                u64::from(r.frame_count - frame - 1)
            }
            _ => 0,
        };
        self.last = Some((r.frame_count, r.link));
        missed
    }
}

/// One followed instance.
pub struct Followed {
    /// The SITL instance.
    pub instance: u32,
    residuals: Subscriber<ipc::Service, Residual, ()>,
    alarms: Subscriber<ipc::Service, AlarmEvent, ()>,
    sequence: Sequence,
    /// When the newest residual came.
    pub heard: Option<Instant>,
    /// Whether the instance's service publishes residuals, as last asked.
    pub publishing: bool,
    /// Residuals received.
    pub received: u64,
    /// Residuals this bridge never saw (gaps in `frame_count`).
    pub lost: u64,
}

/// Every followed instance, on one node.
pub struct Follow {
    /// The instances, in the order given.
    pub vehicles: Vec<Followed>,
    transport: Transport,
    asked: Option<Instant>,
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
                    sequence: Sequence::default(),
                    heard: None,
                    publishing: false,
                    received: 0,
                    lost: 0,
                })
            })
            .collect::<Result<_, BridgeError>>()?;
        Ok(Follow {
            vehicles,
            transport,
            asked: None,
        })
    }

    /// Hands whatever arrived to each of `to`: every instance's residuals, then its alarm
    /// events, each in order (with the index of their vehicle); and asks, when it is time,
    /// whether each instance's service still publishes.
    pub fn drain(&mut self, to: &mut [Box<dyn Destination>]) -> Result<(), BridgeError> {
        let receive = |e| BridgeError::Receive(format!("{e:?}"));
        for (k, v) in self.vehicles.iter_mut().enumerate() {
            while let Some(sample) = v.residuals.receive().map_err(receive)? {
                v.lost += v.sequence.missed_before(&sample);
                v.received += 1;
                v.heard = Some(Instant::now());
                to.iter_mut().for_each(|d| d.residual(k, &sample));
            }
            while let Some(event) = v.alarms.receive().map_err(receive)? {
                to.iter_mut().for_each(|d| d.event(k, &event));
            }
        }
        let now = Instant::now();
        if self.asked.is_none_or(|a| now - a >= PRESENCE) {
            self.asked = Some(now);
            self.transport.clean_up_dead_peers();
            for v in &mut self.vehicles {
                v.publishing = self.transport.publishers(Residuals, v.instance)? > 0;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(frame: u32, link: u64) -> Residual {
        let mut r = Residual::pending(0, frame, u64::from(frame) * 833);
        r.link = link;
        r
    }

    #[test]
    fn a_gap_in_one_link_is_missed_frames_and_a_new_link_is_not() {
        let mut s = Sequence::default();
        let missed: Vec<u64> = [(1, 7), (2, 7), (6, 7), (1, 8), (3, 8), (3, 8)]
            .into_iter()
            .map(|(f, l)| s.missed_before(&residual(f, l)))
            .collect();
        assert_eq!(missed, [0, 0, 3, 0, 1, 0]);
    }
}
