//! The configuration file of `serve`, `replay` and `gain`: the observer's `[vehicle]` and
//! `[observer]` tables, the detector's `[detection]` (written by `sitl-observer calibrate`), and
//! the service's own `[frames]` (validation limits) and `[service]` (how it waits and reports),
//! and for a `serve` of several instances, `[instance.N]` tables that instance N takes instead,
//! key by key (`[instance.3.vehicle]` with `mass = 1.8`: instance 3 is heavier).
//! Every key is optional and defaults to the report's values; an unknown key or a bad value is an
//! error that names it.

use std::collections::BTreeMap;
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
    /// What each instance takes instead of the tables above, by instance number: tables of the
    /// same shape, merged key by key ([`Settings::for_instance`]).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub instance: BTreeMap<String, toml::Table>,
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

    /// The settings of instance `n`: these, with `[instance.n]`'s keys in place of theirs, and
    /// `service.instance` set to `n`; without `[instance]` tables.
    pub fn for_instance(&self, n: u32) -> Result<Settings, SettingsError> {
        let mut base = self.clone();
        base.instance.clear();
        base.service.instance = n;
        let Some(over) = self.instance.get(&n.to_string()) else {
            return Ok(base);
        };
        let invalid = |what: String| SettingsError::Value(format!("instance.{n}: {what}"));
        if over
            .get("service")
            .and_then(|s| s.as_table())
            .is_some_and(|s| s.contains_key("instance"))
        {
            return Err(invalid(
                "service.instance cannot be set per instance (the table's number is the instance)"
                    .into(),
            ));
        }
        let mut table = toml::Table::try_from(&base).map_err(|e| invalid(e.to_string()))?;
        merge(&mut table, over);
        let settings: Settings = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| invalid(e.message().trim().replace('\n', "; ")))?;
        settings
            .validate_one()
            .map_err(|e| invalid(e.to_string()))?;
        Ok(settings)
    }

    /// Checks every value the schema cannot, each instance's too.
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.validate_one()?;
        for key in self.instance.keys() {
            let n: u32 = key.parse().map_err(|_| {
                SettingsError::Value(format!(
                    "[instance.{key}]: an instance is a number (as `-I N` gives it)"
                ))
            })?;
            self.for_instance(n)?;
        }
        Ok(())
    }

    /// Checks the values of these settings' own tables.
    fn validate_one(&self) -> Result<(), SettingsError> {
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

/// Puts `over`'s keys into `table`, table into table.
fn merge(table: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (table.get_mut(key), value) {
            (Some(toml::Value::Table(inner)), toml::Value::Table(over)) => merge(inner, over),
            _ => {
                table.insert(key.clone(), value.clone());
            }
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
    fn an_instance_takes_its_own_keys_and_the_shared_rest() {
        let text = "[vehicle]\nmass = 1.5\n[service]\nwait = \"block\"\n\
                    [instance.3.vehicle]\nmass = 1.8\n[instance.3.service]\ncpus = [1]\n";
        let s = Settings::from_toml_str(text).unwrap();
        let three = s.for_instance(3).unwrap();
        assert_eq!(three.vehicle.mass, 1.8);
        assert_eq!(three.service.cpus, vec![1]);
        assert_eq!(
            (three.service.instance, three.service.wait),
            (3, WaitStrategy::Block)
        );
        assert!(three.instance.is_empty());
        let four = s.for_instance(4).unwrap();
        assert_eq!((four.vehicle.mass, four.service.instance), (1.5, 4));
        assert_eq!(four.vehicle.inertia, three.vehicle.inertia);
        for (text, said) in [
            (
                "[instance.3.vehicle]\nmas = 1.8\n",
                "instance.3: unknown field `mas`",
            ),
            ("[instance.3.vehicle]\nmass = 0.0\n", "instance.3: "),
            ("[instance.x.vehicle]\nmass = 1.0\n", "[instance.x]"),
            (
                "[instance.3.service]\ninstance = 4\n",
                "cannot be set per instance",
            ),
        ] {
            let err = Settings::from_toml_str(text).unwrap_err().to_string();
            assert!(err.contains(said), "{text:?}: {err}");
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
