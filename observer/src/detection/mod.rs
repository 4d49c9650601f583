//! Fault detection and isolation on the sensor residuals: the residuals tested ([`residue`]),
//! the change-detection tests each fault's shape calls for ([`change`]), the detector that
//! normalises, tests and names the sensor at fault ([`detector`]), the autopilot-like gate it is
//! measured against ([`gate`]), and what is learnt from fault-free flight ([`calibration`],
//! [`settings`]).

pub mod calibration;
pub mod change;
pub mod detector;
pub mod gate;
pub mod residue;
pub mod settings;

use std::fmt;

/// What an alarm names. Each class has one bit of the residual's `alarms`, at its position in
/// [`FaultClass::ALL`].
///
/// The signature table, first match wins, over the tests standing in an alarm's first frames:
///
/// | class | signature |
/// | --- | --- |
/// | unexplained | three or more of the GPS, the barometer, the gyro and the accelerometer respond at once: no single sensor's fault (nor a motor's, which moves two) does that; the model itself is broken (another vehicle, a collision, a disturbance beyond it) |
/// | GPS | a GPS fix's step disagrees with its velocity; or only GPS residuals respond |
/// | gyro | the gyro residuals' frame-to-frame spread grows (noise), the accelerometer's do not |
/// | actuator | the gyro residuals shift (an unmodelled torque), with or without the accelerometer's (lost thrust) |
/// | accelerometer | the accelerometer residuals respond, the gyros do not |
/// | barometer | the barometer residual or its disagreement with GPS height responds |
/// | attitude | only the AHRS attitude residuals respond |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultClass {
    /// A GPS fault (a glitch).
    Gps,
    /// A barometer fault (a drift).
    Baro,
    /// A gyro fault (noise).
    Gyro,
    /// An accelerometer fault (a bias).
    Accel,
    /// The autopilot's attitude estimate disagrees with the model.
    Attitude,
    /// A motor or propeller fault (thrust lost).
    Actuator,
    /// The residuals break the model with no sensor's signature.
    Unexplained,
}

impl FaultClass {
    /// Every class, in bit order.
    pub const ALL: [FaultClass; 7] = [
        FaultClass::Gps,
        FaultClass::Baro,
        FaultClass::Gyro,
        FaultClass::Accel,
        FaultClass::Attitude,
        FaultClass::Actuator,
        FaultClass::Unexplained,
    ];

    /// Its bit in `alarms`.
    pub const fn bit(self) -> u64 {
        1 << self as u32
    }

    /// The classes whose bits `alarms` sets.
    pub fn in_bits(alarms: u64) -> impl Iterator<Item = FaultClass> {
        FaultClass::ALL
            .into_iter()
            .filter(move |c| alarms & c.bit() != 0)
    }

    /// Lowercase name, as logs, files and flags write it.
    pub const fn name(self) -> &'static str {
        match self {
            FaultClass::Gps => "gps",
            FaultClass::Baro => "baro",
            FaultClass::Gyro => "gyro",
            FaultClass::Accel => "accel",
            FaultClass::Attitude => "attitude",
            FaultClass::Actuator => "actuator",
            FaultClass::Unexplained => "unexplained",
        }
    }
}

impl fmt::Display for FaultClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
