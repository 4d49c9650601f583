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
        Ok(self.wrench(&self.speeds_sq(pwm)?))
    }

    /// Each motor's squared rotor speed `w_i^2` (rad^2/s^2) that its PWM commands, in steady state.
    pub fn speeds_sq<T: Copy + Into<f64>>(&self, pwm: &[T]) -> Result<[f64; 4], PwmError> {
        if pwm.len() < 4 {
            return Err(PwmError::TooFewChannels { got: pwm.len() });
        }
        let mut speeds = [0.0; 4];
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
            speeds[i] = ((1.0 - self.expo) * cmd + self.expo * cmd * cmd) * self.max_speed_sq;
        }
        Ok(speeds)
    }

    /// The virtual inputs of the motors turning at `speeds_sq` (`w_i^2`).
    pub fn wrench(&self, speeds_sq: &[f64; 4]) -> InputVector {
        InputVector::from_fn(|row, _| {
            (0..4)
                .map(|i| self.factors[row][i] * speeds_sq[i])
                .sum::<f64>()
        })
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

/// The rotors' first-order lag: each rotor's speed follows its commanded speed with time
/// constant `tau`, `dw/dt = (w_cmd - w) / tau` (as AirSim's and SITL's motor models do). Over a
/// frame with the command held, `w(t) = w_cmd + (w_0 - w_cmd) e^(-t/tau)`, and the thrust the frame
/// holds is the mean of `w^2` over it, in closed form:
/// `w_cmd^2 + 2 w_cmd a tau/dt (1 - e^(-dt/tau)) + a^2 tau/(2 dt) (1 - e^(-2 dt/tau))`, `a = w_0 - w_cmd`.
/// With `tau = 0` the speeds are the commanded ones (the report's static law).
#[derive(Debug, Clone, PartialEq)]
pub struct RotorLag {
    tau: f64,
    /// Each rotor's speed at the end of the last frame, rad/s (none before the first).
    speeds: Option<[f64; 4]>,
    /// The last period and its factors `(dt, e^(-dt/tau), tau/dt (1 - e^(-dt/tau)),
    /// tau/(2 dt) (1 - e^(-2 dt/tau)))`: a run's periods are few, so they are rarely recomputed.
    factors: (f64, f64, f64, f64),
}

impl RotorLag {
    /// The lag of rotors with time constant `tau` s, starting in steady state.
    pub fn new(tau: f64) -> RotorLag {
        RotorLag {
            tau,
            speeds: None,
            factors: (0.0, 0.0, 0.0, 0.0),
        }
    }

    /// The rotors' `w_i^2` at the end of the last frame (none before the first).
    pub fn end_speeds_sq(&self) -> Option<[f64; 4]> {
        self.speeds.map(|s| s.map(|w| w * w))
    }

    /// The mean `w_i^2` over a frame of `dt` s with the commanded `target_sq` held, and the rotors
    /// moved on to the frame's end. The first frame, and a frame of `dt` 0 (the first of a new
    /// run), is steady: the rotors turn at the commanded speeds.
    pub fn mean_speeds_sq(&mut self, target_sq: &[f64; 4], dt: f64) -> [f64; 4] {
        let target = target_sq.map(f64::sqrt);
        let Some(start) = self.speeds.filter(|_| self.tau > 0.0 && dt > 0.0) else {
            self.speeds = Some(target);
            return *target_sq;
        };
        let (r1, r2) = ((-dt / self.tau).exp(), (-2.0 * dt / self.tau).exp());
        let (f1, f2) = (
            self.tau / dt * (1.0 - r1),
            self.tau / (2.0 * dt) * (1.0 - r2),
        );
        let mut end = [0.0; 4];
        let mean = std::array::from_fn(|i| {
            let a = start[i] - target[i];
            end[i] = target[i] + a * r1;
            target[i] * target[i] + 2.0 * target[i] * a * f1 + a * a * f2
        });
        self.speeds = Some(end);
        mean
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
    fn the_rotor_lag_averages_w_squared_over_the_frame_as_an_integration_does() {
        let (tau, dt) = (0.02, 0.000833);
        let mut lag = RotorLag::new(tau);
        let (w0, w1) = (400.0f64, 600.0f64);
        assert_eq!(
            lag.mean_speeds_sq(&[w0 * w0; 4], dt),
            [w0 * w0; 4],
            "steady at first"
        );
        // a step of the command: the mean of w^2 against a fine integration of dw/dt
        let got = lag.mean_speeds_sq(&[w1 * w1; 4], dt)[0];
        let steps = 100_000;
        let (mut w, mut sum) = (w0, 0.0);
        for _ in 0..steps {
            let h = dt / steps as f64;
            let mid = w + (w1 - w) / tau * h / 2.0;
            sum += mid * mid * h;
            w += (w1 - mid) / tau * h;
        }
        assert!((got - sum / dt).abs() < 1e-6 * got, "{got} vs {}", sum / dt);
        // and the rotor goes on from where the frame left it, towards the command
        let next = lag.mean_speeds_sq(&[w1 * w1; 4], dt)[0];
        assert!(next > got && next < w1 * w1);
        let mut none = RotorLag::new(0.0);
        none.mean_speeds_sq(&[1.0; 4], dt);
        assert_eq!(
            none.mean_speeds_sq(&[4.0; 4], dt),
            [4.0; 4],
            "no lag: the command"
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
