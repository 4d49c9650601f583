//! A measuring side's load: frames at a rate (or as fast as they are answered), a warm-up, each
//! round trip timed, the lost ones counted, summed up as a whole and per window; and the frame
//! every transport carries.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use service::timing::Timing;
use wire::Frame;

use crate::BenchError;

/// How many frames at which rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Frames to time (after 200 untimed ones).
    pub frames: u64,
    /// Frames per second; 0: as fast as the answers come.
    pub rate: f64,
    /// Also sum up every window of this many timed frames (0: none), for a soak's rows.
    pub window: u64,
}

/// What one transport measured, as `bench` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measured {
    /// Median round trip, us.
    pub p50_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// 99.9th percentile, us.
    pub p999_us: f64,
    /// Largest, us.
    pub max_us: f64,
    /// Frames never answered (within 10 periods, and at least 20 ms).
    pub lost: u64,
    /// Frames answered later than one period.
    pub deadline_misses: u64,
}

/// What a measuring peer prints: the whole run, and each window of it when asked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// All timed frames.
    #[serde(flatten)]
    pub total: Measured,
    /// Each `--window` frames in turn (the last may be shorter).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub windows: Vec<Measured>,
}

/// A sum-up of a timing and its lost frames.
pub fn measured(timing: &Timing, lost: u64) -> Measured {
    let q = timing.latency();
    let us = |ns: u64| ns as f64 / 1e3;
    Measured {
        p50_us: us(q.p50),
        p99_us: us(q.p99),
        p999_us: us(q.p999),
        max_us: us(q.max),
        lost,
        deadline_misses: timing.deadline_misses,
    }
}

/// Frames each measuring side sends untimed first.
pub const WARM_UP: u64 = 200;

impl Load {
    /// The period between frames, at a fixed rate.
    pub fn period(&self) -> Option<Duration> {
        (self.rate > 0.0).then(|| Duration::from_secs_f64(1.0 / self.rate))
    }

    /// How long an answer may take before the frame counts as lost: 10 periods, and 20 ms at
    /// least.
    pub fn timeout(&self) -> Duration {
        self.period()
            .map_or(Duration::ZERO, |p| p * 10)
            .max(Duration::from_millis(20))
    }

    /// Runs `round_trip(k)` (Some(rtt) or None for lost) for the warm-up and the timed frames, at
    /// the rate, and sums up the timed ones, in all and per window.
    pub fn run(
        &self,
        mut round_trip: impl FnMut(u32) -> Result<Option<Duration>, BenchError>,
    ) -> Result<Report, BenchError> {
        let (mut timing, mut window) = (Timing::default(), Timing::default());
        let (mut lost, mut window_lost, mut windows) = (0, 0, Vec::new());
        let period = self.period();
        let start = Instant::now();
        for k in 1..=(WARM_UP + self.frames) {
            if let Some(p) = period {
                pace(start + p * k as u32);
            }
            let answer = round_trip(k as u32)?;
            if k <= WARM_UP {
                continue;
            }
            match answer {
                Some(rtt) => {
                    let (rtt, deadline) = (
                        rtt.as_nanos() as u64,
                        period.map_or(0, |p| p.as_nanos() as u64),
                    );
                    timing.record_latency(rtt, deadline);
                    window.record_latency(rtt, deadline);
                }
                None => (lost, window_lost) = (lost + 1, window_lost + 1),
            }
            let timed = k - WARM_UP;
            if self.window > 0 && (timed.is_multiple_of(self.window) || timed == self.frames) {
                windows.push(measured(&window, window_lost));
                (window, window_lost) = (Timing::default(), 0);
            }
        }
        Ok(Report {
            total: measured(&timing, lost),
            windows,
        })
    }
}

/// Sleeps until shortly before `due`, then spins to it, as a fixed-rate simulator does.
fn pace(due: Instant) {
    let margin = Duration::from_micros(300);
    let now = Instant::now();
    if due > now + margin {
        std::thread::sleep(due - now - margin);
    }
    while Instant::now() < due {
        std::hint::spin_loop();
    }
}

/// A hover frame on the observer's model (the true state and the sensors as they read it, so
/// that the service takes it whole), built once; [`frame`] stamps it per publish.
pub fn hover() -> Frame {
    let params = observer::params::Params::default();
    let x = observer::model::hover_state([0.0, 0.0, -100.0], 0.1);
    let pwm =
        observer::mixer::Mixer::new(&params).uniform_pwm_for_thrust(params.mass * params.gravity);
    simulator::model_flight::model_frame(&params, &x, [pwm.round() as u16; 4], 0, 0)
}

/// `hover` with this count, one period after the previous one.
pub fn frame(hover: &Frame, k: u32) -> Frame {
    Frame {
        frame_count: k,
        time_us: 1_000_000 + u64::from(k) * 833,
        ..*hover
    }
}
