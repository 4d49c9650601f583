//! A flight controller of ArduPilot's shape, flying from the navigation estimate: position P ->
//! velocity PI -> lean angles and thrust -> attitude P -> rate PID -> mixer -> PWM (the missions it
//! flies are in [`crate::mission`]).

use nalgebra::{Matrix4, Vector3, Vector4};
use observer::params::{FrameLayout, Spin};
use observer::state::wrap_angle;

use crate::airframe::Airframe;
use crate::estimator::Estimate;

/// Where the vehicle should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// Target position, NED, m.
    pub position: Vector3<f64>,
    /// Target heading, rad.
    pub yaw: f64,
    /// Largest horizontal speed, m/s.
    pub max_speed: f64,
    /// Largest climb (up) and descent (down) speeds, m/s.
    pub max_climb: f64,
    /// Largest descent speed, m/s.
    pub max_descent: f64,
}

/// A PID term's state.
#[derive(Debug, Clone, Copy, Default)]
struct Integrator {
    sum: Vector3<f64>,
}

impl Integrator {
    fn add(&mut self, error: Vector3<f64>, gain: f64, dt: f64, limit: f64) -> Vector3<f64> {
        self.sum += error * gain * dt;
        self.sum = self.sum.map(|v| v.clamp(-limit, limit));
        self.sum
    }
}

/// Gains of the cascade.
const POSITION_P: f64 = 0.9;
const VELOCITY_P: f64 = 1.8;
const VELOCITY_I: f64 = 0.6;
const MAX_ACCEL: f64 = 3.0;
const MAX_LEAN: f64 = 0.44; // 25 degrees
const ANGLE_P: f64 = 4.5;
const MAX_RATE: f64 = 3.0;
const RATE_P: f64 = 18.0;
const RATE_I: f64 = 6.0;
const RATE_D: f64 = 0.3;

/// The cascade of loops and the mixer.
#[derive(Debug, Clone)]
pub struct Controller {
    frame: Airframe,
    /// Maps per-motor thrust to [total thrust, roll, pitch, yaw torque], inverted.
    allocation_inv: Matrix4<f64>,
    max_motor_thrust: f64,
    velocity_i: Integrator,
    rate_i: Integrator,
    last_rate_error: Vector3<f64>,
}

impl Controller {
    /// A controller tuned for `frame` (it knows the airframe's mass, inertia and rotors, as a
    /// tuned autopilot would).
    pub fn new(frame: &Airframe) -> Controller {
        let torque_per_thrust = frame.power_coefficient * frame.propeller_diameter
            / (frame.thrust_coefficient * std::f64::consts::TAU);
        let mut allocation = Matrix4::zeros();
        for (i, m) in FrameLayout::QuadX.motors().iter().enumerate() {
            let (s, c) = m.bearing_deg.to_radians().sin_cos();
            let spin = if m.spin == Spin::Ccw { 1.0 } else { -1.0 };
            allocation[(0, i)] = 1.0;
            allocation[(1, i)] = -frame.arm_length * s;
            allocation[(2, i)] = frame.arm_length * c;
            allocation[(3, i)] = spin * torque_per_thrust;
        }
        Controller {
            frame: frame.clone(),
            allocation_inv: allocation
                .try_inverse()
                .expect("the quad-X allocation is invertible"),
            max_motor_thrust: frame.rotor_thrust(frame.max_rotor_speed()),
            velocity_i: Integrator::default(),
            rate_i: Integrator::default(),
            last_rate_error: Vector3::zeros(),
        }
    }

    /// Forgets the integrators (on the ground).
    pub fn reset(&mut self) {
        self.velocity_i = Integrator::default();
        self.rate_i = Integrator::default();
        self.last_rate_error = Vector3::zeros();
    }

    /// One control period of `dt` s: the PWM of motors 1..4 that flies towards `target`.
    pub fn update(&mut self, est: &Estimate, target: &Setpoint, dt: f64) -> [u16; 4] {
        let f = &self.frame;
        let g = f.gravity;
        // position -> velocity
        let mut v_cmd = (target.position - est.position) * POSITION_P;
        let horizontal = v_cmd.xy().norm();
        if horizontal > target.max_speed {
            let scale = target.max_speed / horizontal;
            v_cmd.x *= scale;
            v_cmd.y *= scale;
        }
        v_cmd.z = v_cmd.z.clamp(-target.max_climb, target.max_descent);
        // velocity -> acceleration
        let v_err = v_cmd - est.velocity;
        let mut a_cmd = v_err * VELOCITY_P + self.velocity_i.add(v_err, VELOCITY_I, dt, 2.0);
        let a_xy = a_cmd.xy().norm();
        if a_xy > MAX_ACCEL {
            a_cmd.x *= MAX_ACCEL / a_xy;
            a_cmd.y *= MAX_ACCEL / a_xy;
        }
        a_cmd.z = a_cmd.z.clamp(-0.5 * g, 0.5 * g);
        // acceleration -> lean angles and thrust, in the heading's frame
        let [roll, pitch, yaw] = est.euler();
        let (sy, cy) = yaw.sin_cos();
        let forward = cy * a_cmd.x + sy * a_cmd.y;
        let right = -sy * a_cmd.x + cy * a_cmd.y;
        let pitch_t = (-forward / g).atan().clamp(-MAX_LEAN, MAX_LEAN);
        let roll_t = (right * pitch_t.cos() / g)
            .atan()
            .clamp(-MAX_LEAN, MAX_LEAN);
        let thrust = f.mass * (g - a_cmd.z) / (roll.cos() * pitch.cos()).max(0.5);
        // attitude -> rates (body rates approximated by Euler-angle rates near level)
        let angle_err = Vector3::new(roll_t - roll, pitch_t - pitch, wrap_angle(target.yaw - yaw));
        let rate_t = (angle_err * ANGLE_P).map(|r| r.clamp(-MAX_RATE, MAX_RATE));
        // rates -> torques
        let rate_err = rate_t - est.rates;
        let d = (rate_err - self.last_rate_error) / dt;
        self.last_rate_error = rate_err;
        let accel = rate_err * RATE_P + self.rate_i.add(rate_err, RATE_I, dt, 3.0) + d * RATE_D;
        let [ix, iy, iz] = f.inertia;
        let torque = Vector3::new(ix * accel.x, iy * accel.y, iz * accel.z);
        self.mix(thrust, &torque)
    }

    /// Motor PWM for a total thrust and body torques; thrust and tilt keep priority over yaw: as
    /// ArduPilot's mixer does, the yaw torque is scaled down until every motor is in range.
    pub fn mix(&self, thrust: f64, torque: &Vector3<f64>) -> [u16; 4] {
        let base = self.allocation_inv * Vector4::new(thrust, torque.x, torque.y, 0.0);
        let yaw = self.allocation_inv * Vector4::new(0.0, 0.0, 0.0, torque.z);
        let room = (0..4)
            .map(|i| {
                if yaw[i] > 0.0 {
                    (self.max_motor_thrust - base[i]) / yaw[i]
                } else if yaw[i] < 0.0 {
                    -base[i] / yaw[i]
                } else {
                    f64::INFINITY
                }
            })
            .fold(1.0f64, f64::min)
            .max(0.0);
        let per_motor = base + yaw * room;
        let frame = &self.frame;
        std::array::from_fn(|i| {
            frame
                .pwm_for_thrust(per_motor[i].clamp(0.0, self.max_motor_thrust))
                .round() as u16
        })
    }

    /// The PWM of armed motors idling on the ground.
    pub fn idle(&self) -> [u16; 4] {
        let pwm = self.frame.pwm_min + 0.1 * (self.frame.pwm_max - self.frame.pwm_min);
        [pwm.round() as u16; 4]
    }
}
