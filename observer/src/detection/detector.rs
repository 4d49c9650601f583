//! The detector of one vehicle: each residual normalised by its fault-free noise, its three
//! change tests, and isolation of the sensor at fault from which residuals respond and how.
//!
//! Each residual `r` is followed by a slow baseline `b` (the mean of the warm-up, then an
//! exponential mean over `baseline_s`, frozen while an alarm stands; a structured residual's
//! only while an alarm that owns it stands), and the tests see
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
//! the class by the table of [`Alarm`].
//!
//! A standing alarm takes as its own what its class's signature explains (`owns`: its sensors'
//! residuals) and the level of every other observer residual (`CONSEQUENCES`: the estimate it
//! pulls moves them all). A test outside those that rises (quiet for `release_s` before) and
//! goes `SECOND_MARGIN` times past its threshold opens a second decision over what rose outside the
//! standing alarms; when what they hide would have named another class, the alarm is
//! `unexplained` with both candidates. Each class clears once `release_s` has passed with no
//! evidence but the other standing alarms'. A GPS alarm also holds while the fixes stay off the
//! position their own velocity carries from the last fix trusted ([`GlitchHold`]): the observer
//! follows a glitch, the carried position does not; meanwhile the barometer is compared with
//! the GPS height carried by the fixes' velocity alone.

use crate::output::{N_OUTPUTS, Output, Sensor};

use super::change::{Cusum, Jump, Variance, settled};
use super::hold::GlitchHold;
use super::settings::{ChannelCalibration, DetectionError, DetectionSettings};
use super::signal::{Parity, ParityValues, SIGNALS, Signal};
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
    /// The signal's sensor group ([`group`]), looked up once.
    group: usize,
    calibration: ChannelCalibration,
    /// 1 / sigma_departure, 1 / sigma_block, 1 / sigma_step, 1 / block_len.
    inverse: [f64; 4],
    /// How far the baseline follows each sample (0 for a GPS step and `accel_gps`, whose
    /// baseline is the calibrated mean: they are zero-mean by construction, `accel_gps` leaking
    /// back to 0 by itself, and a baseline learnt from the few fixes of a warm-up, a take-off's,
    /// is off by more than the test's threshold).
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
    /// Whether the CUSUM and the variance test may raise ([`raises`]).
    shift_tested: bool,
    noise_tested: bool,
    noise: Variance,
    /// The measurement of the last frame (NaN for a structured residual), and the frames since
    /// it last changed: a sensor read more slowly than the frames repeats its sample between.
    measurement: f64,
    since_sample: u32,
    statistics: Statistics,
    /// Samples left of a baseline being learnt afresh (none tested meanwhile), and how many
    /// were taken.
    relearning: u32,
    relearnt: u32,
}

impl Monitor {
    fn new(signal: Signal, c: ChannelCalibration, settings: &DetectionSettings) -> Monitor {
        // a GPS step comes once per fix: one sample above is a jump
        // the structured residuals come once per GPS fix: one sample above is a jump, and each
        // sample is its own block
        let per_fix = matches!(
            signal,
            Signal::GpsStep(_) | Signal::BaroGps | Signal::AccelGps
        );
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
            group: group(signal),
            calibration: c,
            inverse: [
                c.sigma_departure.recip(),
                c.sigma_block.recip(),
                c.sigma_step.recip(),
                f64::from(block_len).recip(),
            ],
            baseline_weight: if matches!(signal, Signal::GpsStep(_) | Signal::AccelGps) {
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
            shift_tested: raises(signal, 1),
            noise_tested: raises(signal, 2),
            noise: Variance::new(settings.variance_s * samples_per_s, c.variance),
            measurement: f64::NAN,
            since_sample: 1,
            statistics: Statistics::default(),
            relearning: 0,
            relearnt: 0,
        }
    }

    /// Learns the baseline afresh from the next `samples` samples, testing none of them (what the
    /// residual measures changed: the smoothed GPS height started again from the fixes).
    fn relearn(&mut self, samples: u32) {
        (self.relearning, self.relearnt) = (samples, 0);
        self.cusum.reset();
        self.jump.reset();
        (self.shift, self.recent) = (false, 0.0);
        self.previous = f64::NAN;
    }

    /// Forgets the last sample, not the baseline nor the tests' sums: the next is no step from it
    /// (frames were lost in between).
    fn resume(&mut self) {
        self.previous = f64::NAN;
        (self.measurement, self.since_sample) = (f64::NAN, 1);
        self.jump.reset();
    }

    fn reset(&mut self) {
        (self.relearning, self.relearnt) = (0, 0);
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
        if self.relearning > 0 {
            self.relearning -= 1;
            self.relearnt += 1;
            let first = self.relearnt == 1;
            self.baseline = if first {
                r
            } else {
                self.baseline + (r - self.baseline) / f64::from(self.relearnt)
            };
            self.previous = r;
            self.take_measurement(y);
            return Evidence::default();
        }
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
            shift: self.shift_tested && self.shift,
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

/// How far beyond its threshold, as a multiple of it, each test ([`TESTS`]) must respond to open a
/// decision beside a standing alarm: the first fault's consequences lift every statistic a
/// little, and the rates' steps most (the vehicle flies harder on a lost motor: their variance
/// reached twice its threshold in development flights, where 30 deg/s of gyro noise takes it to
/// five times).
const SECOND_MARGIN: [f64; 4] = [1.25, 1.25, 3.0, 1.25];

/// Fixes over which the barometer's disagreement with the smoothed GPS height learns its
/// baseline once that height starts again (the accelerometer's disagreement, a leaky sum against
/// its calibrated mean, needs none: a baseline learnt from a few fixes would hold their error).
const RELEARN_FIXES: u32 = 5;

/// [`Detector::risen`]'s frame of a test that has never responded: quiet for ever.
const NEVER: i64 = i64::MIN / 2;

/// Nominal GPS fixes per second, for the windows of the structured residuals.
const GPS_FIXES_PER_S: f64 = 5.0;

/// What the detector decided at one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Decision {
    /// The alarms standing after this frame, one bit per class ([`Alarm::bit`]).
    pub alarms: u64,
    /// The class raised at this frame.
    pub raised: Option<Alarm>,
    /// For an `unexplained` alarm raised beside another, the classes it could not tell apart
    /// (their bits); zero otherwise.
    pub candidates: u64,
    /// The test whose response opened the raised alarm's decision.
    pub evidence: Option<Firing>,
    /// The classes cleared at this frame (their bits).
    pub cleared: u64,
}

impl Decision {
    /// The decision of a frame that moved the standing alarm from `before` to `now`.
    pub fn between(before: Option<Alarm>, now: Option<Alarm>) -> Decision {
        Decision {
            alarms: now.map_or(0, Alarm::bit),
            raised: now.filter(|_| before != now),
            cleared: before.filter(|_| before != now).map_or(0, Alarm::bit),
            ..Decision::default()
        }
    }
}

/// Which test of which residual responded, with its statistic and threshold (in the units of
/// [`Statistics::tested`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Firing {
    /// The residual.
    pub signal: Signal,
    /// The test, a [`TESTS`] index.
    pub test: usize,
    /// Its statistic at that frame.
    pub statistic: f64,
    /// Its threshold.
    pub threshold: f64,
}

/// The sensor groups a signature gathers evidence by: a signal's group ([`group`]) indexes it.
const GPS: usize = 0;
const GPS_STEP: usize = 1;
const BARO: usize = 2;
const BARO_GPS: usize = 3;
const GYRO: usize = 4;
/// The accelerometer across the body (x, y) and along its thrust (z): a lost thrust moves z alone.
const ACCEL_XY: usize = 5;
const ACCEL_Z: usize = 6;
const AHRS: usize = 7;
/// The accelerometer against the GPS velocity: its bias along the thrust, which no motor moves.
const ACCEL_GPS: usize = 8;
const GROUPS: usize = 9;

/// The group of a signal.
fn group(signal: Signal) -> usize {
    match signal {
        Signal::GpsStep(_) => GPS_STEP,
        Signal::BaroGps => BARO_GPS,
        Signal::AccelGps => ACCEL_GPS,
        Signal::Sensor(output) => match output.sensor() {
            Sensor::Gps => GPS,
            Sensor::Baro => BARO,
            Sensor::Gyro => GYRO,
            Sensor::Accel if output == Output::AccelZ => ACCEL_Z,
            Sensor::Accel => ACCEL_XY,
            Sensor::Ahrs | Sensor::Truth => AHRS,
        },
    }
}

/// Evidence of each sensor group, as [`Evidence::bits`].
type Groups = [u8; GROUPS];

const ALL_TESTS: u8 = 0b1111;
/// The tests on a residual's level (the jump and the CUSUM), as [`Evidence::bits`].
const LEVEL: u8 = 0b0011;
/// The onset test, as [`Evidence::bits`].
const ONSET: u8 = 0b1000;

/// The groups whose every test a standing class takes as its own: its sensors' residuals.
const fn owns(class: Alarm) -> Groups {
    let mut g = [0; GROUPS];
    match class {
        Alarm::Gps => (g[GPS], g[GPS_STEP]) = (ALL_TESTS, ALL_TESTS),
        Alarm::Baro => (g[BARO], g[BARO_GPS]) = (ALL_TESTS, ALL_TESTS),
        Alarm::Gyro => (g[GYRO], g[AHRS]) = (ALL_TESTS, ALL_TESTS),
        Alarm::Accel => (g[ACCEL_XY], g[ACCEL_Z], g[ACCEL_GPS]) = (ALL_TESTS, ALL_TESTS, ALL_TESTS),
        Alarm::Attitude => g[AHRS] = ALL_TESTS,
        // a lost thrust's torque and force move the rates' and the accelerometer's levels and
        // steps the rates at onset; it adds no noise, nor later steps to the accelerometer
        Alarm::Actuator => {
            (g[GYRO], g[AHRS]) = (LEVEL | ONSET, ALL_TESTS);
            (g[ACCEL_XY], g[ACCEL_Z]) = (LEVEL, LEVEL);
        }
        Alarm::Unexplained => g = [ALL_TESTS; GROUPS],
    }
    g
}

/// What a standing fault moves beyond its own sensors, and so opens no second decision: the
/// level of the observer's residuals, which its estimate, pulled by the faulty sensor or
/// by the unmodelled torque, moves everywhere. Their frame-to-frame steps (the onset and
/// the noise tests) follow the sensors alone, and the structured residuals compare two sensors
/// without the estimate: those open a second decision.
const CONSEQUENCES: Groups = {
    let mut g = [LEVEL; GROUPS];
    (g[GPS_STEP], g[BARO_GPS], g[ACCEL_GPS]) = (0, 0, 0);
    g
};

impl Evidence {
    /// The tests standing as bits, in [`TESTS`] order.
    fn bits(self) -> u8 {
        u8::from(self.jump)
            | u8::from(self.shift) << 1
            | u8::from(self.noise) << 2
            | u8::from(self.onset) << 3
    }

    fn from_bits(bits: u8) -> Evidence {
        Evidence {
            jump: bits & 1 != 0,
            shift: bits & 2 != 0,
            noise: bits & 4 != 0,
            onset: bits & 8 != 0,
        }
    }
}

/// Evidence gathered per sensor group over an alarm's first frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Signature(Groups);

impl Signature {
    /// Adds the evidence `e` of a residual of sensor group `group`.
    fn add(&mut self, group: usize, e: Evidence) {
        self.0[group] |= e.bits();
    }

    fn get(&self, group: usize) -> Evidence {
        Evidence::from_bits(self.0[group])
    }

    /// Both signatures' evidence together.
    fn or(self, other: Signature) -> Signature {
        Signature(std::array::from_fn(|g| self.0[g] | other.0[g]))
    }

    /// This signature with the noise flags of `now`.
    fn with_noise_of(self, now: &Signature) -> Signature {
        const NOISE: u8 = 0b0100;
        Signature(std::array::from_fn(|g| {
            self.0[g] & !NOISE | now.0[g] & NOISE
        }))
    }

    fn any(&self) -> bool {
        self.0.iter().any(|b| *b != 0)
    }

    /// The class this signature points to (the table of [`Alarm`]).
    fn class(&self) -> Alarm {
        let any = |g: usize| self.0[g] != 0;
        // the sensors that measure the vehicle (the AHRS follows them): one fault moves one, or
        // two for a motor (the rates and the thrust); three at once fit no sensor's signature
        let sensors = [
            any(GPS) || any(GPS_STEP),
            any(BARO) || any(BARO_GPS),
            any(GYRO),
            any(ACCEL_XY) || any(ACCEL_Z) || any(ACCEL_GPS),
        ];
        if sensors.iter().filter(|s| **s).count() >= 3 {
            Alarm::Unexplained
        } else if any(GPS_STEP) {
            Alarm::Gps
        } else if self.get(GYRO).noise && !any(ACCEL_XY) && !any(ACCEL_Z) {
            Alarm::Gyro
        } else if any(ACCEL_GPS) {
            // the accelerometer disagrees with the GPS velocity: no lost thrust does that
            Alarm::Accel
        } else if any(GYRO) {
            Alarm::Actuator
        } else if any(ACCEL_XY) || any(ACCEL_Z) {
            Alarm::Accel
        } else if any(BARO) || any(BARO_GPS) {
            Alarm::Baro
        } else if any(GPS) {
            Alarm::Gps
        } else {
            Alarm::Attitude
        }
    }
}

/// The tests of a residual, in the order of [`Statistics`]' tested values (`z`, `cusum`,
/// `variance`, `step_z`).
pub const TESTS: [&str; 4] = ["jump", "cusum", "variance", "onset"];

/// Whether test `test` ([`TESTS`]) of `signal` may raise an alarm. Not the variance of the AHRS
/// attitude: its steps follow the autopilot's own fusion, not a sensor's noise. Not the CUSUM of
/// `baro_gps` or `accel_gps`: each is a level carried from fix to fix (a smoothed height, a leaky
/// sum), whose departures a CUSUM sums a second time, and whose CUSUM's tail outgrew the fitted
/// one on flights calibration never saw (development seeds 1-313: 7 false alarms in 18.3 h, all
/// from these two CUSUMs, against 0.06 per hour promised). Without them, their jump and onset
/// tests found the same flights' barometer drifts as soon, and 17 of the 18 small accelerometer
/// biases the CUSUM had found.
fn raises(signal: Signal, test: usize) -> bool {
    match test {
        1 => !matches!(signal, Signal::BaroGps | Signal::AccelGps),
        2 => !matches!(signal, Signal::Sensor(o) if o.sensor() == Sensor::Ahrs),
        _ => true,
    }
}

/// The class an alarm names when test `test` ([`TESTS`]) of `signal` alone responds; none for a
/// test that raises nothing ([`raises`]).
pub fn class_alone(signal: Signal, test: usize) -> Option<Alarm> {
    let evidence = Evidence {
        jump: test == 0,
        shift: test == 1 && raises(signal, 1),
        noise: test == 2 && raises(signal, 2),
        onset: test == 3,
    };
    let mut signature = Signature::default();
    signature.add(group(signal), evidence);
    signature.any().then(|| signature.class())
}

impl Statistics {
    /// The tested values, in [`TESTS`] order.
    pub fn tested(&self) -> [f64; 4] {
        [self.z, self.cusum, self.variance, self.step_z]
    }
}

impl Monitor {
    /// The test of `evidence` furthest beyond its threshold, by its ratio to it.
    fn firing(&self, evidence: Evidence) -> Firing {
        let bits = evidence.bits();
        let tested = self.statistics.tested();
        let (test, _) = (0..TESTS.len())
            .filter(|t| bits & (1 << t) != 0)
            .map(|t| (t, tested[t] / self.calibration.threshold(t)))
            .fold((0, f64::NEG_INFINITY), |best, this| {
                if this.1 > best.1 { this } else { best }
            });
        Firing {
            signal: self.signal,
            test,
            statistic: tested[test],
            threshold: self.calibration.threshold(test),
        }
    }
}

/// A decision being gathered: a test responded that no standing alarm explains.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Window {
    /// Frames gathered.
    frames: u32,
    /// What no standing alarm explains.
    signature: Signature,
    /// What rose meanwhile in the groups the standing alarms take as their own: had they been
    /// seen, the class might have been another.
    hidden: Signature,
    /// The test that opened it.
    opened_by: Firing,
}

/// A standing alarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Standing {
    /// Frames in a row without evidence it explains.
    quiet: u32,
    /// The groups it takes as its own.
    owns: Groups,
}

/// The detector of one vehicle. Built once (allocates); [`Detector::update`] never allocates.
#[derive(Debug, Clone)]
pub struct Detector {
    monitors: Vec<Monitor>,
    parity: Parity,
    parity_values: Option<ParityValues>,
    /// Frames left before the tests run after a (re)initialisation (0: they run).
    warming: u32,
    /// The alarms standing, by [`Alarm::index`].
    standing: [Option<Standing>; Alarm::COUNT],
    /// The decision being gathered, if any.
    window: Option<Window>,
    /// Frames [`Detector::risen`] has counted.
    counted: i64,
    /// Per group and test ([`TESTS`]), the frame (of `counted`) at which it last responded
    /// ([`NEVER`] if it has not).
    last_fired: [[i64; 4]; GROUPS],
    /// Per group, the tests that have risen ([`Detector::risen`]).
    rising: Groups,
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
        // the smoothed GPS height takes no fix the GPS step's test would flag
        let step_gate = std::array::from_fn(|axis| {
            monitors
                .iter()
                .find(|m| m.signal == Signal::GpsStep(axis))
                .map_or(f64::INFINITY, |m| {
                    m.calibration.jump * m.calibration.sigma_departure
                })
        });
        Ok(Detector {
            monitors,
            parity: Parity::new(settings.gps_lag_s, step_gate),
            parity_values: None,
            warming: warmup,
            standing: [None; Alarm::COUNT],
            window: None,
            counted: 0,
            last_fired: [[NEVER; 4]; GROUPS],
            rising: [0; GROUPS],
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
        self.monitors.is_empty() || (self.running() && self.alarms() == 0 && self.window.is_none())
    }

    /// The alarms standing, one bit per class.
    pub fn alarms(&self) -> u64 {
        Alarm::ALL
            .into_iter()
            .filter(|c| self.standing[c.index()].is_some())
            .fold(0, |bits, c| bits | c.bit())
    }

    fn running(&self) -> bool {
        self.warming == 0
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
        let before = self.alarms();
        if self.misfit {
            // the model does not fit the vehicle: what the residuals show names no sensor
            let owns = owns(Alarm::Unexplained);
            self.standing = [None; Alarm::COUNT];
            self.standing[Alarm::Unexplained.index()] = Some(Standing { quiet: 0, owns });
            self.window = None;
            return self.decision(before, None);
        }
        if restarted {
            self.restart();
        }
        self.parity_values = None;
        if !tested || self.monitors.is_empty() {
            return self.decision(before, None);
        }
        if resumed {
            self.settling = self.settle;
            self.monitors.iter_mut().for_each(Monitor::resume);
            self.parity.reset();
            self.hold.reset();
        }
        if self.settling > 0 {
            self.settling -= 1;
            return self.decision(before, None);
        }
        // while a GPS alarm stands, the barometer is compared with the height carried by the
        // fixes' velocity alone: what is left is the barometer's
        let coast = self.standing[Alarm::Gps.index()].is_some();
        let parity = self.parity.update(time_us, y, coast);
        self.hold.take(parity.fix, parity.gps_step);
        self.parity_values = Some(parity);
        let value = |signal: Signal| match signal {
            Signal::Sensor(o) => (r[o.index()], y[o.index()]),
            Signal::GpsStep(axis) => (parity.gps_step[axis], f64::NAN),
            Signal::BaroGps => (parity.baro_gps, f64::NAN),
            Signal::AccelGps => (parity.accel_gps, f64::NAN),
        };
        if !self.running() {
            for m in &mut self.monitors {
                let (v, measured) = value(m.signal);
                if v.is_finite() {
                    m.warm(v, measured);
                }
            }
            self.warming -= 1;
            if self.running() {
                // the blocks start afresh
                self.monitors.iter_mut().for_each(|m| m.block_n = 0);
            }
            return self.decision(before, None);
        }
        if parity.restarted {
            self.monitors
                .iter_mut()
                .filter(|m| m.signal == Signal::BaroGps)
                .for_each(|m| m.relearn(RELEARN_FIXES));
        }
        let standing = self.alarms();
        let owned = self.owned_except(0);
        // the baselines freeze while an alarm stands or is decided, since its estimate moves
        // every observer residual; a structured residual no standing alarm owns is not moved
        // by it, and follows its own slow wander on
        let undecided = self.window.is_none();
        let adapt =
            |g: usize| undecided && (standing == 0 || CONSEQUENCES[g] == 0 && owned[g] == 0);
        // each residual's evidence, and each group's
        let mut evidence = [0u8; SIGNALS];
        let mut now = Signature::default();
        for (m, bits) in self.monitors.iter_mut().zip(&mut evidence) {
            let (v, measured) = value(m.signal);
            if v.is_finite() {
                let e = m.update(v, measured, adapt(m.group));
                now.add(m.group, e);
                *bits = e.bits();
            }
        }
        let (risen, rising) = self.risen(&now, parity.fix);
        // beside standing alarms, what is theirs is left to them, and what their estimate moves
        // everywhere opens no decision: only what rose elsewhere counts
        let mask = |s: &Signature, keep: &dyn Fn(usize) -> u8| {
            Signature(std::array::from_fn(|g| s.0[g] & keep(g)))
        };
        let (fresh, hidden, triggers, now_new) = if standing == 0 {
            (now, Signature::default(), now, now)
        } else {
            (
                mask(&risen, &|g| !owned[g]),
                mask(&risen, &|g| owned[g]),
                mask(&rising, &|g| !owned[g] & !CONSEQUENCES[g]),
                mask(&now, &|g| !owned[g]),
            )
        };
        let window = match self.window {
            Some(w) => Some(Window {
                frames: w.frames + 1,
                signature: w.signature.or(fresh),
                hidden: w.hidden.or(hidden),
                ..w
            }),
            None => self
                .monitors
                .iter()
                .zip(evidence)
                .find_map(|(m, bits)| {
                    let opening = bits & triggers.0[m.group];
                    let firing = (opening != 0).then(|| m.firing(Evidence::from_bits(opening)))?;
                    // beside a standing fault, a second one must stand out
                    let margin = if standing == 0 {
                        1.0
                    } else {
                        SECOND_MARGIN[firing.test]
                    };
                    (firing.statistic >= margin * firing.threshold).then_some(firing)
                })
                .map(|opened_by| {
                    let mut signature = fresh;
                    signature.add(
                        group(opened_by.signal),
                        Evidence::from_bits(1 << opened_by.test),
                    );
                    Window {
                        frames: 1,
                        signature,
                        hidden,
                        opened_by,
                    }
                }),
        };
        let mut raised = None;
        self.window = window.and_then(|w| match self.decided(w, now_new) {
            Ok(class) => {
                raised = class.map(|c| self.raise(c, &w, standing));
                None
            }
            Err(open) => Some(open),
        });
        self.release_quiet(now, time_us, raised.map(|(c, _, _)| c));
        if self.alarms() == 0 && self.window.is_none() {
            self.hold.trust(parity.fix, time_us);
        }
        self.decision(
            before,
            raised.map(|(_, candidates, firing)| (candidates, firing)),
        )
    }

    /// The tests of `now` that rose at this frame (quiet for a release before it), and those
    /// that have risen: each responds without a break since it rose (a structured residual's
    /// tests are sampled at a fix, `fix`, and hold in between). Counts every test's quiet
    /// frames.
    fn risen(&mut self, now: &Signature, fix: bool) -> (Signature, Signature) {
        self.counted += 1;
        let (frame, release) = (self.counted, i64::from(self.release));
        let mut rose = Signature::default();
        for g in 0..GROUPS {
            let fired = now.0[g];
            if fix || !matches!(g, GPS_STEP | BARO_GPS | ACCEL_GPS) {
                self.rising[g] &= fired;
            }
            // only the tests that respond are looked at: most frames, none
            let mut bits = fired;
            while bits != 0 {
                let t = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                // quiet for `release` frames between its last response and this one
                if frame - self.last_fired[g][t] > release {
                    rose.0[g] |= 1 << t;
                    self.rising[g] |= 1 << t;
                }
                self.last_fired[g][t] = frame;
            }
        }
        (rose, Signature(self.rising))
    }

    /// The groups the standing alarms other than `except` (bits) take as their own.
    fn owned_except(&self, except: u64) -> Groups {
        let mut owned = [0; GROUPS];
        for c in Alarm::ALL.into_iter().filter(|c| except & c.bit() == 0) {
            if let Some(s) = self.standing[c.index()] {
                (0..GROUPS).for_each(|g| owned[g] |= s.owns[g]);
            }
        }
        owned
    }

    /// Stands `class`, decided from window `w` beside the alarms `standing`: or `unexplained`
    /// with both candidates, when what the standing alarms hide would have named another.
    /// Returns the class stood, its candidates' bits and the test that opened the window.
    fn raise(&mut self, class: Alarm, w: &Window, standing: u64) -> (Alarm, u64, Firing) {
        let seen = w.signature.or(w.hidden).class();
        // the rates' response is what tells a lost thrust from an accelerometer's bias: with
        // the gyro's level taken by a standing alarm, a step of the accelerometer along the
        // thrust alone may be either, unless the GPS velocity disagrees with it
        let blind_to_torque = self.owned_except(0)[GYRO] & LEVEL != 0;
        let along_thrust = !w.signature.get(ACCEL_XY).any() && !w.signature.get(ACCEL_GPS).any();
        let other = if class == Alarm::Accel && blind_to_torque && along_thrust {
            Some(Alarm::Actuator)
        } else {
            Some(seen).filter(|&s| s != class && standing & s.bit() == 0 && s != Alarm::Unexplained)
        };
        let (named, candidates, owns) = if let Some(seen) = other.filter(|_| standing != 0) {
            let (a, b) = (owns(class), owns(seen));
            (
                Alarm::Unexplained,
                class.bit() | seen.bit(),
                std::array::from_fn(|g| a[g] | b[g]),
            )
        } else {
            (class, 0, owns(class))
        };
        let slot = &mut self.standing[named.index()];
        match slot {
            Some(s) => {
                s.quiet = 0;
                (0..GROUPS).for_each(|g| s.owns[g] |= owns[g]);
            }
            None => *slot = Some(Standing { quiet: 0, owns }),
        }
        (named, candidates, w.opened_by)
    }

    /// Counts each standing alarm's quiet frames (a frame with evidence no other standing alarm
    /// takes as its own is not quiet; nor, for a GPS alarm, one whose fixes stay off the carried
    /// position) and clears those quiet for a release. `raised`, just stood, is left alone.
    fn release_quiet(&mut self, now: Signature, time_us: u64, raised: Option<Alarm>) {
        let held = self.hold.holds(time_us);
        for c in Alarm::ALL {
            if Some(c) == raised || self.standing[c.index()].is_none() {
                continue;
            }
            let others = self.owned_except(c.bit());
            let evident = (0..GROUPS).any(|g| now.0[g] & !others[g] != 0);
            let release = self.release;
            if let Some(s) = &mut self.standing[c.index()] {
                if evident || (c == Alarm::Gps && held) {
                    s.quiet = 0;
                } else {
                    s.quiet += 1;
                }
                if s.quiet >= release {
                    self.standing[c.index()] = None;
                }
            }
        }
    }

    /// The class window `w` decides after `decide_s`, or at once when its signature is
    /// conclusive (a GPS step names the GPS whatever follows); none when it ends with no
    /// evidence; the window still open, `now` the last frame's signature. Jumps, shifts and
    /// onsets count from any frame of the window; added noise only if it still stands at its
    /// end, so that a burst of a few frames confirms nothing.
    fn decided(&self, w: Window, now: Signature) -> Result<Option<Alarm>, Window> {
        let signature = w.signature;
        if w.frames < self.decide && !signature.get(GPS_STEP).any() {
            return Err(w);
        }
        // the accelerometer alone waits for the gyro: a motor's lost thrust moves the
        // accelerometer at once and the rates a few tens of milliseconds later
        if w.frames < ACCEL_WAIT * self.decide && signature.class() == Alarm::Accel {
            return Err(w);
        }
        let confirmed = signature.with_noise_of(&now);
        Ok(confirmed.any().then(|| confirmed.class()))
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
        self.standing = [None; Alarm::COUNT];
        self.window = None;
        (self.last_fired, self.rising) = ([[NEVER; 4]; GROUPS], [0; GROUPS]);
        self.warming = self.warmup;
    }

    fn decision(&self, before: u64, raised: Option<(u64, Firing)>) -> Decision {
        let alarms = self.alarms();
        let new = alarms & !before;
        Decision {
            alarms,
            raised: Alarm::in_bits(new).next(),
            candidates: raised.map_or(0, |(c, _)| c),
            evidence: raised.map(|(_, f)| f),
            cleared: before & !alarms,
        }
    }
}
