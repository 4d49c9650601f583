//! The configuration file of `serve`, `replay` and `gain`: the observer's `[vehicle]` and
//! `[observer]` tables, the detector's `[detection]` (written by `sitl-observer calibrate`), and
//! the service's own `[frames]` (validation limits) and `[service]` (how it waits and reports).
//! Every key is optional and defaults to the report's values; an unknown key or a bad value is an
//! error that names it.

use std::path::{Path, PathBuf};

use observer::config::{Config, ConfigError, ObserverSettings, parse_toml};
use observer::detection::settings::{DetectionError, DetectionSettings};
use observer::params::Params;
use recording::RunDir;
use serde::{Deserialize, Serialize};

use crate::validate::FrameLimits;
use crate::wait::WaitStrategy;

/// The calibration of the built-in simulator the repository ships (`calibration/simulator.toml`,
/// made by `sitl-observer calibrate --simulated 100`): a whole settings file.
pub const SIMULATOR_CALIBRATION: &str = include_str!("../../calibration/simulator.toml");

/// Settings of the running service.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceSettings {
    /// SITL instance whose frames are observed (`-I N`).
    pub instance: u32,
    /// How the service waits for the next frame.
    pub wait: WaitStrategy,
    /// Seconds between two summary lines in the log (0: none).
    pub summary_interval_s: f64,
    /// A frame's deadline, us after it was published; 0: its own period (the physics time since
    /// the previous frame).
    pub deadline_us: u64,
    /// CPUs the frame loop may run on; empty: wherever the kernel puts it.
    pub cpus: Vec<usize>,
}

impl Default for ServiceSettings {
    fn default() -> Self {
        ServiceSettings {
            instance: 0,
            wait: WaitStrategy::Hybrid,
            summary_interval_s: 5.0,
            deadline_us: 0,
            cpus: Vec::new(),
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// The quadrotor's physical parameters.
    pub vehicle: Params,
    /// The observer's design.
    pub observer: ObserverSettings,
    /// Fault detection: the tests' shapes and the calibration (none: no alarms).
    pub detection: DetectionSettings,
    /// What a frame must satisfy to be taken.
    pub frames: FrameLimits,
    /// The running service.
    pub service: ServiceSettings,
}

/// Why settings cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// The syntax, or the `[vehicle]` and `[observer]` part, is invalid.
    #[error(transparent)]
    Observer(#[from] ConfigError),
    /// The `[detection]` table is invalid.
    #[error(transparent)]
    Detection(#[from] DetectionError),
    /// A `[frames]` or `[service]` value is invalid (the message names the key).
    #[error("{0}")]
    Value(String),
    /// The file cannot be read.
    #[error("cannot read configuration {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// The file's settings are invalid.
    #[error("invalid configuration {}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: Box<SettingsError>,
    },
}

impl Settings {
    /// Reads a settings file; `None` gives the defaults.
    pub fn load(path: Option<&Path>) -> Result<Settings, SettingsError> {
        let Some(path) = path else {
            return Ok(Settings::default());
        };
        let text = std::fs::read_to_string(path).map_err(|source| SettingsError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| SettingsError::Invalid {
            path: path.to_owned(),
            source: Box::new(e),
        })
    }

    /// Reads a settings file; `None` gives the shipped calibration of the built-in simulator
    /// ([`SIMULATOR_CALIBRATION`]), what `demo`, `evaluate` and `dashboard` test with by default.
    pub fn load_or_simulator(path: Option<&Path>) -> Result<Settings, SettingsError> {
        match path {
            Some(_) => Settings::load(path),
            None => {
                Settings::from_toml_str(SIMULATOR_CALIBRATION).map_err(|e| SettingsError::Invalid {
                    path: PathBuf::from("calibration/simulator.toml (shipped)"),
                    source: Box::new(e),
                })
            }
        }
    }

    /// The settings a recorded run was flown with (its `settings.toml`), if it has them.
    pub fn recorded(run: &RunDir) -> Result<Option<Settings>, SettingsError> {
        let path = run.settings_path();
        path.exists()
            .then(|| Settings::load(Some(&path)))
            .transpose()
    }

    /// Parses and validates settings from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Settings, SettingsError> {
        let settings: Settings = parse_toml(text)?;
        settings.validate()?;
        Ok(settings)
    }

    /// Checks every value the schema cannot.
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.observer_config().validate()?;
        self.detection.validate()?;
        self.frames.validate().map_err(SettingsError::Value)?;
        let s = self.service.summary_interval_s;
        if !(s.is_finite() && s >= 0.0) {
            return Err(SettingsError::Value(format!(
                "service.summary_interval_s = {s} must be 0 or more seconds"
            )));
        }
        Ok(())
    }

    /// The settings as a TOML file that loads back to the same settings.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("settings are plain numbers, strings and arrays")
    }

    /// The observer's configuration (`[vehicle]` and `[observer]`).
    pub fn observer_config(&self) -> Config {
        Config {
            vehicle: self.vehicle.clone(),
            observer: self.observer.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_text_is_the_defaults_and_errors_name_the_key() {
        assert_eq!(Settings::from_toml_str("").unwrap(), Settings::default());
        let mut changed = Settings::default();
        changed.observer.psi0 = 0.3;
        changed.observer.poles[2] = observer::config::Pole::Complex([-3.0, 1.0]);
        changed.observer.poles[3] = observer::config::Pole::Complex([-3.0, -1.0]);
        assert_eq!(
            Settings::from_toml_str(&changed.to_toml()).unwrap(),
            changed
        );
        let s =
            Settings::from_toml_str("[service]\nwait = \"spin\"\n[frames]\nmax_period_us = 9000\n")
                .unwrap();
        assert_eq!(s.service.wait, WaitStrategy::Spin);
        assert_eq!(s.frames.max_period_us, 9000);
        for (text, key) in [
            ("[service]\nwiat = \"spin\"\n", "wiat"),
            ("[service]\nwait = \"sometimes\"\n", "sometimes"),
            ("[frames]\nmax_period_us = 0\n", "frames.max_period_us"),
            ("[frames]\npwm_margin_us = -1.0\n", "frames.pwm_margin_us"),
            (
                "[service]\nsummary_interval_s = -2.0\n",
                "service.summary_interval_s",
            ),
            (
                "[observer]\nrelinearise_yaw_deg = 200.0\n",
                "relinearise_yaw_deg",
            ),
            ("[vehicle]\nmass = 0.0\n", "mass"),
            ("[extra]\n", "extra"),
        ] {
            let err = Settings::from_toml_str(text).unwrap_err().to_string();
            assert!(err.contains(key), "{text:?}: {err}");
        }
    }

    #[test]
    fn the_example_file_documents_every_key_with_its_default() {
        let text = include_str!("../../sitl-observer.example.toml");
        assert_eq!(Settings::from_toml_str(text).unwrap(), Settings::default());
        let keys = |t: &toml::Table| -> Vec<String> {
            t.iter()
                .flat_map(|(table, v)| {
                    let inner = v.as_table().expect("tables at the top");
                    inner
                        .keys()
                        .map(move |k| format!("{table}.{k}"))
                        .collect::<Vec<_>>()
                })
                .collect()
        };
        let documented = keys(&text.parse::<toml::Table>().unwrap());
        let all = keys(
            &Settings::default()
                .to_toml()
                .parse::<toml::Table>()
                .unwrap(),
        );
        assert_eq!(documented, all);
    }
}
