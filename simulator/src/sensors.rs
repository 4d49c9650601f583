//! The sensors the flight controller flies from: two IMUs (gyro, accelerometer as specific
//! force), a GPS at 5 Hz with lag, a barometer and a compass, with noise (SITL's defaults where
//! it has them: the barometer's SIM_BARO_RND of 0.2 m, the GPS's 5 Hz; small levels elsewhere,
//! where SITL's are zero), and the report's four faults applied as SITL's sensor drivers apply
//! them. A fault's own randomness comes from a
//! stream of its own, so a fault changes its sensor and nothing else.

use std::collections::VecDeque;

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::airframe::RigidBody;
use crate::scenario::{FaultKind, Scenario};

/// Noise levels and rates of the sensors (uniform noise, +- these values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorSpec {
    /// Gyro noise, rad/s.
    pub gyro_noise: f64,
    /// Accelerometer noise, m/s^2.
    pub accel_noise: f64,
    /// GPS position noise per axis, m.
    pub gps_position_noise: f64,
    /// GPS velocity noise per axis, m/s.
    pub gps_velocity_noise: f64,
    /// GPS fixes per second.
    pub gps_rate_hz: f64,
    /// Age of the state a GPS fix reports, s.
    pub gps_lag_s: f64,
    /// Barometer noise, m.
    pub baro_noise: f64,
    /// Compass heading noise, rad.
    pub compass_noise: f64,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec {
            gyro_noise: 0.002,
            accel_noise: 0.05,
            gps_position_noise: 0.3,
            gps_velocity_noise: 0.05,
            gps_rate_hz: 5.0,
            gps_lag_s: 0.2,
            baro_noise: 0.2,
            compass_noise: 0.005,
        }
    }
}

/// One GPS fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// Position, NED, m from home.
    pub position: Vector3<f64>,
    /// Velocity, NED, m/s.
    pub velocity: Vector3<f64>,
}

/// What the sensors read at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// Angular rate of each IMU, body, rad/s.
    pub gyro: [Vector3<f64>; 2],
    /// Specific force of each IMU, body, m/s^2.
    pub accel: [Vector3<f64>; 2],
    /// The latest GPS fix (none before the first).
    pub gps: Option<GpsFix>,
    /// Whether `gps` is new at this instant.
    pub gps_fresh: bool,
    /// Barometric altitude, m above home.
    pub baro_altitude: f64,
    /// Compass heading, rad.
    pub compass_yaw: f64,
}

/// Barometer drift is integrated at this rate, as SITL does.
const BARO_DRIFT_HZ: f64 = 100.0;

/// The sensor suite of one vehicle.
#[derive(Debug)]
pub struct Sensors {
    spec: SensorSpec,
    noise: StdRng,
    fault_noise: StdRng,
    /// Recent true position and velocity, for the GPS's lag.
    history: VecDeque<(f64, Vector3<f64>, Vector3<f64>)>,
    gps: Option<GpsFix>,
    next_fix_s: f64,
    baro_drift: f64,
    next_drift_s: f64,
}

fn uniform(rng: &mut StdRng, size: f64) -> f64 {
    if size > 0.0 {
        rng.random_range(-size..=size)
    } else {
        0.0
    }
}

fn uniform3(rng: &mut StdRng, size: f64) -> Vector3<f64> {
    Vector3::new(uniform(rng, size), uniform(rng, size), uniform(rng, size))
}

impl Sensors {
    /// Sensors with these noise levels; `seed` makes a run repeatable.
    pub fn new(spec: &SensorSpec, seed: u64) -> Sensors {
        Sensors {
            spec: spec.clone(),
            noise: StdRng::seed_from_u64(seed),
            fault_noise: StdRng::seed_from_u64(seed ^ 0x5eed_fa17),
            history: VecDeque::with_capacity(1024),
            gps: None,
            next_fix_s: 0.0,
            baro_drift: 0.0,
            next_drift_s: 0.0,
        }
    }

    /// Reads every sensor at time `t` s for the body's true state; `throttle` (0..1, the mean
    /// motor command) scales the gyro-noise fault as SITL does; `faults` act on top.
    pub fn read(&mut self, t: f64, body: &RigidBody, throttle: f64, faults: &Scenario) -> Readings {
        let spec = &self.spec;
        let rng = &mut self.noise;
        let mut gyro = [body.rates; 2].map(|g| g + uniform3(rng, spec.gyro_noise));
        let mut accel = [body.specific_force; 2].map(|a| a + uniform3(rng, spec.accel_noise));
        let baro_noise = uniform(rng, spec.baro_noise);
        let compass_yaw = body.euler()[2] + uniform(rng, spec.compass_noise);

        self.history.push_back((t, body.position, body.velocity));
        while self.history.len() > 2 && self.history[1].0 <= t - spec.gps_lag_s {
            self.history.pop_front();
        }
        let gps_fresh = t >= self.next_fix_s;
        if gps_fresh {
            self.next_fix_s = t + 1.0 / spec.gps_rate_hz;
            let (_, position, velocity) = self.history[0];
            self.gps = Some(GpsFix {
                position: position + uniform3(rng, spec.gps_position_noise),
                velocity: velocity + uniform3(rng, spec.gps_velocity_noise),
            });
        }

        let mut drift_rate = 0.0;
        for fault in &faults.fault {
            let level = fault.level(t);
            let v = Vector3::from(fault.value) * level;
            match fault.kind {
                // as SITL's GPS does, the glitch is part of each new fix
                FaultKind::GpsGlitch => {
                    if let (true, Some(fix)) = (gps_fresh, self.gps.as_mut()) {
                        fix.position += v;
                    }
                }
                FaultKind::AccelBias => accel.iter_mut().for_each(|a| *a += v),
                FaultKind::GyroNoise => {
                    let size = v.x.to_radians() * throttle.clamp(0.0, 1.0);
                    let noise = &mut self.fault_noise;
                    gyro.iter_mut().for_each(|g| *g += uniform3(noise, size));
                }
                FaultKind::BaroDrift => drift_rate += v.x,
                // a motor fault acts in the physics: the sensors see its consequences only
                FaultKind::Motor => {}
            }
        }
        while self.next_drift_s <= t {
            self.baro_drift += drift_rate / BARO_DRIFT_HZ;
            self.next_drift_s += 1.0 / BARO_DRIFT_HZ;
        }
        Readings {
            gyro,
            accel,
            gps: self.gps,
            gps_fresh,
            baro_altitude: -body.position.z + baro_noise + self.baro_drift,
            compass_yaw,
        }
    }
}
