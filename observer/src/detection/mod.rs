//! Fault detection on the sensor residuals: normalised residuals, the change-detection tests
//! each fault's shape calls for ([`change`]), and isolation to the sensor at fault.

pub mod calibration;
pub mod change;
