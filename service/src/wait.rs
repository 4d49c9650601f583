//! How the service waits for the next frame.
//!
//! - `spin`: polls the subscriber without pause; the lowest latency, a whole core.
//! - `block`: sleeps on the `frames/ready` event until the shim's wake-up; no CPU while idle, the
//!   kernel's wake-up latency on every frame.
//! - `hybrid` (the default): learns the frames' pace from the publish stamps, sleeps on a
//!   high-resolution timer (a socket's timeout has the kernel's tick) until shortly before the
//!   next frame is due, spins through a window around that moment, and sleeps on the event if the
//!   frame is late. The pace is a cycle of intervals: ArduPilot SITL faster than real time
//!   sends the physics steps of one autopilot loop back to back (4 at 1200 Hz under a 300 Hz
//!   loop) and then waits for its next loop, so the interval expected next is the one a cycle
//!   before (the median of the last few at that place in the cycle); a steady stream is a cycle
//!   of one, and one that fits no cycle is taken as steady. The window opens twice the timer's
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
/// Intervals between consecutive frames kept, from which the cycle is learnt.
const KEPT: usize = 64;
/// The most frames one cycle of the publisher may hold.
const MAX_CYCLE: usize = 8;
/// Intervals at one place in the cycle the next is expected from (their median): nine for a
/// steady stream, so that a pause moves it for no more than a few frames; three in a cycle of
/// bursts, so that a burst of another length is followed within two cycles.
const STEADY_SAMPLES: usize = 9;
const BURST_SAMPLES: usize = 3;
/// Arrivals between two looks for the cycle.
const CYCLE_EVERY: usize = 16;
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

/// The frames' pace as the waiter learnt it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pace {
    /// Frames per cycle: 1 for a steady stream, more where they come in bursts; 0 where no cycle
    /// of up to eight frames fits (the next frame is then expected after the median of the last
    /// intervals, as in a steady stream).
    pub cycle: usize,
    /// The mean interval between frames over the last cycle (the last nine intervals, if none).
    pub period: Duration,
}

impl std::fmt::Display for Pace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let us = self.period.as_secs_f64() * 1e6;
        match self.cycle {
            1 => write!(f, "frame period {us:.1} us"),
            0 => write!(f, "frame period {us:.1} us on average, irregular"),
            n => write!(
                f,
                "frame period {us:.1} us on average, in bursts of {n} every {:.1} us",
                us * n as f64
            ),
        }
    }
}

/// The waiting side of the service's loop.
pub struct Waiter {
    strategy: WaitStrategy,
    /// The interval expected before the next frame, and the longest of those it is expected
    /// from (in a cycle, where the spin window closes).
    next: Option<(Duration, Duration)>,
    /// The last intervals between consecutive frames, a ring: the `k`th recorded at `k % KEPT`.
    intervals: [Duration; KEPT],
    recorded: usize,
    /// Frames per cycle (0: none fits).
    cycle: usize,
    last_arrival: Option<Instant>,
    /// Smoothed lateness of the timer's wake-ups, which the spin window must start before.
    oversleep: Duration,
}

impl Waiter {
    /// A waiter with no period learnt yet.
    pub fn new(strategy: WaitStrategy) -> Self {
        Waiter {
            strategy,
            next: None,
            intervals: [Duration::ZERO; KEPT],
            recorded: 0,
            cycle: 1,
            last_arrival: None,
            oversleep: Duration::from_micros(50),
        }
    }

    /// The pace learnt so far.
    pub fn pace(&self) -> Option<Pace> {
        self.next?;
        let span = match self.cycle {
            0 => STEADY_SAMPLES,
            n => n,
        }
        .min(self.recorded);
        let sum: Duration = (1..=span).map(|back| self.interval(back)).sum();
        Some(Pace {
            cycle: self.cycle,
            period: sum / span as u32,
        })
    }

    /// The interval recorded `back` intervals ago (1: the last).
    fn interval(&self, back: usize) -> Duration {
        self.intervals[(self.recorded - back) % KEPT]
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
            self.intervals[self.recorded % KEPT] = at.saturating_duration_since(last);
            self.recorded += 1;
            if self.recorded.is_multiple_of(CYCLE_EVERY) {
                self.cycle = self.find_cycle();
            }
            self.next = Some(self.expected_interval());
        }
        self.last_arrival = Some(at);
    }

    /// The interval expected before the next frame: the median of the last few a cycle, two
    /// cycles, ... before it (with no cycle, of the last few); and the longest of those.
    fn expected_interval(&self) -> (Duration, Duration) {
        let mut samples = [Duration::ZERO; STEADY_SAMPLES];
        let (step, wanted) = match self.cycle {
            0 | 1 => (1, STEADY_SAMPLES),
            n => (n, BURST_SAMPLES),
        };
        let mut taken = 0;
        // the next interval's place in the cycle is `step` back, then `2 step`, ...
        let mut back = step;
        while taken < wanted && back <= self.recorded.min(KEPT) {
            samples[taken] = self.interval(back);
            taken += 1;
            back += step;
        }
        if taken == 0 {
            // fewer intervals than a cycle: the last one
            return (self.interval(1), self.interval(1));
        }
        let known = &mut samples[..taken];
        known.sort_unstable();
        (known[taken / 2], known[taken - 1])
    }

    /// The fewest frames per cycle whose intervals repeat from one cycle to the next (each
    /// within half the longer of the two, or `LEAD_MIN`) in all but an eighth of the kept
    /// ones; 0 if none does. Until enough are kept, a steady stream (1).
    fn find_cycle(&self) -> usize {
        let kept = self.recorded.min(KEPT);
        if kept < 3 * MAX_CYCLE {
            return 1;
        }
        // every length compared over the same intervals
        let compared = kept - MAX_CYCLE;
        let agree = |a: Duration, b: Duration| a.abs_diff(b) <= a.max(b) / 2 + LEAD_MIN;
        (1..=MAX_CYCLE)
            .find(|&n| {
                let differ = (1..=compared)
                    .filter(|&back| !agree(self.interval(back), self.interval(back + n)))
                    .count();
                differ * 8 <= compared
            })
            .unwrap_or(0)
    }

    /// The spin window around the next frame: it opens early enough for the timer's lateness
    /// (twice its smoothed value) and closes a sixteenth of a period after the frame is due (in a
    /// cycle, or when the latest interval it was expected from would have brought it, if that is
    /// later); the part before the frame is due never covers more than 3/8 of the interval.
    fn expected(&self) -> Option<(Instant, Instant)> {
        let (last, (period, latest)) = (self.last_arrival?, self.next?);
        let due = last + period;
        let before = (self.oversleep * 2 + LEAD_MIN).min(period * 3 / 8);
        let after = (period / 16).clamp(LEAD_MIN, LEAD_MAX);
        // in a cycle of bursts, the intervals at the next one's place agree within half of the
        // longest: a window to the latest of them is about that long
        let closes = match self.cycle {
            0 | 1 => due + after,
            _ => (due + after).max(last + latest.min(period * 3 / 2) + LEAD_MIN),
        };
        Some((due - before, closes))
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
        let p = w.next.unwrap().0;
        assert_eq!(w.pace().unwrap().cycle, 1);
        assert!(
            p.abs_diff(Duration::from_micros(833)) < Duration::from_micros(2),
            "{p:?}"
        );
        // a pause of a second is one interval of nine: the median stays
        w.arrived(at + Duration::from_secs(1), true);
        w.arrived(at + Duration::from_secs(3), false);
        assert_eq!(w.next.unwrap().0, p);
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
        assert_eq!(w.next.unwrap().0, Duration::from_micros(16));
        for _ in 0..5 {
            at += Duration::from_micros(833);
            w.arrived(at, true);
        }
        assert_eq!(w.next.unwrap().0, Duration::from_micros(833));
    }

    /// ArduPilot SITL's pace: the 4 physics steps of each autopilot loop back to back, `short`
    /// apart (`jitter` more for the first and the last), then the rest of the loop's 3333 us.
    fn bursts(w: &mut Waiter, at: &mut Instant, loops: usize, short: u64, jitter: u64) {
        for k in 0..loops * 4 {
            let gap = match k % 4 {
                0 => 3333 - 3 * short - 2 * jitter,
                _ => short + jitter * (k as u64 % 2),
            };
            *at += Duration::from_micros(gap);
            w.arrived(*at, true);
        }
    }

    #[test]
    fn bursts_of_frames_are_learnt_as_a_cycle_and_the_gap_after_each_is_slept() {
        let mut w = Waiter::new(WaitStrategy::Hybrid);
        let mut at = Instant::now();
        w.arrived(at, true);
        bursts(&mut w, &mut at, 50, 80, 60);
        let pace = w.pace().unwrap();
        assert_eq!(pace.cycle, 4, "{pace:?}");
        assert!(pace.period.abs_diff(Duration::from_micros(833)) < Duration::from_micros(2));
        assert_eq!(
            pace.to_string(),
            "frame period 833.2 us on average, in bursts of 4 every 3333.0 us"
        );
        // the last of a burst: the next comes after the loop's gap, and the window opens shortly
        // before it, twice the timer's lateness (50 us before any was measured) and 20 us (the
        // waiter sleeps until then rather than on the frame event)
        let long = Duration::from_micros(3333 - 240 - 120);
        assert_eq!(w.next.unwrap().0, long);
        let (opens, closes) = w.expected().unwrap();
        assert_eq!(opens - at, long - Duration::from_micros(120));
        assert_eq!(closes - at, long + long / 16);
        // within a burst the window opens at most 3/8 of the interval early, and closes after
        // the latest of the intervals seen there
        at += long;
        w.arrived(at, true);
        let short = Duration::from_micros(140);
        assert_eq!(w.next.unwrap().0, short);
        let (opens, closes) = w.expected().unwrap();
        assert_eq!(opens - at, short - short * 3 / 8);
        assert_eq!(closes - at, short + LEAD_MIN);
    }

    #[test]
    fn a_burst_of_another_length_is_followed_within_two_cycles() {
        let mut w = Waiter::new(WaitStrategy::Hybrid);
        let mut at = Instant::now();
        w.arrived(at, true);
        bursts(&mut w, &mut at, 30, 100, 0);
        // one burst of five: the cycle shifts by one frame
        at += Duration::from_micros(100);
        w.arrived(at, true);
        bursts(&mut w, &mut at, 2, 100, 0);
        assert_eq!(w.next.unwrap().0, Duration::from_micros(3033));
        assert_eq!(w.pace().unwrap().cycle, 4);
    }

    #[test]
    fn a_jittery_steady_stream_is_a_cycle_of_one_and_an_irregular_one_expects_its_median() {
        let mut w = Waiter::new(WaitStrategy::Hybrid);
        let mut at = Instant::now();
        for k in 0..200u64 {
            // 833 us, up to 30 % off
            at += Duration::from_micros(833 + (k * 7919 % 500) - 250);
            w.arrived(at, true);
        }
        assert_eq!(w.pace().unwrap().cycle, 1);
        let mut w = Waiter::new(WaitStrategy::Hybrid);
        for k in 0..200u64 {
            // anything from 50 us to 5 ms
            at += Duration::from_micros(50 + (k * k * 7919 % 4950));
            w.arrived(at, true);
        }
        assert_eq!(w.pace().unwrap().cycle, 0);
        let mut last_nine: Vec<Duration> = (0..9).map(|back| w.interval(back + 1)).collect();
        last_nine.sort();
        assert_eq!(w.next.unwrap().0, last_nine[4]);
    }
}
