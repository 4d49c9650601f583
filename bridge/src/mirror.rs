//! The viewer's side of the zenoh streams: the residuals and alarm events of a remote host's
//! instances, published again on this machine's iceoryx2 under a setup of its own, where
//! `watch` and `dashboard` read them exactly as they read a local service. An instance is
//! published here while its host's liveliness token for it stands (or its residuals arrive);
//! when the token goes (the bridge, its service or the network gone), its publishers here go
//! too, and the viewers say the service is gone until it is back.
//!
//! A payload that is not what its key carries is refused: said once per key with the reason,
//! then counted.

use std::collections::BTreeSet;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::time::Duration;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::ipc;
use wire::{AlarmEvent, Alarms, Residual, Residuals, Transport};
use zenoh::Wait;
use zenoh::sample::{Sample, SampleKind};

use crate::BridgeError;
use crate::follow::Sequence;
use crate::payload::{self, PayloadError};
use crate::session::{self, Stream};

/// Samples queued between zenoh's threads and the mirror's (1.7 s of 8 vehicles at 1200 Hz):
/// when it is full, zenoh stops reading this link, and the host drops for it alone.
const QUEUE: usize = 16384;
/// How often the mirror looks at its stop flag while nothing comes.
const IDLE: Duration = Duration::from_millis(100);

/// One mirrored instance: its publishers here while it is live, and what came.
struct Mirrored {
    instance: u32,
    /// The host whose instance this is, once one was heard.
    host: Option<String>,
    ports: Option<Ports>,
    /// Residuals published here.
    residuals: u64,
    /// Frames whose residual never came (gaps in `frame_count`).
    lost: u64,
    sequence: Sequence,
}

struct Ports {
    residuals: Publisher<ipc::Service, Residual, ()>,
    alarms: Publisher<ipc::Service, AlarmEvent, ()>,
}

/// A payload, decoded.
// one at a time on the stack: a box would allocate per residual
#[allow(clippy::large_enum_variant)]
enum Data {
    Residual(Residual),
    Alarm(AlarmEvent),
}

impl Data {
    /// Itself, if it is of the instance its key names.
    fn of(self, instance: u32) -> Result<Data, PayloadError> {
        let of = match &self {
            Data::Residual(r) => r.instance,
            Data::Alarm(e) => e.instance,
        };
        match of == instance {
            true => Ok(self),
            false => Err(PayloadError::Instance { of, key: instance }),
        }
    }
}

/// What the mirror did, for the line it prints when it stops.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MirrorReport {
    /// Residuals published here.
    pub residuals: u64,
    /// Alarm events published here.
    pub events: u64,
    /// Residuals the link lost (gaps in `frame_count`).
    pub lost: u64,
    /// Payloads refused.
    pub refused: u64,
    /// Samples of another host's instance of the same number (the first host heard is kept).
    pub other_host: u64,
}

/// The mirror of `host`'s (`*`: any one host's) `instances` onto `transport`.
pub struct Mirror {
    vehicles: Vec<Mirrored>,
    transport: Transport,
    samples: Receiver<(bool, Sample)>,
    /// zenoh's subscribers, which feed `samples` while they are held.
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    /// Keys whose refusal was said.
    said: BTreeSet<String>,
    report: MirrorReport,
}

impl Mirror {
    /// Subscribes, on `session`, to the residuals, alarms and liveliness of `host`'s
    /// `instances`, to be published on `transport`.
    pub fn subscribe(
        session: &zenoh::Session,
        host: &str,
        instances: &[u32],
        transport: Transport,
    ) -> Result<Mirror, BridgeError> {
        let zenoh = |e: zenoh::Error| BridgeError::Zenoh(e.to_string());
        let (tx, rx) = sync_channel(QUEUE);
        // each sample as it comes, with whether it is a liveliness token's
        let forward = |tx: &SyncSender<(bool, Sample)>, liveliness: bool| {
            let tx = tx.clone();
            move |sample: Sample| {
                // the mirror gone: nothing left to feed
                let _ = tx.send((liveliness, sample));
            }
        };
        let mut subscribers = Vec::new();
        for &instance in instances {
            for stream in [Stream::Residual, Stream::Alarm] {
                let subscriber = session
                    .declare_subscriber(session::key(host, instance, stream))
                    .callback(forward(&tx, false))
                    .wait()
                    .map_err(zenoh)?;
                subscribers.push(subscriber);
            }
        }
        let tokens = session
            .liveliness()
            .declare_subscriber(format!("{}/**", session::token(host, None)))
            .history(true)
            .callback(forward(&tx, true))
            .wait()
            .map_err(zenoh)?;
        subscribers.push(tokens);
        Ok(Mirror {
            vehicles: instances
                .iter()
                .map(|&instance| Mirrored {
                    instance,
                    host: None,
                    ports: None,
                    residuals: 0,
                    lost: 0,
                    sequence: Sequence::default(),
                })
                .collect(),
            transport,
            samples: rx,
            _subscribers: subscribers,
            said: BTreeSet::new(),
            report: MirrorReport::default(),
        })
    }

    /// Publishes what comes until `stop` says so; returns what it did.
    pub fn run(mut self, stop: &dyn Fn() -> bool) -> Result<MirrorReport, BridgeError> {
        while !stop() {
            match self.samples.recv_timeout(IDLE) {
                Ok((true, sample)) => self.token(&sample)?,
                Ok((false, sample)) => self.data(&sample)?,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        self.report.residuals = self.vehicles.iter().map(|v| v.residuals).sum();
        self.report.lost = self.vehicles.iter().map(|v| v.lost).sum();
        Ok(self.report)
    }

    /// The vehicle of `instance` heard from `host`, if it is mirrored and `host` is its host
    /// (the first heard of it); a sample of another host's is counted in `report`.
    fn vehicle<'a>(
        vehicles: &'a mut [Mirrored],
        report: &mut MirrorReport,
        host: &str,
        instance: u32,
    ) -> Option<&'a mut Mirrored> {
        let v = vehicles.iter_mut().find(|v| v.instance == instance)?;
        match &v.host {
            Some(h) if h != host => {
                report.other_host += 1;
                if report.other_host == 1 {
                    tracing::warn!(
                        "host {host} also publishes instance {instance}; only {h}'s is shown (--host chooses; counted, said once)"
                    );
                }
                None
            }
            Some(_) => Some(v),
            None => {
                v.host = Some(host.to_owned());
                Some(v)
            }
        }
    }

    fn open(transport: &Transport, instance: u32) -> Result<Ports, BridgeError> {
        Ok(Ports {
            residuals: transport.publisher(Residuals, instance)?,
            alarms: transport.publisher(Alarms, instance)?,
        })
    }

    /// A liveliness token's coming or going.
    fn token(&mut self, sample: &Sample) -> Result<(), BridgeError> {
        let live = sample.kind() == SampleKind::Put;
        let Some((host, instance, None)) = session::parse(sample.key_expr().as_str()) else {
            return Ok(());
        };
        let Some(instance) = instance else {
            match live {
                true => tracing::info!("host {host}'s bridge is up"),
                false => tracing::warn!("host {host}'s bridge is gone"),
            }
            return Ok(());
        };
        let Some(v) = Self::vehicle(&mut self.vehicles, &mut self.report, host, instance) else {
            return Ok(());
        };
        let transport = &self.transport;
        match (live, v.ports.is_some()) {
            (true, false) => {
                v.ports = Some(Self::open(transport, instance)?);
                tracing::info!("instance {instance} of host {host} is served");
            }
            (false, true) => {
                v.ports = None;
                tracing::warn!("instance {instance} of host {host} is gone");
            }
            _ => {}
        }
        Ok(())
    }

    /// A residual or an alarm event.
    fn data(&mut self, sample: &Sample) -> Result<(), BridgeError> {
        let key = sample.key_expr().as_str();
        let Some((host, Some(instance), Some(stream))) = session::parse(key) else {
            return Ok(());
        };
        let bytes = sample.payload().to_bytes();
        let decoded = match stream {
            Stream::Alarm => payload::decode_alarm(&bytes).map(Data::Alarm),
            _ => payload::decode_residual(&bytes).map(Data::Residual),
        }
        .and_then(|d| d.of(instance));
        let decoded = match decoded {
            Ok(d) => d,
            Err(e) => {
                self.report.refused += 1;
                if !self.said.contains(key) {
                    self.said.insert(key.to_owned());
                    tracing::warn!("refused a payload on {key}: {e} (further ones counted)");
                }
                return Ok(());
            }
        };
        let Some(v) = Self::vehicle(&mut self.vehicles, &mut self.report, host, instance) else {
            return Ok(());
        };
        let transport = &self.transport;
        if v.ports.is_none() {
            v.ports = Some(Self::open(transport, instance)?);
        }
        let ports = v.ports.as_ref().expect("opened above");
        match decoded {
            Data::Residual(residual) => {
                v.lost += v.sequence.missed_before(&residual);
                v.residuals += 1;
                let sample = ports.residuals.loan_uninit().map_err(publish_error)?;
                sample
                    .write_payload(residual)
                    .send()
                    .map_err(publish_error)?;
            }
            Data::Alarm(event) => {
                self.report.events += 1;
                let sample = ports.alarms.loan_uninit().map_err(publish_error)?;
                sample.write_payload(event).send().map_err(publish_error)?;
            }
        }
        Ok(())
    }
}

/// A refusal of this machine's iceoryx2 to loan or send.
fn publish_error(e: impl std::fmt::Debug) -> BridgeError {
    BridgeError::Publish(format!("{e:?}"))
}
