//! The vehicle's model learnt from its own fault-free flights (`sitl-observer identify`): the
//! parameters of the observer's equations that a flight can tell apart, fitted by least squares
//! to the frames `serve --record` keeps (PWM, IMU, AHRS attitude, GPS velocity).
//!
//! The equations are the observer's ([`observer::model::dynamics`], [`observer::mixer`]), in
//! the body frame, over windows of [`WINDOW`] airborne frames:
//! - specific force: `f = -(KT wmax^2 / m) W e_z - (kd / m) R' v + R' b` with `W` the rotors'
//!   `(w / wmax)^2` summed, `R` the attitude, `v` the GPS velocity and `b = (kd / m) w` the
//!   flight's mean wind (unknown, one per flight, horizontal: a vertical one would be a constant
//!   beside the hover's thrust, and take part of it);
//! - body rates: `dp = (L KT wmax^2 / Ix) int U_p - (kr / Ix) int p + ((Iy - Iz) / Ix) int q r`,
//!   and so for q and r, the yaw torque's factor `KQ wmax^2 / Iz`.
//!
//! The rotor speeds follow the command through the thrust expo `e`,
//! `(w / wmax)^2 = (1 - e) c + e c^2`, and a first-order lag of time constant `tau`; the sensors
//! may read the rotors a few frames late ([`MAX_DELAY`]). These three enter nonlinearly: they are
//! found by a grid and golden-section search on the weighted residual sum of the linear fit
//! (separable least squares: G. H. Golub and V. Pereyra, SIAM J. Numer. Anal. 10(2), 1973).
//! Uncertainties are the least squares' covariance, inflated for the residuals' correlation
//! from one window to the next, and for `tau` and `e` the curvature of the residual sum.
//!
//! What no flight can tell apart is taken from the prior vehicle (its datasheet): the mass (the
//! thrust is known per unit mass only), the arm length, the yaw inertia (the yaw torque is known
//! per unit inertia only), the PWM range and the rotors' top speed.

mod equations;
mod search;

use nalgebra::Rotation3;
use observer::params::{Params, Spin};
use serde::Serialize;
use wire::Frame;
use wire::frame::{VALID_AHRS, VALID_GPS, VALID_IMU1};

use equations::{Fit, Windows};

/// Frames per window of the equations (10 ms at 1200 Hz).
pub const WINDOW: usize = 12;
/// Most frames the sensors may read the rotors late by.
pub const MAX_DELAY: usize = 3;
/// Height above the first frame's barometer above which a frame is airborne, m.
pub const AIRBORNE_M: f64 = 2.0;
/// Least airborne seconds to identify from.
pub const MIN_AIRBORNE_S: f64 = 60.0;

/// Why flights cannot be identified from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// The prior vehicle is invalid.
    #[error(transparent)]
    Prior(#[from] observer::params::ParamsError),
    /// Too little airborne flight with every sensor.
    #[error(
        "{seconds:.1} s of airborne flight with IMU, AHRS and GPS; identification needs {MIN_AIRBORNE_S} s or more (5 minutes give each ratio to about 1 %)"
    )]
    TooShort {
        /// Seconds of usable windows.
        seconds: f64,
    },
    /// The fit's equations are singular: the flights do not move the vehicle enough.
    #[error(
        "the flights do not excite {0}: fly manoeuvres (climbs, turns, speed changes) and try again"
    )]
    Unexcited(&'static str),
}

/// One identified quantity: its value, its standard deviation and the prior's value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// What it is.
    pub name: &'static str,
    /// The identified value.
    pub value: f64,
    /// Its standard deviation (one sigma).
    pub sigma: f64,
    /// The prior vehicle's value.
    pub prior: f64,
    /// The unit.
    pub unit: &'static str,
}

/// What identification found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Identified {
    /// The prior vehicle with the identified parameters in.
    #[serde(skip)]
    pub vehicle: Params,
    /// The identified ratios ([`RATIOS`] order).
    pub estimates: Vec<Estimate>,
    /// Airborne seconds the windows cover.
    pub airborne_s: f64,
    /// Frames the accelerometer and the gyro read the rotors late by.
    pub delay_frames: [usize; 2],
    /// Share of each equation's variance the fit explains: specific force x, y, z, rates p, q, r.
    pub explained: [f64; 6],
}

/// The names and units of the ratios identified.
pub const RATIOS: [(&str, &str); 10] = [
    (
        "thrust per unit mass at full command, KT wmax^2 / m",
        "m/s^2",
    ),
    ("thrust expo", ""),
    ("roll torque per unit inertia, L KT wmax^2 / Ix", "rad/s^2"),
    ("pitch torque per unit inertia, L KT wmax^2 / Iy", "rad/s^2"),
    ("yaw torque per unit inertia, KQ wmax^2 / Iz", "rad/s^2"),
    ("motor time constant", "s"),
    ("linear drag per unit mass, kd / m", "1/s"),
    ("roll rate damping, kr / Ix", "1/s"),
    ("pitch rate damping, kr / Iy", "1/s"),
    ("yaw rate damping, kr / Iz", "1/s"),
];

/// The ratios of `p`, in [`RATIOS`] order.
pub fn ratios(p: &Params) -> [f64; 10] {
    let w2 = p.max_rotor_speed().powi(2);
    let [ix, iy, iz] = p.inertia;
    let thrust = p.thrust_coefficient * w2;
    [
        thrust / p.mass,
        p.thrust_expo,
        p.arm_length * thrust / ix,
        p.arm_length * thrust / iy,
        p.torque_coefficient * w2 / iz,
        p.motor_time_constant,
        p.linear_drag / p.mass,
        p.angular_drag / ix,
        p.angular_drag / iy,
        p.angular_drag / iz,
    ]
}

/// The motors' geometry as the torque equations take it: roll and pitch arms over the arm
/// length, and the yaw sign, per motor.
fn geometry(p: &Params) -> [[f64; 3]; 4] {
    p.frame.motors().map(|m| {
        let (s, c) = m.bearing_deg.to_radians().sin_cos();
        let spin = match m.spin {
            Spin::Ccw => 1.0,
            Spin::Cw => -1.0,
        };
        [-s, c, spin]
    })
}

/// One frame's inputs, as the equations need them.
#[derive(Debug, Clone, Copy)]
struct FrameInputs {
    /// Seconds since the previous frame.
    dt: f64,
    /// The motors' commands, 0 to 1.
    cmd: [f64; 4],
    /// The window whose equations it is part of (none: not airborne, or a sensor missing).
    window: Option<u32>,
    /// The accelerometer's z reading, m/s^2, when airborne with every sensor (else NaN).
    accel_z: f64,
}

/// One flight's frames as the equations need them.
#[derive(Debug, Clone, Default)]
pub struct Flight {
    frames: Vec<FrameInputs>,
    windows: Windows,
}

impl Flight {
    /// A flight from its frames, in order, for the vehicle `prior` (its PWM range).
    pub fn new(frames: impl IntoIterator<Item = Frame>, prior: &Params) -> Flight {
        let needed = VALID_IMU1 | VALID_AHRS | VALID_GPS;
        let mut flight = Flight::default();
        let mut ground: Option<f64> = None;
        let mut previous_us: Option<u64> = None;
        // the frames of the window filling: the gyro before it, then each frame's sensors
        let mut pending: Vec<Sensors> = Vec::with_capacity(WINDOW + 1);
        let mut last_sensors: Option<Sensors> = None;
        for frame in frames {
            let dt = previous_us.map_or(0.0, |t| frame.time_us.saturating_sub(t) as f64 * 1e-6);
            previous_us = Some(frame.time_us);
            let span = prior.pwm_max - prior.pwm_min;
            let cmd = std::array::from_fn(|i| {
                ((f64::from(frame.pwm[i]) - prior.pwm_min) / span).clamp(0.0, 1.0)
            });
            let ground = *ground.get_or_insert(frame.baro_altitude);
            let usable = frame.valid & needed == needed
                && frame.baro_altitude - ground > AIRBORNE_M
                && dt > 0.0;
            let sensors = usable.then(|| Sensors::of(&frame, dt));
            let mut window = None;
            match (sensors, last_sensors) {
                (Some(s), Some(before)) => {
                    if pending.is_empty() {
                        pending.push(before);
                    }
                    pending.push(s);
                    window = Some(flight.windows.len() as u32);
                    if pending.len() == WINDOW + 1 {
                        flight.windows.push(&pending);
                        pending.clear();
                    }
                }
                // a window interrupted is dropped
                _ => flight.drop_window(&mut pending),
            }
            last_sensors = sensors;
            flight.frames.push(FrameInputs {
                dt,
                cmd,
                window,
                accel_z: sensors.map_or(f64::NAN, |s| s.accel[2]),
            });
        }
        // a window left unfilled is dropped
        flight.drop_window(&mut pending);
        flight
    }

    /// Drops the window filling (`pending`: the frame before it, then its frames so far): its
    /// frames, the last ones taken, lose their mark.
    fn drop_window(&mut self, pending: &mut Vec<Sensors>) {
        let start = self.frames.len() - pending.len().saturating_sub(1);
        self.frames[start..]
            .iter_mut()
            .for_each(|f| f.window = None);
        pending.clear();
    }

    /// Airborne seconds its windows cover.
    pub fn airborne_s(&self) -> f64 {
        self.windows.seconds()
    }
}

/// One frame's sensors, for the equations.
#[derive(Debug, Clone, Copy)]
struct Sensors {
    dt: f64,
    gyro: [f64; 3],
    accel: [f64; 3],
    /// Body-to-earth rotation from the AHRS attitude.
    rotation: Rotation3<f64>,
    velocity: [f64; 3],
}

impl Sensors {
    fn of(frame: &Frame, dt: f64) -> Sensors {
        let [roll, pitch, yaw] = frame.ahrs_attitude;
        Sensors {
            dt,
            gyro: frame.imu_gyro[0],
            accel: frame.imu_accel[0],
            rotation: Rotation3::from_euler_angles(roll, pitch, yaw),
            velocity: frame.gps_velocity_ned,
        }
    }
}

/// Identifies the ratios of [`RATIOS`] from `flights`, and the vehicle: `prior` with them in.
pub fn identify(flights: &[Flight], prior: &Params) -> Result<Identified, IdentifyError> {
    prior.validate()?;
    let airborne_s: f64 = flights.iter().map(Flight::airborne_s).sum();
    if airborne_s < MIN_AIRBORNE_S {
        return Err(IdentifyError::TooShort {
            seconds: airborne_s,
        });
    }
    let geometry = geometry(prior);
    let best = search::best(flights, &geometry, prior)?;
    Ok(estimates(&best, prior, airborne_s))
}

/// The identified vehicle and its ratios from the best fit.
fn estimates(best: &search::Best, prior: &Params, airborne_s: f64) -> Identified {
    let Fit {
        translation,
        rotation,
        ..
    } = &best.fit;
    let prior_ratios = ratios(prior);
    let (thrust, thrust_sigma) = translation.coefficient(0);
    let (drag, drag_sigma) = translation.coefficient(1);
    let axes: [((f64, f64), (f64, f64)); 3] =
        std::array::from_fn(|a| (rotation[a].coefficient(0), rotation[a].coefficient(1)));
    // the regressors' signs are the equations': thrust acts along -z, drag and damping against
    // the velocity and the rates
    let values = [
        (-thrust, thrust_sigma),
        best.expo,
        axes[0].0,
        axes[1].0,
        axes[2].0,
        best.tau,
        (-drag, drag_sigma),
        (-axes[0].1.0, axes[0].1.1),
        (-axes[1].1.0, axes[1].1.1),
        (-axes[2].1.0, axes[2].1.1),
    ];
    let estimates = RATIOS
        .iter()
        .zip(values)
        .zip(prior_ratios)
        .map(|((&(name, unit), (value, sigma)), prior)| Estimate {
            name,
            value,
            sigma,
            prior,
            unit,
        })
        .collect::<Vec<_>>();
    let w2 = prior.max_rotor_speed().powi(2);
    let mut vehicle = prior.clone();
    let kt_w2 = estimates[0].value * prior.mass;
    vehicle.thrust_coefficient = kt_w2 / w2;
    vehicle.thrust_expo = estimates[1].value.clamp(0.0, 1.0);
    vehicle.inertia[0] = prior.arm_length * kt_w2 / estimates[2].value;
    vehicle.inertia[1] = prior.arm_length * kt_w2 / estimates[3].value;
    vehicle.torque_coefficient = estimates[4].value * prior.inertia[2] / w2;
    vehicle.motor_time_constant = estimates[5].value.max(0.0);
    vehicle.linear_drag = (estimates[6].value * prior.mass).max(0.0);
    let damping: f64 = (0..3)
        .map(|a| estimates[7 + a].value * vehicle.inertia[a])
        .sum::<f64>()
        / 3.0;
    vehicle.angular_drag = damping.max(0.0);
    Identified {
        vehicle,
        estimates,
        airborne_s,
        delay_frames: best.delay,
        explained: best.fit.explained(),
    }
}
