//! From motor PWM to the virtual inputs `[uf, up, uq, ur]`.
//!
//! `cmd_i = clamp((pwm_i - pwm_min) / (pwm_max - pwm_min), 0, 1)`,
//! `w_i^2 = ((1 - e) cmd_i + e cmd_i^2) w_max^2` with e the thrust expo (ArduPilot's
//! MOT_THST_EXPO; 0 in the report, where `w_i^2 = cmd_i w_max^2`), `T_i = KT w_i^2`,
//! `Q_i = KQ w_i^2`. A motor at arm bearing `b` (from the nose, towards the right)
//! sits at body `(l cos b, l sin b)`; thrust along body -z gives roll torque `-y T` and pitch torque
//! `x T`; a CCW propeller's drag turns the body clockwise seen from above, positive yaw in NED.

use crate::model::InputVector;
use crate::params::{Params, Spin};

/// Why a set of PWM values could not be mapped to virtual inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PwmError {
    /// Fewer channels than motors were given.
    #[error("{got} PWM channels given, a quadrotor needs 4")]
    TooFewChannels {
        /// Number of channels given.
        got: usize,
    },
    /// A motor's channel is 0: ArduPilot does not drive it.
    #[error("motor {motor} is not driven (PWM 0): a quadrotor needs all 4 motors")]
    Undriven {
        /// Motor number, 1-based as in ArduPilot.
        motor: usize,
    },
    /// A motor's PWM is NaN or infinite.
    #[error("motor {motor} PWM is not finite ({value})")]
    NonFinite {
        /// Motor number, 1-based as in ArduPilot.
        motor: usize,
        /// The offending value.
        value: f64,
    },
}

/// Maps motor PWM to virtual inputs for one vehicle; precomputes the per-motor factors.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixer {
    pwm_min: f64,
    pwm_span: f64,
    /// Rows uf, up, uq, ur; column i maps `w_i^2` of motor i.
    factors: [[f64; 4]; 4],
    max_speed_sq: f64,
    expo: f64,
}

impl Mixer {
    /// Builds the mixer for a vehicle (the parameters are assumed validated).
    pub fn new(params: &Params) -> Self {
        let kt = params.thrust_coefficient;
        let mut factors = [[0.0; 4]; 4];
        for (i, motor) in params.frame.motors().iter().enumerate() {
            let (sb, cb) = motor.bearing_deg.to_radians().sin_cos();
            let (x, y) = (params.arm_length * cb, params.arm_length * sb);
            factors[0][i] = kt;
            factors[1][i] = -y * kt;
            factors[2][i] = x * kt;
            factors[3][i] = match motor.spin {
                Spin::Ccw => params.torque_coefficient,
                Spin::Cw => -params.torque_coefficient,
            };
        }
        let w_max = params.max_rotor_speed();
        Mixer {
            pwm_min: params.pwm_min,
            pwm_span: params.pwm_max - params.pwm_min,
            factors,
            max_speed_sq: w_max * w_max,
            expo: params.thrust_expo,
        }
    }

    /// Virtual inputs from the PWM of servo channels 1.. (only the first four are motors).
    ///
    /// A channel value of 0 means "not driven", as ArduPilot sends it. Values outside the PWM range
    /// are clamped to zero or full command.
    pub fn virtual_input<T: Copy + Into<f64>>(&self, pwm: &[T]) -> Result<InputVector, PwmError> {
        if pwm.len() < 4 {
            return Err(PwmError::TooFewChannels { got: pwm.len() });
        }
        let mut u = InputVector::zeros();
        for (i, &raw) in pwm[..4].iter().enumerate() {
            let value: f64 = raw.into();
            if !value.is_finite() {
                return Err(PwmError::NonFinite {
                    motor: i + 1,
                    value,
                });
            }
            if value == 0.0 {
                return Err(PwmError::Undriven { motor: i + 1 });
            }
            let cmd = ((value - self.pwm_min) / self.pwm_span).clamp(0.0, 1.0);
            let speed_sq = ((1.0 - self.expo) * cmd + self.expo * cmd * cmd) * self.max_speed_sq;
            for (row, factor) in self.factors.iter().enumerate() {
                u[row] += factor[i] * speed_sq;
            }
        }
        Ok(u)
    }

    /// The PWM that, on all four motors, gives a total thrust `thrust` (N) with no torque.
    pub fn uniform_pwm_for_thrust(&self, thrust: f64) -> f64 {
        let share = thrust / (4.0 * self.factors[0][0] * self.max_speed_sq);
        // solve (1 - e) cmd + e cmd^2 = share for cmd in [0, 1]
        let e = self.expo;
        let cmd = if e == 0.0 {
            share
        } else {
            ((e - 1.0) + ((1.0 - e).powi(2) + 4.0 * e * share).sqrt()) / (2.0 * e)
        };
        self.pwm_min + cmd * self.pwm_span
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::FrameLayout;

    /// The reference page's quad-X formulas, written out independently.
    fn reference_quad_x(p: &Params, pwm: [f64; 4]) -> [f64; 4] {
        let w2 = pwm.map(|v| ((v - 1000.0) / 1000.0).clamp(0.0, 1.0) * p.max_rotor_speed().powi(2));
        let t = w2.map(|w| p.thrust_coefficient * w);
        let d = p.arm_length / 2f64.sqrt();
        [
            t.iter().sum(),
            d * (-t[0] + t[1] + t[2] - t[3]),
            d * (t[0] - t[1] + t[2] - t[3]),
            p.torque_coefficient * (w2[0] + w2[1] - w2[2] - w2[3]),
        ]
    }

    #[test]
    fn quad_x_matches_the_reference_formulas() {
        let p = Params::default();
        let mixer = Mixer::new(&p);
        for pwm in [
            [1500.0, 1500.0, 1500.0, 1500.0],
            [1100.0, 1730.0, 1420.0, 1990.0],
            [900.0, 2100.0, 1000.0, 2000.0],
        ] {
            let u = mixer.virtual_input(&pwm).unwrap();
            let r = reference_quad_x(&p, pwm);
            for k in 0..4 {
                assert!(
                    (u[k] - r[k]).abs() <= 1e-12 * r[k].abs().max(1.0),
                    "{k}: {} vs {}",
                    u[k],
                    r[k]
                );
            }
        }
    }

    #[test]
    fn front_motors_pitch_nose_up_and_right_motors_roll_left() {
        for frame in [FrameLayout::QuadX, FrameLayout::QuadPlus] {
            let p = Params {
                frame,
                ..Params::default()
            };
            let mixer = Mixer::new(&p);
            let motors = frame.motors();
            let mut pwm = [1500u16; 4];
            for (i, m) in motors.iter().enumerate() {
                if m.bearing_deg.to_radians().cos() > 0.1 {
                    pwm[i] = 1600;
                }
            }
            assert!(
                mixer.virtual_input(&pwm).unwrap()[2] > 0.0,
                "{frame:?} pitch"
            );
            let mut pwm = [1500u16; 4];
            for (i, m) in motors.iter().enumerate() {
                if m.bearing_deg.to_radians().sin() > 0.1 {
                    pwm[i] = 1600;
                }
            }
            assert!(
                mixer.virtual_input(&pwm).unwrap()[1] < 0.0,
                "{frame:?} roll"
            );
        }
    }

    #[test]
    fn hover_pwm_gives_weight_and_no_torque_at_any_thrust_expo() {
        for expo in [0.0, 0.65, 1.0] {
            let p = Params {
                thrust_expo: expo,
                ..Params::default()
            };
            let mixer = Mixer::new(&p);
            let pwm = mixer.uniform_pwm_for_thrust(p.mass * p.gravity);
            let u = mixer.virtual_input(&[pwm; 4]).unwrap();
            assert!((u[0] - p.mass * p.gravity).abs() < 1e-12, "expo {expo}");
            assert!(u.rows(1, 3).amax() < 1e-15);
        }
        // expo 1: the rotor speed is linear in the command, so half command is a quarter thrust
        let p = Params {
            thrust_expo: 1.0,
            ..Params::default()
        };
        let mixer = Mixer::new(&p);
        let full = mixer.virtual_input(&[2000.0; 4]).unwrap()[0];
        let half = mixer.virtual_input(&[1500.0; 4]).unwrap()[0];
        assert!((half / full - 0.25).abs() < 1e-15);
        assert!(
            Params {
                thrust_expo: 1.5,
                ..p
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn bad_pwm_is_refused_with_the_motor_named() {
        let mixer = Mixer::new(&Params::default());
        assert_eq!(
            mixer.virtual_input(&[1500u16; 3]),
            Err(PwmError::TooFewChannels { got: 3 })
        );
        assert_eq!(
            mixer.virtual_input(&[1500u16, 1500, 0, 1500]),
            Err(PwmError::Undriven { motor: 3 })
        );
        assert!(matches!(
            mixer.virtual_input(&[1500.0, f64::NAN, 1500.0, 1500.0]),
            Err(PwmError::NonFinite { motor: 2, .. })
        ));
        // channels beyond the four motors are ignored, whatever they hold
        assert!(
            mixer
                .virtual_input(&[1500u16, 1500, 1500, 1500, 0, 0, 1900])
                .is_ok()
        );
    }
}
