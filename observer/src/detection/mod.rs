//! Fault detection and isolation on the sensor residuals: the signals tested ([`signal`]),
//! the change-detection tests each fault's shape calls for ([`change`]), the detector that
//! normalises, tests and names the sensor at fault ([`detector`]), the autopilot-like gate it is
//! measured against ([`gate`]), the hold of a GPS alarm while a glitch stands ([`hold`]), and
//! what is learnt from fault-free flight ([`calibration`],
//! [`settings`], and the tails of the tests' statistics that set their thresholds: [`tail`]).
//!
//! An alarm names a fault class, a [`wire::Alarm`]: one bit of the residual's `alarms` each.
//!
//! The signature table, first match wins, over the tests standing in an alarm's first frames:
//!
//! | class | signature |
//! | --- | --- |
//! | unexplained | three or more of the GPS, the barometer, the gyro and the accelerometer respond at once: no single sensor's fault (nor a motor's, which moves two) does that; the model itself is broken (another vehicle, a collision, a disturbance beyond it) |
//! | GPS | a GPS fix's step disagrees with its velocity; or only GPS residuals respond |
//! | gyro | the gyro residuals' frame-to-frame spread grows (noise), the accelerometer's do not |
//! | actuator | the gyro residuals shift (an unmodelled torque), with or without the accelerometer's (lost thrust) |
//! | accelerometer | the accelerometer residuals respond, the gyros do not |
//! | barometer | the barometer residual or its disagreement with GPS height responds |
//! | attitude | only the AHRS attitude residuals respond |

pub mod calibration;
pub mod change;
pub mod detector;
pub mod gate;
pub mod hold;
pub mod settings;
pub mod signal;
pub mod tail;
