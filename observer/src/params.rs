//! Vehicle parameters: mass, inertia, rotor law and motor layout.
//!
//! The defaults are the report's laboratory drone (see `shared/reference/observer-model.md`).

use serde::{Deserialize, Serialize};

/// Motor layout of a quadrotor, with ArduPilot's motor numbering (`AP_MotorsMatrix`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameLayout {
    /// Quad X (FRAME_TYPE 1): motor 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW.
    #[default]
    QuadX,
    /// Quad plus (FRAME_TYPE 0): motor 1 right CCW, 2 left CCW, 3 front CW, 4 back CW.
    QuadPlus,
}

/// Direction a propeller turns, seen from above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spin {
    /// Counter-clockwise: its drag torque turns the body clockwise (positive yaw in NED).
    Ccw,
    /// Clockwise: its drag torque turns the body counter-clockwise.
    Cw,
}

/// Where one motor sits and which way it turns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motor {
    /// Arm bearing from the nose, degrees, positive towards the right wing.
    pub bearing_deg: f64,
    /// Propeller spin direction.
    pub spin: Spin,
}

impl FrameLayout {
    /// The four motors in ArduPilot's output order (servo channel 1..4).
    pub const fn motors(self) -> [Motor; 4] {
        const fn m(bearing_deg: f64, spin: Spin) -> Motor {
            Motor { bearing_deg, spin }
        }
        match self {
            FrameLayout::QuadX => [
                m(45.0, Spin::Ccw),
                m(-135.0, Spin::Ccw),
                m(-45.0, Spin::Cw),
                m(135.0, Spin::Cw),
            ],
            FrameLayout::QuadPlus => [
                m(90.0, Spin::Ccw),
                m(-90.0, Spin::Ccw),
                m(0.0, Spin::Cw),
                m(180.0, Spin::Cw),
            ],
        }
    }
}

/// Physical parameters of the quadrotor used by the observer's model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Mass, kg.
    pub mass: f64,
    /// Gravitational acceleration, m/s^2.
    pub gravity: f64,
    /// Principal moments of inertia [Ix, Iy, Iz], kg m^2.
    pub inertia: [f64; 3],
    /// Distance from the centre to each motor, m.
    pub arm_length: f64,
    /// Rotor thrust coefficient KT, N/(rad/s)^2: T = KT w^2.
    pub thrust_coefficient: f64,
    /// Rotor drag-torque coefficient KQ, N m/(rad/s)^2: Q = KQ w^2.
    pub torque_coefficient: f64,
    /// Rotor speed at full command, rpm.
    pub max_rpm: f64,
    /// PWM giving zero command, us.
    pub pwm_min: f64,
    /// PWM giving full command, us.
    pub pwm_max: f64,
    /// How the rotor's thrust follows the command, as ArduPilot's MOT_THST_EXPO: `w^2 / w_max^2 =
    /// (1 - expo) cmd + expo cmd^2`; 0 (the report's) makes `w^2` linear in the command, 1 makes
    /// `w` linear in it.
    pub thrust_expo: f64,
    /// Time constant of a rotor's speed following its command, s (0 in the report: the thrust
    /// follows the PWM at once).
    pub motor_time_constant: f64,
    /// Linear translational drag kt, N/(m/s) (0 in the report).
    pub linear_drag: f64,
    /// Linear rotational drag kr, N m/(rad/s) (0 in the report).
    pub angular_drag: f64,
    /// Motor layout and numbering.
    pub frame: FrameLayout,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            mass: 1.22,
            gravity: 9.807,
            inertia: [0.008154, 0.009846, 0.017458],
            arm_length: 0.25,
            thrust_coefficient: 1.077e-5,
            torque_coefficient: 9.596e-8,
            max_rpm: 6396.667,
            pwm_min: 1000.0,
            pwm_max: 2000.0,
            thrust_expo: 0.0,
            motor_time_constant: 0.0,
            linear_drag: 0.0,
            angular_drag: 0.0,
            frame: FrameLayout::QuadX,
        }
    }
}

/// A parameter that cannot describe a physical quadrotor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("vehicle parameter `{name}` = {value} is invalid: {why}")]
pub struct ParamsError {
    /// The TOML key of the parameter.
    pub name: &'static str,
    /// The offending value.
    pub value: f64,
    /// What it must be.
    pub why: &'static str,
}

impl Params {
    /// Rotor speed at full command, rad/s.
    pub fn max_rotor_speed(&self) -> f64 {
        self.max_rpm / 60.0 * 2.0 * std::f64::consts::PI
    }

    /// Checks that every parameter is finite and physically meaningful.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let positive = [
            ("mass", self.mass),
            ("gravity", self.gravity),
            ("inertia[0]", self.inertia[0]),
            ("inertia[1]", self.inertia[1]),
            ("inertia[2]", self.inertia[2]),
            ("arm_length", self.arm_length),
            ("thrust_coefficient", self.thrust_coefficient),
            ("torque_coefficient", self.torque_coefficient),
            ("max_rpm", self.max_rpm),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamsError {
                    name,
                    value,
                    why: "must be finite and positive",
                });
            }
        }
        for (name, value) in [
            ("motor_time_constant", self.motor_time_constant),
            ("linear_drag", self.linear_drag),
            ("angular_drag", self.angular_drag),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ParamsError {
                    name,
                    value,
                    why: "must be finite and non-negative",
                });
            }
        }
        if !(0.0..=1.0).contains(&self.thrust_expo) {
            return Err(ParamsError {
                name: "thrust_expo",
                value: self.thrust_expo,
                why: "must be in [0, 1] (MOT_THST_EXPO)",
            });
        }
        if !self.pwm_min.is_finite() || self.pwm_min < 0.0 {
            return Err(ParamsError {
                name: "pwm_min",
                value: self.pwm_min,
                why: "must be finite and non-negative",
            });
        }
        if !(self.pwm_max.is_finite() && self.pwm_max > self.pwm_min) {
            return Err(ParamsError {
                name: "pwm_max",
                value: self.pwm_max,
                why: "must be finite and above pwm_min",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_report_drone_and_valid() {
        let p = Params::default();
        p.validate().unwrap();
        assert_eq!(p.mass, 1.22);
        assert!((p.max_rotor_speed() - 669.8574).abs() < 1e-3);
    }

    #[test]
    fn invalid_values_are_named() {
        let p = Params {
            inertia: [0.1, f64::NAN, 0.1],
            ..Params::default()
        };
        assert_eq!(p.validate().unwrap_err().name, "inertia[1]");
        let p = Params {
            pwm_max: 900.0,
            ..Params::default()
        };
        assert_eq!(p.validate().unwrap_err().name, "pwm_max");
        let p = Params {
            angular_drag: -1.0,
            ..Params::default()
        };
        assert_eq!(p.validate().unwrap_err().name, "angular_drag");
    }
}
