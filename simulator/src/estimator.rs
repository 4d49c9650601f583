//! What the flight controller believes: a complementary-filter navigation estimate from the
//! sensors alone (ArduPilot uses an EKF; the shape of the errors is what matters here). The
//! attitude integrates the mean gyro; roll and pitch lean towards agreement between the
//! accelerometer's specific force and the one the GPS's acceleration implies (a multirotor's
//! accelerometer alone always reads "level"), the heading towards the compass. Position and
//! velocity integrate the accelerometer in the earth frame and are pulled towards each GPS fix
//! and, vertically, towards the barometer. So a sensor fault becomes an estimation error, which
//! the controller then flies.

use nalgebra::{UnitQuaternion, Vector3};
use observer::state::wrap_angle;

use crate::sensors::Readings;

/// Per-second pull of roll and pitch towards the specific force the GPS implies.
const TILT_GAIN: f64 = 0.3;
/// Share of each new GPS acceleration taken into its smoothed value.
const GPS_ACCEL_SMOOTHING: f64 = 0.3;
/// Per-second pull of the heading towards the compass.
const HEADING_GAIN: f64 = 1.0;
/// Share of a GPS fix's position and velocity error taken at each fix.
const GPS_POSITION_GAIN: f64 = 0.25;
const GPS_VELOCITY_GAIN: f64 = 0.35;
/// Per-second pull of altitude and climb rate towards the barometer.
const BARO_GAIN: f64 = 1.5;
const BARO_RATE_GAIN: f64 = 0.6;

/// The navigation estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Position, NED, m.
    pub position: Vector3<f64>,
    /// Velocity, NED, m/s.
    pub velocity: Vector3<f64>,
    /// Body-to-earth rotation.
    pub attitude: UnitQuaternion<f64>,
    /// Body rates, rad/s (the mean gyro).
    pub rates: Vector3<f64>,
}

impl Estimate {
    /// Roll, pitch, yaw, rad.
    pub fn euler(&self) -> [f64; 3] {
        let (r, p, y) = self.attitude.euler_angles();
        [r, p, y]
    }
}

/// The navigation filter.
#[derive(Debug, Clone)]
pub struct Navigator {
    estimate: Estimate,
    gravity: f64,
    /// The previous GPS fix's velocity and time, and the smoothed acceleration between fixes.
    last_fix: Option<(Vector3<f64>, f64)>,
    gps_accel: Vector3<f64>,
    time: f64,
}

impl Navigator {
    /// Starts at rest at home, level, with heading `yaw`.
    pub fn new(yaw: f64, gravity: f64) -> Navigator {
        Navigator {
            estimate: Estimate {
                position: Vector3::zeros(),
                velocity: Vector3::zeros(),
                attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                rates: Vector3::zeros(),
            },
            gravity,
            last_fix: None,
            gps_accel: Vector3::zeros(),
            time: 0.0,
        }
    }

    /// The current estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }

    /// Takes the readings of one period of `dt` s.
    pub fn update(&mut self, r: &Readings, dt: f64) {
        self.time += dt;
        if let (Some(fix), true) = (r.gps, r.gps_fresh) {
            if let Some((velocity, at)) = self.last_fix {
                let accel = (fix.velocity - velocity) / (self.time - at);
                self.gps_accel += GPS_ACCEL_SMOOTHING * (accel - self.gps_accel);
            }
            self.last_fix = Some((fix.velocity, self.time));
        }
        let gravity = Vector3::new(0.0, 0.0, self.gravity);
        let e = &mut self.estimate;
        let gyro = (r.gyro[0] + r.gyro[1]) / 2.0;
        let accel = (r.accel[0] + r.accel[1]) / 2.0;
        e.rates = gyro;
        e.attitude *= UnitQuaternion::from_scaled_axis(gyro * dt);

        // turn the measured specific force towards the one the GPS implies (roll and pitch)
        let measured = e.attitude * accel;
        let expected = self.gps_accel - gravity;
        let norms = measured.norm() * expected.norm();
        if norms > 0.0 {
            let correction = measured.cross(&expected) / norms * (TILT_GAIN * dt).min(1.0);
            e.attitude = UnitQuaternion::from_scaled_axis(correction) * e.attitude;
        }
        let (roll, pitch, yaw) = e.attitude.euler_angles();
        let h = (HEADING_GAIN * dt).min(1.0);
        e.attitude = UnitQuaternion::from_euler_angles(
            roll,
            pitch,
            yaw + h * wrap_angle(r.compass_yaw - yaw),
        );

        let earth_accel = e.attitude * accel + gravity;
        e.position += e.velocity * dt + earth_accel * (0.5 * dt * dt);
        e.velocity += earth_accel * dt;
        if let (Some(fix), true) = (r.gps, r.gps_fresh) {
            e.position += GPS_POSITION_GAIN * (fix.position - e.position);
            e.velocity += GPS_VELOCITY_GAIN * (fix.velocity - e.velocity);
        }
        let altitude_error = -r.baro_altitude - e.position.z;
        e.position.z += (BARO_GAIN * dt).min(1.0) * altitude_error;
        e.velocity.z += BARO_RATE_GAIN * dt * altitude_error;
    }
}
