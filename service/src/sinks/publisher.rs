//! Each residual on `sitl/N/residuals` and each alarm event on `sitl/N/alarms`, for the shim and
//! any number of subscribers. A residual is published first, then its waiters are woken only if
//! one may be asleep (`wire::rendezvous`), or always for a shim that does not count its sleeps.
//! A sample that cannot be loaned or sent is counted, never waited for.

use std::io;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::ipc;
use wire::rendezvous::Rendezvous;
use wire::services::ServiceNames;
use wire::{AlarmEvent, Alarms, FrameStamp, Residual, Residuals, Transport, TransportError};

use crate::answer::Answer;
use crate::sinks::Sink;

/// The answer's publishers of one instance.
pub struct AnswerPublisher {
    residuals: Publisher<ipc::Service, Residual, ()>,
    ready: Notifier<ipc::Service>,
    alarms: Publisher<ipc::Service, AlarmEvent, ()>,
    /// Who sleeps on `residuals/ready`.
    rendezvous: Rendezvous,
    failures: u64,
}

impl AnswerPublisher {
    /// The publishers of `instance`'s residuals and alarm events.
    pub fn open(transport: &Transport, instance: u32) -> Result<AnswerPublisher, TransportError> {
        let names = ServiceNames::for_instance(instance);
        Ok(AnswerPublisher {
            residuals: transport.publisher(Residuals, instance)?,
            ready: transport.notifier(&names.residuals_ready)?,
            alarms: transport.publisher(Alarms, instance)?,
            rendezvous: transport.rendezvous(instance)?,
            failures: 0,
        })
    }

    /// Residuals and alarm events that could not be published.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// Publishes the answer to the frame stamped `stamp` and wakes its waiters if one may be
    /// asleep; false if it could not be sent.
    fn publish(&self, residual: &Residual, stamp: &FrameStamp) -> bool {
        let Ok(sample) = self.residuals.loan_uninit() else {
            return false;
        };
        let sent = sample.write_payload(*residual).send().is_ok();
        let counted = stamp.flags & FrameStamp::COUNTS_SLEEPS != 0;
        self.rendezvous.wake_subscribers(&self.ready, !counted);
        sent
    }
}

impl Sink for AnswerPublisher {
    fn take(&mut self, answer: &Answer<'_>) -> io::Result<()> {
        if !self.publish(&answer.processed.residual, answer.stamp) {
            self.failures += 1;
        }
        for event in answer.processed.events() {
            let sent = self
                .alarms
                .loan_uninit()
                .is_ok_and(|sample| sample.write_payload(event).send().is_ok());
            if !sent {
                self.failures += 1;
            }
        }
        Ok(())
    }
}
