//! Frame validation: what a frame must satisfy to be taken, and what breaks the observer's
//! continuity (a SITL restart, a physics reset, a gap) so that it must start again.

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
    },
    /// Take it as the first frame of a new run: the observer starts again from it.
    Restart(RejectReason),
    /// Refuse it; nothing changes.
    Refuse(RejectReason),
}

/// Checks each frame against the limits and against the previous frame taken.
#[derive(Debug, Clone)]
pub struct Validator {
    pwm_low: f64,
    pwm_high: f64,
    max_period_us: u64,
    /// The measured channels, and the frame groups that hold them.
    mask: [bool; N_OUTPUTS],
    groups: u32,
    /// `frame_count` and `time_us` of the last frame taken.
    last: Option<(u32, u64)>,
}

impl Validator {
    /// A validator for this vehicle's PWM range, these limits and the `measured` channels, with
    /// no frame taken yet.
    pub fn new(vehicle: &Params, limits: &FrameLimits, measured: &[Output]) -> Self {
        let mut mask = [false; N_OUTPUTS];
        measured.iter().for_each(|c| mask[c.index()] = true);
        Validator {
            pwm_low: vehicle.pwm_min - limits.pwm_margin_us,
            pwm_high: vehicle.pwm_max + limits.pwm_margin_us,
            max_period_us: limits.max_period_us,
            mask,
            groups: crate::measurement::groups(measured),
            last: None,
        }
    }

    /// Whether a frame has been taken since the start.
    pub fn started(&self) -> bool {
        self.last.is_some()
    }

    /// Judges one frame whose channels read `y` ([`crate::measurement::measure`]), and
    /// remembers it if it is taken.
    pub fn judge(&mut self, frame: &Frame, y: &OutputVector) -> Verdict {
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
        let verdict = match self.last {
            None => Verdict::Take { missed: 0 },
            Some((count, time_us)) => {
                // frame_count wraps at 2^32: compare by the signed difference
                let advance = frame.frame_count.wrapping_sub(count) as i32;
                if advance == 0 {
                    Verdict::Refuse(RejectReason::Repeated)
                } else if advance < 0 {
                    Verdict::Restart(RejectReason::FrameCountDecreased)
                } else if frame.time_us < time_us {
                    Verdict::Restart(RejectReason::TimeBackwards)
                } else if frame.time_us == time_us {
                    Verdict::Refuse(RejectReason::TimeBackwards)
                } else if frame.time_us - time_us > self.max_period_us {
                    Verdict::Restart(RejectReason::FrameGap)
                } else {
                    Verdict::Take {
                        missed: advance as u32 - 1,
                    }
                }
            }
        };
        if !matches!(verdict, Verdict::Refuse(_)) {
            self.last = Some((frame.frame_count, frame.time_us));
        }
        verdict
    }
}
