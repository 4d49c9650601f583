//! The report's four sensor faults and a motor losing thrust, with SITL's meanings and units,
//! scheduled in time.
//!
//! A scenario file (TOML) lists faults:
//!
//! ```toml
//! [[fault]]
//! kind = "gps-glitch"     # gps-glitch | accel-bias | gyro-noise | baro-drift | motor
//! value = [15.0, 0.0, 0.0]
//! start_s = 60.0
//! ramp_s = 2.0            # from 0 to the full value
//! end_s = 80.0            # optional: to the end of the flight
//! ```

use serde::{Deserialize, Serialize};

/// Which sensor fault, as SITL injects it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// GPS position offset per axis, NED, m (SIM_GPS1_GLTCH_X/Y/Z, converted to metres).
    GpsGlitch,
    /// Accelerometer bias per body axis, m/s^2, on both IMUs (SIM_ACC1_BIAS, SIM_ACC2_BIAS).
    AccelBias,
    /// Gyro noise, deg/s, uniform +-, scaled by throttle, on both IMUs (SIM_GYR1_RND); the value's
    /// first element is used.
    GyroNoise,
    /// Barometer drift, m/s, integrated into the altitude (SIM_BARO_DRIFT); the value's first
    /// element is used.
    BaroDrift,
    /// A motor losing thrust: `[multiplier, motor mask, 0]`, SIM_ENGINE_MUL (0..1, the share of
    /// thrust left) on the motors whose bits SIM_ENGINE_FAIL sets (1 = motor 1 ... 15 = all four).
    /// A ramp moves the share from 1 to the multiplier. It acts in the physics, not in a sensor.
    Motor,
}

impl FaultKind {
    /// Every kind.
    pub const ALL: [FaultKind; 5] = [
        FaultKind::GpsGlitch,
        FaultKind::AccelBias,
        FaultKind::GyroNoise,
        FaultKind::BaroDrift,
        FaultKind::Motor,
    ];

    /// The kind of that name.
    pub fn named(name: &str) -> Option<FaultKind> {
        FaultKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The name used in files and flags.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::GpsGlitch => "gps-glitch",
            FaultKind::AccelBias => "accel-bias",
            FaultKind::GyroNoise => "gyro-noise",
            FaultKind::BaroDrift => "baro-drift",
            FaultKind::Motor => "motor",
        }
    }
}

/// One fault over a time window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// What is injected.
    pub kind: FaultKind,
    /// Its full size (units of the kind), per axis.
    pub value: [f64; 3],
    /// When it starts, s of simulated time.
    pub start_s: f64,
    /// How long it takes to reach the full value, s.
    #[serde(default)]
    pub ramp_s: f64,
    /// When it ends, s (none: never).
    #[serde(default)]
    pub end_s: Option<f64>,
}

impl Fault {
    /// The fraction of the full value at time `t` s: 0 before, ramping, 1, then 0 after the end.
    pub fn level(&self, t: f64) -> f64 {
        if t < self.start_s || self.end_s.is_some_and(|end| t >= end) {
            0.0
        } else if self.ramp_s > 0.0 {
            ((t - self.start_s) / self.ramp_s).min(1.0)
        } else {
            1.0
        }
    }

    /// Whether the fault acts at `t`.
    pub fn active(&self, t: f64) -> bool {
        self.level(t) > 0.0
    }
}

/// A set of scheduled faults.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// The faults.
    pub fault: Vec<Fault>,
}

/// Why a scenario cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The TOML is malformed or has an unknown key.
    #[error("{0}")]
    Syntax(String),
    /// A value is out of range.
    #[error("fault {index} ({kind}): {message}")]
    Value {
        /// 1-based position in the file.
        index: usize,
        /// Its kind.
        kind: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A built-in name that does not exist.
    #[error(
        "unknown scenario `{0}` (none, gps-glitch, accel-bias, gyro-noise, baro-drift, motor, or a TOML file)"
    )]
    Unknown(String),
}

impl Scenario {
    /// Parses and checks a scenario file.
    pub fn from_toml_str(text: &str) -> Result<Scenario, ScenarioError> {
        let scenario: Scenario =
            observer::config::parse_toml(text).map_err(|e| ScenarioError::Syntax(e.to_string()))?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Checks every fault's numbers.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        for (i, f) in self.fault.iter().enumerate() {
            let bad = |message: String| ScenarioError::Value {
                index: i + 1,
                kind: f.kind.name(),
                message,
            };
            if f.value.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("value {:?} is not finite", f.value)));
            }
            if !(f.start_s.is_finite() && f.start_s >= 0.0) {
                return Err(bad(format!("start_s = {} must be 0 or more", f.start_s)));
            }
            if !(f.ramp_s.is_finite() && f.ramp_s >= 0.0) {
                return Err(bad(format!("ramp_s = {} must be 0 or more", f.ramp_s)));
            }
            if let Some(end) = f.end_s
                && !(end.is_finite() && end > f.start_s)
            {
                return Err(bad(format!("end_s = {end} must be after start_s")));
            }
            if f.kind == FaultKind::GyroNoise && f.value[0] < 0.0 {
                return Err(bad("gyro noise must be 0 or more deg/s".into()));
            }
            if f.kind == FaultKind::Motor {
                let [mul, mask, _] = f.value;
                if !(0.0..=1.0).contains(&mul) {
                    return Err(bad(format!(
                        "the thrust multiplier (SIM_ENGINE_MUL) {mul} must be in [0, 1]"
                    )));
                }
                if !(mask.fract() == 0.0 && (1.0..=15.0).contains(&mask)) {
                    return Err(bad(format!(
                        "the motor mask (SIM_ENGINE_FAIL) {mask} must be a whole number 1..15"
                    )));
                }
            }
        }
        Ok(())
    }

    /// A built-in scenario: one of the report's faults, or motor 1 at 70 % thrust, during the
    /// waypoint legs of the mission, from 60 s to 90 s, or none.
    pub fn builtin(name: &str) -> Result<Scenario, ScenarioError> {
        let one = |kind, value| Scenario {
            fault: vec![Fault {
                kind,
                value,
                start_s: 60.0,
                ramp_s: 0.0,
                end_s: Some(90.0),
            }],
        };
        Ok(match name {
            "none" => Scenario::default(),
            "gps-glitch" => one(FaultKind::GpsGlitch, [15.0, 10.0, 0.0]),
            "accel-bias" => one(FaultKind::AccelBias, [1.5, -1.0, 0.0]),
            "gyro-noise" => one(FaultKind::GyroNoise, [30.0, 0.0, 0.0]),
            "baro-drift" => one(FaultKind::BaroDrift, [0.5, 0.0, 0.0]),
            "motor" => one(FaultKind::Motor, [0.7, 1.0, 0.0]),
            other => return Err(ScenarioError::Unknown(other.to_owned())),
        })
    }

    /// The first time any fault acts, s.
    pub fn first_start(&self) -> Option<f64> {
        self.fault.iter().map(|f| f.start_s).reduce(f64::min)
    }

    /// Each motor's share of its thrust at `t` (1 where no motor fault acts).
    pub fn thrust_scale(&self, t: f64) -> [f64; 4] {
        let mut scale = [1.0; 4];
        for f in self.fault.iter().filter(|f| f.kind == FaultKind::Motor) {
            let [mul, mask, _] = f.value;
            let share = 1.0 - f.level(t) * (1.0 - mul);
            for (i, s) in scale.iter_mut().enumerate() {
                if (mask as u32) & (1 << i) != 0 {
                    *s *= share;
                }
            }
        }
        scale
    }

    /// Whether any fault acts at `t`.
    pub fn active(&self, t: f64) -> bool {
        self.fault.iter().any(|f| f.active(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_follow_start_ramp_and_end() {
        let f = Fault {
            kind: FaultKind::BaroDrift,
            value: [1.0, 0.0, 0.0],
            start_s: 10.0,
            ramp_s: 4.0,
            end_s: Some(20.0),
        };
        assert_eq!(f.level(9.99), 0.0);
        assert_eq!(f.level(11.0), 0.25);
        assert_eq!(f.level(15.0), 1.0);
        assert_eq!(f.level(20.0), 0.0);
    }

    #[test]
    fn files_parse_and_errors_name_the_fault() {
        let s = Scenario::from_toml_str(
            "[[fault]]\nkind = \"gps-glitch\"\nvalue = [5.0, 0.0, 0.0]\nstart_s = 3.0\n",
        )
        .unwrap();
        assert_eq!(s.fault[0].end_s, None);
        assert_eq!(s.first_start(), Some(3.0));
        for (text, needle) in [
            (
                "[[fault]]\nkind = \"magnet\"\nvalue = [0,0,0]\nstart_s = 1\n",
                "magnet",
            ),
            (
                "[[fault]]\nkind = \"baro-drift\"\nvalue = [1,0,0]\nstart_s = 5\nend_s = 4\n",
                "end_s",
            ),
            (
                "[[fault]]\nkind = \"gyro-noise\"\nvalue = [-1,0,0]\nstart_s = 1\n",
                "gyro",
            ),
            (
                "[[fault]]\nkind = \"baro-drift\"\nvalue = [1,0,0]\nstart = 1\n",
                "start",
            ),
        ] {
            let err = Scenario::from_toml_str(text).unwrap_err().to_string();
            assert!(err.contains(needle), "{text:?}: {err}");
        }
        assert!(Scenario::builtin("wind").is_err());
        for name in [
            "none",
            "gps-glitch",
            "accel-bias",
            "gyro-noise",
            "baro-drift",
            "motor",
        ] {
            Scenario::builtin(name).unwrap().validate().unwrap();
        }
        let motor = Scenario::builtin("motor").unwrap();
        assert_eq!(motor.thrust_scale(59.0), [1.0; 4]);
        assert_eq!(motor.thrust_scale(61.0), [0.7, 1.0, 1.0, 1.0]);
        for bad in ["[1.5, 1, 0]", "[0.5, 0, 0]", "[0.5, 2.5, 0]"] {
            let text = format!("[[fault]]\nkind = \"motor\"\nvalue = {bad}\nstart_s = 1\n");
            assert!(Scenario::from_toml_str(&text).is_err(), "{bad}");
        }
    }
}
