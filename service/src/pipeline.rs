//! One frame in, its residual out: validation, PWM to virtual inputs, the yaw-scheduled observer,
//! fault detection, and the alarm events of the frame. The same code runs live (`serve`) and
//! offline (`replay`, campaigns), which is why their residuals (alarms included) agree bit for bit.

use observer::config::MAX_ACCEL_DELAY_FRAMES;
use observer::design::DesignError;
use observer::detection::detector::{Decision, Detector, Sample};
use observer::detection::settings::DetectionError;
use observer::luenberger::StepError;
use observer::mixer::{Mixer, RotorLag};
use observer::model::{InputVector, StateVector};
use observer::model_fit::{FitFrame, Misfit, ModelFit};
use observer::output::{N_OUTPUTS, Output, OutputVector};
use observer::schedule::{Relinearisation, YawScheduled};
use wire::{Alarm, AlarmEvent, Frame, RejectReason, Residual, Status};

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
    /// Physics time since the previous frame received, us (`None` for the first).
    pub period_us: Option<u64>,
    /// Whether the frame directly follows the previous one received.
    pub consecutive: bool,
    /// The detector's decision (the alarms are also in the residual).
    pub decision: Decision,
    /// Whether the detector's tests took this frame (taken by the observer, airborne).
    pub tested: bool,
    /// Whether the tests started again at this frame (the observer (re)initialised, or lift-off).
    pub restarted: bool,
    /// Whether the observer stepped across lost frames to this one.
    pub resumed: bool,
    /// What the model gets wrong, at the frame the check found it (once per run): the detector
    /// names no sensor from then on, an `unexplained` alarm stands.
    pub misfit: Option<Misfit>,
}

impl Processed {
    /// The frame's outcome as the detector took it (to run another detector beside it, or a
    /// calibration).
    pub fn sample(&self) -> Sample<'_> {
        Sample {
            time_us: self.residual.time_us,
            tested: self.tested,
            restarted: self.restarted,
            resumed: self.resumed,
            y: &self.residual.y,
            r: &self.residual.r,
        }
    }

    /// The frame's alarm events: the clears first, then the raise.
    pub fn events(&self) -> impl Iterator<Item = AlarmEvent> + use<> {
        let (residual, decision) = (self.residual, self.decision);
        let event = move |class: Alarm, raised: bool| AlarmEvent {
            alarms: residual.alarms,
            ..AlarmEvent::bare(
                residual.instance,
                residual.frame_count,
                residual.time_us,
                class.bit(),
                raised,
            )
        };
        let raise = decision.raised.map(move |c| {
            let mut e = event(c, true);
            e.candidates = decision.candidates;
            if let Some(f) = decision.evidence {
                // TESTS' order is the wire's, after its `none`
                e.test = f.test as u32 + 1;
                e.signal = f.signal.index();
                (e.statistic, e.threshold) = (f.statistic, f.threshold);
            }
            e
        });
        Alarm::in_bits(decision.cleared)
            .map(move |c| event(c, false))
            .chain(raise)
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
    read: ReadDelay,
    validator: Validator,
    observer: YawScheduled,
    detector: Detector,
    fit: ModelFit,
    /// Height above home above which it is taken to be airborne, m.
    airborne_height: f64,
    /// Whether the last frame taken had the vehicle airborne.
    airborne: bool,
    mask: [bool; N_OUTPUTS],
    /// The last estimate, reported with refused frames (NaN before the first).
    last_state: StateVector,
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
            read: ReadDelay::new(config.observer.accel_delay_frames),
            validator: Validator::new(&config.vehicle, &settings.frames, measured),
            observer,
            detector,
            fit: ModelFit::new(&config.vehicle),
            airborne_height: settings.detection.airborne_height,
            airborne: false,
            mask,
            last_state: StateVector::repeat(f64::NAN),
        })
    }

    /// Yaw of the linearisation point in use, rad.
    pub fn psi0(&self) -> f64 {
        self.observer.psi0()
    }

    /// Whether the detector tests anything (a calibrated `[detection]` table).
    pub fn detects(&self) -> bool {
        self.detector.signals().next().is_some()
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
        let (verdict, continuity) = self.validator.judge(frame, &y);
        let (status, reason, interval_us) = match verdict {
            Verdict::Refuse(reason) => (Status::Rejected, reason, 0),
            Verdict::Start(None) => (Status::Initialising, RejectReason::None, 0),
            Verdict::Start(Some(reason)) => {
                self.observer.reset();
                (Status::Reinitialised, reason, 0)
            }
            Verdict::Take {
                missed,
                interval_us,
            } => (Status::Ok, gap(missed), interval_us),
        };
        let (status, reason, u) = if status == Status::Rejected {
            (status, reason, None)
        } else {
            match self.step(frame, &y, interval_us, &mut residual) {
                Ok(u) => {
                    self.validator.taken(frame);
                    (status, reason, Some(u))
                }
                Err(refused) => (Status::Rejected, refused, None),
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
        // stepped across frames it never saw (lost, or refused)
        let resumed = status == Status::Ok && reason == RejectReason::FrameGap;
        let decision = self.detector.update(Sample {
            time_us: frame.time_us,
            tested,
            restarted,
            resumed,
            y: &residual.y,
            r: &residual.r,
        });
        residual.alarms = decision.alarms;
        let misfit = match u {
            Some(u) if tested && !restarted && !resumed && self.detector.quiet() => {
                self.judge_fit(&residual, &u, interval_us)
            }
            _ => {
                self.fit.skip();
                None
            }
        };
        Processed {
            residual,
            lost: continuity.lost,
            period_us: continuity.period_us,
            consecutive: continuity.consecutive,
            decision,
            tested,
            restarted,
            resumed,
            misfit,
        }
    }

    /// Takes a fault-free airborne frame into the model-fit check; the misfit when it is found
    /// (the detector then stands an `unexplained` alarm instead of naming sensors).
    fn judge_fit(
        &mut self,
        residual: &Residual,
        u: &InputVector,
        interval_us: u64,
    ) -> Option<Misfit> {
        let (y, r) = (&residual.y, &residual.r);
        let z = Output::AccelZ.index();
        let gyro = Output::GyroX.index();
        let misfit = self.fit.take(FitFrame {
            dt: interval_us as f64 * 1e-6,
            u,
            gyro: [y[gyro], y[gyro + 1], y[gyro + 2]],
            accel_z: (y[z], y[z] + r[z]),
        });
        if misfit.is_some() {
            self.detector.model_misfit();
        }
        misfit
    }

    /// Whether the last frame asked for a re-linearisation.
    pub fn relinearisation_due(&self) -> bool {
        self.observer.relinearisation_due()
    }

    /// Re-linearises at the current yaw if the last frame asked for it (allocates: call it after
    /// the residual is published).
    pub fn relinearise_if_due(&mut self) -> Option<Relinearisation> {
        self.observer.relinearise_if_due()
    }

    /// Steps the observer to the frame, `interval_us` after the frame it took before.
    fn step(
        &mut self,
        frame: &Frame,
        y: &OutputVector,
        interval_us: u64,
        residual: &mut Residual,
    ) -> Result<InputVector, RejectReason> {
        // the validator has checked the motors, so only a wholly unexpected input fails here
        let commanded = self
            .mixer
            .speeds_sq(frame.channels())
            .map_err(|_| RejectReason::UndrivenMotor)?;
        // the rotors' lag over the interval since the frame the observer last took (none: the
        // first frame of a run, which starts steady); the lag moves on only with a frame it takes
        let dt = if self.observer.observer().started() {
            interval_us as f64 * 1e-6
        } else {
            0.0
        };
        let (mut rotors, mut read) = (self.rotors.clone(), self.read.clone());
        let u = self.mixer.wrench(&rotors.mean_speeds_sq(&commanded, dt));
        let ended = rotors.end_speeds_sq().expect("a frame was just taken");
        let u_read = self.mixer.wrench(&read.push(ended, dt == 0.0));
        let estimate = self
            .observer
            .step(interval_us, &u, &u_read, y)
            .map_err(|e| match e {
                StepError::ZeroInterval => RejectReason::TimeBackwards,
                StepError::NonFiniteInput { .. } | StepError::NonFiniteMeasurement { .. } => {
                    RejectReason::NonFinite
                }
            })?;
        (self.rotors, self.read) = (rotors, read);
        self.last_state = estimate.state;
        residual.xhat = estimate.state.into();
        residual.r = estimate.residual.into();
        Ok(u)
    }
}

/// The rotors' `w_i^2` at the end of the last frames taken: what the accelerometer reads, some
/// frames late.
#[derive(Debug, Clone)]
struct ReadDelay {
    ring: [[f64; 4]; MAX_ACCEL_DELAY_FRAMES as usize + 1],
    newest: usize,
    delay: usize,
}

impl ReadDelay {
    fn new(delay: u32) -> ReadDelay {
        ReadDelay {
            ring: [[0.0; 4]; MAX_ACCEL_DELAY_FRAMES as usize + 1],
            newest: 0,
            delay: delay as usize,
        }
    }

    /// Takes a frame's end-of-frame `w_i^2` (`fresh`: the first of a run, which starts
    /// steady) and gives the one `delay` frames before.
    fn push(&mut self, ended: [f64; 4], fresh: bool) -> [f64; 4] {
        if fresh {
            self.ring = [ended; MAX_ACCEL_DELAY_FRAMES as usize + 1];
        }
        let len = self.ring.len();
        self.newest = (self.newest + 1) % len;
        self.ring[self.newest] = ended;
        self.ring[(self.newest + len - self.delay) % len]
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

#[cfg(test)]
mod tests {
    use super::*;
    use observer::detection::detector::Firing;
    use observer::detection::signal::Signal;
    use observer::output::Output;

    #[test]
    fn a_frame_that_moves_the_alarm_gives_its_clear_then_its_raise() {
        let mut r = Residual::pending(2, 7, 1000);
        r.alarms = Alarm::Baro.bit();
        let processed = |decision: Decision| Processed {
            residual: r,
            lost: 0,
            period_us: None,
            consecutive: false,
            decision,
            tested: true,
            restarted: false,
            resumed: false,
            misfit: None,
        };
        let moved = processed(Decision::between(Some(Alarm::Gps), Some(Alarm::Baro)));
        let e: Vec<AlarmEvent> = moved.events().collect();
        assert_eq!(e.len(), 2);
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::Gps.bit(), 0));
        assert_eq!((e[1].alarm, e[1].raised), (Alarm::Baro.bit(), 1));
        assert!(
            e.iter()
                .all(|e| e.instance == 2 && e.frame_count == 7 && e.alarms == r.alarms)
        );
        assert_eq!(processed(Decision::default()).events().count(), 0);
        // two clears at once, and a raise with its evidence and candidates
        let evidence = Firing {
            signal: Signal::Sensor(Output::AccelZ),
            test: 3,
            statistic: 24.5,
            threshold: 4.0,
        };
        let both = processed(Decision {
            alarms: Alarm::Unexplained.bit(),
            raised: Some(Alarm::Unexplained),
            candidates: Alarm::Accel.bit() | Alarm::Actuator.bit(),
            evidence: Some(evidence),
            cleared: Alarm::Gps.bit() | Alarm::Baro.bit(),
        });
        let e: Vec<AlarmEvent> = both.events().collect();
        assert_eq!(e.len(), 3);
        assert!(e[..2].iter().all(|e| e.raised == 0 && e.test == 0));
        let raise = e[2];
        assert_eq!(raise.test, wire::AlarmTest::Onset as u32);
        assert_eq!(wire::SIGNAL_NAMES[raise.signal as usize], "accel_z");
        assert_eq!((raise.statistic, raise.threshold), (24.5, 4.0));
        assert_eq!(
            raise.evidence(),
            "onset of accel_z at 24.50 (threshold 4.00), accel or actuator"
        );
    }
}
