//! The dashboard's subscriber: it drains one instance's residuals and alarm events, keeps the
//! counts, the quantiles of the compute time and of SITL's round trip, whether the service is alive, closes a bucket per tick,
//! and hands each residual, event and tick to the outputs. It runs on its own thread, never in
//! the frame loop: when it falls behind, the service's bounded subscriber queue drops the oldest
//! residuals for this subscriber alone (counted as lost).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use observer::output::N_OUTPUTS;
use serde::Serialize;
use wire::{AlarmEvent, Gap, RejectReason, Residual, Residuals, Status, Transport};

use crate::DashboardError;
use crate::buckets::{Bucket, Buckets};
use crate::layout::Layout;

/// How long without a residual before the service's frames are said to have stopped.
pub const SILENCE: Duration = Duration::from_secs(2);
/// How often the feed looks for residuals (the service's queue holds
/// [`wire::services::RESIDUAL_BUFFER`] for it: 1.3 s at 1200 Hz).
const POLL: Duration = Duration::from_millis(4);
/// How often it asks whether a service still publishes, while residuals are missing.
const PRESENCE: Duration = Duration::from_millis(500);
/// Residuals whose compute times and round trips the quantiles cover (1 s at 1200 Hz).
const TIMING_WINDOW: usize = 1200;

/// Whether frames and the service are alive, as the page shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Liveness {
    /// No residual yet, and no service publishing them.
    Waiting,
    /// Residuals arrive.
    Live,
    /// A service publishes, but no residual came for [`SILENCE`] (SITL stopped, or paused).
    NoFrames,
    /// No service publishes residuals any more.
    ServiceGone,
}

/// Counts since the dashboard started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Residuals received.
    pub frames: u64,
    /// Frames whose residual this dashboard never saw (gaps in `frame_count`).
    pub lost: u64,
    /// Residuals of refused frames.
    pub rejected: u64,
    /// Residuals of frames that re-initialised the observer.
    pub reinitialised: u64,
}

/// One alarm in the log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlarmRecord {
    /// The class.
    pub class: &'static str,
    /// Physics time of the raise, s.
    pub raised_s: f64,
    /// Physics time of the clear, s (`None` while it stands).
    pub cleared_s: Option<f64>,
    /// The frame of the raise.
    pub frame: u32,
    /// Why it rose ([`wire::AlarmEvent::evidence`]).
    pub why: String,
}

/// What one tick shows: the bucket of residuals it closed (if any) and the state at its end.
#[derive(Debug, Clone)]
pub struct Tick {
    /// The residuals gathered since the previous tick.
    pub bucket: Option<Bucket<N_OUTPUTS>>,
    /// The bucket follows a restarted run (the service said so: a new observer, or SITL's
    /// restart or physics reset): earlier data is another run.
    pub restart: bool,
    /// The last residual received, if any.
    pub latest: Option<Residual>,
    /// Alarm bits standing at any residual of the bucket.
    pub alarms: u64,
    /// The counts so far.
    pub counts: Counts,
    /// The service's compute time over the last second, p50 and p99, us.
    pub compute_us: [f64; 2],
    /// SITL's round trip over the last second's frames whose shim reported one, p50 and p99, us
    /// (NaN: none reported).
    pub round_trip_us: [f64; 2],
    /// Frames and the service.
    pub liveness: Liveness,
    /// Seconds since the last residual (0 while live).
    pub silent_s: f64,
    /// Alarm events since the previous tick.
    pub events: Vec<AlarmEvent>,
}

/// Where the feed hands what it receives.
pub trait Outputs {
    /// Each residual, in order.
    fn residual(&mut self, residual: &Residual);
    /// Each gap, before the residual that follows it.
    fn gap(&mut self, gap: &Gap);
    /// Each alarm event, in order.
    fn event(&mut self, event: &AlarmEvent);
    /// Each tick.
    fn tick(&mut self, tick: &Tick);
}

/// The state the feed keeps between residuals.
pub struct Feed {
    layout: Layout,
    buckets: Buckets<N_OUTPUTS>,
    counts: Counts,
    alarms: u64,
    last_frame: Option<u32>,
    latest: Option<Residual>,
    /// The compute time and reported round trip (0: none) of the latest residuals, ns.
    timings: VecDeque<(u64, u64)>,
    heard: Option<Instant>,
    started: Instant,
    publishers: usize,
    asked: Option<Instant>,
    restart: bool,
    events: Vec<AlarmEvent>,
}

impl Feed {
    /// A feed of `layout`'s instance.
    pub fn new(layout: Layout) -> Feed {
        Feed {
            layout,
            buckets: Buckets::new(),
            counts: Counts::default(),
            alarms: 0,
            last_frame: None,
            latest: None,
            timings: VecDeque::with_capacity(TIMING_WINDOW),
            heard: None,
            started: Instant::now(),
            publishers: 0,
            asked: None,
            restart: false,
            events: Vec::new(),
        }
    }

    /// The layout it shows.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Takes one residual.
    pub fn residual(&mut self, r: &Residual) -> Option<Tick> {
        let gap = self.gap_before(r);
        let c = &mut self.counts;
        c.frames += 1;
        match r.status() {
            Some(Status::Rejected) => c.rejected += 1,
            Some(Status::Reinitialised) => c.reinitialised += 1,
            _ => {}
        }
        if let Some(gap) = gap {
            c.lost += gap.frames;
        }
        self.last_frame = Some(r.frame_count);
        if self.timings.len() == TIMING_WINDOW {
            self.timings.pop_front();
        }
        self.timings.push_back((r.compute_ns, r.round_trip_ns));
        // a restarted run: the old run's bucket is sent on its own
        let before = if self.latest.is_some() && starts_a_run(r) {
            let bucket = self.buckets.take();
            let tick = bucket.map(|b| self.tick_of(Some(b), Instant::now()));
            self.restart = true;
            tick
        } else {
            None
        };
        self.heard = Some(Instant::now());
        self.latest = Some(*r);
        self.buckets.push(r.time_us, &r.r);
        self.alarms |= r.alarms;
        before
    }

    /// The frames missed between the last residual and `r`, if any (a run that starts again
    /// misses none).
    pub fn gap_before(&self, r: &Residual) -> Option<Gap> {
        let (last, latest) = (self.last_frame?, self.latest?);
        (r.frame_count > last.saturating_add(1)).then(|| Gap {
            instance: r.instance,
            after_frame: last,
            before_frame: r.frame_count,
            frames: u64::from(r.frame_count - last - 1),
            from_us: latest.time_us,
            to_us: r.time_us,
        })
    }

    /// Takes one alarm event.
    pub fn event(&mut self, e: &AlarmEvent) {
        self.events.push(*e);
    }

    /// Closes the tick at `now`.
    pub fn tick(&mut self, now: Instant) -> Tick {
        let bucket = self.buckets.take();
        self.tick_of(bucket, now)
    }

    /// Whether it is time to ask how many services publish (while residuals are missing).
    pub fn should_ask(&self, now: Instant) -> bool {
        let silent = self.heard.is_none_or(|h| now - h >= SILENCE);
        silent && self.asked.is_none_or(|a| now - a >= PRESENCE)
    }

    /// How many services publish residuals, as last asked.
    pub fn publishers(&mut self, count: usize, now: Instant) {
        (self.publishers, self.asked) = (count, Some(now));
    }

    fn tick_of(&mut self, bucket: Option<Bucket<N_OUTPUTS>>, now: Instant) -> Tick {
        let silent = now - self.heard.unwrap_or(self.started);
        let liveness = match (self.heard, silent < SILENCE, self.publishers) {
            (Some(_), true, _) => Liveness::Live,
            (None, _, 0) => Liveness::Waiting,
            (_, _, 0) => Liveness::ServiceGone,
            _ => Liveness::NoFrames,
        };
        let tick = Tick {
            bucket,
            restart: std::mem::take(&mut self.restart),
            latest: self.latest,
            alarms: std::mem::take(&mut self.alarms),
            counts: self.counts,
            compute_us: median_and_p99_us(self.timings.iter().map(|t| t.0)),
            round_trip_us: median_and_p99_us(self.timings.iter().map(|t| t.1).filter(|&ns| ns > 0)),
            liveness,
            silent_s: if liveness == Liveness::Live {
                0.0
            } else {
                silent.as_secs_f64()
            },
            events: std::mem::take(&mut self.events),
        };
        if let Some(latest) = self.latest {
            self.alarms = latest.alarms;
        }
        tick
    }
}

/// Runs the feed of `feed`'s instance until `stop` says so, ticking every `tick`.
pub fn run<O: Outputs>(
    transport: &Transport,
    mut feed: Feed,
    tick: Duration,
    outputs: &mut O,
    stop: &dyn Fn() -> bool,
) -> Result<Counts, DashboardError> {
    let instance = feed.layout().instance;
    let residuals = transport.subscriber(Residuals, instance)?;
    let alarms = transport.subscriber(wire::Alarms, instance)?;
    let mut next = Instant::now() + tick;
    while !stop() {
        while let Some(sample) = residuals
            .receive()
            .map_err(|e| DashboardError::Receive(format!("{e:?}")))?
        {
            if let Some(gap) = feed.gap_before(&sample) {
                outputs.gap(&gap);
            }
            if let Some(before) = feed.residual(&sample) {
                outputs.tick(&before);
            }
            outputs.residual(&sample);
        }
        while let Some(event) = alarms
            .receive()
            .map_err(|e| DashboardError::Receive(format!("{e:?}")))?
        {
            feed.event(&event);
            outputs.event(&event);
        }
        let now = Instant::now();
        if feed.should_ask(now) {
            transport.clean_up_dead_peers();
            feed.publishers(transport.publishers(Residuals, instance)?, now);
        }
        if now >= next {
            next = (next + tick).max(now);
            outputs.tick(&feed.tick(now));
        }
        std::thread::sleep(POLL.min(next.saturating_duration_since(Instant::now())));
    }
    Ok(feed.counts)
}

/// The median and the 99th percentile of `ns`, in us (NaN when there are none).
fn median_and_p99_us(ns: impl Iterator<Item = u64>) -> [f64; 2] {
    let mut sorted: Vec<u64> = ns.collect();
    sorted.sort_unstable();
    let quantile = |q: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
            .map_or(f64::NAN, |&ns| ns as f64 * 1e-3)
    };
    [quantile(0.5), quantile(0.99)]
}

/// Whether the service says this residual starts a new run: the first frame its observer took
/// (a new service), or one that restarted it after SITL's restart or physics reset (a gap
/// forward in time restarts the observer, but not the run).
fn starts_a_run(r: &Residual) -> bool {
    match r.status() {
        Some(Status::Initialising) => true,
        Some(Status::Reinitialised) => matches!(
            r.reason(),
            Some(RejectReason::FrameCountDecreased | RejectReason::TimeBackwards)
        ),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use observer::output::Output;

    fn residual(frame: u32, time_us: u64) -> Residual {
        let mut r = Residual::pending(0, frame, time_us);
        r.status = Status::Ok as u32;
        r.compute_ns = 1000 * u64::from(frame % 10);
        r
    }

    #[test]
    fn counts_gaps_restarts_and_liveness() {
        let mut feed = Feed::new(Layout::new(0, Output::SENSORS, |_| None));
        let start = Instant::now();
        assert_eq!(feed.tick(start).liveness, Liveness::Waiting);
        for f in [1, 2, 3, 7, 8] {
            let r = residual(f, u64::from(f) * 833);
            let gap = feed.gap_before(&r);
            assert_eq!(gap.is_some(), f == 7);
            if let Some(gap) = gap {
                assert_eq!((gap.after_frame, gap.before_frame, gap.frames), (3, 7, 3));
                assert_eq!((gap.from_us, gap.to_us), (3 * 833, 7 * 833));
            }
            assert!(feed.residual(&r).is_none());
        }
        let mut rejected = residual(9, 9 * 833);
        rejected.status = Status::Rejected as u32;
        rejected.alarms = 0b10;
        feed.residual(&rejected);
        let tick = feed.tick(Instant::now());
        assert_eq!(tick.liveness, Liveness::Live);
        assert_eq!(
            tick.counts,
            Counts {
                frames: 6,
                lost: 3,
                rejected: 1,
                reinitialised: 0
            }
        );
        assert_eq!(tick.bucket.unwrap().samples, 6);
        assert_eq!(tick.alarms, 0b10);
        assert!(tick.compute_us[0] > 0.0 && tick.compute_us[1] >= tick.compute_us[0]);
        // no shim reported a round trip: none is shown, rather than 0
        assert!(tick.round_trip_us.iter().all(|us| us.is_nan()));
        // the alarm still stands in the next tick, with no residual in it
        let quiet = feed.tick(Instant::now());
        assert!(quiet.bucket.is_none() && quiet.alarms == 0b10);
        // silence: frames stopped while a service publishes; then no service
        let later = Instant::now() + SILENCE;
        assert!(feed.should_ask(later));
        feed.publishers(1, later);
        assert_eq!(feed.tick(later).liveness, Liveness::NoFrames);
        assert!(!feed.should_ask(later), "asked at most every PRESENCE");
        feed.publishers(0, later);
        assert_eq!(feed.tick(later).liveness, Liveness::ServiceGone);
        // a new run: the old run's bucket goes on its own, the next tick says restart
        feed.residual(&residual(10, 10 * 833));
        let mut first = residual(1, 833);
        first.status = Status::Initialising as u32;
        let before = feed.residual(&first).expect("a new run");
        assert_eq!(before.bucket.unwrap().first_us, 10 * 833);
        assert!(!before.restart);
        let after = feed.tick(Instant::now());
        assert!(after.restart && after.bucket.unwrap().first_us == 833);
        assert_eq!(after.liveness, Liveness::Live);
        // the service says which re-initialisations start a run: SITL's restart does, a gap in
        // time does not (the plot goes on)
        let mut gap = residual(3, 90_000);
        (gap.status, gap.reason) = (Status::Reinitialised as u32, RejectReason::FrameGap as u32);
        assert!(feed.residual(&gap).is_none());
        let mut restarted = residual(1, 833);
        restarted.status = Status::Reinitialised as u32;
        restarted.reason = RejectReason::FrameCountDecreased as u32;
        assert!(feed.residual(&restarted).is_some());
    }

    #[test]
    fn round_trips_are_the_reported_ones_of_the_last_second() {
        let mut feed = Feed::new(Layout::new(0, Output::SENSORS, |_| None));
        // a polling shim reports on every other frame: in the last second 1 us .. 600 us
        for f in 1..=2 * TIMING_WINDOW as u32 {
            let mut r = residual(f, u64::from(f) * 833);
            r.round_trip_ns = if f.is_multiple_of(2) {
                1000 * u64::from(f / 2 % 600 + 1)
            } else {
                0
            };
            feed.residual(&r);
        }
        let [p50, p99] = feed.tick(Instant::now()).round_trip_us;
        assert!((299.0..=302.0).contains(&p50), "{p50}");
        assert!((593.0..=596.0).contains(&p99), "{p99}");
        // a source that stops reporting: the window empties within a second's frames
        for f in 0..TIMING_WINDOW as u32 {
            feed.residual(&residual(3 * TIMING_WINDOW as u32 + f, 0));
        }
        assert!(feed.tick(Instant::now()).round_trip_us[0].is_nan());
    }
}
