//! The mathematics of the SITL diagnostic observer, with no I/O.
//!
//! - [`model`]: the quadrotor's nonlinear dynamics in NED and its linearisation at hover;
//! - [`state`]: the 12 states by name, and angle wrapping;
//! - [`params`]: the vehicle's physical parameters;
//! - [`mixer`]: motor PWM to virtual inputs (thrust and body torques), and the rotors' lag;
//! - [`output`]: what each sensor should read, `y = h(x, u)`, and its C and D at hover;
//! - [`observability`]: which states a set of output channels cannot see;
//! - [`place`]: robust pole placement (KNV method 0, Tits-Yang) on faer;
//! - [`expm`] and [`discrete`]: the exact zero-order-hold discretisation of the observer;
//! - [`design`]: linearisation, observability and placement of the gain H;
//! - [`luenberger`]: the per-frame Luenberger observer and its residual;
//! - [`schedule`]: re-linearisation at the current yaw as the vehicle turns;
//! - [`detection`]: fault detection and isolation on the residuals: the signals tested, the
//!   change tests, the detector that names the sensor at fault, the autopilot-like gate, and
//!   calibration from fault-free flight;
//! - [`model_fit`]: whether the model fits the vehicle flown, judged from fault-free flight;
//! - [`config`]: the vehicle and observer configuration, loadable from TOML.
//!
//! The fault classes an alarm names are the wire's (`wire::Alarm`), so that the detector, the
//! residual's alarm bits and the C header share one definition.

pub mod config;
pub mod design;
pub mod detection;
pub mod discrete;
pub mod expm;
pub mod luenberger;
pub mod mixer;
pub mod model;
pub mod model_fit;
pub mod observability;
pub mod output;
pub mod params;
pub mod place;
pub mod schedule;
pub mod state;
