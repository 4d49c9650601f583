//! The built-in stand-in for ArduPilot SITL with AirSim, so that the whole system runs anywhere.
//!
//! - [`airframe`]: the report's drone as a rigid body with lagged rotors, drag and ground contact;
//! - [`wind`]: mean wind and turbulence with SITL's parameters;
//! - [`sensors`]: IMUs, GPS, barometer and compass, with noise and the report's four faults;
//! - [`scenario`]: the faults (the report's four and a motor losing thrust) and their schedule;
//! - [`estimator`]: the navigation estimate the controller flies from, with its test ratios;
//! - [`controller`]: an ArduPilot-shaped cascade of loops and its mixer;
//! - [`mission`]: what it flies, by name, from a file, or drawn from a seed;
//! - [`simulation`]: all of it stepped at the SITL rate, one wire [`wire::Frame`] per step, and the
//!   physics alone for ArduPilot's JSON backend;
//! - [`json`]: SITL's JSON physics protocol;
//! - [`model_flight`]: reference flights on the observer's own model, for tests and benchmarks.

pub mod airframe;
pub mod controller;
pub mod estimator;
pub mod json;
pub mod mission;
pub mod model_flight;
pub mod scenario;
pub mod sensors;
pub mod simulation;
pub mod wind;
