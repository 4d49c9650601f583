//! A SITL instance's frames, as the shim in SIM_JSON publishes them over iceoryx2: the service's
//! live source. It marks the instance as served in the rendezvous (so the shim notifies only a
//! sleeping service, and busy-polls for its answer when this one spins), waits for each frame as
//! the [`Waiter`] does, and learns the frames' pace from what became of each.
//!
//! It follows one SITL at a time: the link (the shim's identity in every frame's stamp) it heard
//! first. A frame of another link is a restarted SITL when the first one's publisher is gone,
//! and the source follows the new link; while both publish (two SITL processes on one instance,
//! or a shim-linked SITL beside `sim --json --publish`), the other link's frames are not passed
//! on: they are counted ([`SitlSource::other_link_frames`]) and said once in the log. Whether the
//! first publisher is still there is asked of iceoryx2 at most once a second.

use std::time::{Duration, Instant};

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
    instance: u32,
    /// The link followed.
    link: Option<u64>,
    /// A link found publishing beside it, and when that was last checked.
    other: Option<(u64, Instant)>,
    other_frames: u64,
    warned: bool,
}

/// How often a second link's frames make the source ask whether the first publisher is gone.
const RECHECK: Duration = Duration::from_secs(1);
/// How long the followed link must have sent nothing before another link may take over.
const QUIET: Duration = Duration::from_millis(100);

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
            instance,
            link: None,
            other: None,
            other_frames: 0,
            warned: false,
        })
    }

    /// Frames of a second link, publishing beside the one followed, that were not passed on.
    pub fn other_link_frames(&self) -> u64 {
        self.other_frames
    }

    /// Whether a frame of `link` is to be passed on: the link followed, or one that takes over
    /// from a publisher that has gone.
    fn follows(&mut self, link: u64, at: Instant) -> bool {
        match self.link {
            Some(followed) if followed == link => return true,
            None => {
                self.link = Some(link);
                return true;
            }
            Some(_) => {}
        }
        if self
            .other
            .is_some_and(|(other, checked)| other == link && at - checked < RECHECK)
        {
            self.other_frames += 1;
            return false;
        }
        self.transport.clean_up_dead_peers();
        let publishers = self
            .transport
            .publishers(Frames, self.instance)
            .unwrap_or(2);
        // the followed link still sending: whatever the count says (one taken while a publisher
        // comes or goes can be one short), nobody has restarted
        let quiet = self.last.is_none_or(|(_, heard)| at - heard >= QUIET);
        if publishers <= 1 && quiet {
            // the one publisher left is the new link's: SITL restarted
            tracing::info!(
                "SITL instance {}: link {:016x} is gone, following link {link:016x}",
                self.instance,
                self.link.unwrap_or(0)
            );
            (self.link, self.other) = (Some(link), None);
            return true;
        }
        if !self.warned && publishers > 1 {
            self.warned = true;
            tracing::warn!(
                "{publishers} SITL processes publish frames on instance {} (links {:016x} and \
                 {link:016x}): answering the first only; give each its own instance (-I N, \
                 SITL_SHIM_INSTANCE), or stop `sim --json --publish` beside a SITL with the shim",
                self.instance,
                self.link.unwrap_or(0)
            );
        }
        self.other = Some((link, at));
        self.other_frames += 1;
        false
    }

    /// The frames' pace learnt so far.
    pub fn pace(&self) -> Option<crate::wait::Pace> {
        self.waiter.pace()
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
        let (frame, stamp, at) = loop {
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
            if self.follows(stamp.link, at) {
                break (frame, stamp, at);
            }
        };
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
