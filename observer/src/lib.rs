//! The mathematics of the SITL diagnostic observer, with no I/O.
//!
//! - [`model`]: the quadrotor's nonlinear dynamics in NED and its linearisation at hover;
//! - [`mixer`]: motor PWM to virtual inputs (thrust and body torques);
//! - [`output`]: what each sensor should read, `y = h(x, u)`, and its C and D at hover;
//! - [`observability`]: which states a set of output channels cannot see;
//! - [`place`]: robust pole placement (KNV method 0, Tits-Yang) on faer;
//! - [`discrete`]: the exact zero-order-hold discretisation of the observer;
//! - [`design`]: linearisation, observability and placement of the gain H;
//! - [`observer`]: the per-frame Luenberger observer and its residual;
//! - [`detection`]: change-detection tests on the residuals, and isolation (in progress);
//! - [`schedule`]: re-linearisation at the current yaw as the vehicle turns;
//! - [`config`]: the vehicle and observer configuration, loadable from TOML.

pub mod config;
pub mod design;
pub mod detection;
pub mod discrete;
pub mod expm;
pub mod mixer;
pub mod model;
pub mod observability;
pub mod observer;
pub mod output;
pub mod params;
pub mod place;
pub mod schedule;
pub mod state;
