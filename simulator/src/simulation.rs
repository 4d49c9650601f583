//! The whole stand-in for ArduPilot SITL with AirSim: physics at the SITL rate in wind, sensors
//! with faults, the navigation filter and the flight controller at the copter's loop rate, and one
//! [`Frame`] per physics step, filled as the shim fills it: the true state from SIM_JSON, the
//! sensor groups and the estimator's attitude and test ratios from the autopilot's libraries.

use serde::{Deserialize, Serialize};
use wire::Frame;
use wire::frame::{
    VALID_AHRS, VALID_BARO, VALID_EKF, VALID_GPS, VALID_IMU1, VALID_IMU2, VALID_TRUE_STATE,
    gps_status,
};

use crate::airframe::{Airframe, Dynamics, Environment, RigidBody};
use crate::controller::Controller;
use crate::estimator::Navigator;
use crate::mission::{Mission, Phase};
use crate::scenario::Scenario;
use crate::sensors::{Readings, SensorSpec, Sensors};
use crate::wind::{Wind, WindSpec};

/// Settings of a simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// The vehicle.
    pub airframe: Airframe,
    /// Its sensors.
    pub sensors: SensorSpec,
    /// The wind it flies in.
    pub wind: WindSpec,
    /// Physics frames per second (SIM_RATE_HZ).
    pub rate_hz: u32,
    /// Flight-controller updates per second (the copter's main loop).
    pub controller_hz: u32,
    /// Seed of the sensor noise and the turbulence.
    pub seed: u64,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            airframe: Airframe::default(),
            sensors: SensorSpec::default(),
            wind: WindSpec::default(),
            rate_hz: 1200,
            controller_hz: 400,
            seed: 1,
        }
    }
}

/// Frames the simulator's accelerometer reads the rotors late by: a frame's sensors are read
/// before its physics step, and a step's specific force is that of the state it starts from, so
/// the reading follows the rotors as they were at the end of the frame two before (what
/// `sitl-observer identify` finds from the frames alone).
pub const ACCEL_DELAY_FRAMES: u32 = 2;

/// A simulated flight.
#[derive(Debug)]
pub struct Simulation {
    dynamics: Dynamics,
    body: RigidBody,
    wind: Wind,
    sensors: Sensors,
    readings: Option<Readings>,
    navigator: Navigator,
    controller: Controller,
    mission: Mission,
    scenario: Scenario,
    frame_us: u64,
    control_every: u64,
    frames: u64,
    pwm: [u16; 4],
}

impl Simulation {
    /// A vehicle armed on the ground at home, about to fly `mission` under `scenario`.
    pub fn new(settings: &SimSettings, mission: Mission, scenario: Scenario) -> Simulation {
        let frame = &settings.airframe;
        let controller = Controller::new(frame);
        let pwm = controller.idle();
        Simulation {
            dynamics: Dynamics::new(frame),
            body: RigidBody::on_ground(0.0, frame.gravity),
            wind: Wind::new(&settings.wind, settings.seed),
            sensors: Sensors::new(&settings.sensors, settings.seed),
            readings: None,
            navigator: Navigator::new(0.0, frame.gravity),
            controller,
            mission,
            scenario,
            frame_us: 1_000_000 / u64::from(settings.rate_hz.max(1)),
            control_every: u64::from((settings.rate_hz / settings.controller_hz.max(1)).max(1)),
            frames: 0,
            pwm,
        }
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        (self.frames * self.frame_us) as f64 * 1e-6
    }

    /// The true state.
    pub fn body(&self) -> &RigidBody {
        &self.body
    }

    /// The mission's phase.
    pub fn phase(&self) -> Phase {
        self.mission.phase()
    }

    /// The faults.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The navigation estimate the controller flies from.
    pub fn estimate(&self) -> &crate::estimator::Estimate {
        self.navigator.estimate()
    }

    /// The last sensor readings.
    pub fn readings(&self) -> Option<&Readings> {
        self.readings.as_ref()
    }

    /// Whether the mission has ended (landed).
    pub fn finished(&self) -> bool {
        self.mission.phase() == Phase::Landed
    }

    /// Advances one physics frame and returns it: the state the PWM produced, with the PWM.
    pub fn step(&mut self) -> Frame {
        let dt = self.frame_us as f64 * 1e-6;
        let t = self.time_s();
        let throttle = self
            .pwm
            .iter()
            .map(|&p| {
                self.dynamics.airframe().commanded_speed(p)
                    / self.dynamics.airframe().max_rotor_speed()
            })
            .sum::<f64>()
            / 4.0;
        let readings = self.sensors.read(t, &self.body, throttle, &self.scenario);
        self.navigator.update(&readings, dt);
        self.readings = Some(readings);
        if self.frames.is_multiple_of(self.control_every) {
            let control_dt = dt * self.control_every as f64;
            let on_ground = self.body.position.z >= 0.0;
            let est = *self.navigator.estimate();
            self.pwm = match self.mission.update(t, &est, on_ground) {
                Some(target) => self.controller.update(&est, &target, control_dt),
                None => {
                    self.controller.reset();
                    if self.mission.phase() == Phase::Landed {
                        [1000; 4]
                    } else {
                        self.controller.idle()
                    }
                }
            };
        }
        let env = Environment {
            wind: self.wind.step(dt),
            thrust_scale: self.scenario.thrust_scale(t),
        };
        self.body = self.dynamics.step(&self.body, &self.pwm, dt, &env);
        self.frames += 1;
        self.frame()
    }

    /// The current frame, as the shim fills it: the true state, both IMUs, the GPS fix, the
    /// barometer, and the navigation filter's attitude and test ratios.
    fn frame(&self) -> Frame {
        let mut frame =
            true_state_frame(&self.body, self.frames as u32, self.frames * self.frame_us);
        frame.pwm[..4].copy_from_slice(&self.pwm);
        frame.pwm_count = 16;
        if let Some(r) = &self.readings {
            frame.imu_gyro = r.gyro.map(Into::into);
            frame.imu_accel = r.accel.map(Into::into);
            frame.valid |= VALID_IMU1 | VALID_IMU2;
            frame.gps_status = gps_status::NO_FIX;
            if let Some(fix) = r.gps {
                frame.gps_position_ned = fix.position.into();
                frame.gps_velocity_ned = fix.velocity.into();
                frame.gps_status = gps_status::FIX_3D;
                frame.valid |= VALID_GPS;
            }
            frame.baro_altitude = r.baro_altitude;
            frame.valid |= VALID_BARO;
            frame.ahrs_attitude = self.navigator.estimate().euler();
            let ratios = self.navigator.ratios();
            frame.ekf_velocity_ratio = ratios.velocity;
            frame.ekf_position_ratio = ratios.position;
            frame.ekf_height_ratio = ratios.height;
            frame.ekf_magnetometer_ratio = [ratios.magnetometer; 3];
            frame.valid |= VALID_AHRS | VALID_EKF;
        }
        frame
    }
}

/// A frame of a body's true state, as the shim fills it from SIM_JSON's `Aircraft` (no PWM yet).
pub fn true_state_frame(body: &RigidBody, frame_count: u32, time_us: u64) -> Frame {
    Frame {
        frame_count,
        time_us,
        valid: VALID_TRUE_STATE,
        position_ned: body.position.into(),
        velocity_ned: body.velocity.into(),
        gyro: body.rates.into(),
        accel_body: body.specific_force.into(),
        attitude: body.euler(),
        ..Frame::EMPTY
    }
}

/// The physics alone, driven by PWM from outside (ArduPilot through the JSON protocol).
#[derive(Debug, Clone)]
pub struct Physics {
    dynamics: Dynamics,
    body: RigidBody,
    time_us: u64,
}

impl Physics {
    /// At rest on the ground at home.
    pub fn new(frame: &Airframe) -> Physics {
        Physics {
            dynamics: Dynamics::new(frame),
            body: RigidBody::on_ground(0.0, frame.gravity),
            time_us: 0,
        }
    }

    /// Advances by `dt_us` with motors 1..4 at `pwm`.
    pub fn step(&mut self, pwm: &[u16; 4], dt_us: u64) {
        let env = Environment::CALM;
        self.body = self
            .dynamics
            .step(&self.body, pwm, dt_us as f64 * 1e-6, &env);
        self.time_us += dt_us;
    }

    /// The true state.
    pub fn body(&self) -> &RigidBody {
        &self.body
    }

    /// Physics time, us.
    pub fn time_us(&self) -> u64 {
        self.time_us
    }
}
