//! A SITL instance's frames, as the shim in SIM_JSON publishes them over iceoryx2: the service's
//! live source. It marks the instance as served in the rendezvous (so the shim notifies only a
//! sleeping service, and busy-polls for its answer when this one spins), waits for each frame as
//! the [`Waiter`] does, and learns the frames' pace from what became of each.

use std::time::Instant;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use wire::rendezvous::Serving;
use wire::services::ServiceNames;
use wire::{Frame, FrameStamp, Frames, Transport, TransportError};

use crate::answer::Answer;
use crate::sources::{Arrival, Next, Source};
use crate::wait::{WaitStrategy, Waiter, published_at};

/// The frames of one SITL instance.
pub struct SitlSource<'a> {
    transport: &'a Transport,
    frames: Subscriber<ipc::Service, Frame, FrameStamp>,
    ready: Listener<ipc::Service>,
    /// The instance's rendezvous, marked as served by this process while the source lives.
    rendezvous: Serving,
    waiter: Waiter,
    /// The publish stamp of the frame given last, and when it arrived.
    last: Option<(FrameStamp, Instant)>,
}

impl<'a> SitlSource<'a> {
    /// Subscribes to the frames of `instance` and marks it as served, waiting as `wait` says.
    pub fn open(
        transport: &'a Transport,
        instance: u32,
        wait: WaitStrategy,
    ) -> Result<SitlSource<'a>, TransportError> {
        let names = ServiceNames::for_instance(instance);
        Ok(SitlSource {
            transport,
            frames: transport.subscriber(Frames, instance)?,
            ready: transport.listener(&names.frames_ready)?,
            rendezvous: transport
                .rendezvous(instance)?
                .serve(wait == WaitStrategy::Spin),
            waiter: Waiter::new(wait),
            last: None,
        })
    }

    /// The frame period learnt so far.
    pub fn period(&self) -> Option<std::time::Duration> {
        self.waiter.period()
    }
}

impl Source for SitlSource<'_> {
    type Error = TransportError;

    fn next(&mut self) -> Result<Next, TransportError> {
        let receive = |frames: &Subscriber<ipc::Service, Frame, FrameStamp>| {
            frames
                .receive()
                .map_err(|e| TransportError::Wait(format!("cannot receive frames: {e:?}")))
        };
        let sample = match receive(&self.frames)? {
            Some(sample) => sample,
            None => {
                self.waiter
                    .wait(&self.ready, &self.frames, Some(&self.rendezvous))?;
                match receive(&self.frames)? {
                    Some(sample) => sample,
                    None => return Ok(Next::Idle),
                }
            }
        };
        let at = Instant::now();
        let (frame, stamp) = (*sample.payload(), *sample.user_header());
        drop(sample);
        // the shim yields its core while it spins for the answer only to a service on its CPU
        let cpu = wire::sys::current_cpu();
        self.rendezvous.set_service_cpu(cpu);
        self.last = Some((stamp, at));
        Ok(Next::Frame(Arrival {
            frame,
            stamp,
            at: Some(at),
            on_publisher_cpu: cpu == Some(stamp.publisher_cpu),
        }))
    }

    fn answered(&mut self, answer: &Answer<'_>) {
        if let Some((stamp, at)) = self.last.take() {
            let published = published_at(stamp.published_ns).unwrap_or(at);
            self.waiter.arrived(published, answer.processed.consecutive);
        }
    }

    fn housekeeping(&mut self) {
        self.transport.clean_up_dead_peers();
    }
}
