//! The simulated vehicle: a rigid body with four rotors, integrated by fixed-step RK4.
//!
//! It is the report's laboratory drone as AirSim flies it, deliberately not the observer's model:
//! the rotor speed follows the command linearly through a first-order lag (so thrust goes with
//! the command squared), thrust and torque come from AirSim's coefficients
//! `T = C_T rho n^2 D^4`, `Q = C_P rho n^2 D^5 / (2 pi)` (n in rev/s), there is linear drag, the
//! gyroscopic coupling of the full rigid body, and ground contact. The [`Environment`] adds wind
//! (drag acts on the velocity through the air) and a failing motor's lost thrust.

use nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector4};
use observer::params::{FrameLayout, Params, Spin};
use serde::{Deserialize, Serialize};

/// Physical parameters of the simulated quadrotor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Airframe {
    /// Mass, kg.
    pub mass: f64,
    /// Gravitational acceleration, m/s^2.
    pub gravity: f64,
    /// Principal moments of inertia [Ix, Iy, Iz], kg m^2.
    pub inertia: [f64; 3],
    /// Centre to motor, m.
    pub arm_length: f64,
    /// Rotor thrust coefficient C_T (AirSim).
    pub thrust_coefficient: f64,
    /// Rotor power coefficient C_P (AirSim).
    pub power_coefficient: f64,
    /// Propeller diameter, m.
    pub propeller_diameter: f64,
    /// Air density, kg/m^3.
    pub air_density: f64,
    /// Rotor speed at full command, rpm.
    pub max_rpm: f64,
    /// Time constant of a motor's speed response, s.
    pub motor_time_constant: f64,
    /// Linear drag on the velocity through the air, N/(m/s).
    pub linear_drag: f64,
    /// Linear drag on the body rates, N m/(rad/s).
    pub angular_drag: f64,
    /// PWM of zero command, us.
    pub pwm_min: f64,
    /// PWM of full command, us.
    pub pwm_max: f64,
}

impl Default for Airframe {
    fn default() -> Self {
        Airframe {
            mass: 1.22,
            gravity: 9.807,
            inertia: [0.008154, 0.009846, 0.017458],
            arm_length: 0.25,
            thrust_coefficient: 0.1271,
            power_coefficient: 0.0311,
            propeller_diameter: 0.2413,
            air_density: 1.225,
            max_rpm: 6396.667,
            motor_time_constant: 0.02,
            linear_drag: 0.15,
            angular_drag: 0.002,
            pwm_min: 1000.0,
            pwm_max: 2000.0,
        }
    }
}

/// A vehicle file that cannot be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AirframeError {
    /// The file is no TOML of the airframe's keys.
    #[error("{0}")]
    Syntax(String),
    /// A value is out of range.
    #[error("{name} = {value} must be a positive number")]
    Value {
        /// The key.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The PWM range is empty.
    #[error("pwm_max = {max} must be above pwm_min = {min}")]
    Pwm {
        /// `pwm_min`.
        min: f64,
        /// `pwm_max`.
        max: f64,
    },
}

impl Airframe {
    /// The airframe a vehicle file (TOML, the keys of [`Airframe`]; those left out are the lab
    /// drone's) describes.
    pub fn from_toml_str(text: &str) -> Result<Airframe, AirframeError> {
        let airframe: Airframe =
            observer::config::parse_toml(text).map_err(|e| AirframeError::Syntax(e.to_string()))?;
        airframe.validate()?;
        Ok(airframe)
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), AirframeError> {
        let [ix, iy, iz] = self.inertia;
        for (name, value) in [
            ("mass", self.mass),
            ("gravity", self.gravity),
            ("inertia[0]", ix),
            ("inertia[1]", iy),
            ("inertia[2]", iz),
            ("arm_length", self.arm_length),
            ("thrust_coefficient", self.thrust_coefficient),
            ("power_coefficient", self.power_coefficient),
            ("propeller_diameter", self.propeller_diameter),
            ("air_density", self.air_density),
            ("max_rpm", self.max_rpm),
            ("motor_time_constant", self.motor_time_constant),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(AirframeError::Value { name, value });
            }
        }
        for (name, value) in [
            ("linear_drag", self.linear_drag),
            ("angular_drag", self.angular_drag),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(AirframeError::Value { name, value });
            }
        }
        if !(self.pwm_max > self.pwm_min && self.pwm_min >= 0.0) {
            return Err(AirframeError::Pwm {
                min: self.pwm_min,
                max: self.pwm_max,
            });
        }
        Ok(())
    }

    /// Rotor speed at full command, rad/s.
    pub fn max_rotor_speed(&self) -> f64 {
        self.max_rpm / 60.0 * std::f64::consts::TAU
    }

    /// Thrust of one rotor at `speed` rad/s, N.
    pub fn rotor_thrust(&self, speed: f64) -> f64 {
        let n = speed / std::f64::consts::TAU;
        self.thrust_coefficient * self.air_density * n * n * self.propeller_diameter.powi(4)
    }

    /// Drag torque of one rotor at `speed` rad/s, N m.
    pub fn rotor_torque(&self, speed: f64) -> f64 {
        let n = speed / std::f64::consts::TAU;
        self.power_coefficient * self.air_density * n * n * self.propeller_diameter.powi(5)
            / std::f64::consts::TAU
    }

    /// The rotor speed a PWM commands, rad/s (linear in the command, clamped).
    pub fn commanded_speed(&self, pwm: u16) -> f64 {
        let cmd = ((f64::from(pwm) - self.pwm_min) / (self.pwm_max - self.pwm_min)).clamp(0.0, 1.0);
        cmd * self.max_rotor_speed()
    }

    /// The observer's model of this airframe: the same mass, inertia and drag, and its rotor law
    /// in the observer's form `T = KT w^2`, `Q = KQ w^2` (w in rad/s), so
    /// `KT = C_T rho D^4 / (2 pi)^2` and `KQ = C_P rho D^5 / (2 pi)^3`, with the rotor speed
    /// linear in the command (thrust expo 1), and the rotors' lag. What it leaves out is the
    /// gyroscopic coupling.
    pub fn observer_params(&self) -> Params {
        let tau = std::f64::consts::TAU;
        Params {
            mass: self.mass,
            gravity: self.gravity,
            inertia: self.inertia,
            arm_length: self.arm_length,
            thrust_coefficient: self.rotor_thrust(tau) / (tau * tau),
            torque_coefficient: self.rotor_torque(tau) / (tau * tau),
            max_rpm: self.max_rpm,
            pwm_min: self.pwm_min,
            pwm_max: self.pwm_max,
            thrust_expo: 1.0,
            motor_time_constant: self.motor_time_constant,
            linear_drag: self.linear_drag,
            angular_drag: self.angular_drag,
            frame: FrameLayout::QuadX,
        }
    }

    /// The PWM whose steady rotor speed gives `thrust` N on one rotor.
    pub fn pwm_for_thrust(&self, thrust: f64) -> f64 {
        let full = self.rotor_thrust(self.max_rotor_speed());
        let cmd = (thrust / full).clamp(0.0, 1.0).sqrt();
        self.pwm_min + cmd * (self.pwm_max - self.pwm_min)
    }
}

/// The vehicle's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// Position, NED, m.
    pub position: Vector3<f64>,
    /// Velocity, NED, m/s.
    pub velocity: Vector3<f64>,
    /// Body-to-earth rotation.
    pub attitude: UnitQuaternion<f64>,
    /// Body rates, FRD, rad/s.
    pub rates: Vector3<f64>,
    /// Rotor speeds, rad/s, motors 1..4.
    pub rotors: Vector4<f64>,
    /// Specific force in the body frame at the last step, m/s^2 (what an accelerometer feels).
    pub specific_force: Vector3<f64>,
}

impl RigidBody {
    /// At rest on the ground at the origin, level, facing `yaw`.
    pub fn on_ground(yaw: f64, gravity: f64) -> RigidBody {
        RigidBody {
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            rates: Vector3::zeros(),
            rotors: Vector4::zeros(),
            specific_force: Vector3::new(0.0, 0.0, -gravity),
        }
    }

    /// Roll, pitch, yaw (ZYX), rad.
    pub fn euler(&self) -> [f64; 3] {
        let (r, p, y) = self.attitude.euler_angles();
        [r, p, y]
    }
}

/// What acts on the vehicle from outside its own commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Environment {
    /// The air's velocity, NED, m/s.
    pub wind: Vector3<f64>,
    /// Each motor's share of its thrust and torque (1: healthy; SITL's SIM_ENGINE_MUL on the
    /// motors of SIM_ENGINE_FAIL).
    pub thrust_scale: [f64; 4],
}

impl Environment {
    /// Calm air, every motor healthy.
    pub const CALM: Environment = Environment {
        wind: Vector3::new(0.0, 0.0, 0.0),
        thrust_scale: [1.0; 4],
    };
}

/// The time derivative of a body: what RK4 integrates.
#[derive(Debug, Clone, Copy)]
struct Rate {
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    /// Body rates, integrated as the attitude's rotation vector.
    attitude: Vector3<f64>,
    rates: Vector3<f64>,
    rotors: Vector4<f64>,
}

/// The rigid-body simulation of one airframe.
#[derive(Debug, Clone)]
pub struct Dynamics {
    frame: Airframe,
    inertia: Matrix3<f64>,
    inertia_inv: Matrix3<f64>,
    /// Each motor's body position (x forward, y right) and spin sign (+1 CCW).
    motors: [(f64, f64, f64); 4],
}

impl Dynamics {
    /// The dynamics of `frame` in ArduPilot's quad-X layout.
    pub fn new(frame: &Airframe) -> Dynamics {
        let [ix, iy, iz] = frame.inertia;
        let inertia = Matrix3::from_diagonal(&Vector3::new(ix, iy, iz));
        let motors = FrameLayout::QuadX.motors().map(|m| {
            let (s, c) = m.bearing_deg.to_radians().sin_cos();
            let spin = match m.spin {
                Spin::Ccw => 1.0,
                Spin::Cw => -1.0,
            };
            (frame.arm_length * c, frame.arm_length * s, spin)
        });
        Dynamics {
            frame: frame.clone(),
            inertia,
            inertia_inv: Matrix3::from_diagonal(&Vector3::new(1.0 / ix, 1.0 / iy, 1.0 / iz)),
            motors,
        }
    }

    /// The airframe.
    pub fn airframe(&self) -> &Airframe {
        &self.frame
    }

    /// Body force (N) and torque (N m) of the rotors at `speeds`, each scaled by its share.
    fn rotor_wrench(
        &self,
        speeds: &Vector4<f64>,
        scale: &[f64; 4],
    ) -> (Vector3<f64>, Vector3<f64>) {
        let mut thrust = 0.0;
        let mut torque = Vector3::zeros();
        for (i, &(x, y, spin)) in self.motors.iter().enumerate() {
            let t = self.frame.rotor_thrust(speeds[i]) * scale[i];
            thrust += t;
            // thrust along -z at (x, y, 0): torque r x F = (-y t, x t, 0)
            let q = self.frame.rotor_torque(speeds[i]) * scale[i];
            torque += Vector3::new(-y * t, x * t, spin * q);
        }
        (Vector3::new(0.0, 0.0, -thrust), torque)
    }

    fn rate(
        &self,
        body: &RigidBody,
        target: &Vector4<f64>,
        env: &Environment,
    ) -> (Rate, Vector3<f64>) {
        let f = &self.frame;
        let (force_body, torque) = self.rotor_wrench(&body.rotors, &env.thrust_scale);
        let drag = -f.linear_drag * (body.velocity - env.wind);
        let accel =
            body.attitude * force_body / f.mass + Vector3::new(0.0, 0.0, f.gravity) + drag / f.mass;
        let w = body.rates;
        let angular =
            self.inertia_inv * (torque - f.angular_drag * w - w.cross(&(self.inertia * w)));
        let specific = body.attitude.inverse() * (accel - Vector3::new(0.0, 0.0, f.gravity));
        (
            Rate {
                position: body.velocity,
                velocity: accel,
                attitude: w,
                rates: angular,
                rotors: (target - body.rotors) / f.motor_time_constant,
            },
            specific,
        )
    }

    fn moved(body: &RigidBody, d: &Rate, h: f64) -> RigidBody {
        RigidBody {
            position: body.position + d.position * h,
            velocity: body.velocity + d.velocity * h,
            attitude: body.attitude * UnitQuaternion::from_scaled_axis(d.attitude * h),
            rates: body.rates + d.rates * h,
            rotors: body.rotors + d.rotors * h,
            specific_force: body.specific_force,
        }
    }

    /// Advances the body by `dt` s with the motors commanded by `pwm` (motors 1..4) in `env`,
    /// one RK4 step.
    pub fn step(&self, body: &RigidBody, pwm: &[u16; 4], dt: f64, env: &Environment) -> RigidBody {
        let target = Vector4::from_fn(|i, _| self.frame.commanded_speed(pwm[i]));
        let (k1, specific) = self.rate(body, &target, env);
        let (k2, _) = self.rate(&Self::moved(body, &k1, dt / 2.0), &target, env);
        let (k3, _) = self.rate(&Self::moved(body, &k2, dt / 2.0), &target, env);
        let (k4, _) = self.rate(&Self::moved(body, &k3, dt), &target, env);
        let mean = Rate {
            position: (k1.position + 2.0 * k2.position + 2.0 * k3.position + k4.position) / 6.0,
            velocity: (k1.velocity + 2.0 * k2.velocity + 2.0 * k3.velocity + k4.velocity) / 6.0,
            attitude: (k1.attitude + 2.0 * k2.attitude + 2.0 * k3.attitude + k4.attitude) / 6.0,
            rates: (k1.rates + 2.0 * k2.rates + 2.0 * k3.rates + k4.rates) / 6.0,
            rotors: (k1.rotors + 2.0 * k2.rotors + 2.0 * k3.rotors + k4.rotors) / 6.0,
        };
        let mut next = Self::moved(body, &mean, dt);
        next.specific_force = specific;
        self.touch_ground(&mut next, env);
        next
    }

    /// Ground contact at d = 0: the ground carries the weight the rotors do not, stops the
    /// vehicle and keeps it level.
    fn touch_ground(&self, body: &mut RigidBody, env: &Environment) {
        if body.position.z < 0.0 {
            return;
        }
        body.position.z = 0.0;
        let (force_body, _) = self.rotor_wrench(&body.rotors, &env.thrust_scale);
        let lifting = -force_body.z > self.frame.mass * self.frame.gravity;
        if body.velocity.z > 0.0 || !lifting {
            body.velocity = Vector3::zeros();
            body.rates = Vector3::zeros();
            let (_, _, yaw) = body.attitude.euler_angles();
            body.attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            // at rest the accelerometer feels the ground's push
            body.specific_force = Vector3::new(0.0, 0.0, -self.frame.gravity);
        }
    }
}
