//! One frame in, its residual out: validation, PWM to virtual inputs, the yaw-scheduled observer,
//! fault detection. The same code runs live (`serve`) and offline (`replay`), which is why their
//! residuals (alarms included) agree bit for bit.

use observer::design::DesignError;
use observer::detection::detector::{Decision, Detector, Sample};
use observer::detection::settings::DetectionError;
use observer::mixer::{Mixer, RotorLag};
use observer::model::StateVector;
use observer::observer::StepError;
use observer::output::{N_OUTPUTS, Output, OutputVector};
use observer::schedule::{Relinearisation, YawScheduled};
use wire::{Frame, RejectReason, Residual, Status};

use crate::measurement::measure;
use crate::settings::Settings;
use crate::validate::{Validator, Verdict};

/// What the pipeline made of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Processed {
    /// The answer to publish (`compute_ns` left at 0 for the caller to fill).
    pub residual: Residual,
    /// Frames that never arrived between the previous frame received and this one.
    pub lost: u32,
    /// The detector's decision (the alarms are also in the residual).
    pub decision: Decision,
    /// Whether the detector's tests took this frame (taken by the observer, airborne).
    pub tested: bool,
    /// Whether the tests started again at this frame (the observer (re)initialised, or lift-off).
    pub restarted: bool,
}

impl Processed {
    /// The frame's outcome as the detector took it (to run another detector beside it, or a
    /// calibration).
    pub fn sample(&self) -> Sample<'_> {
        Sample {
            time_us: self.residual.time_us,
            tested: self.tested,
            restarted: self.restarted,
            y: &self.residual.y,
            r: &self.residual.r,
        }
    }
}

/// Why a pipeline cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PipelineError {
    /// The observer cannot be designed.
    #[error(transparent)]
    Design(#[from] DesignError),
    /// The `[detection]` table cannot be used.
    #[error(transparent)]
    Detection(#[from] DetectionError),
}

/// The per-frame pipeline of one vehicle.
#[derive(Debug, Clone)]
pub struct Pipeline {
    mixer: Mixer,
    rotors: RotorLag,
    validator: Validator,
    observer: YawScheduled,
    detector: Detector,
    /// Height above home above which it is taken to be airborne, m.
    airborne_height: f64,
    /// Whether the last frame taken had the vehicle airborne.
    airborne: bool,
    mask: [bool; N_OUTPUTS],
    /// The last estimate, reported with refused frames (NaN before the first).
    last_state: StateVector,
    /// `frame_count` of the last frame received, whatever became of it.
    last_received: Option<u32>,
}

impl Pipeline {
    /// The pipeline the settings describe; designs the observer (places H) now.
    pub fn new(settings: &Settings) -> Result<Pipeline, PipelineError> {
        let config = settings.observer_config();
        let observer = YawScheduled::new(&config)?;
        let measured = &config.observer.measured;
        let detector = Detector::new(&settings.detection, measured)?;
        let mut mask = [false; N_OUTPUTS];
        measured.iter().for_each(|c| mask[c.index()] = true);
        Ok(Pipeline {
            mixer: Mixer::new(&config.vehicle),
            rotors: RotorLag::new(config.vehicle.motor_time_constant),
            validator: Validator::new(&config.vehicle, &settings.frames, measured),
            observer,
            detector,
            airborne_height: settings.detection.airborne_height,
            airborne: false,
            mask,
            last_state: StateVector::repeat(f64::NAN),
            last_received: None,
        })
    }

    /// Yaw of the linearisation point in use, rad.
    pub fn psi0(&self) -> f64 {
        self.observer.psi0()
    }

    /// Whether the detector tests anything (a calibrated `[detection]` table).
    pub fn detects(&self) -> bool {
        self.detector.residues().next().is_some()
    }

    /// Discretisations computed so far.
    pub fn discretisations_computed(&self) -> u64 {
        self.observer.observer().discretisations_computed()
    }

    /// Processes one frame. Never allocates, never panics on any frame content.
    pub fn process(&mut self, frame: &Frame) -> Processed {
        let y = measure(frame);
        let mut residual = Residual::pending(frame.instance, frame.frame_count, frame.time_us);
        residual.y = masked(&y, &self.mask);
        let initialising = !self.validator.started();
        let (status, reason) = match self.validator.judge(frame, &y) {
            Verdict::Refuse(reason) => (Status::Rejected, reason),
            Verdict::Restart(reason) => {
                self.observer.reset();
                (Status::Reinitialised, reason)
            }
            Verdict::Take { missed } if initialising => (Status::Initialising, gap(missed)),
            Verdict::Take { missed } => (Status::Ok, gap(missed)),
        };
        let (status, reason) = if status == Status::Rejected {
            (status, reason)
        } else {
            match self.step(frame, &y, &mut residual) {
                Ok(()) => (status, reason),
                Err(refused) => (Status::Rejected, refused),
            }
        };
        if status == Status::Rejected {
            residual.xhat = self.last_state.into();
        }
        residual.status = status as u32;
        residual.reason = reason as u32;
        // the tests run in flight only: on the ground the model knows no ground reaction; they
        // start again (after their warm-up) when the vehicle lifts off
        let taken = status != Status::Rejected;
        let airborne = if taken {
            height(&residual.y) > self.airborne_height
        } else {
            self.airborne
        };
        let restarted = matches!(status, Status::Initialising | Status::Reinitialised)
            || (airborne && !self.airborne);
        self.airborne = airborne;
        let tested = taken && airborne;
        let decision = self.detector.update(Sample {
            time_us: frame.time_us,
            tested,
            restarted,
            y: &residual.y,
            r: &residual.r,
        });
        residual.alarms = decision.alarms;
        // only a forward jump loses frames; a restart or a repeat loses none
        let lost = self.last_received.map_or(0, |previous| {
            let advance = frame.frame_count.wrapping_sub(previous) as i32;
            (advance - 1).max(0) as u32
        });
        self.last_received = Some(frame.frame_count);
        Processed {
            residual,
            lost,
            decision,
            tested,
            restarted,
        }
    }

    /// Re-linearises at the current yaw if the last frame asked for it (allocates: call it after
    /// the residual is published).
    pub fn relinearise_if_due(&mut self) -> Option<Relinearisation> {
        self.observer.relinearise_if_due()
    }

    fn step(
        &mut self,
        frame: &Frame,
        y: &OutputVector,
        residual: &mut Residual,
    ) -> Result<(), RejectReason> {
        // the validator has checked the motors, so only a wholly unexpected input fails here
        let commanded = self
            .mixer
            .speeds_sq(frame.channels())
            .map_err(|_| RejectReason::UndrivenMotor)?;
        // the rotors' lag over the period since the frame the observer last took (none: the first
        // frame of a run, which starts steady); the lag moves on only with a frame it takes
        let dt = self
            .observer
            .observer()
            .last_time_us()
            .map_or(0.0, |t| frame.time_us.saturating_sub(t) as f64 * 1e-6);
        let mut rotors = self.rotors.clone();
        let u = self.mixer.wrench(&rotors.mean_speeds_sq(&commanded, dt));
        let estimate = self
            .observer
            .step(frame.time_us, &u, y)
            .map_err(|e| match e {
                StepError::TimeNotIncreasing { .. } => RejectReason::TimeBackwards,
                StepError::NonFiniteInput { .. } | StepError::NonFiniteMeasurement { .. } => {
                    RejectReason::NonFinite
                }
            })?;
        self.rotors = rotors;
        self.last_state = estimate.state;
        residual.xhat = estimate.state.into();
        residual.r = estimate.residual.into();
        Ok(())
    }
}

/// Height above home from the measured channels: the larger of the barometer's and the GPS's
/// (so that one faulty sensor cannot suspend the tests), infinite when neither is measured.
fn height(y: &[f64; N_OUTPUTS]) -> f64 {
    let (baro, gps) = (y[Output::BaroAlt.index()], -y[Output::GpsD.index()]);
    match (baro.is_nan(), gps.is_nan()) {
        (true, true) => f64::INFINITY,
        _ => baro.max(gps),
    }
}

/// A taken frame's reason: none, or the gap it stepped across.
fn gap(missed: u32) -> RejectReason {
    if missed > 0 {
        RejectReason::FrameGap
    } else {
        RejectReason::None
    }
}

fn masked(y: &OutputVector, mask: &[bool; N_OUTPUTS]) -> [f64; N_OUTPUTS] {
    std::array::from_fn(|i| if mask[i] { y[i] } else { f64::NAN })
}
