//! The one frame loop: frames from a [`Source`], through the [`Pipeline`], to [`Sink`]s.
//!
//! ```text
//! source ──frame──▶ pipeline ──answer──▶ sink, sink, ...
//!   ▲                  │
//!   └──── answered ────┘        (then, off the frame's path: re-linearisation)
//! ```
//!
//! `serve` is the SITL link's source with the residual publisher, the alarm log and the recorder;
//! `replay` is a recording's frames with a `residuals.csv` writer; a campaign's flight is the
//! built-in simulator with a scoring closure. Whatever the source, a frame goes the same way:
//! the pipeline answers it (its compute time stamped from its arrival), each sink takes the
//! answer in the order given (the publisher first, so that what follows costs the answer
//! nothing), the loop counts it in its [`Timing`] (the latency from the publisher's stamp to
//! that moment, against the frame's period), the source hears what became of it, and only then
//! is the observer re-linearised if the frame asked for it (which allocates and takes about
//! 100 us). So `replay` equals `serve` by construction, and the live loop is the loop the
//! allocation test counts.

use std::io;
use std::time::{Duration, Instant};

use observer::schedule::Relinearisation;
use wire::frame::{VALID_SENSORS, VALID_TRUE_STATE};
use wire::{Frame, RejectReason};

use crate::answer::Answer;
use crate::pipeline::Pipeline;
use crate::settings::ServiceSettings;
use crate::sinks::Sink;
use crate::sources::{Arrival, Next, Source};
use crate::timing::Timing;

/// Why the loop stopped before its source ended.
#[derive(Debug, thiserror::Error)]
pub enum LoopError<E: std::error::Error + 'static> {
    /// The source failed.
    #[error(transparent)]
    Source(E),
    /// A sink could not take an answer (a file that cannot be written).
    #[error(transparent)]
    Sink(io::Error),
}

/// The loop of one vehicle: its pipeline, its counters, and when to sum up.
pub struct FrameLoop {
    pipeline: Pipeline,
    timing: Timing,
    /// A frame's deadline after its publish, us; 0: its own period.
    deadline_us: u64,
    /// How often to log a summary line (zero: never).
    summary_every: Duration,
    next_summary: Option<Instant>,
    warned_of_shared_cpu: bool,
    warned_of_true_state_only: bool,
}

impl FrameLoop {
    /// A loop of `pipeline` that keeps deadlines and logs summaries as `service` says.
    pub fn new(pipeline: Pipeline, service: &ServiceSettings) -> FrameLoop {
        FrameLoop {
            pipeline,
            timing: Timing::default(),
            deadline_us: service.deadline_us,
            summary_every: Duration::from_secs_f64(service.summary_interval_s),
            next_summary: None,
            warned_of_shared_cpu: false,
            warned_of_true_state_only: false,
        }
    }

    /// A loop of `pipeline` for frames that are not live (a recording, a simulation): no
    /// summaries, no deadlines but the frames' own periods.
    pub fn offline(pipeline: Pipeline) -> FrameLoop {
        let quiet = ServiceSettings {
            summary_interval_s: 0.0,
            ..ServiceSettings::default()
        };
        FrameLoop::new(pipeline, &quiet)
    }

    /// The pipeline.
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// What the loop counted so far.
    pub fn timing(&self) -> &Timing {
        &self.timing
    }

    /// Runs frames from `source` through the pipeline to `sinks` until the source ends or
    /// `stop` (asked after every frame, and whenever the source is idle) says so.
    pub fn run<S: Source>(
        &mut self,
        source: &mut S,
        sinks: &mut [&mut dyn Sink],
        stop: &dyn Fn(&Timing) -> bool,
    ) -> Result<(), LoopError<S::Error>> {
        if !self.summary_every.is_zero() {
            self.next_summary
                .get_or_insert(Instant::now() + self.summary_every);
        }
        while !stop(&self.timing) {
            match source.next().map_err(LoopError::Source)? {
                Next::End => break,
                Next::Idle => self.sum_up(Instant::now(), source),
                Next::Frame(arrival) => self
                    .answer(&arrival, source, sinks)
                    .map_err(LoopError::Sink)?,
            }
        }
        self.warn_of_shared_cpu();
        Ok(())
    }

    /// Answers one frame `source` gave: the pipeline, every sink, the counts, the source told,
    /// the re-linearisation if due, and a summary if one is due. [`FrameLoop::run`] calls it for
    /// every frame; it is public so that a benchmark can time exactly this.
    pub fn answer<S: Source>(
        &mut self,
        arrival: &Arrival,
        source: &mut S,
        sinks: &mut [&mut dyn Sink],
    ) -> io::Result<()> {
        let mut processed = self.pipeline.process(&arrival.frame);
        processed.residual.answers(&arrival.stamp);
        if let Some(at) = arrival.at {
            processed.residual.compute_ns = at.elapsed().as_nanos() as u64;
        }
        let answer = Answer {
            frame: &arrival.frame,
            stamp: &arrival.stamp,
            processed: &processed,
        };
        for sink in sinks.iter_mut() {
            sink.take(&answer)?;
        }
        self.count(&answer, arrival.on_publisher_cpu);
        source.answered(&answer);
        self.relinearise();
        if let Some(at) = arrival.at {
            self.sum_up(at, source);
        }
        Ok(())
    }

    /// Counts an answered frame: its status, the frames lost before it, its compute time, and,
    /// when its publisher stamped it, its latency to now against its deadline.
    fn count(&mut self, answer: &Answer<'_>, on_publisher_cpu: bool) {
        let processed = answer.processed;
        let published_ns = answer.stamp.published_ns;
        let latency = (published_ns > 0).then(|| {
            let deadline_us = match self.deadline_us {
                0 => processed.period_us.unwrap_or(0),
                us => us,
            };
            let now_ns = wire::sys::monotonic_ns();
            (now_ns.saturating_sub(published_ns), deadline_us * 1000)
        });
        self.timing.record_frame(
            &processed.residual,
            processed.lost,
            processed.residual.compute_ns,
            latency,
        );
        self.timing.record_decision(&processed.decision);
        if on_publisher_cpu {
            self.timing.on_sitl_cpu += 1;
        }
        if processed.residual.reason() == Some(RejectReason::SensorMissing) {
            self.warn_of_true_state_only(answer.frame);
        }
        if let Some(misfit) = processed.misfit {
            tracing::warn!(
                "the model does not fit the vehicle flown: {misfit}. From now on an `unexplained` \
                 alarm stands, instead of alarms that would name sensors that are fine. Record a \
                 fault-free flight (`serve --record DIR`), learn its [vehicle] with `sitl-observer \
                 identify --recording DIR --out vehicle.toml`, and serve with it (`--config`)"
            );
        }
    }

    /// Says once, when frames that carry the true state alone are refused for their missing
    /// sensors, that the observer measures the sensors and how to measure the true state.
    fn warn_of_true_state_only(&mut self, frame: &Frame) {
        let true_state_only =
            frame.valid & VALID_SENSORS == 0 && frame.valid & VALID_TRUE_STATE != 0;
        if true_state_only && !self.warned_of_true_state_only {
            self.warned_of_true_state_only = true;
            tracing::warn!(
                "the frames carry the true state only (`sim --json --publish`, or a shim that does \
                 not call fill_sensors), and the observer measures the sensors, so every frame is \
                 refused: measure the true state with `[observer] measured = \"truth\"` \
                 (sitl-observer.example.toml), or link the shim into SITL"
            );
        }
    }

    /// Re-linearises if the last frame asked for it, timed.
    fn relinearise(&mut self) {
        if !self.pipeline.relinearisation_due() {
            return;
        }
        let started = Instant::now();
        if let Some(done) = self.pipeline.relinearise_if_due() {
            let succeeded = matches!(done, Relinearisation::Done(_));
            self.timing
                .record_relinearisation(started.elapsed().as_nanos() as u64, succeeded);
            if let Relinearisation::Failed { yaw, error } = done {
                tracing::warn!("cannot re-linearise at yaw {yaw:.4} rad: {error}");
            }
        }
    }

    /// Every summary interval: a summary line, the source's housekeeping, and the warning of a
    /// shared CPU.
    fn sum_up<S: Source>(&mut self, now: Instant, source: &mut S) {
        if self.summary_every.is_zero() {
            return;
        }
        let next = *self.next_summary.get_or_insert(now + self.summary_every);
        if now >= next {
            self.next_summary = Some(next + self.summary_every);
            tracing::info!("{}", self.timing.summary());
            self.warn_of_shared_cpu();
            source.housekeeping();
        }
    }

    /// Says once, when most frames so far were read on the CPU that published them, that SITL
    /// and the service take turns on one core, and what to do about it.
    fn warn_of_shared_cpu(&mut self) {
        let t = &self.timing;
        if !self.warned_of_shared_cpu && t.frames >= 100 && t.on_sitl_cpu * 2 > t.frames {
            self.warned_of_shared_cpu = true;
            tracing::warn!(
                "{} of {} frames were read on the CPU SITL published them from: each answer waits \
                 for SITL to give that core up; pin the two apart (`taskset -c 0` for SITL, \
                 `serve --cpus 1`; README, Placement)",
                t.on_sitl_cpu,
                t.frames
            );
        }
    }
}
