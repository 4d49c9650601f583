//! How the service waits for the next frame.
//!
//! - `spin`: polls the subscriber without pause; the lowest latency, a whole core.
//! - `block`: sleeps on the `frames/ready` event until the shim's wake-up; no CPU while idle, the
//!   kernel's wake-up latency on every frame.
//! - `hybrid` (the default): learns the frame period from the publish stamps (the median of the
//!   last intervals), sleeps on a high-resolution timer (a socket's timeout has the kernel's
//!   tick) until shortly before the next frame is due, spins through a window around that
//!   moment, and sleeps on the event if the frame is late. The window opens twice the timer's
//!   smoothed lateness early (at most 3/8 of the period) and closes a sixteenth of the period
//!   late, so at SITL's rates a 2-core machine keeps a core for SITL. Where the sleep would be
//!   shorter than the timer's lateness (lockstep far faster than real time) it spins instead.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use serde::{Deserialize, Serialize};
use wire::rendezvous::{Rendezvous, Sleeper, sleep_on};
use wire::{Frame, FrameStamp, TransportError};

/// The longest single wait, so that the caller sees stop requests and writes its summaries.
pub const MAX_WAIT: Duration = Duration::from_millis(50);
/// How many intervals between frames the period is the median of.
const INTERVALS: usize = 9;
/// Shortest spin on either side of an expected frame, and the longest after it (or of a timer's
/// lateness taken into account).
const LEAD_MIN: Duration = Duration::from_micros(20);
const LEAD_MAX: Duration = Duration::from_micros(200);

/// Polls of a busy wait between two looks at the clock.
const SPIN_TURNS_PER_CLOCK: u32 = 16;

/// A way of waiting for frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaitStrategy {
    /// Poll without pause (a whole core).
    Spin,
    /// Sleep on the frame event.
    Block,
    /// Sleep, then spin around the expected arrival of the next frame.
    #[default]
    Hybrid,
}

impl WaitStrategy {
    /// Every strategy.
    pub const ALL: [WaitStrategy; 3] = [
        WaitStrategy::Spin,
        WaitStrategy::Block,
        WaitStrategy::Hybrid,
    ];

    /// The name used in configuration files and flags.
    pub fn name(self) -> &'static str {
        match self {
            WaitStrategy::Spin => "spin",
            WaitStrategy::Block => "block",
            WaitStrategy::Hybrid => "hybrid",
        }
    }
}

impl std::str::FromStr for WaitStrategy {
    type Err = String;

    fn from_str(name: &str) -> Result<WaitStrategy, String> {
        WaitStrategy::ALL
            .into_iter()
            .find(|w| w.name() == name)
            .ok_or_else(|| format!("`{name}` is not a wait strategy (spin, block, hybrid)"))
    }
}

/// The moment a frame stamped `published_ns` (`wire::clock::monotonic_ns`) was published, as an
/// `Instant`; `None` for an unstamped frame or a stamp that is not from the last 10 s.
pub fn published_at(published_ns: u64) -> Option<Instant> {
    let age = wire::sys::monotonic_ns().checked_sub(published_ns)?;
    (published_ns > 0 && age < 10_000_000_000)
        .then(|| Instant::now().checked_sub(Duration::from_nanos(age)))
        .flatten()
}

/// The waiting side of the service's loop.
pub struct Waiter {
    strategy: WaitStrategy,
    /// The median of the last intervals between consecutive frames: a pause moves it for no
    /// more than a few frames, and a new rate takes over within a few.
    period: Option<Duration>,
    intervals: [Duration; INTERVALS],
    recorded: usize,
    last_arrival: Option<Instant>,
    /// Smoothed lateness of the timer's wake-ups, which the spin window must start before.
    oversleep: Duration,
}

impl Waiter {
    /// A waiter with no period learnt yet.
    pub fn new(strategy: WaitStrategy) -> Self {
        Waiter {
            strategy,
            period: None,
            intervals: [Duration::ZERO; INTERVALS],
            recorded: 0,
            last_arrival: None,
            oversleep: Duration::from_micros(50),
        }
    }

    /// The period learnt so far.
    pub fn period(&self) -> Option<Duration> {
        self.period
    }

    /// Returns when a frame may have arrived, or after at most [`MAX_WAIT`]. With a
    /// `rendezvous` its sleeps on the frame event are counted there, so that the shim notifies
    /// only while the service may be asleep; without, every frame's notification is expected.
    pub fn wait(
        &mut self,
        listener: &Listener<ipc::Service>,
        frames: &Subscriber<ipc::Service, Frame, FrameStamp>,
        rendezvous: Option<&Rendezvous>,
    ) -> Result<(), TransportError> {
        let has = || {
            frames
                .has_samples()
                .map_err(|e| TransportError::Wait(format!("{e:?}")))
        };
        let sleep = |limit: Duration| match rendezvous {
            Some(r) => r.sleep(Sleeper::Service, listener, limit.min(MAX_WAIT), has),
            None => sleep_on(listener, limit.min(MAX_WAIT)),
        };
        // a hybrid spin yields the core at every turn: a peer that shares it (the kernel may
        // run SITL on the service's core) then runs at once, not after a time slice
        // a busy poll reads the clock every few turns only: a clock read costs as much as a poll
        let spin_until = |end: Instant, yielding: bool| -> Result<(), TransportError> {
            for turn in 0u32.. {
                if has()? || (turn % SPIN_TURNS_PER_CLOCK == 0 && Instant::now() >= end) {
                    break;
                }
                if yielding {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
            Ok(())
        };
        // a publisher that notifies every frame: its wake-ups of frames already read, consumed
        // here, after the last frame was answered, rather than before reading the next (a system
        // call on the frame's path); a frame that comes after this still finds its wake-up
        // pending. Through the rendezvous a wake-up comes only to a counted sleep, which takes it.
        if rendezvous.is_none() {
            let _ = listener.try_wait(|_| {});
        }
        if has()? {
            return Ok(());
        }
        let now = Instant::now();
        match self.strategy {
            WaitStrategy::Spin => spin_until(now + MAX_WAIT, false),
            WaitStrategy::Block => sleep(MAX_WAIT),
            WaitStrategy::Hybrid => match self.expected() {
                // a socket timeout has the kernel's tick (up to 4 ms): sleep on a high-resolution
                // timer to the window instead; a frame earlier than the window waits for it
                // a sleep shorter than the timer's lateness would overshoot the window: spin
                Some((opens, closes)) if now < opens && opens - now < self.oversleep * 2 => {
                    spin_until(closes, true)
                }
                Some((opens, _)) if now < opens => {
                    let wanted = (opens - now).min(MAX_WAIT);
                    std::thread::sleep(wanted);
                    let late = now.elapsed().saturating_sub(wanted);
                    self.oversleep = (self.oversleep * 7 + late.min(LEAD_MAX)) / 8;
                    Ok(())
                }
                Some((_, closes)) if now < closes => spin_until(closes, true),
                _ => sleep(MAX_WAIT),
            },
        }
    }

    /// Takes note of a frame's arrival (its publish time where known: the time it was noticed
    /// would drift later with every late wake-up); `consecutive` when it directly follows the
    /// previous one.
    pub fn arrived(&mut self, at: Instant, consecutive: bool) {
        if let (Some(last), true) = (self.last_arrival, consecutive) {
            self.intervals[self.recorded % INTERVALS] = at.saturating_duration_since(last);
            self.recorded += 1;
            let mut sorted = self.intervals;
            let known = &mut sorted[..self.recorded.min(INTERVALS)];
            known.sort_unstable();
            self.period = Some(known[known.len() / 2]);
        }
        self.last_arrival = Some(at);
    }

    /// The spin window around the next frame: it opens early enough for the timer's lateness
    /// (twice its smoothed value) and closes a sixteenth of a period after the frame is due; it
    /// never covers more than half the period, unless the period is shorter than the smallest
    /// window.
    fn expected(&self) -> Option<(Instant, Instant)> {
        let (last, period) = (self.last_arrival?, self.period?);
        let due = last + period;
        let before = (self.oversleep * 2 + LEAD_MIN).min(period * 3 / 8);
        let after = (period / 16).clamp(LEAD_MIN, LEAD_MAX);
        Some((due - before, due + after))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shortest_sleeps_return() {
        let prefix = format!("wait{}_", std::process::id());
        let (done, finished) = std::sync::mpsc::channel();
        let inner = prefix.clone();
        std::thread::spawn(move || {
            let t = wire::Transport::new(Some(&inner)).unwrap();
            let listener = t.listener("sitl/0/frames/ready").unwrap();
            for ns in [0, 1, 500, 999, 1000, 20_000] {
                sleep_on(&listener, Duration::from_nanos(ns)).unwrap();
            }
            drop((listener, t));
            let _ = done.send(());
        });
        let returned = finished.recv_timeout(Duration::from_secs(10));
        wire::services::remove_setup_files(&prefix);
        assert!(returned.is_ok(), "a sub-microsecond sleep never returned");
    }

    #[test]
    fn the_period_is_learnt_from_consecutive_frames_and_ignores_pauses() {
        let mut w = Waiter::new(WaitStrategy::Hybrid);
        let start = Instant::now();
        let mut at = start;
        for _ in 0..200 {
            w.arrived(at, true);
            at += Duration::from_micros(833);
        }
        let p = w.period().unwrap();
        assert!(
            p.abs_diff(Duration::from_micros(833)) < Duration::from_micros(2),
            "{p:?}"
        );
        // a pause of a second is one interval of nine: the median stays
        w.arrived(at + Duration::from_secs(1), true);
        w.arrived(at + Duration::from_secs(3), false);
        assert_eq!(w.period(), Some(p));
        let (opens, closes) = w.expected().unwrap();
        let due = at + Duration::from_secs(3) + p;
        assert_eq!(opens, due - (Duration::from_micros(100) + LEAD_MIN));
        assert_eq!(closes, due + p / 16);
    }

    #[test]
    fn a_new_rate_takes_over_within_a_few_frames() {
        // frames in a burst (a warm-up, a history sample), then at 1200 Hz: the burst's period
        // must not stick
        let mut w = Waiter::new(WaitStrategy::Hybrid);
        let mut at = Instant::now();
        for _ in 0..20 {
            w.arrived(at, true);
            at += Duration::from_micros(16);
        }
        assert_eq!(w.period(), Some(Duration::from_micros(16)));
        for _ in 0..5 {
            at += Duration::from_micros(833);
            w.arrived(at, true);
        }
        assert_eq!(w.period(), Some(Duration::from_micros(833)));
    }
}
