//! The autopilot's own rule, as the baseline the detector is measured against: each sensor
//! channel's residual, normalised by its fault-free mean and sigma, is gated at 5 sigma (EKF3's
//! default innovation gates are 5 sigma), and a channel outside its gate for 1 s in a row raises
//! an alarm (Copter's EKF failsafe acts after about 1 s of bad innovations). The alarm names the
//! sensor of the first channel to fail; it cannot name an actuator, nor tell a fault from its
//! consequences.

use crate::output::{Output, Sensor};

use super::change::Jump;
use super::detector::{Decision, Sample};
use super::settings::{DetectionError, DetectionSettings};
use wire::Alarm;

/// The gate, sigmas.
pub const GATE_SIGMAS: f64 = 5.0;
/// How long a channel must stay outside the gate, s.
pub const PERSISTENCE_S: f64 = 1.0;

/// The autopilot-like gate of one vehicle.
#[derive(Debug, Clone)]
pub struct Gate {
    channels: Vec<(Output, f64, f64, Jump)>,
    alarm: Option<Alarm>,
}

impl Gate {
    /// The gate over the measured sensor channels the calibration covers.
    pub fn new(settings: &DetectionSettings, measured: &[Output]) -> Result<Gate, DetectionError> {
        settings.validate()?;
        let frames = settings.frames(PERSISTENCE_S);
        let channels = if settings.enabled() {
            measured
                .iter()
                .filter_map(|o| {
                    let c = settings.channel.get(o.name())?;
                    Some((*o, c.mean, c.sigma, Jump::new(GATE_SIGMAS, frames, frames)))
                })
                .collect()
        } else {
            Vec::new()
        };
        Ok(Gate {
            channels,
            alarm: None,
        })
    }

    /// Takes one frame's outcome (as [`Detector::update`](super::detector::Detector::update)).
    pub fn update(&mut self, sample: Sample) -> Decision {
        let (taken, r) = (sample.tested, sample.r);
        let before = self.alarm;
        if sample.restarted {
            self.channels.iter_mut().for_each(|c| c.3.reset());
            self.alarm = None;
        }
        if taken {
            let mut first = None;
            let mut any = false;
            for (output, mean, sigma, gate) in &mut self.channels {
                let value = r[output.index()];
                if value.is_finite() && gate.update((value - *mean) / *sigma) {
                    any = true;
                    first = first.or(Some(*output));
                }
            }
            self.alarm = match (self.alarm, first) {
                (Some(class), _) if any => Some(class),
                (None, Some(output)) => Some(class_of(output.sensor())),
                _ => None,
            };
        }
        Decision::between(before, self.alarm)
    }
}

fn class_of(sensor: Sensor) -> Alarm {
    match sensor {
        Sensor::Gps => Alarm::Gps,
        Sensor::Baro => Alarm::Baro,
        Sensor::Gyro => Alarm::Gyro,
        Sensor::Accel => Alarm::Accel,
        Sensor::Ahrs => Alarm::Attitude,
        Sensor::Truth => Alarm::Unexplained,
    }
}
