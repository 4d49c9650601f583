//! The `[detection]` table: the tests' shapes (windows, allowance, persistence) and, per sensor
//! channel, what `sitl-observer calibrate` learnt from fault-free flight (the residual's noise
//! levels and the largest value each test's statistic reached, from which its threshold is set).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::signal::Signal;

/// What the detector of one channel needs, learnt from fault-free flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelCalibration {
    /// Mean of the residual.
    pub mean: f64,
    /// Standard deviation of the residual (the baseline gate's sigma).
    pub sigma: f64,
    /// Standard deviation of the residual's departure from its slow baseline.
    pub sigma_departure: f64,
    /// Standard deviation of the departure's mean over a block of `block_s`.
    pub sigma_block: f64,
    /// Standard deviation of the residual's change from one frame to the next.
    pub sigma_step: f64,
    /// Threshold of the step test on the normalised departure, sigmas.
    pub jump: f64,
    /// Threshold of the CUSUM of the normalised block means.
    pub cusum: f64,
    /// Threshold of a single normalised frame-to-frame step, sigmas.
    pub onset: f64,
    /// Threshold of the variance test on the normalised step (a variance ratio).
    pub variance: f64,
}

impl ChannelCalibration {
    /// Test `test`'s threshold, in [`super::detector::TESTS`] order.
    pub fn threshold(&self, test: usize) -> f64 {
        [self.jump, self.cusum, self.variance, self.onset][test]
    }

    /// The band `[low, high]` of the residual outside which the step test raises at once: its
    /// threshold in departures' sigmas around the calibrated mean (what dashboards draw).
    pub fn alarm_band(&self) -> [f64; 2] {
        let half = self.jump * self.sigma_departure;
        [self.mean - half, self.mean + half]
    }
}

/// The false alarms per hour and class that calibrations aim at unless told otherwise.
pub const DEFAULT_FALSE_ALARMS_PER_HOUR: f64 = 0.04;

/// What a calibration predicts of its thresholds: the false alarms per hour of each class, with
/// the 95 % interval of the tail model's fit, and the flight behind them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Promise {
    /// Hours of tested fault-free flight the tail models were fitted on.
    pub hours: f64,
    /// Per class (its name), and for all classes together (`all`): the predicted false alarms
    /// per hour, `[low, fit, high]`.
    pub per_hour: BTreeMap<String, [f64; 3]>,
}

/// The `[detection]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectionSettings {
    /// Frames per second of the flights the calibration came from; the windows below are
    /// converted to frames at this rate (0: not calibrated).
    pub rate_hz: f64,
    /// Seconds after a (re)initialisation of the observer, or after lift-off, during which no
    /// test runs.
    pub warmup_s: f64,
    /// The vehicle is taken to be airborne while its barometric or GPS height above home is
    /// above this, m; on the ground the tests are suspended (the model knows no ground reaction,
    /// and a touchdown is no fault).
    pub airborne_height: f64,
    /// Time constant of each residual's slow baseline, s; a departure from it is what the tests
    /// see, so that slowly changing model errors (wind, a payload) do not raise alarms.
    pub baseline_s: f64,
    /// Frames in a row the step test must see above its threshold.
    pub persistence: u32,
    /// Length of the blocks whose mean departure the CUSUM takes, s.
    pub block_s: f64,
    /// The CUSUM's allowance, block sigmas: half the smallest shift it is tuned to.
    pub cusum_k: f64,
    /// Window of the variance test, s.
    pub variance_s: f64,
    /// How long the signatures of the first frames of an alarm are gathered before its class is
    /// decided, s.
    pub decide_s: f64,
    /// How long every test must be quiet before an alarm clears, s.
    pub release_s: f64,
    /// The GPS's lag behind the barometer, s (learnt: see `baro_gps` in
    /// [`signal`](super::signal)).
    pub gps_lag_s: f64,
    /// False alarms per hour of flight the thresholds are set for, per class: each test's
    /// threshold is the level its fault-free statistic's tail model ([`tail`](super::tail))
    /// exceeds at this rate shared among the class's tests. 0: the largest fault-free value of
    /// each statistic times `margin` instead, with no rate promised.
    pub false_alarms_per_hour: f64,
    /// With `false_alarms_per_hour = 0`, thresholds are the largest fault-free value of each
    /// statistic times this margin.
    pub margin: f64,
    /// What the calibration predicts of these thresholds (written by `calibrate`).
    pub promise: Option<Promise>,
    /// Per residual, by its name ([`Signal::name`]); a residual without one is not tested.
    pub channel: BTreeMap<String, ChannelCalibration>,
}

impl Default for DetectionSettings {
    fn default() -> Self {
        DetectionSettings {
            rate_hz: 0.0,
            warmup_s: 3.0,
            airborne_height: 1.0,
            baseline_s: 3.0,
            persistence: 2,
            block_s: 0.025,
            cusum_k: 0.5,
            variance_s: 0.02,
            decide_s: 0.02,
            release_s: 1.0,
            gps_lag_s: 0.0,
            false_alarms_per_hour: DEFAULT_FALSE_ALARMS_PER_HOUR,
            margin: 1.2,
            promise: None,
            channel: BTreeMap::new(),
        }
    }
}

/// A `[detection]` table that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectionError {
    /// A shape parameter is out of range.
    #[error("detection.{key} = {value} {requirement}")]
    Value {
        /// The key.
        key: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A channel's calibration is not usable.
    #[error("detection.channel.{channel}.{key} = {value} {requirement}")]
    Channel {
        /// The residual.
        channel: Signal,
        /// The key.
        key: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A calibrated name that is no residual the detector evaluates.
    #[error(
        "detection.channel.{0} is not a residual the detector tests (the sensor channels gps_n ... ahrs_yaw, and gps_step_n, gps_step_e, gps_step_d, baro_gps)"
    )]
    Unknown(String),
}

impl DetectionSettings {
    /// Whether there is anything to test (a calibration with channels).
    pub fn enabled(&self) -> bool {
        self.rate_hz > 0.0 && !self.channel.is_empty()
    }

    /// A window in seconds as a whole number of frames at the calibrated rate (at least 1).
    pub fn frames(&self, seconds: f64) -> u32 {
        (seconds * self.rate_hz).round().max(1.0) as u32
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), DetectionError> {
        let positive = |key, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(DetectionError::Value {
                    key,
                    value,
                    requirement: "must be a positive number",
                })
            }
        };
        let not_negative = |key, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(DetectionError::Value {
                    key,
                    value,
                    requirement: "must be 0 or more",
                })
            }
        };
        not_negative("rate_hz", self.rate_hz)?;
        not_negative("warmup_s", self.warmup_s)?;
        if !self.airborne_height.is_finite() {
            return Err(DetectionError::Value {
                key: "airborne_height",
                value: self.airborne_height,
                requirement: "must be a number",
            });
        }
        positive("baseline_s", self.baseline_s)?;
        positive("persistence", f64::from(self.persistence))?;
        positive("block_s", self.block_s)?;
        not_negative("cusum_k", self.cusum_k)?;
        positive("variance_s", self.variance_s)?;
        not_negative("decide_s", self.decide_s)?;
        positive("release_s", self.release_s)?;
        not_negative("gps_lag_s", self.gps_lag_s)?;
        not_negative("false_alarms_per_hour", self.false_alarms_per_hour)?;
        if !(self.margin.is_finite() && self.margin >= 1.0) {
            return Err(DetectionError::Value {
                key: "margin",
                value: self.margin,
                requirement: "must be 1 or more",
            });
        }
        for (name, c) in &self.channel {
            let Some(channel) = Signal::named(name) else {
                return Err(DetectionError::Unknown(name.clone()));
            };
            for (key, value) in [
                ("sigma", c.sigma),
                ("sigma_departure", c.sigma_departure),
                ("sigma_block", c.sigma_block),
                ("sigma_step", c.sigma_step),
                ("jump", c.jump),
                ("cusum", c.cusum),
                ("variance", c.variance),
                ("onset", c.onset),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(DetectionError::Channel {
                        channel,
                        key,
                        value,
                        requirement: "must be a positive number",
                    });
                }
            }
            if !c.mean.is_finite() {
                return Err(DetectionError::Channel {
                    channel,
                    key: "mean",
                    value: c.mean,
                    requirement: "must be a finite number",
                });
            }
        }
        Ok(())
    }
}
