//! Frame validation: what a frame must satisfy to be taken, and what breaks the observer's
//! continuity (a SITL restart, a physics reset, a gap) so that it must start again.
//!
//! The validator is the one place that remembers the frames before: the last one received and the
//! last one the observer took. Everything below it (the observer's step, the rotors' lag) and
//! above it (deadlines, lost frames, the live source's pacing, subscribers reading the status)
//! takes the intervals, the gaps and the restarts it decides.

use observer::output::{N_OUTPUTS, Output, OutputVector};
use observer::params::Params;
use serde::{Deserialize, Serialize};
use wire::{Frame, RejectReason};

/// Limits a frame is checked against (`[frames]` in the configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrameLimits {
    /// Motor PWM is accepted this far outside `[pwm_min, pwm_max]`, us.
    pub pwm_margin_us: f64,
    /// The longest physics time between two frames that the observer steps across, us; a longer
    /// one re-initialises it.
    pub max_period_us: u64,
}

impl Default for FrameLimits {
    fn default() -> Self {
        FrameLimits {
            pwm_margin_us: 100.0,
            max_period_us: 50_000,
        }
    }
}

impl FrameLimits {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.pwm_margin_us.is_finite() && self.pwm_margin_us >= 0.0) {
            return Err(format!(
                "frames.pwm_margin_us = {} must be 0 or more",
                self.pwm_margin_us
            ));
        }
        if self.max_period_us == 0 {
            return Err("frames.max_period_us must be above 0".to_owned());
        }
        Ok(())
    }
}

/// What to do with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Take it; `missed` frames were skipped just before it.
    Take {
        /// Frames missing between the previous frame taken and this one.
        missed: u32,
        /// Physics time since the previous frame taken, us.
        interval_us: u64,
    },
    /// Take it as the first frame of a run (the first of all, or after a restart, `None`): the
    /// observer starts from it.
    Start(Option<RejectReason>),
    /// Refuse it; nothing changes.
    Refuse(RejectReason),
}

/// A frame against the frame received before it, whatever became of either.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Continuity {
    /// Frames that never arrived between the previous frame received and this one: only a
    /// forward jump of `frame_count` loses frames; a restart or a repeat loses none.
    pub lost: u32,
    /// Physics time since the previous frame received, us (0 when time went back; `None` for
    /// the first frame).
    pub period_us: Option<u64>,
    /// Whether its `frame_count` directly follows the previous frame's.
    pub consecutive: bool,
}

/// Checks each frame against the limits and against the frames before it.
#[derive(Debug, Clone)]
pub struct Validator {
    pwm_low: f64,
    pwm_high: f64,
    max_period_us: u64,
    /// The measured channels, and the frame groups that hold them.
    mask: [bool; N_OUTPUTS],
    groups: u32,
    /// `frame_count` and `time_us` of the last frame received.
    received: Option<(u32, u64)>,
    /// `frame_count` and `time_us` of the last frame the observer took.
    taken: Option<(u32, u64)>,
}

impl Validator {
    /// A validator for this vehicle's PWM range, these limits and the `measured` channels, with
    /// no frame received yet.
    pub fn new(vehicle: &Params, limits: &FrameLimits, measured: &[Output]) -> Self {
        let mut mask = [false; N_OUTPUTS];
        measured.iter().for_each(|c| mask[c.index()] = true);
        Validator {
            pwm_low: vehicle.pwm_min - limits.pwm_margin_us,
            pwm_high: vehicle.pwm_max + limits.pwm_margin_us,
            max_period_us: limits.max_period_us,
            mask,
            groups: crate::measurement::groups(measured),
            received: None,
            taken: None,
        }
    }

    /// Judges one frame whose channels read `y` ([`crate::measurement::measure`]) and notes its
    /// arrival; a frame to take is remembered as taken only once [`Validator::taken`] says so.
    pub fn judge(&mut self, frame: &Frame, y: &OutputVector) -> (Verdict, Continuity) {
        let continuity = match self.received {
            None => Continuity::default(),
            Some((count, time_us)) => {
                // frame_count wraps at 2^32: compare by the signed difference
                let advance = frame.frame_count.wrapping_sub(count) as i32;
                Continuity {
                    lost: (advance - 1).max(0) as u32,
                    period_us: Some(frame.time_us.saturating_sub(time_us)),
                    consecutive: advance == 1,
                }
            }
        };
        self.received = Some((frame.frame_count, frame.time_us));
        (self.verdict(frame, y), continuity)
    }

    /// Remembers `frame`, just judged to be taken, as the last frame the observer took.
    pub fn taken(&mut self, frame: &Frame) {
        self.taken = Some((frame.frame_count, frame.time_us));
    }

    fn verdict(&self, frame: &Frame, y: &OutputVector) -> Verdict {
        if frame.valid & self.groups != self.groups {
            return Verdict::Refuse(RejectReason::SensorMissing);
        }
        if (0..N_OUTPUTS).any(|i| self.mask[i] && !y[i].is_finite()) {
            return Verdict::Refuse(RejectReason::NonFinite);
        }
        let channels = frame.channels();
        for motor in 0..4 {
            let pwm = f64::from(channels.get(motor).copied().unwrap_or(0));
            if pwm == 0.0 {
                return Verdict::Refuse(RejectReason::UndrivenMotor);
            }
            if !(self.pwm_low..=self.pwm_high).contains(&pwm) {
                return Verdict::Refuse(RejectReason::PwmOutOfRange);
            }
        }
        let Some((count, time_us)) = self.taken else {
            return Verdict::Start(None);
        };
        let advance = frame.frame_count.wrapping_sub(count) as i32;
        if advance == 0 {
            Verdict::Refuse(RejectReason::Repeated)
        } else if advance < 0 {
            Verdict::Start(Some(RejectReason::FrameCountDecreased))
        } else if frame.time_us < time_us {
            Verdict::Start(Some(RejectReason::TimeBackwards))
        } else if frame.time_us == time_us {
            Verdict::Refuse(RejectReason::TimeBackwards)
        } else if frame.time_us - time_us > self.max_period_us {
            Verdict::Start(Some(RejectReason::FrameGap))
        } else {
            Verdict::Take {
                missed: advance as u32 - 1,
                interval_us: frame.time_us - time_us,
            }
        }
    }
}
