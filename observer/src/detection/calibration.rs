//! What the detector learns from fault-free flight, in two passes over the same flights
//! ([`Calibration`]): first each residual's mean and sigma, its departure's and its step's sigma
//! (Welford's one-pass update, B. P. Welford, Technometrics 4(3), 1962); then, with those, each
//! test's statistic's maximum over every block of [`BLOCK_S`] of flight. The residuals of a
//! Luenberger observer are far from white (lag-1 autocorrelation 0.97 to 1.0 at 1200 Hz here),
//! so a threshold from a white-noise formula would alarm all the time: the tail is measured.
//!
//! Each class's false-alarm rate (`[detection] false_alarms_per_hour`) is shared equally among
//! the tests whose response alone names that class ([`class_alone`]), and each test's threshold
//! is the level its block maxima's Gumbel fit ([`tail`](super::tail)) exceeds at its share. The
//! rates the thresholds give, with their bootstrap interval, are the calibration's
//! [`Promise`]; a calibration whose interval reaches beyond [`PROMISE_FACTOR`] times the target
//! refuses, saying how many hours would do. With a rate of 0, thresholds are the largest
//! statistic seen times the margin (no rate promised). Flights that are too short, or that do
//! not look like the others, are refused by name.

use crate::output::{N_OUTPUTS, Output, Sensor};

use std::collections::BTreeMap;

use wire::Alarm;

use super::detector::{Detector, Sample, class_alone};
use super::settings::{ChannelCalibration, DetectionError, DetectionSettings, Promise};
use super::signal::{SIGNALS, Signal};
use super::tail::{BLOCK_S, Bootstrap, Gumbel, REPLICATES, quantile};

/// Running mean and standard deviation of one residual.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelStats {
    count: u64,
    mean: f64,
    /// Sum of squared deviations from the running mean.
    m2: f64,
}

impl ChannelStats {
    /// Takes one value; NaN (a frame not taken, a first step) is skipped.
    pub fn add(&mut self, r: f64) {
        if !r.is_finite() {
            return;
        }
        self.count += 1;
        let delta = r - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (r - self.mean);
    }

    /// Adds another sequence's statistics (Chan, Golub and LeVeque's pairwise update).
    pub fn merge(&mut self, other: &ChannelStats) {
        if other.count == 0 {
            return;
        }
        if self.count == 0 {
            *self = *other;
            return;
        }
        let n = (self.count + other.count) as f64;
        let delta = other.mean - self.mean;
        self.m2 += other.m2 + delta * delta * self.count as f64 * other.count as f64 / n;
        self.mean += delta * other.count as f64 / n;
        self.count += other.count;
    }

    /// Values taken.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Mean.
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// Standard deviation (population).
    pub fn sigma(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.m2 / self.count as f64).sqrt()
        }
    }
}

/// Least seconds of tested frames a calibration flight must have.
pub const MIN_FLIGHT_S: f64 = 30.0;
/// Least thresholds, whatever the flights showed: the step test's (sigmas), the CUSUM's, the
/// variance ratio's, a single step's (sigmas).
pub const FLOORS: [f64; 4] = [4.0, 10.0, 2.0, 4.0];
/// A flight whose departure sigma on one residual is this many times the median of the flights
/// is taken to contain a fault (checked with three flights or more).
pub const OUTLIER_RATIO: f64 = 4.0;

/// Least blocks of [`BLOCK_S`] a tail model is fitted on (30 minutes of flight).
pub const MIN_BLOCKS: usize = 60;
/// A calibration promises a false-alarm rate when the high end of each class's 95 % interval is
/// at most this many times the target.
pub const PROMISE_FACTOR: f64 = 2.0;

/// Why flights cannot be calibrated from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// The shape settings are invalid.
    #[error(transparent)]
    Settings(#[from] DetectionError),
    /// No flight was given, or none had a sensor residual.
    #[error("no fault-free flight to learn from")]
    Empty,
    /// A flight is too short.
    #[error(
        "flight {flight} has {seconds:.1} s of tested frames; calibration needs {MIN_FLIGHT_S} s or more of fault-free flight"
    )]
    TooShort {
        /// 1-based flight number.
        flight: usize,
        /// Its tested seconds.
        seconds: f64,
    },
    /// A flight's residual has a mean the vehicle's model cannot have.
    #[error(
        "flight {flight}: the {signal} residual averages {mean:.3} {unit}: the frames come from another vehicle than [vehicle] describes (mass, thrust, inertia)"
    )]
    AnotherVehicle {
        /// 1-based flight number.
        flight: usize,
        /// The residual.
        signal: Signal,
        /// Its mean.
        mean: f64,
        /// Its unit.
        unit: &'static str,
    },
    /// The flights are too few blocks to fit the tails on.
    #[error(
        "{hours:.2} h of fault-free flight cannot promise {target} false alarms per hour per class: the tails are fitted on {MIN_BLOCKS} blocks of {BLOCK_S} s or more, 0.5 h: fly more, or ask for a rate of 0 (thresholds from the largest statistics, no rate promised)"
    )]
    TooFewBlocks {
        /// Hours of tested flight given, in whole blocks.
        hours: f64,
        /// The rate asked for, per class.
        target: f64,
    },
    /// The flights are too few hours to promise the false-alarm rate asked for.
    #[error(
        "{hours:.2} h of fault-free flight cannot promise {target} false alarms per hour per class ({class}: up to {high:.3} per hour at 95 %); that needs about {needed:.1} h: fly more, or ask for a rate of 0 (thresholds from the largest statistics, no rate promised)"
    )]
    TooFewHours {
        /// Hours of tested flight given.
        hours: f64,
        /// The rate asked for, per class.
        target: f64,
        /// The class whose interval is widest.
        class: &'static str,
        /// The high end of its interval.
        high: f64,
        /// The hours that would narrow it enough.
        needed: f64,
    },
    /// A flight's residual is far noisier than the others'.
    #[error(
        "flight {flight}: the {signal} residual moves {ratio:.1} times as much as in the other flights: it contains a fault or a disturbance"
    )]
    Faulty {
        /// 1-based flight number.
        flight: usize,
        /// The residual.
        signal: Signal,
        /// Its departure sigma over the flights' median.
        ratio: f64,
    },
}

/// The largest mean a fault-free residual may have, per sensor, in its unit: beyond it the
/// model's vehicle is not the one flown. The accelerometer's x and y are not held to one: a
/// steady wind, which the model does not know, offsets them by the drag per unit mass times its
/// speed (1.6 m/s^2 for a drag of 0.2 /s in 8 m/s).
fn mean_limit(signal: Signal) -> (f64, &'static str) {
    match signal {
        Signal::Sensor(o) => match o.sensor() {
            Sensor::Gyro => (0.05, "rad/s"),
            Sensor::Accel if o == Output::AccelZ => (1.0, "m/s^2"),
            Sensor::Ahrs => (0.1, "rad"),
            _ => (f64::INFINITY, o.unit()),
        },
        _ => (f64::INFINITY, "m"),
    }
}

/// One flight's statistics per residual, from the first pass.
#[derive(Debug, Clone, Copy)]
struct FlightStats {
    /// The flight's number, from 0.
    flight: usize,
    frames: u64,
    value: [ChannelStats; SIGNALS],
    departure: [ChannelStats; SIGNALS],
    block: [ChannelStats; SIGNALS],
    step: [ChannelStats; SIGNALS],
    /// Sums of the lag fit: n, x, y, xx, xy (x the GPS down velocity, y the unlagged height
    /// disagreement).
    lag_fit: [f64; 5],
}

impl Default for FlightStats {
    fn default() -> Self {
        FlightStats {
            flight: 0,
            frames: 0,
            value: [ChannelStats::default(); SIGNALS],
            departure: [ChannelStats::default(); SIGNALS],
            block: [ChannelStats::default(); SIGNALS],
            step: [ChannelStats::default(); SIGNALS],
            lag_fit: [0.0; 5],
        }
    }
}

/// A calibration in progress: feed every flight's frames with [`Calibration::add`], closing each
/// flight with [`Calibration::end_flight`], once in the first pass, then again after
/// [`Calibration::second_pass`] (before the first pass, some flights may be fed for the GPS lag
/// alone, ended by [`Calibration::learn_lag`]); [`Calibration::finish`] gives the `[detection]`
/// table. Flights may be fed to [`Calibration::worker`]s on threads of their own,
/// [`Calibration::merge`]d after each pass: the result does not depend on which worker flew which
/// flight.
#[derive(Debug, Clone)]
pub struct Calibration {
    shape: DetectionSettings,
    measured: Vec<Output>,
    detector: Detector,
    seen: [u64; SIGNALS],
    flights: Vec<FlightStats>,
    current: FlightStats,
    learnt: Option<DetectionSettings>,
    /// Whether the GPS lag was learnt by a pass of its own ([`Calibration::learn_lag`]).
    lag_learnt: bool,
    largest: [[f64; 4]; SIGNALS],
    /// The second pass's whole blocks (a flight's own): each test's largest statistic in each
    /// block with its flight, the block now filling, its
    /// tested frames and the frames a block holds.
    maxima: Vec<(usize, [[f64; 4]; SIGNALS])>,
    block: [[f64; 4]; SIGNALS],
    block_tested: u64,
    block_frames: u64,
}

fn index(signal: Signal) -> usize {
    Signal::ALL
        .iter()
        .position(|r| *r == signal)
        .expect("every signal is in ALL")
}

impl Calibration {
    /// Starts the first pass with the tests' shapes of `shape` (its channels are ignored), for
    /// frames at `rate_hz`, over the residuals `measured` makes available.
    pub fn new(
        shape: &DetectionSettings,
        rate_hz: f64,
        measured: &[Output],
    ) -> Result<Calibration, CalibrationError> {
        let mut shape = shape.clone();
        shape.rate_hz = rate_hz;
        // unit sigmas and unreachable thresholds: the tests run, nothing alarms
        let unit = ChannelCalibration {
            mean: 0.0,
            sigma: 1.0,
            sigma_departure: 1.0,
            sigma_block: 1.0,
            sigma_step: 1.0,
            jump: f64::MAX,
            cusum: f64::MAX,
            variance: f64::MAX,
            onset: f64::MAX,
        };
        shape.channel = Signal::ALL
            .iter()
            .map(|r| (r.name().to_owned(), unit))
            .collect();
        let detector = Detector::new(&shape, measured)?;
        Ok(Calibration {
            shape,
            measured: measured.to_vec(),
            detector,
            seen: [0; SIGNALS],
            flights: Vec::new(),
            current: FlightStats::default(),
            learnt: None,
            lag_learnt: false,
            largest: [[0.0; 4]; SIGNALS],
            maxima: Vec::new(),
            block: [[0.0; 4]; SIGNALS],
            block_tested: 0,
            block_frames: (BLOCK_S * rate_hz).round().max(1.0) as u64,
        })
    }

    /// Takes one frame's outcome, as [`Detector::update`] does.
    pub fn add(&mut self, sample: Sample) {
        self.detector.update(sample);
        if let Some(p) = self.detector.parity()
            && self.learnt.is_none()
            && p.baro_gps_unlagged.0.is_finite()
        {
            let (d, vd) = p.baro_gps_unlagged;
            let sums = &mut self.current.lag_fit;
            for (sum, v) in sums.iter_mut().zip([1.0, vd, d, vd * vd, vd * d]) {
                *sum += v;
            }
        }
        let mut tested = false;
        for (signal, s) in self.detector.signals().zip(self.detector.statistics()) {
            let k = index(signal);
            if s.count == self.seen[k] {
                continue;
            }
            self.seen[k] = s.count;
            tested |= matches!(signal, Signal::Sensor(_));
            if self.learnt.is_some() {
                for (m, v) in self.block[k].iter_mut().zip(s.tested()) {
                    *m = m.max(v);
                }
            } else {
                self.current.value[k].add(s.value);
                self.current.departure[k].add(s.departure);
                self.current.block[k].add(s.block);
                self.current.step[k].add(s.step);
            }
        }
        self.current.frames += u64::from(tested);
        if self.learnt.is_some() && tested {
            self.block_tested += 1;
            if self.block_tested == self.block_frames {
                self.close_block(self.current.flight, true);
            }
        }
    }

    /// Ends the block filling (of flight `flight`): its maxima join the largest statistics, and
    /// the blocks the tails are fitted on if `fitted`.
    fn close_block(&mut self, flight: usize, fitted: bool) {
        for (largest, block) in self.largest.iter_mut().zip(&self.block) {
            for (m, v) in largest.iter_mut().zip(block) {
                *m = m.max(*v);
            }
        }
        let block = std::mem::replace(&mut self.block, [[0.0; 4]; SIGNALS]);
        if fitted {
            self.maxima.push((flight, block));
        }
        self.block_tested = 0;
    }

    /// Starts flight `flight` (numbered from 0, each once per pass).
    pub fn begin_flight(&mut self, flight: usize) {
        self.current = FlightStats {
            flight,
            ..FlightStats::default()
        };
    }

    /// Closes the flight begun: the next frames are another flight's (its observer starts
    /// again).
    pub fn end_flight(&mut self) {
        if self.learnt.is_none() {
            self.flights.push(std::mem::take(&mut self.current));
        } else {
            // the flight's last block, short, counts for the largest statistics only: the tails
            // are fitted on maxima of one length
            self.close_block(self.current.flight, false);
        }
        // the next flight's first frame restarts the tests; the statistics' counts go on
        let nan = [f64::NAN; N_OUTPUTS];
        self.detector.update(Sample {
            time_us: 0,
            tested: false,
            restarted: true,
            resumed: false,
            y: &nan,
            r: &nan,
        });
    }

    /// A calibration that gathers what this one would, for flights fed to it instead.
    pub fn worker(&self) -> Calibration {
        Calibration {
            flights: Vec::new(),
            current: FlightStats::default(),
            largest: [[0.0; 4]; SIGNALS],
            maxima: Vec::new(),
            block: [[0.0; 4]; SIGNALS],
            block_tested: 0,
            ..self.clone()
        }
    }

    /// Takes what a [`Calibration::worker`] gathered in this pass.
    pub fn merge(&mut self, worker: Calibration) {
        self.flights.extend(worker.flights);
        self.maxima.extend(worker.maxima);
        for (mine, theirs) in self.largest.iter_mut().zip(worker.largest) {
            for (m, t) in mine.iter_mut().zip(theirs) {
                *m = m.max(t);
            }
        }
    }

    /// The GPS lag the flights taken show: the height disagreement without its lag term is
    /// `-lag * vd`, so the lag is the least-squares slope on the down velocity, its sign turned
    /// (none without enough fixes or vertical motion).
    fn fitted_lag(&self) -> Option<f64> {
        let [n, x, y, xx, xy] = self.flights.iter().fold([0.0; 5], |mut sum, f| {
            sum.iter_mut().zip(f.lag_fit).for_each(|(s, v)| *s += v);
            sum
        });
        let var = xx / n.max(1.0) - (x / n.max(1.0)).powi(2);
        (n > 10.0 && var > 1e-6).then(|| (-(xy / n - x * y / (n * n)) / var).max(0.0))
    }

    /// Ends a pass that learnt only the GPS lag (over some of the flights, before the first
    /// pass): the first pass then measures the height disagreement the detector will test, with
    /// that lag, where without it its sigmas take the lag's error in every climb and descent.
    pub fn learn_lag(&mut self) {
        if let Some(lag) = self.fitted_lag() {
            self.shape.gps_lag_s = lag;
        }
        self.detector = Detector::new(&self.shape, &self.measured)
            .expect("Calibration::new took this shape, and a fitted lag is finite, not negative");
        (self.flights, self.seen, self.lag_learnt) = (Vec::new(), [0; SIGNALS], true);
    }

    /// Checks the flights of the first pass and starts the second, with the sigmas learnt.
    pub fn second_pass(&mut self) -> Result<(), CalibrationError> {
        self.flights.sort_by_key(|f| f.flight);
        let rate = self.shape.rate_hz;
        let signals: Vec<Signal> = self.detector.signals().collect();
        if self.flights.is_empty() || signals.is_empty() {
            return Err(CalibrationError::Empty);
        }
        for f in &self.flights {
            let i = f.flight;
            let seconds = f.frames as f64 / rate;
            if seconds < MIN_FLIGHT_S {
                return Err(CalibrationError::TooShort {
                    flight: i + 1,
                    seconds,
                });
            }
            for &signal in &signals {
                let (limit, unit) = mean_limit(signal);
                let mean = f.value[index(signal)].mean();
                if mean.abs() > limit {
                    return Err(CalibrationError::AnotherVehicle {
                        flight: i + 1,
                        signal,
                        mean,
                        unit,
                    });
                }
            }
        }
        if self.flights.len() >= 3 {
            for &signal in &signals {
                let k = index(signal);
                let mut sigmas: Vec<f64> = self
                    .flights
                    .iter()
                    .map(|f| f.departure[k].sigma())
                    .collect();
                sigmas.sort_by(f64::total_cmp);
                let median = sigmas[sigmas.len() / 2];
                for f in &self.flights {
                    let ratio = f.departure[k].sigma() / median;
                    if ratio > OUTLIER_RATIO {
                        return Err(CalibrationError::Faulty {
                            flight: f.flight + 1,
                            signal,
                            ratio,
                        });
                    }
                }
            }
        }
        let mut learnt = self.shape.clone();
        learnt.channel.clear();
        if !self.lag_learnt
            && let Some(lag) = self.fitted_lag()
        {
            learnt.gps_lag_s = lag;
        }
        for &signal in &signals {
            let k = index(signal);
            let mut all = [ChannelStats::default(); 4];
            for f in &self.flights {
                all[0].merge(&f.value[k]);
                all[1].merge(&f.departure[k]);
                all[2].merge(&f.step[k]);
                all[3].merge(&f.block[k]);
            }
            if all[0].count() < 2 {
                continue;
            }
            // a residual that never moves (a held channel) gets the least sigma its unit allows
            let sigma = |s: &ChannelStats| s.sigma().max(1e-9);
            learnt.channel.insert(
                signal.name().to_owned(),
                ChannelCalibration {
                    mean: all[0].mean(),
                    sigma: sigma(&all[0]),
                    sigma_departure: sigma(&all[1]),
                    sigma_block: sigma(&all[3]),
                    sigma_step: sigma(&all[2]),
                    jump: f64::MAX,
                    cusum: f64::MAX,
                    variance: f64::MAX,
                    onset: f64::MAX,
                },
            );
        }
        self.detector = Detector::new(&learnt, &self.measured)?;
        self.seen = [0; SIGNALS];
        self.learnt = Some(learnt);
        Ok(())
    }

    /// The `[detection]` table: thresholds from the tails of the second pass's statistics for
    /// the rate asked for (or the largest statistics times the margin, at a rate of 0), at least
    /// [`FLOORS`].
    pub fn finish(mut self) -> Result<DetectionSettings, CalibrationError> {
        let mut learnt = self.learnt.take().ok_or(CalibrationError::Empty)?;
        // in the flights' order, each flight's blocks in theirs
        self.maxima.sort_by_key(|(flight, _)| *flight);
        for (name, c) in learnt.channel.iter_mut() {
            let k = index(Signal::named(name).expect("learnt from the signals"));
            for (t, largest) in self.largest[k].iter().enumerate() {
                *threshold(c, t) = (largest * learnt.margin).max(FLOORS[t]);
            }
        }
        learnt.promise = if learnt.false_alarms_per_hour > 0.0 {
            Some(self.tail_thresholds(&mut learnt)?)
        } else {
            None
        };
        learnt.validate()?;
        Ok(learnt)
    }

    /// Sets each test's threshold from its tail model for the rate `learnt` asks for, and
    /// predicts each class's rate with its interval.
    fn tail_thresholds(&self, learnt: &mut DetectionSettings) -> Result<Promise, CalibrationError> {
        let target = learnt.false_alarms_per_hour;
        let blocks = self.maxima.len();
        let hours = blocks as f64 * BLOCK_S / 3600.0;
        if blocks < MIN_BLOCKS {
            return Err(CalibrationError::TooFewBlocks { hours, target });
        }
        // each test that alone names a class, and how many share each class's rate
        let mut tests: Vec<(String, usize, Alarm)> = Vec::new();
        for name in learnt.channel.keys() {
            let signal = Signal::named(name).expect("learnt from the signals");
            tests.extend((0..4).filter_map(|t| Some((name.clone(), t, class_alone(signal, t)?))));
        }
        let mut sharing: BTreeMap<&'static str, usize> = BTreeMap::new();
        tests
            .iter()
            .for_each(|(_, _, c)| *sharing.entry(c.name()).or_default() += 1);
        let bootstrap = Bootstrap::new(blocks);
        let mut fit_rate: BTreeMap<&'static str, f64> = BTreeMap::new();
        let mut replicates: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
        for (name, t, class) in &tests {
            let k = index(Signal::named(name).expect("learnt from the signals"));
            let series: Vec<f64> = self.maxima.iter().map(|(_, b)| b[k][*t]).collect();
            let mut sorted = series.clone();
            sorted.sort_by(f64::total_cmp);
            let fit = Gumbel::fit(&sorted).expect("at least MIN_BLOCKS blocks");
            let c = learnt.channel.get_mut(name).expect("a learnt channel");
            let share = target / sharing[class.name()] as f64;
            // a statistic that never moved keeps the margin's threshold
            if fit.scale > 0.0 {
                *threshold(c, *t) = fit.level(share).max(FLOORS[*t]);
            }
            let level = *threshold(c, *t);
            let rates: Vec<f64> = bootstrap
                .fits(&series)
                .iter()
                .map(|f| f.map_or(0.0, |f| f.rate_per_hour(level)))
                .collect();
            for key in [class.name(), "all"] {
                *fit_rate.entry(key).or_default() += fit.rate_per_hour(level);
                let sums = replicates
                    .entry(key)
                    .or_insert_with(|| vec![0.0; REPLICATES]);
                sums.iter_mut().zip(&rates).for_each(|(sum, r)| *sum += r);
            }
        }
        let mut per_hour = BTreeMap::new();
        let mut worst: Option<(&'static str, f64, f64)> = None;
        for (key, mut sums) in replicates {
            let (low, high) = (quantile(&mut sums, 0.025), quantile(&mut sums, 0.975));
            let fit = fit_rate[key];
            per_hour.insert(key.to_owned(), [low, fit, high]);
            if key == "all" || high <= PROMISE_FACTOR * target {
                continue;
            }
            // the interval's log-width goes as 1 / sqrt(hours): the hours at which its high end
            // comes down to the factor
            let span = (high / fit.max(f64::MIN_POSITIVE)).ln();
            let room = (PROMISE_FACTOR * target / fit.max(f64::MIN_POSITIVE)).ln();
            let needed = hours * (span / room).powi(2);
            if worst.is_none_or(|(_, _, n)| needed > n) {
                worst = Some((key, high, needed));
            }
        }
        if let Some((class, high, needed)) = worst {
            return Err(CalibrationError::TooFewHours {
                hours,
                target,
                class,
                high,
                needed,
            });
        }
        Ok(Promise { hours, per_hour })
    }
}

/// Test `t`'s threshold ([`super::detector::TESTS`] order) in a channel's calibration.
fn threshold(c: &mut ChannelCalibration, t: usize) -> &mut f64 {
    match t {
        0 => &mut c.jump,
        1 => &mut c.cusum,
        2 => &mut c.variance,
        _ => &mut c.onset,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_in_pieces_merge_to_those_of_the_whole() {
        // x_k = m + rho (x_{k-1} - m) + e_k, e uniform: stationary sigma = s_e / sqrt(1 - rho^2)
        let (m, rho) = (2.5, 0.9);
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (mut whole, mut pieces) = (ChannelStats::default(), [ChannelStats::default(); 3]);
        let mut x = m;
        for k in 0..400_000 {
            x = m + rho * (x - m) + uniform();
            whole.add(x);
            pieces[k % 3].add(x);
        }
        let sigma = (1.0f64 / 12.0).sqrt() / (1.0 - rho * rho).sqrt();
        assert!((whole.mean() - m).abs() < 0.01, "{}", whole.mean());
        assert!(
            (whole.sigma() / sigma - 1.0).abs() < 0.02,
            "{}",
            whole.sigma()
        );
        let mut merged = ChannelStats::default();
        pieces.iter().for_each(|p| merged.merge(p));
        assert_eq!(merged.count(), whole.count());
        assert!((merged.mean() - whole.mean()).abs() < 1e-12);
        assert!((merged.sigma() - whole.sigma()).abs() < 1e-12);
        // a frame not taken is skipped, not counted
        whole.add(f64::NAN);
        assert_eq!(whole.count(), 400_000);
    }
}
