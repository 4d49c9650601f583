//! The host's side of the zenoh streams ([`crate::session`]): every residual as it comes, with
//! congestion control that drops (a link that cannot keep up loses residuals, counted by the
//! viewer from the gaps in `frame_count`, and delays neither the bridge nor another viewer); a
//! summary of each vehicle 20 times a second; every alarm event, sent reliably at a higher
//! priority; and the liveliness tokens of the host and of each instance whose service
//! publishes.

use std::time::{Duration, Instant};

use dashboard::buckets::Buckets;
use observer::output::{N_OUTPUTS, Output};
use wire::{Alarm, AlarmEvent, Residual};
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};

use crate::BridgeError;
use crate::follow::{Destination, Followed};
use crate::payload::{self, Summary};
use crate::session::{self, Stream};

/// The summary stream's period (20 Hz).
pub const SUMMARY_PERIOD: Duration = Duration::from_millis(50);

/// One vehicle's publishers, and its summary so far.
struct Vehicle {
    instance: u32,
    residual: Publisher<'static>,
    summary: Publisher<'static>,
    alarm: Publisher<'static>,
    /// Declared while the instance's service publishes.
    token: Option<LivelinessToken>,
    buckets: Buckets<N_OUTPUTS>,
    /// Alarms standing at any residual since the last summary.
    alarms: u64,
    latest: Option<Residual>,
    /// Bytes put on each stream: residual, summary, alarm.
    bytes: [u64; 3],
}

/// The zenoh session of the host's bridge, as a destination.
pub struct Publish {
    session: zenoh::Session,
    host: String,
    vehicles: Vec<Vehicle>,
    channels: Vec<Output>,
    /// The host's liveliness token, held while the bridge runs.
    _host_token: LivelinessToken,
    next_summary: Instant,
    /// Puts zenoh refused (said once).
    failed: u64,
    /// When it started, for the bandwidth of the report.
    started: Instant,
}

impl Publish {
    /// Declares, on `session`, the streams of `instances` as host `host`, with `channels` in the
    /// summary.
    pub fn declare(
        session: zenoh::Session,
        host: &str,
        instances: &[u32],
        channels: Vec<Output>,
    ) -> Result<Publish, BridgeError> {
        let zenoh = |e: zenoh::Error| BridgeError::Zenoh(e.to_string());
        let publisher = |instance: u32, stream: Stream| {
            let (congestion, priority) = match stream {
                Stream::Alarm => (CongestionControl::Block, Priority::InteractiveHigh),
                Stream::Residual | Stream::Summary => (CongestionControl::Drop, Priority::Data),
            };
            session
                .declare_publisher(session::key(host, instance, stream))
                .congestion_control(congestion)
                .priority(priority)
                .wait()
                .map_err(zenoh)
        };
        let vehicles = instances
            .iter()
            .map(|&instance| {
                Ok(Vehicle {
                    instance,
                    residual: publisher(instance, Stream::Residual)?,
                    summary: publisher(instance, Stream::Summary)?,
                    alarm: publisher(instance, Stream::Alarm)?,
                    token: None,
                    buckets: Buckets::new(),
                    alarms: 0,
                    latest: None,
                    bytes: [0; 3],
                })
            })
            .collect::<Result<_, BridgeError>>()?;
        let host_token = session
            .liveliness()
            .declare_token(session::token(host, None))
            .wait()
            .map_err(zenoh)?;
        Ok(Publish {
            session,
            host: host.to_owned(),
            vehicles,
            channels,
            _host_token: host_token,
            next_summary: Instant::now() + SUMMARY_PERIOD,
            failed: 0,
            started: Instant::now(),
        })
    }

    /// Puts `bytes` (handed to zenoh whole, not copied) and counts them.
    fn put(failed: &mut u64, publisher: &Publisher<'_>, bytes: Vec<u8>, count: &mut u64) {
        let len = bytes.len() as u64;
        match publisher.put(bytes).wait() {
            Ok(()) => *count += len,
            Err(e) => {
                *failed += 1;
                if *failed == 1 {
                    tracing::warn!(
                        "zenoh refused a put on {}: {e} (counted, said once)",
                        publisher.key_expr()
                    );
                }
            }
        }
    }

    /// The summary of `v` since the last one, if it had residuals.
    fn summary(v: &mut Vehicle, followed: &Followed, channels: &[Output]) -> Option<Summary> {
        let bucket = v.buckets.take()?;
        let latest = v.latest?;
        let finite = |x: f64| x.is_finite().then_some(x);
        Some(Summary {
            instance: v.instance,
            frame: latest.frame_count,
            time_s: [bucket.first_us as f64 * 1e-6, bucket.last_us as f64 * 1e-6],
            residuals: bucket.samples,
            lost: followed.lost,
            status: latest.status_text().to_owned(),
            alarms: Alarm::in_bits(std::mem::replace(&mut v.alarms, latest.alarms))
                .map(|a| a.name().to_owned())
                .collect(),
            channels: channels
                .iter()
                .map(|c| {
                    let span = bucket.spans[c.index()];
                    let values = [finite(span.min), finite(span.max), finite(span.last)];
                    (c.name().to_owned(), values)
                })
                .collect(),
        })
    }
}

impl Destination for Publish {
    fn residual(&mut self, k: usize, residual: &Residual) {
        let v = &mut self.vehicles[k];
        let mut bytes = Vec::with_capacity(payload::RESIDUAL_BYTES);
        payload::encode_residual(residual, &mut bytes);
        Self::put(&mut self.failed, &v.residual, bytes, &mut v.bytes[0]);
        v.buckets.push(residual.time_us, &residual.r);
        v.alarms |= residual.alarms;
        v.latest = Some(*residual);
    }

    fn event(&mut self, k: usize, event: &AlarmEvent) {
        let v = &mut self.vehicles[k];
        let mut bytes = Vec::with_capacity(payload::ALARM_BYTES);
        payload::encode_alarm(event, &mut bytes);
        Self::put(&mut self.failed, &v.alarm, bytes, &mut v.bytes[2]);
    }

    fn tick(&mut self, now: Instant, followed: &[Followed]) {
        for (v, f) in self.vehicles.iter_mut().zip(followed) {
            match (f.publishing, v.token.is_some()) {
                (true, false) => {
                    let token = self
                        .session
                        .liveliness()
                        .declare_token(session::token(&self.host, Some(v.instance)))
                        .wait();
                    match token {
                        Ok(token) => v.token = Some(token),
                        Err(e) => {
                            tracing::warn!("zenoh refused instance {}'s token: {e}", v.instance)
                        }
                    }
                }
                (false, true) => v.token = None,
                _ => {}
            }
        }
        if now < self.next_summary {
            return;
        }
        self.next_summary = (self.next_summary + SUMMARY_PERIOD).max(now);
        for (v, f) in self.vehicles.iter_mut().zip(followed) {
            if let Some(summary) = Self::summary(v, f, &self.channels) {
                let json = serde_json::to_vec(&summary).expect("a summary serialises");
                Self::put(&mut self.failed, &v.summary, json, &mut v.bytes[1]);
            }
        }
    }

    fn report(&self) -> String {
        let seconds = self.started.elapsed().as_secs_f64().max(1e-3);
        let rates: Vec<String> = self
            .vehicles
            .iter()
            .map(|v| {
                let [r, s, a] = v.bytes.map(|b| b as f64 / seconds / 1e3);
                format!(
                    "instance {}: residual {r:.1} kB/s, summary {s:.2} kB/s, alarm {a:.3} kB/s",
                    v.instance
                )
            })
            .collect();
        format!(
            "zenoh as host {}: {}; {} puts refused",
            self.host,
            rates.join("; "),
            self.failed
        )
    }
}
