//! What the flight controller believes: a complementary-filter navigation estimate from the
//! sensors alone (ArduPilot uses an EKF; the shape of the errors is what matters here). The
//! attitude integrates the mean gyro; roll and pitch lean towards agreement between the
//! accelerometer's specific force and the one the GPS's acceleration implies (a multirotor's
//! accelerometer alone always reads "level"), the heading towards the compass. Position and
//! velocity integrate the accelerometer in the earth frame and are pulled towards each GPS fix
//! and, vertically, towards the barometer. So a sensor fault becomes an estimation error, which
//! the controller then flies.
//!
//! Like ArduPilot's EKF it reports innovation test ratios (`AP::ahrs().get_variances`): each
//! innovation's size over its gate, `sqrt(sum innovation^2 / (gate^2 sum variance))`, with EKF3's
//! default measurement noise (GPS velocity 0.3 m/s, position 0.5 m, height 2 m, heading 0.5 rad)
//! and gates (5 sigma; 3 for the compass), so 0 is consistent and 1 is the gate. This filter has
//! no covariance of its own, so the variance is the measurement noise alone.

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

/// EKF3's default measurement noise (EK3_VELNE_M_NSE, EK3_POSNE_M_NSE, EK3_ALT_M_NSE,
/// EK3_YAW_M_NSE) and innovation gates in sigmas (EK3_*_I_GATE / 100).
const VELOCITY_NOISE: f64 = 0.3;
const POSITION_NOISE: f64 = 0.5;
const HEIGHT_NOISE: f64 = 2.0;
const HEADING_NOISE: f64 = 0.5;
const GATE: f64 = 5.0;
const HEADING_GATE: f64 = 3.0;

/// The innovation test ratios, in ArduPilot's sense (0 consistent, 1 the gate).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TestRatios {
    /// GPS velocity (three axes), updated at each fix.
    pub velocity: f64,
    /// GPS horizontal position, updated at each fix.
    pub position: f64,
    /// Barometric height.
    pub height: f64,
    /// Compass heading (the same on each axis: this compass measures heading only).
    pub magnetometer: f64,
}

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
    ratios: TestRatios,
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
            ratios: TestRatios::default(),
        }
    }

    /// The innovation test ratios of the last updates.
    pub fn ratios(&self) -> &TestRatios {
        &self.ratios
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
        let heading_innovation = wrap_angle(r.compass_yaw - yaw);
        self.ratios.magnetometer = heading_innovation.abs() / (HEADING_GATE * HEADING_NOISE);
        e.attitude = UnitQuaternion::from_euler_angles(roll, pitch, yaw + h * heading_innovation);

        let earth_accel = e.attitude * accel + gravity;
        e.position += e.velocity * dt + earth_accel * (0.5 * dt * dt);
        e.velocity += earth_accel * dt;
        if let (Some(fix), true) = (r.gps, r.gps_fresh) {
            let (dp, dv) = (fix.position - e.position, fix.velocity - e.velocity);
            self.ratios.velocity = dv.norm() / (GATE * (3.0f64).sqrt() * VELOCITY_NOISE);
            self.ratios.position = dp.xy().norm() / (GATE * (2.0f64).sqrt() * POSITION_NOISE);
            e.position += GPS_POSITION_GAIN * dp;
            e.velocity += GPS_VELOCITY_GAIN * dv;
        }
        let altitude_error = -r.baro_altitude - e.position.z;
        self.ratios.height = altitude_error.abs() / (GATE * HEIGHT_NOISE);
        e.position.z += (BARO_GAIN * dt).min(1.0) * altitude_error;
        e.velocity.z += BARO_RATE_GAIN * dt * altitude_error;
    }
}
