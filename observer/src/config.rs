//! Configuration of the observer: the vehicle, the poles, the measured output channels and psi0.
//!
//! Every key has a default (the report's values, measuring the sensors), so an empty file is a
//! valid configuration; an unknown key or a bad value is an error that names it.

use faer::c64;
use serde::{Deserialize, Serialize};

use crate::output::{N_OUTPUTS, Output};
use crate::params::{Params, ParamsError};
use crate::place::Method;

/// A pole: a real number, or `[re, im]` for one member of a complex pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Pole {
    /// A real pole.
    Real(f64),
    /// A complex pole `[re, im]`; its conjugate must be listed too.
    Complex([f64; 2]),
}

impl Pole {
    /// The pole as a complex number.
    pub fn value(self) -> c64 {
        match self {
            Pole::Real(re) => c64::new(re, 0.0),
            Pole::Complex([re, im]) => c64::new(re, im),
        }
    }
}

/// Settings of the observer itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObserverSettings {
    /// Eigenvalues of A - H C, one per state (1/s).
    pub poles: Vec<Pole>,
    /// The output channels the observer takes (the rows of C and D), in any order: a list of
    /// channel names, or a preset, `"sensors"` (the default: what the autopilot reads) or
    /// `"truth"` (the 12 true states, as the report measured them).
    #[serde(with = "measured_channels")]
    pub measured: Vec<Output>,
    /// Yaw of the linearisation point, rad.
    pub psi0: f64,
    /// Eigenvector choice of the pole placement.
    pub method: Method,
    /// Re-linearise at the current yaw when the estimate's yaw is more than this far from the
    /// linearisation point, degrees (0: never).
    pub relinearise_yaw_deg: f64,
    /// Frames the accelerometer reads the rotors' thrust late by: its model is fed the thrust of
    /// the rotors at the end of the frame this many frames before (0: the frame's own end).
    /// `sitl-observer identify` measures it; the built-in simulator's is 2.
    pub accel_delay_frames: u32,
}

/// Most frames the accelerometer may read the rotors late by.
pub const MAX_ACCEL_DELAY_FRAMES: u32 = 8;

impl Default for ObserverSettings {
    fn default() -> Self {
        ObserverSettings {
            poles: (12..=23).rev().map(|p| Pole::Real(-(p as f64))).collect(),
            measured: Output::SENSORS.to_vec(),
            psi0: 0.0,
            method: Method::TitsYang,
            relinearise_yaw_deg: 10.0,
            accel_delay_frames: 0,
        }
    }
}

/// The whole configuration: `[vehicle]` and `[observer]` tables.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The quadrotor's physical parameters.
    pub vehicle: Params,
    /// The observer's design.
    pub observer: ObserverSettings,
}

/// A configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The text is not valid TOML for this schema (the message names the key and line).
    #[error("{0}")]
    Syntax(String),
    /// A vehicle parameter is out of range.
    #[error(transparent)]
    Vehicle(#[from] ParamsError),
    /// No channel is measured.
    #[error("observer.measured is empty: at least one channel must be measured")]
    NothingMeasured,
    /// A channel is listed twice.
    #[error("observer.measured lists `{0}` twice")]
    DuplicateChannel(Output),
    /// A pole is not in the open left half-plane: the estimation error would not decay.
    #[error(
        "observer.poles[{index}] = {re}{im} is not in the left half-plane: the estimation error would grow instead of decaying (every pole needs a negative real part)",
        re = pole.re,
        im = if pole.im == 0.0 { String::new() } else { format!(" {:+}i", pole.im) }
    )]
    UnstablePole {
        /// 0-based position in the list.
        index: usize,
        /// The pole.
        pole: c64,
    },
    /// psi0 is not finite.
    #[error("observer.psi0 = {0} is not finite")]
    NonFinitePsi0(f64),
    /// The re-linearisation angle is negative, not finite, or 180 degrees or more.
    #[error("observer.relinearise_yaw_deg = {0} must be in [0, 180) degrees (0: never)")]
    RelineariseAngle(f64),
    /// The accelerometer's delay is beyond [`MAX_ACCEL_DELAY_FRAMES`].
    #[error("observer.accel_delay_frames = {0} must be at most {MAX_ACCEL_DELAY_FRAMES}")]
    AccelDelay(u32),
}

impl Config {
    /// Parses and validates a TOML configuration.
    pub fn from_toml_str(text: &str) -> Result<Config, ConfigError> {
        let config: Config = parse_toml(text)?;
        config.validate()?;
        Ok(config)
    }

    /// Checks everything the TOML schema cannot (pole sets are checked by the placement).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.vehicle.validate()?;
        let measured = &self.observer.measured;
        if measured.is_empty() {
            return Err(ConfigError::NothingMeasured);
        }
        let mut seen = [false; N_OUTPUTS];
        for c in measured {
            if std::mem::replace(&mut seen[c.index()], true) {
                return Err(ConfigError::DuplicateChannel(*c));
            }
        }
        if let Some((index, pole)) = self
            .poles()
            .into_iter()
            .enumerate()
            .find(|(_, p)| p.re >= 0.0)
        {
            return Err(ConfigError::UnstablePole { index, pole });
        }
        if !self.observer.psi0.is_finite() {
            return Err(ConfigError::NonFinitePsi0(self.observer.psi0));
        }
        let angle = self.observer.relinearise_yaw_deg;
        if !(0.0..180.0).contains(&angle) {
            return Err(ConfigError::RelineariseAngle(angle));
        }
        if self.observer.accel_delay_frames > MAX_ACCEL_DELAY_FRAMES {
            return Err(ConfigError::AccelDelay(self.observer.accel_delay_frames));
        }
        Ok(())
    }

    /// The poles as complex numbers.
    pub fn poles(&self) -> Vec<c64> {
        self.observer.poles.iter().map(|p| p.value()).collect()
    }
}

/// `observer.measured` in TOML: a preset name or a list of channel names.
mod measured_channels {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::output::Output;

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Written {
        Preset(String),
        List(Vec<String>),
    }

    pub fn serialize<S: Serializer>(channels: &[Output], s: S) -> Result<S::Ok, S::Error> {
        channels.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Output>, D::Error> {
        use serde::de::Error;
        match Written::deserialize(d).map_err(|_| {
            D::Error::custom("expected a preset (\"sensors\" or \"truth\") or a list of channel names")
        })? {
            Written::Preset(name) => Output::preset(&name).map(<[Output]>::to_vec).ok_or_else(|| {
                D::Error::custom(format!(
                    "unknown preset `{name}` (\"sensors\" or \"truth\", or a list of channel names)"
                ))
            }),
            Written::List(names) => names
                .iter()
                .map(|n| n.parse::<Output>().map_err(D::Error::custom))
                .collect(),
        }
    }
}

/// Parses TOML text into any schema, with errors as one line that quotes the offending line
/// (for files that hold this configuration's tables beside tables of their own).
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Syntax(one_line(text, &e)))
}

/// A TOML error as one line: where, the offending line itself, and what is wrong.
fn one_line(text: &str, err: &toml::de::Error) -> String {
    let message = err.message().trim().replace('\n', "; ");
    match err.span() {
        Some(span) => {
            let start = span.start.min(text.len());
            let line_no = text[..start].matches('\n').count() + 1;
            let line = text.lines().nth(line_no - 1).unwrap_or("").trim();
            format!("line {line_no} `{line}`: {message}")
        }
        None => message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_report_configuration() {
        let c = Config::from_toml_str("").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.poles()[0], c64::new(-23.0, 0.0));
        assert_eq!(c.poles()[11], c64::new(-12.0, 0.0));
        assert_eq!(c.observer.measured, Output::SENSORS);
    }

    #[test]
    fn keys_parse_and_errors_name_the_key() {
        let c = Config::from_toml_str(
            "[vehicle]\nmass = 2.0\nframe = \"quad-plus\"\n[observer]\npoles = [-1, [-2, 3], [-2, -3]]\nmeasured = [\"n\", \"ahrs_yaw\"]\nmethod = \"knv0\"\n",
        )
        .unwrap();
        assert_eq!(c.vehicle.mass, 2.0);
        assert_eq!(c.poles()[1], c64::new(-2.0, 3.0));
        assert_eq!(c.observer.measured, vec![Output::N, Output::AhrsYaw]);
        let truth = Config::from_toml_str("[observer]\nmeasured = \"truth\"\n").unwrap();
        assert_eq!(truth.observer.measured, Output::TRUTH);
        let err = Config::from_toml_str("[observer]\nmeasured = \"all\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown preset `all`"), "{err}");

        let err = Config::from_toml_str("[vehicle]\nmas = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("mas"), "{err}");
        let err = Config::from_toml_str("[observer]\nmeasured = [\"x\"]\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("measured") || err.contains("x"), "{err}");
        let err = Config::from_toml_str("[vehicle]\nmass = -1.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("mass"), "{err}");
        let err = Config::from_toml_str("[observer]\nmeasured = [\"n\", \"n\"]\n").unwrap_err();
        assert_eq!(err, ConfigError::DuplicateChannel(Output::N));
        let unstable =
            "[observer]\npoles = [-23, -22, -21, -20, -19, -18, -17, -16, -15, -14, -13, 0.5]\n";
        let err = Config::from_toml_str(unstable).unwrap_err().to_string();
        assert!(
            err.contains("observer.poles[11] = 0.5 is not in the left half-plane"),
            "{err}"
        );
        assert_eq!(
            Config::from_toml_str("[observer]\nmeasured = []\n").unwrap_err(),
            ConfigError::NothingMeasured
        );
    }
}
