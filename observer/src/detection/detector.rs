//! The detector of one vehicle: each residual normalised by its fault-free noise, its three
//! change tests, and isolation of the sensor at fault from which residuals respond and how.
//!
//! Each residual `r` is followed by a slow baseline `b` (the mean of the warm-up, then an
//! exponential mean over `baseline_s`, frozen while an alarm stands), and the tests see
//! - the departure `z = (r - b) / sigma_departure`: a step test, for jumps;
//! - the departure's mean over blocks of `block_s`, normalised by the block means' own sigma:
//!   Page's CUSUM, for biases and drifts. The residuals are correlated over a few tens of
//!   milliseconds, so block means are nearly independent, as the CUSUM assumes, and a manoeuvre's
//!   brief model error weighs less than a bias that stays. The CUSUM restarts when the last
//!   blocks are back within a sigma, so that its alarm ends with the shift;
//! - the step `(r_k - r_{k-1}) / sigma_step`, clipped to 4: a variance test, for added noise. The observer's
//!   residuals move smoothly in fault-free flight (lag-1 autocorrelation 0.97 to 1.0 at 1200 Hz),
//!   so the frame-to-frame step is where white noise stands out, and a smooth shift (a motor
//!   losing thrust) adds no spread to it.
//!
//! Isolation uses the structure of the residuals (structured residuals, Gertler 1998): which
//! sensor's residuals respond in the first `decide_s` of an alarm (three times that when only the
//! accelerometer's do, so that a motor's torque can show in the rates), and by which test, gives
//! the class by the table of [`Alarm`]. The class holds until every test has been quiet for
//! `release_s`: what follows the first frames (the estimate pulled by a faulty sensor, which then
//! disagrees with the others) is the same fault's consequence. One fault at a time is assumed.
//! A GPS alarm also holds while the fixes stay off the position their own velocity carries from
//! the last fix trusted ([`GlitchHold`]): the observer follows a glitch, the carried position
//! does not.

use crate::output::{N_OUTPUTS, Output, Sensor};

use super::change::{Cusum, Jump, Variance, settled};
use super::hold::GlitchHold;
use super::settings::{ChannelCalibration, DetectionError, DetectionSettings};
use super::signal::{Parity, ParityValues, Signal};
use wire::Alarm;

/// One frame's outcome, as the detector takes it.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// The frame's physics time, us.
    pub time_us: u64,
    /// Whether the tests take this frame (the observer took it and the vehicle is airborne): a
    /// frame they do not take changes nothing.
    pub tested: bool,
    /// Whether the tests start again at it (the observer (re)initialised, or the vehicle lifted
    /// off): they wait out their warm-up.
    pub restarted: bool,
    /// Whether frames were lost just before it (the observer stepped across them): the
    /// residuals move for a while by the inputs the observer did not see, so the tests wait
    /// [`GAP_SETTLE_S`] and take their steps afresh.
    pub resumed: bool,
    /// The measurement over all output channels (NaN where not measured).
    pub y: &'a [f64; N_OUTPUTS],
    /// The residual over all output channels (NaN where not measured).
    pub r: &'a [f64; N_OUTPUTS],
}

/// Which tests of a residual stand in alarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Evidence {
    /// The step test on the departure.
    pub jump: bool,
    /// The CUSUM of the departure's block means.
    pub shift: bool,
    /// The variance test on the frame-to-frame step.
    pub noise: bool,
    /// A single frame-to-frame step beyond its threshold (the onset of a bias or of a lost
    /// thrust, which the observer then follows).
    pub onset: bool,
}

impl Evidence {
    /// Whether any test stands.
    pub fn any(self) -> bool {
        self.jump || self.shift || self.noise || self.onset
    }

    fn or(self, other: Evidence) -> Evidence {
        Evidence {
            jump: self.jump || other.jump,
            shift: self.shift || other.shift,
            noise: self.noise || other.noise,
            onset: self.onset || other.onset,
        }
    }
}

/// The tests' statistics after the last sample, for calibration and display.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Statistics {
    /// Samples taken since the detector was built.
    pub count: u64,
    /// The residual's value.
    pub value: f64,
    /// The departure from the baseline, in the residual's unit.
    pub departure: f64,
    /// The change since the previous frame, in the residual's unit (NaN for the first, and for a
    /// frame that repeats its sensor's last sample).
    pub step: f64,
    /// The departure's mean over the block this sample ended, in the residual's unit (NaN when
    /// it ended none).
    pub block: f64,
    /// `|departure| / sigma_departure`.
    pub z: f64,
    /// The CUSUM's larger sum.
    pub cusum: f64,
    /// The variance ratio of the normalised step.
    pub variance: f64,
    /// `|step| / sigma_step`.
    pub step_z: f64,
}

/// One residual's baseline and tests.
#[derive(Debug, Clone)]
struct Monitor {
    signal: Signal,
    calibration: ChannelCalibration,
    /// 1 / sigma_departure, 1 / sigma_block, 1 / sigma_step, 1 / block_len.
    inverse: [f64; 4],
    /// How far the baseline follows each sample (0 for a GPS step, whose baseline is the
    /// calibrated mean: it is zero-mean by construction, and a baseline learnt from the few fixes
    /// of a warm-up, a take-off's, is off by more than the test's threshold).
    baseline_weight: f64,
    baseline: f64,
    previous: f64,
    block_len: u32,
    block_n: u32,
    block_sum: f64,
    jump: Jump,
    cusum: Cusum,
    /// Whether the CUSUM stood in alarm at the last block's end.
    shift: bool,
    /// The last few block means, block sigmas (an exponential mean over [`RECENT_S`]).
    recent: f64,
    recent_weight: f64,
    /// Whether added noise is a fault of this residual's sensor (not of the AHRS attitude: its
    /// steps follow the autopilot's own fusion, not a sensor's noise).
    noise_tested: bool,
    noise: Variance,
    /// The measurement of the last frame (NaN for a structured residual), and the frames since
    /// it last changed: a sensor read more slowly than the frames repeats its sample between.
    measurement: f64,
    since_sample: u32,
    statistics: Statistics,
}

impl Monitor {
    fn new(signal: Signal, c: ChannelCalibration, settings: &DetectionSettings) -> Monitor {
        // a GPS step comes once per fix: one sample above is a jump
        // the structured residuals come once per GPS fix: one sample above is a jump, and each
        // sample is its own block
        let per_fix = matches!(signal, Signal::GpsStep(_) | Signal::BaroGps);
        let (persistence, samples_per_s, block_len) = if per_fix {
            (1, GPS_FIXES_PER_S, 1)
        } else {
            (
                settings.persistence,
                settings.rate_hz,
                settings.frames(settings.block_s),
            )
        };
        Monitor {
            signal,
            calibration: c,
            inverse: [
                c.sigma_departure.recip(),
                c.sigma_block.recip(),
                c.sigma_step.recip(),
                f64::from(block_len).recip(),
            ],
            baseline_weight: if matches!(signal, Signal::GpsStep(_)) {
                0.0
            } else {
                1.0 / (settings.baseline_s * samples_per_s).max(1.0)
            },
            baseline: f64::NAN,
            previous: f64::NAN,
            block_len,
            block_n: 0,
            block_sum: 0.0,
            jump: Jump::new(c.jump, persistence, 1),
            cusum: Cusum::new(settings.cusum_k, c.cusum),
            shift: false,
            recent: 0.0,
            recent_weight: 1.0 - (-f64::from(block_len) / samples_per_s / RECENT_S).exp(),
            noise_tested: !matches!(signal, Signal::Sensor(o) if o.sensor() == Sensor::Ahrs),
            noise: Variance::new(settings.variance_s * samples_per_s, c.variance),
            measurement: f64::NAN,
            since_sample: 1,
            statistics: Statistics::default(),
        }
    }

    /// Forgets the last sample, not the baseline nor the tests' sums: the next is no step from it
    /// (frames were lost in between).
    fn resume(&mut self) {
        self.previous = f64::NAN;
        (self.measurement, self.since_sample) = (f64::NAN, 1);
        self.jump.reset();
    }

    fn reset(&mut self) {
        self.baseline = f64::NAN;
        self.previous = f64::NAN;
        (self.block_n, self.block_sum) = (0, 0.0);
        self.jump.reset();
        self.cusum.reset();
        (self.shift, self.recent) = (false, 0.0);
        self.noise.reset();
        (self.measurement, self.since_sample) = (f64::NAN, 1);
    }

    /// Takes one sample of the warm-up (the residual `r` of the measurement `y`): the baseline
    /// starts as the warm-up's mean (a fixed baseline, as the calibrated mean).
    fn warm(&mut self, r: f64, y: f64) {
        if self.baseline_weight == 0.0 {
            self.baseline = self.calibration.mean;
        } else if self.baseline.is_nan() {
            (self.baseline, self.block_n) = (r, 1);
        } else {
            self.block_n += 1;
            self.baseline += (r - self.baseline) / f64::from(self.block_n);
        }
        self.previous = r;
        self.take_measurement(y);
    }

    /// Takes the frame's measurement; whether it is a new sample of its sensor, and the frames
    /// since the last new one (this one included).
    fn take_measurement(&mut self, y: f64) -> (bool, u32) {
        let fresh = y != self.measurement;
        let spanned = self.since_sample;
        self.measurement = y;
        self.since_sample = if fresh { 1 } else { spanned + 1 };
        (fresh, spanned)
    }

    /// Takes one sample, the residual `r` of the measurement `y` (NaN for a structured
    /// residual); `adapt`: whether the baseline may follow it (when no test flags it).
    fn update(&mut self, r: f64, y: f64, adapt: bool) -> Evidence {
        if self.baseline.is_nan() {
            self.baseline = if self.baseline_weight == 0.0 {
                self.calibration.mean
            } else {
                r
            };
        }
        let departure = r - self.baseline;
        // the step tests take the sensor's new samples only: between two, a sensor read more
        // slowly than the frames (the autopilot's loop, a GPS's fix) repeats its last, and the
        // residual moves by the estimate alone
        let (fresh, spanned) = self.take_measurement(y);
        let step = if fresh { r - self.previous } else { f64::NAN };
        self.previous = r;
        // reciprocals, so that a frame divides nothing
        let [per_departure, per_block, per_step, per_block_len] = self.inverse;
        let z = departure * per_departure;
        self.block_sum += departure;
        self.block_n += 1;
        let block = if self.block_n == self.block_len {
            let mean = self.block_sum * per_block_len;
            (self.block_n, self.block_sum) = (0, 0.0);
            let zb = mean * per_block;
            self.recent = settled(self.recent + self.recent_weight * (zb - self.recent));
            // Page's scheme restarts once the shift it signalled is gone, instead of waiting for
            // its sums to drain at k per block (minutes after a large fault)
            self.shift = self.cusum.update(zb);
            if self.shift && self.recent.abs() < RECENT_FLOOR {
                self.cusum.reset();
                self.shift = false;
            }
            mean
        } else {
            f64::NAN
        };
        let step_n = step * per_step;
        let step_z = step_n.abs();
        let noise = if step.is_finite() {
            self.noise
                .update_spanning(step_n.clamp(-STEP_CLIP, STEP_CLIP), spanned)
        } else {
            self.noise.standing()
        };
        let evidence = Evidence {
            onset: step_z > self.calibration.onset,
            jump: self.jump.update(z),
            shift: self.shift,
            noise: self.noise_tested && noise,
        };
        // the baseline follows the fault-free residual only: not a sample any test flags
        if adapt && !evidence.any() {
            self.baseline += self.baseline_weight * departure;
        }
        self.statistics = Statistics {
            count: self.statistics.count + 1,
            value: r,
            departure,
            step,
            block,
            z: z.abs(),
            cusum: self.cusum.statistic(),
            variance: self.noise.statistic(),
            step_z: if step_z.is_nan() { 0.0 } else { step_z },
        };
        evidence
    }
}

/// Time constant of the recent block mean that tells whether a signalled shift still stands, s.
const RECENT_S: f64 = 0.125;
/// A signalled shift whose recent block mean is back within this many block sigmas is gone.
const RECENT_FLOOR: f64 = 1.0;

/// The variance test takes each normalised step clipped to this many sigmas: sustained noise
/// fills its window with large steps, a single step (the onset of a bias, of a lost motor's
/// torque) adds only one.
const STEP_CLIP: f64 = 4.0;

/// How long the tests wait after lost frames, s: three time constants of the default observer's
/// slowest pole (12 rad/s), after which 5 % of the transient is left.
pub const GAP_SETTLE_S: f64 = 0.25;

/// An accelerometer-only signature is decided after this many decision windows (the gyro's
/// response to a motor that lost a tenth of its thrust comes 20 to 40 ms after the
/// accelerometer's).
const ACCEL_WAIT: u32 = 3;

/// Nominal GPS fixes per second, for the windows of the structured residuals.
const GPS_FIXES_PER_S: f64 = 5.0;

/// What the detector decided at one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Decision {
    /// The alarms standing after this frame, one bit per class ([`Alarm::bit`]).
    pub alarms: u64,
    /// The class raised at this frame.
    pub raised: Option<Alarm>,
    /// The class cleared at this frame.
    pub cleared: Option<Alarm>,
}

impl Decision {
    /// The decision of a frame that moved the standing alarm from `before` to `now`.
    pub fn between(before: Option<Alarm>, now: Option<Alarm>) -> Decision {
        Decision {
            alarms: now.map_or(0, Alarm::bit),
            raised: now.filter(|_| before != now),
            cleared: before.filter(|_| before != now),
        }
    }
}

/// Evidence gathered per sensor over an alarm's first frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Signature {
    gps: Evidence,
    gps_step: Evidence,
    baro: Evidence,
    baro_gps: Evidence,
    gyro: Evidence,
    accel: Evidence,
    ahrs: Evidence,
}

impl Signature {
    fn add(&mut self, signal: Signal, e: Evidence) {
        let slot = match signal {
            Signal::GpsStep(_) => &mut self.gps_step,
            Signal::BaroGps => &mut self.baro_gps,
            Signal::Sensor(output) => match output.sensor() {
                Sensor::Gps => &mut self.gps,
                Sensor::Baro => &mut self.baro,
                Sensor::Gyro => &mut self.gyro,
                Sensor::Accel => &mut self.accel,
                Sensor::Ahrs | Sensor::Truth => &mut self.ahrs,
            },
        };
        *slot = slot.or(e);
    }

    fn groups(&mut self) -> [&mut Evidence; 7] {
        [
            &mut self.gps,
            &mut self.gps_step,
            &mut self.baro,
            &mut self.baro_gps,
            &mut self.gyro,
            &mut self.accel,
            &mut self.ahrs,
        ]
    }

    /// Both signatures' evidence together.
    fn or(mut self, other: Signature) -> Signature {
        let mut other = other;
        for (mine, theirs) in self.groups().into_iter().zip(other.groups()) {
            *mine = mine.or(*theirs);
        }
        self
    }

    /// This signature with the noise flags of `now`.
    fn with_noise_of(mut self, now: &Signature) -> Signature {
        let mut now = *now;
        for (mine, theirs) in self.groups().into_iter().zip(now.groups()) {
            mine.noise = theirs.noise;
        }
        self
    }

    fn any(&self) -> bool {
        [
            self.gps,
            self.gps_step,
            self.baro,
            self.baro_gps,
            self.gyro,
            self.accel,
            self.ahrs,
        ]
        .iter()
        .any(|e| e.any())
    }

    /// The class this signature points to (the table of [`Alarm`]).
    fn class(&self) -> Alarm {
        // the sensors that measure the vehicle (the AHRS follows them): one fault moves one, or
        // two for a motor (the rates and the thrust); three at once fit no sensor's signature
        let sensors = [
            self.gps.any() || self.gps_step.any(),
            self.baro.any() || self.baro_gps.any(),
            self.gyro.any(),
            self.accel.any(),
        ];
        if sensors.iter().filter(|s| **s).count() >= 3 {
            Alarm::Unexplained
        } else if self.gps_step.any() {
            Alarm::Gps
        } else if self.gyro.noise && !self.accel.any() {
            Alarm::Gyro
        } else if self.gyro.any() {
            Alarm::Actuator
        } else if self.accel.any() {
            Alarm::Accel
        } else if self.baro.any() || self.baro_gps.any() {
            Alarm::Baro
        } else if self.gps.any() {
            Alarm::Gps
        } else {
            Alarm::Attitude
        }
    }
}

/// The tests of a residual, in the order of [`Statistics`]' tested values (`z`, `cusum`,
/// `variance`, `step_z`).
pub const TESTS: [&str; 4] = ["jump", "cusum", "variance", "onset"];

/// The class an alarm names when test `test` ([`TESTS`]) of `signal` alone responds; none for a
/// test that raises nothing (the variance of the AHRS attitude).
pub fn class_alone(signal: Signal, test: usize) -> Option<Alarm> {
    let noise_tested = !matches!(signal, Signal::Sensor(o) if o.sensor() == Sensor::Ahrs);
    let evidence = Evidence {
        jump: test == 0,
        shift: test == 1,
        noise: test == 2 && noise_tested,
        onset: test == 3,
    };
    let mut signature = Signature::default();
    signature.add(signal, evidence);
    signature.any().then(|| signature.class())
}

impl Statistics {
    /// The tested values, in [`TESTS`] order.
    pub fn tested(&self) -> [f64; 4] {
        [self.z, self.cusum, self.variance, self.step_z]
    }
}

/// Where the detector stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Frames left before the tests run after a (re)initialisation.
    WarmingUp(u32),
    /// No alarm.
    Quiet,
    /// A test stands; the signature is gathered until the class is decided.
    Deciding { frames: u32, signature: Signature },
    /// An alarm stands; `quiet` frames in a row without evidence.
    Alarm { class: Alarm, quiet: u32 },
}

/// The detector of one vehicle. Built once (allocates); [`Detector::update`] never allocates.
#[derive(Debug, Clone)]
pub struct Detector {
    monitors: Vec<Monitor>,
    parity: Parity,
    parity_values: Option<ParityValues>,
    phase: Phase,
    warmup: u32,
    decide: u32,
    release: u32,
    /// Frames the tests still wait out after lost frames, and how many they wait.
    settling: u32,
    settle: u32,
    /// The position a GPS alarm is held against while a glitch stands.
    hold: GlitchHold,
    /// Whether the model was found not to fit the vehicle: an `unexplained` alarm stands.
    misfit: bool,
}

impl Detector {
    /// The detector the settings describe, over the residuals `measured` makes available and the
    /// calibration covers. With settings that are not [`DetectionSettings::enabled`], it never
    /// raises an alarm.
    pub fn new(
        settings: &DetectionSettings,
        measured: &[Output],
    ) -> Result<Detector, DetectionError> {
        settings.validate()?;
        let monitors: Vec<Monitor> = if settings.enabled() {
            Signal::ALL
                .into_iter()
                .filter(|r| r.available(measured))
                .filter_map(|r| {
                    let c = settings.channel.get(r.name())?;
                    Some(Monitor::new(r, *c, settings))
                })
                .collect()
        } else {
            Vec::new()
        };
        let warmup = settings.frames(settings.warmup_s);
        // the hold needs the GPS steps' sigmas on all three axes
        let step_sigma = |axis: usize| {
            monitors
                .iter()
                .find(|m| m.signal == Signal::GpsStep(axis))
                .map(|m| m.calibration.sigma_departure)
        };
        let sigmas = || Some([step_sigma(0)?, step_sigma(1)?, step_sigma(2)?]);
        let hold = GlitchHold::new(sigmas());
        Ok(Detector {
            monitors,
            parity: Parity::new(settings.gps_lag_s),
            parity_values: None,
            phase: Phase::WarmingUp(warmup),
            warmup,
            decide: settings.frames(settings.decide_s),
            release: settings.frames(settings.release_s),
            settling: 0,
            settle: settings.frames(GAP_SETTLE_S),
            hold,
            misfit: false,
        })
    }

    /// The residuals tested.
    pub fn signals(&self) -> impl Iterator<Item = Signal> + '_ {
        self.monitors.iter().map(|m| m.signal)
    }

    /// Each tested residual's statistics after the last frame, in [`Detector::signals`] order.
    pub fn statistics(&self) -> impl Iterator<Item = Statistics> + '_ {
        self.monitors.iter().map(|m| m.statistics)
    }

    /// The structured residuals of the last frame the tests took.
    pub fn parity(&self) -> Option<ParityValues> {
        self.parity_values
    }

    /// Whether the tests run with no alarm standing nor being decided (nor warming up); a
    /// detector that tests nothing is always quiet.
    pub fn quiet(&self) -> bool {
        self.monitors.is_empty() || self.phase == Phase::Quiet
    }

    /// The alarm standing, if any.
    pub fn alarm(&self) -> Option<Alarm> {
        match self.phase {
            Phase::Alarm { class, .. } => Some(class),
            _ => None,
        }
    }

    /// Takes one frame's outcome and decides.
    pub fn update(&mut self, sample: Sample) -> Decision {
        let Sample {
            time_us,
            tested,
            restarted,
            resumed,
            y,
            r,
        } = sample;
        let standing = self.alarm();
        if self.misfit {
            // the model does not fit the vehicle: what the residuals show names no sensor
            self.phase = Phase::Alarm {
                class: Alarm::Unexplained,
                quiet: 0,
            };
            return self.decision(standing);
        }
        if restarted {
            self.restart();
        }
        self.parity_values = None;
        if !tested || self.monitors.is_empty() {
            return self.decision(standing);
        }
        if resumed {
            self.settling = self.settle;
            self.monitors.iter_mut().for_each(Monitor::resume);
            self.parity.reset();
            self.hold.reset();
        }
        if self.settling > 0 {
            self.settling -= 1;
            return self.decision(standing);
        }
        let parity = self.parity.update(time_us, y);
        self.parity_values = Some(parity);
        let value = |signal: Signal| match signal {
            Signal::Sensor(o) => (r[o.index()], y[o.index()]),
            Signal::GpsStep(axis) => (parity.gps_step[axis], f64::NAN),
            Signal::BaroGps => (parity.baro_gps, f64::NAN),
        };
        if let Phase::WarmingUp(left) = self.phase {
            for m in &mut self.monitors {
                let (v, measured) = value(m.signal);
                if v.is_finite() {
                    m.warm(v, measured);
                }
            }
            self.phase = if left > 1 {
                Phase::WarmingUp(left - 1)
            } else {
                // the blocks start afresh
                self.monitors.iter_mut().for_each(|m| m.block_n = 0);
                Phase::Quiet
            };
            return self.decision(standing);
        }
        let adapt = matches!(self.phase, Phase::Quiet);
        let mut signature = Signature::default();
        for m in &mut self.monitors {
            let (v, measured) = value(m.signal);
            if v.is_finite() {
                signature.add(m.signal, m.update(v, measured, adapt));
            }
        }
        self.hold.take(parity.fix, parity.gps_step);
        // a GPS alarm stands while the fixes stay off the position their velocity carries
        let held = |class: Alarm| class == Alarm::Gps && self.hold.holds(time_us);
        self.phase = match self.phase {
            Phase::Quiet if signature.any() => self.decided(1, signature, signature),
            Phase::Deciding {
                frames,
                signature: gathered,
            } => self.decided(frames + 1, gathered.or(signature), signature),
            Phase::Alarm { class, quiet } if !signature.any() && !held(class) => {
                if quiet + 1 >= self.release {
                    Phase::Quiet
                } else {
                    Phase::Alarm {
                        class,
                        quiet: quiet + 1,
                    }
                }
            }
            Phase::Alarm { class, .. } => Phase::Alarm { class, quiet: 0 },
            other => other,
        };
        if self.phase == Phase::Quiet {
            self.hold.trust(parity.fix, time_us);
        }
        self.decision(standing)
    }

    /// The phase after `frames` frames of gathering `signature`, `now` the last frame's:
    /// decided after `decide_s`, or at once when the signature is conclusive (a GPS step names
    /// the GPS whatever follows). Jumps, shifts and onsets count from any frame of the window;
    /// added noise only if it still stands at its end, so that a burst of a few frames confirms
    /// nothing; a window left with no evidence raises no alarm.
    fn decided(&self, frames: u32, signature: Signature, now: Signature) -> Phase {
        if frames < self.decide && !signature.gps_step.any() {
            return Phase::Deciding { frames, signature };
        }
        // the accelerometer alone waits for the gyro: a motor's lost thrust moves the
        // accelerometer at once and the rates a few tens of milliseconds later
        if frames < ACCEL_WAIT * self.decide && signature.class() == Alarm::Accel {
            return Phase::Deciding { frames, signature };
        }
        let confirmed = signature.with_noise_of(&now);
        if confirmed.any() {
            Phase::Alarm {
                class: confirmed.class(),
                quiet: 0,
            }
        } else {
            Phase::Quiet
        }
    }

    /// Stands an `unexplained` alarm from the next frame on, for as long as the detector lives,
    /// and tests nothing more: the model does not fit the vehicle ([`crate::model_fit`]), so no
    /// alarm would name the right sensor.
    pub fn model_misfit(&mut self) {
        self.misfit = true;
    }

    fn restart(&mut self) {
        self.monitors.iter_mut().for_each(Monitor::reset);
        self.parity.reset();
        self.hold.reset();
        self.settling = 0;
        self.phase = Phase::WarmingUp(self.warmup);
    }

    fn decision(&self, before: Option<Alarm>) -> Decision {
        Decision::between(before, self.alarm())
    }
}
