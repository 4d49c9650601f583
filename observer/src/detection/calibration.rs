//! What the detector learns from fault-free flight, in two passes over the same flights
//! ([`Calibration`]): first each residual's mean and sigma, its departure's and its step's sigma
//! (Welford's one-pass update, B. P. Welford, Technometrics 4(3), 1962); then, with those, the
//! largest value each test's statistic reaches, times the margin, as its threshold. The residuals
//! of a Luenberger observer are far from white (lag-1 autocorrelation 0.97 to 1.0 at 1200 Hz
//! here), so a threshold from a white-noise formula would alarm all the time: it is measured.
//! Flights that are too short, or that do not look like the others, are refused by name.

use crate::output::{N_OUTPUTS, Output, Sensor};

use super::detector::{Detector, Sample};
use super::settings::{ChannelCalibration, DetectionError, DetectionSettings};
use super::signal::{SIGNALS, Signal};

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
/// model's vehicle is not the one flown.
fn mean_limit(signal: Signal) -> (f64, &'static str) {
    match signal {
        Signal::Sensor(o) => match o.sensor() {
            Sensor::Gyro => (0.05, "rad/s"),
            Sensor::Accel => (1.0, "m/s^2"),
            Sensor::Ahrs => (0.1, "rad"),
            _ => (f64::INFINITY, o.unit()),
        },
        _ => (f64::INFINITY, "m"),
    }
}

/// One flight's statistics per residual, from the first pass.
#[derive(Debug, Clone, Copy)]
struct FlightStats {
    frames: u64,
    value: [ChannelStats; SIGNALS],
    departure: [ChannelStats; SIGNALS],
    block: [ChannelStats; SIGNALS],
    step: [ChannelStats; SIGNALS],
}

impl Default for FlightStats {
    fn default() -> Self {
        FlightStats {
            frames: 0,
            value: [ChannelStats::default(); SIGNALS],
            departure: [ChannelStats::default(); SIGNALS],
            block: [ChannelStats::default(); SIGNALS],
            step: [ChannelStats::default(); SIGNALS],
        }
    }
}

/// A calibration in progress: feed every flight's frames with [`Calibration::add`], closing each
/// flight with [`Calibration::end_flight`], once in the first pass, then again after
/// [`Calibration::second_pass`]; [`Calibration::finish`] gives the `[detection]` table.
#[derive(Debug, Clone)]
pub struct Calibration {
    shape: DetectionSettings,
    measured: Vec<Output>,
    detector: Detector,
    seen: [u64; SIGNALS],
    flights: Vec<FlightStats>,
    current: FlightStats,
    learnt: Option<DetectionSettings>,
    largest: [[f64; 4]; SIGNALS],
    /// Sums of the lag fit: n, x, y, xx, xy (x the GPS down velocity, y the unlagged height
    /// disagreement).
    lag_fit: [f64; 5],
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
            largest: [[0.0; 4]; SIGNALS],
            lag_fit: [0.0; 5],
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
            for (sum, v) in self.lag_fit.iter_mut().zip([1.0, vd, d, vd * vd, vd * d]) {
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
                let largest = &mut self.largest[k];
                for (m, v) in largest.iter_mut().zip([s.z, s.cusum, s.variance, s.step_z]) {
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
    }

    /// Closes a flight: the next frames are another flight's (its observer starts again).
    pub fn end_flight(&mut self) {
        if self.learnt.is_none() {
            self.flights.push(std::mem::take(&mut self.current));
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

    /// Checks the flights of the first pass and starts the second, with the sigmas learnt.
    pub fn second_pass(&mut self) -> Result<(), CalibrationError> {
        let rate = self.shape.rate_hz;
        let signals: Vec<Signal> = self.detector.signals().collect();
        if self.flights.is_empty() || signals.is_empty() {
            return Err(CalibrationError::Empty);
        }
        for (i, f) in self.flights.iter().enumerate() {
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
                for (i, f) in self.flights.iter().enumerate() {
                    let ratio = f.departure[k].sigma() / median;
                    if ratio > OUTLIER_RATIO {
                        return Err(CalibrationError::Faulty {
                            flight: i + 1,
                            signal,
                            ratio,
                        });
                    }
                }
            }
        }
        let mut learnt = self.shape.clone();
        learnt.channel.clear();
        // the disagreement is -lag * vd: the least-squares slope, with its sign turned
        let [n, x, y, xx, xy] = self.lag_fit;
        let var = xx / n.max(1.0) - (x / n.max(1.0)).powi(2);
        if n > 10.0 && var > 1e-6 {
            let slope = (xy / n - x * y / (n * n)) / var;
            learnt.gps_lag_s = (-slope).max(0.0);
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

    /// The `[detection]` table: the second pass's largest statistics times the margin, at least
    /// [`FLOORS`].
    pub fn finish(self) -> Result<DetectionSettings, CalibrationError> {
        let mut learnt = self.learnt.ok_or(CalibrationError::Empty)?;
        for (name, c) in learnt.channel.iter_mut() {
            let signal = Signal::named(name).expect("learnt from the signals");
            let [jump, cusum, variance, onset] = self.largest[index(signal)];
            c.jump = (jump * learnt.margin).max(FLOORS[0]);
            c.cusum = (cusum * learnt.margin).max(FLOORS[1]);
            c.variance = (variance * learnt.margin).max(FLOORS[2]);
            c.onset = (onset * learnt.margin).max(FLOORS[3]);
        }
        learnt.validate()?;
        Ok(learnt)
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
